"""damper_node: closes the loop, turning the caster state into a king-pin yaw torque command.

Topics (relative; SI units):
- sub ``caster/state`` (sensor_msgs/JointState, joint ``caster``: angle [rad], rate [rad/s]).
- sub ``towing/velocity`` (geometry_msgs/TwistStamped, twist.linear.x [m/s]) for the schedule.
- pub ``damper/torque_command`` (geometry_msgs/WrenchStamped, torque.z [N m], stamped with the state's
  stamp so the loop latency can be measured); pub ``/diagnostics``.
Parameters: ``mode`` (off | passive | scheduled | active), gains, limits and the watchdog (see
:class:`shimmy_ros.control.damper.DamperSettings`); ``schedule_file`` (YAML from ``shimmy schedule``,
relative paths under config/damping/); ``towing_speed`` [m/s] until a speed message arrives. All can be
changed at run time; invalid values are refused with a reason.
"""

from __future__ import annotations

import math
import time
from pathlib import Path

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from geometry_msgs.msg import TwistStamped, WrenchStamped
from rcl_interfaces.msg import SetParametersResult
from rclpy.clock import Clock, ClockType
from rclpy.context import Context
from rclpy.qos import QoSProfile
from sensor_msgs.msg import JointState

from shimmy_ros.analysis.damping_schedule import ScheduleTable
from shimmy_ros.config_paths import config_dir
from shimmy_ros.control.damper import DamperController, DamperSettings, TableSchedule
from shimmy_ros.nodes.base import ShimmyNode
from shimmy_ros.nodes.diagnostics import node_status, publish_status
from shimmy_ros.nodes.runner import NodeConfigError, main_for

NODE_NAME = "shimmy_damper"
SETTING_PARAMETERS = (
    ("mode", "off", "off | passive | scheduled | active"),
    ("passive_damping", 0.0, "viscous yaw damping of the passive mode [N m s/rad]"),
    ("angle_gain", 0.0, "active mode: torque per caster angle [N m/rad]"),
    ("rate_gain", 0.0, "active mode: torque per caster rate [N m s/rad]"),
    ("torque_limit", 10.0, "saturation of the commanded torque [N m]"),
    ("torque_rate_limit", 1000.0, "slew limit of the commanded torque [N m/s]"),
    ("watchdog_timeout", 0.1, "state older than this [s] makes the command ramp to 0"),
)


def _mode_name(value) -> str:
    return "off" if value is False else str(value)


def load_schedule(path_text: str) -> TableSchedule | None:
    """Load a damping schedule; relative paths are under config/damping/. Empty text: none."""
    if not path_text:
        return None
    path = Path(path_text)
    if not path.is_absolute():
        path = config_dir() / "damping" / path
    table = ScheduleTable.from_yaml(path)
    return TableSchedule(table.speeds, table.dampings)


class DamperNode(ShimmyNode):
    """Answer every caster state with a limited yaw torque; fall back to 0 when the state stops."""

    def __init__(self, context: Context | None = None, **kwargs):
        super().__init__(NODE_NAME, context=context, **kwargs)
        values = {}
        for name, default, text in SETTING_PARAMETERS:
            # YAML reads an unquoted `mode:=off` as the boolean false: accept it as 'off'.
            values[name] = self.declare(name, default, text, dynamic_typing=name == "mode")
        values["mode"] = _mode_name(values["mode"])
        schedule_file = self.declare("schedule_file", "", "damping schedule YAML (config/damping/)")
        self.speed = float(self.declare("towing_speed", 1.0, "speed for the schedule [m/s]"))
        try:
            self.schedule = load_schedule(schedule_file)
            self.controller = DamperController(DamperSettings(**values), self.schedule)
        except (OSError, KeyError, ValueError) as exc:
            raise NodeConfigError(f"damper settings rejected: {exc}") from exc
        self.commands_sent = 0
        self.rejected_states = 0
        self._command_msg = WrenchStamped()
        self._command_msg.header.frame_id = "kingpin"
        qos = QoSProfile(depth=100)
        self.command_pub = self.create_publisher(WrenchStamped, "damper/torque_command", qos)
        self.diag_pub = self.create_publisher(DiagnosticArray, "/diagnostics", 10)
        # A short queue: a burst of states is answered in order, but no long backlog can build up.
        self.create_subscription(JointState, "caster/state", self._on_state, 10)
        self.create_subscription(TwistStamped, "towing/velocity", self._on_speed, 10)
        self.add_on_set_parameters_callback(self._on_set_parameters)
        steady = Clock(clock_type=ClockType.STEADY_TIME)
        self.create_timer(0.01, self._on_watchdog, clock=steady)
        self.create_timer(1.0, self._publish_diagnostics, clock=steady)
        self.get_logger().info(
            f"damper mode {values['mode']}, torque limit {values['torque_limit']:g} N m; answering "
            f"{self.resolve_topic_name('caster/state')} on {self.resolve_topic_name('damper/torque_command')}"
            + (f", schedule {schedule_file}" if schedule_file else "")
        )

    def _on_set_parameters(self, params) -> SetParametersResult:
        settings = dict(vars(self.controller.settings))
        schedule = self.schedule
        speed = self.speed
        for p in params:
            if p.name == "mode":
                settings["mode"] = _mode_name(p.value)
            elif p.name in settings:
                settings[p.name] = p.value
            elif p.name == "schedule_file":
                try:
                    schedule = load_schedule(p.value)
                except (OSError, KeyError, ValueError) as exc:
                    return SetParametersResult(successful=False, reason=f"schedule_file: {exc}")
            elif p.name == "towing_speed":
                if not math.isfinite(p.value):
                    return SetParametersResult(successful=False, reason="towing_speed must be finite")
                speed = p.value
        try:
            # The new controller continues from the last command, so a mode switch respects the slew limit.
            controller = self.controller.with_settings(DamperSettings(**settings), schedule)
        except (TypeError, ValueError) as exc:
            return SetParametersResult(successful=False, reason=str(exc))
        self.controller, self.schedule, self.speed = controller, schedule, speed
        return SetParametersResult(successful=True)

    def _on_speed(self, msg: TwistStamped) -> None:
        if math.isfinite(msg.twist.linear.x):
            self.speed = msg.twist.linear.x

    def _publish(self, torque: float, stamp) -> None:
        cmd = self._command_msg  # reused: building a message costs about half of this callback
        cmd.header.stamp.sec, cmd.header.stamp.nanosec = stamp.sec, stamp.nanosec
        cmd.wrench.torque.z = float(torque)
        self.command_pub.publish(cmd)
        self.commands_sent += 1

    def _on_state(self, msg: JointState) -> None:
        try:
            i = list(msg.name).index("caster")
            angle, rate = msg.position[i], msg.velocity[i]
        except (ValueError, IndexError):
            self.rejected_states += 1
            return
        torque = self.controller.on_state(time.monotonic(), angle, rate, self.speed)
        if torque is None:
            self.rejected_states += 1
            return
        self._publish(torque, msg.header.stamp)

    def _on_watchdog(self) -> None:
        torque = self.controller.tick(time.monotonic())
        if torque is not None and self.controller.has_state:
            self._publish(torque, self.get_clock().now().to_msg())

    def health_status(self) -> DiagnosticStatus:
        """Return the damper's DiagnosticStatus (WARN while the state is stale or saturated)."""
        c = self.controller
        s = c.settings
        warnings = self.graph_warnings()
        if c.stale:
            warnings.insert(0, "caster state stale: commanding 0 N m")
        elif c.saturated:
            warnings.insert(0, "torque saturated")
        if warnings:
            level, message = DiagnosticStatus.WARN, "; ".join(warnings)
        else:
            level, message = DiagnosticStatus.OK, f"mode {s.mode}"
        values = {
            "mode": s.mode,
            "torque_Nm": f"{c.torque:g}",
            "stale": str(c.stale),
            "saturated": str(c.saturated),
            "commands_sent": str(self.commands_sent),
            "rejected_states": str(self.rejected_states),
            "towing_speed_mps": f"{self.speed:g}",
        }
        if s.mode == "scheduled":
            values["scheduled_damping_Nms_per_rad"] = f"{self.schedule.damping_at(self.speed):g}"
        return node_status(self, "damper", level, message, values)

    def _publish_diagnostics(self) -> None:
        publish_status(self.diag_pub, self.health_status(), self.get_clock().now().to_msg())


def main() -> None:
    """Run damper_node until SIGINT."""
    main_for(DamperNode)


if __name__ == "__main__":
    main()
