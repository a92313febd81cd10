"""damper_node: turns the caster state into a king-pin yaw torque command.

Topics: subscribes ``caster/state`` (sensor_msgs/JointState); publishes
``damper/torque_command`` (geometry_msgs/WrenchStamped, torque.z = yaw torque [N m]).
Mode ``off`` (the only one so far) commands zero torque for every state received.
"""

from __future__ import annotations

from geometry_msgs.msg import WrenchStamped
from rclpy.context import Context
from rclpy.node import Node
from sensor_msgs.msg import JointState

from shimmy_ros.nodes.runner import main_for

NODE_NAME = "shimmy_damper"


class DamperNode(Node):
    """Answer every caster state with a yaw torque command."""

    def __init__(self, context: Context | None = None, **kwargs):
        super().__init__(NODE_NAME, context=context, **kwargs)
        self.commands_sent = 0
        self.command_pub = self.create_publisher(WrenchStamped, "damper/torque_command", 10)
        self.create_subscription(JointState, "caster/state", self._on_state, 10)

    def _on_state(self, msg: JointState) -> None:
        cmd = WrenchStamped()
        cmd.header.stamp = msg.header.stamp
        cmd.header.frame_id = "kingpin"
        cmd.wrench.torque.z = 0.0
        self.command_pub.publish(cmd)
        self.commands_sent += 1


def main() -> None:
    """Run damper_node until SIGINT."""
    main_for(DamperNode)


if __name__ == "__main__":
    main()
