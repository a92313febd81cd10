"""recorder_node: subscribes to the caster state; counts it until bag writing is added.

Topics: subscribes ``caster/state`` (sensor_msgs/JointState).
"""

from __future__ import annotations

from rclpy.context import Context
from rclpy.node import Node
from sensor_msgs.msg import JointState

from shimmy_ros.nodes.runner import main_for

NODE_NAME = "shimmy_recorder"


class RecorderNode(Node):
    """Count the caster states it would record."""

    def __init__(self, context: Context | None = None, **kwargs):
        super().__init__(NODE_NAME, context=context, **kwargs)
        self.received = 0
        self.create_subscription(JointState, "caster/state", self._on_state, 100)

    def _on_state(self, msg: JointState) -> None:
        self.received += 1


def main() -> None:
    """Run recorder_node until SIGINT."""
    main_for(RecorderNode)


if __name__ == "__main__":
    main()
