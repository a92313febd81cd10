"""monitor_node: subscribes to the caster state and reports on /diagnostics.

Topics: subscribes ``caster/state`` (sensor_msgs/JointState); publishes ``/diagnostics``
(diagnostic_msgs/DiagnosticArray) once a second with the number of states received.
"""

from __future__ import annotations

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from rclpy.context import Context
from sensor_msgs.msg import JointState

from shimmy_ros.nodes.base import ShimmyNode
from shimmy_ros.nodes.diagnostics import node_status, publish_status
from shimmy_ros.nodes.runner import main_for

NODE_NAME = "shimmy_monitor"


class MonitorNode(ShimmyNode):
    """Count caster states and publish a diagnostic status about them."""

    def __init__(self, context: Context | None = None, **kwargs):
        super().__init__(NODE_NAME, context=context, **kwargs)
        self.received = 0
        self.create_subscription(JointState, "caster/state", self._on_state, 100)
        self.diag_pub = self.create_publisher(DiagnosticArray, "/diagnostics", 10)
        self.create_timer(1.0, self._publish_diagnostics)
        self.get_logger().info(f"monitoring {self.resolve_topic_name('caster/state')}")

    def _on_state(self, msg: JointState) -> None:
        self.received += 1

    def _publish_diagnostics(self) -> None:
        warnings = ([] if self.received else ["no caster state received"]) + self.graph_warnings()
        status = node_status(
            self,
            "caster state",
            DiagnosticStatus.WARN if warnings else DiagnosticStatus.OK,
            "; ".join(warnings) or "receiving caster state",
            {"states_received": str(self.received)},
        )
        publish_status(self.diag_pub, status, self.get_clock().now().to_msg())


def main() -> None:
    """Run monitor_node until SIGINT."""
    main_for(MonitorNode)


if __name__ == "__main__":
    main()
