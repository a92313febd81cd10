"""sim_node: steps a shimmy model at a fixed step and publishes the caster state.

Topics (relative names, so namespaces and remaps apply):
- publishes ``caster/state`` (sensor_msgs/JointState): joint ``caster`` with position =
  caster_angle [rad] and velocity = caster_rate [rad/s].
"""

from __future__ import annotations

from rclpy.context import Context
from rclpy.node import Node
from sensor_msgs.msg import JointState

from shimmy_ros.models import ParameterError, create_model
from shimmy_ros.nodes.runner import NodeConfigError, main_for

NODE_NAME = "shimmy_sim"


class SimNode(Node):
    """Publish the state of one model advanced in fixed steps on a wall-clock timer."""

    def __init__(self, context: Context | None = None, **kwargs):
        super().__init__(NODE_NAME, context=context, **kwargs)
        model_name = self.declare_parameter("model", "rigid_caster").value
        parameter_set = self.declare_parameter("parameter_set", "takacs2005_trolley").value
        self.publish_rate_hz = float(self.declare_parameter("publish_rate", 500.0).value)
        initial_angle = float(self.declare_parameter("initial_caster_angle", 0.05).value)
        if not self.publish_rate_hz > 0:
            raise NodeConfigError(f"publish_rate must be > 0 Hz, got {self.publish_rate_hz}")
        try:
            self.model = create_model(model_name, parameter_set or None)
        except ParameterError as exc:
            raise NodeConfigError(str(exc)) from exc
        self.state = self.model.initial_state(caster_angle=initial_angle)
        period = 1.0 / self.publish_rate_hz
        self.steps_per_period = max(1, round(period / self.model.default_time_step))
        self.time_step = period / self.steps_per_period
        self.sim_time = 0.0
        self.published = 0
        self.state_pub = self.create_publisher(JointState, "caster/state", 10)
        self.timer = self.create_timer(period, self._on_timer)

    def _on_timer(self) -> None:
        for _ in range(self.steps_per_period):
            self.state = self.model.step(self.state, self.time_step)
        self.sim_time += self.steps_per_period * self.time_step
        msg = JointState()
        msg.header.stamp = self.get_clock().now().to_msg()
        msg.name = ["caster"]
        angle_idx = self.model.state_index("caster_angle")
        rate_idx = self.model.state_index("caster_rate")
        msg.position = [float(self.state[angle_idx])]
        msg.velocity = [float(self.state[rate_idx])]
        self.state_pub.publish(msg)
        self.published += 1


def main() -> None:
    """Run sim_node until SIGINT."""
    main_for(SimNode)


if __name__ == "__main__":
    main()
