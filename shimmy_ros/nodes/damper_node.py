"""damper_node: closes the loop, turning the caster state into a king-pin yaw torque command.

Topics (relative; SI units):
- sub ``caster/state`` (sensor_msgs/JointState, the joint ``joint_name``: angle [rad], rate [rad/s];
  other joints ignored), QoS ``state_qos``: reliable or sensor_data (best effort). Without a velocity
  (an empty array) the rate is the backward difference of the positions over the stamps (the
  header's, or with ``stamp_source`` ``receive`` the node clock's at reception), as in the monitor.
- sub ``towing/velocity`` (``speed_msg_type``: TwistStamped, Twist or Odometry; linear.x [m/s]) for
  the schedule.
- sub ``monitor/estimate`` (std_msgs/Float64MultiArray of the monitor, names in ``layout.dim[0].label``):
  level, ``amplitude_rad`` and ``region_code`` drive mode ``auto``; an array without those names is
  counted (``malformed_estimates``) and ignored.
- sub ``/parameter_events`` with ``schedule_source`` ``map``: the sim's ``params.*`` (the map's
  operating point; the towing speed too until a ``towing/velocity`` message arrives).
- sub ``/diagnostics``: the raised rules of the monitor publishing ``monitor/estimate``, which an auto
  change's reason names (:mod:`shimmy_ros.nodes.monitor_status`).
- pub ``damper/torque_command`` (geometry_msgs/WrenchStamped, torque.z [N m], stamped with the state's
  stamp so the loop latency can be measured; the watchdog's commands with the last state's, so stamps
  never run back after a pause of the states); pub ``/diagnostics`` once a second and on every change
  of the auto law (message ``auto: from -> to: reason``, level the monitor's that caused it).
Parameters: ``mode`` (off | passive | scheduled | active | auto), gains, limits, the watchdog and the
auto settings (see :class:`shimmy_ros.control.damper.DamperSettings`); ``schedule_source`` ``table``
(``schedule_file``: YAML from ``shimmy schedule``, relative paths under config/damping/) or ``map``
(:class:`~shimmy_ros.control.schedules.MapDampingSchedule` of the sim's model and set, asked from
``sim_node`` unless ``model`` is given; ``map_field``, ``safety_factor``); ``gains_file`` (a
:class:`~shimmy_ros.control.schedules.GainTable`, relative paths under config/damping/);
``towing_speed`` [m/s] until a speed arrives. Given ``model``, ``params.*`` of its own are the map's
operating point (:mod:`shimmy_ros.nodes.model_parameters`; ``params.towing_speed`` the speed until one
arrives); without, given ``params.*`` are refused. Modes ``active`` and ``auto`` need an active law
(a gain table or non-zero gains). All but ``model``, ``parameter_set`` and ``sim_node`` can be changed
at run time; invalid values are refused with a reason.
"""

from __future__ import annotations

import math
import time

from builtin_interfaces.msg import Time
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from geometry_msgs.msg import WrenchStamped
from rcl_interfaces.msg import SetParametersResult
from rclpy.clock import Clock, ClockType
from rclpy.context import Context
from rclpy.qos import QoSProfile
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray

from shimmy_ros.control.auto import AutoEvent, MonitorEstimate
from shimmy_ros.control.damper import DamperController
from shimmy_ros.control.laws import (
    SCHEDULE_PARAMETERS,
    SCHEDULE_SOURCES,
    SETTING_PARAMETERS,
    DamperLaws,
    damper_laws,
    load_gains,
    load_schedule,
    mode_name,
)
from shimmy_ros.errors import ShimmyError
from shimmy_ros.estimation.joint_input import BackwardDifference, read_joint
from shimmy_ros.estimation.monitor import REGION_CODES
from shimmy_ros.maps.lookup import MapLookup
from shimmy_ros.nodes import vehicle_io
from shimmy_ros.nodes.base import ShimmyNode
from shimmy_ros.nodes.diagnostics import node_status, publish_status
from shimmy_ros.nodes.model_parameters import ModelParameters
from shimmy_ros.nodes.monitor_status import MonitorStatus
from shimmy_ros.nodes.runner import NodeConfigError, main_for
from shimmy_ros.nodes.sim_follower import SimFollower

NODE_NAME = "shimmy_damper"
LAW_LEVELS = {0: DiagnosticStatus.OK, 1: DiagnosticStatus.WARN, 2: DiagnosticStatus.ERROR}
# [s] an auto change waits this long for the monitor's status naming its rules before it is reported
# without them: the monitor publishes it at once on a level change, and at least once a second
RULES_WAIT_S = 1.5
# the laws' builders live in the core (control.laws), shared with the offline play
__all__ = ["SCHEDULE_SOURCES", "DamperNode", "load_gains", "load_schedule", "main"]


class DamperNode(ShimmyNode):
    """Answer every caster state with a limited yaw torque; fall back to 0 when the state stops."""

    CHECKED_AT_CONFIGURE = ("params.",)  # named by the given model, checked as it is built

    def __init__(self, context: Context | None = None, **kwargs):
        super().__init__(NODE_NAME, context=context, **kwargs)
        for name, default, text in SETTING_PARAMETERS:
            # YAML reads an unquoted `mode:=off` as the boolean false: accept it as 'off'.
            self.declare(name, default, text, dynamic_typing=name == "mode")
        for name, default, text in SCHEDULE_PARAMETERS:
            self.declare(name, default, text)
        self.declare(
            "model",
            "",
            "map schedule: whose map; empty: the sim's (asked from sim_node); while unconfigured only",
        )
        self.declare("parameter_set", "", "map schedule: the model's parameter set; while unconfigured only")
        self.declare(
            "sim_node", "shimmy_sim", "node whose model and params.* the map follows; while unconfigured only"
        )
        self.declare("towing_speed", 1.0, "schedule speed until towing/velocity arrives [m/s]")
        self.declare(
            "joint_name",
            "caster",
            "JointState joint of the caster; states without it, or with positions not one per name, are "
            "counted (rejected_states), and one without a velocity and no differenced rate yet (the "
            "first after a start or a gap) as states_without_rate, not answered",
        )
        vehicle_io.declare_state_qos(self)
        vehicle_io.declare_speed_msg_type(self)
        vehicle_io.declare_stamp_source(self)
        self.model_parameters = ModelParameters(self)
        self.model_parameters.declare_given_model()
        self.add_on_set_parameters_callback(self._on_set_parameters)
        self.start()

    def _configure(self) -> None:
        values = {name: self.value(name) for name, _, _ in (*SETTING_PARAMETERS, *SCHEDULE_PARAMETERS)}
        values["mode"] = mode_name(values["mode"])
        model, parameter_set = self.value("model"), self.value("parameter_set")
        self.sim_node = self.value("sim_node")
        self.speed = float(self.value("towing_speed"))
        self.joint = self.value("joint_name")
        state_qos = vehicle_io.state_subscription_qos(vehicle_io.state_qos(self), 10)
        speed_type = vehicle_io.speed_msg_type(self)
        self.stamp_source = vehicle_io.stamp_source(self)
        self._speed_from_topic = False
        self._no_model = f"waiting for the model of {self.resolve_topic_name(self.sim_node)}"
        given = self.model_parameters.given_model_values(model, parameter_set, self.sim_node)
        self.speed = given.get("towing_speed", self.speed)
        try:
            self.follower = SimFollower(
                self,
                self.sim_node,
                model,
                parameter_set,
                on_model=self._on_model,
                on_parameters=self._on_sim_parameters,
                enabled=lambda: self.laws.schedule_source == "map",
                parameters=given,
            )
            self.laws: DamperLaws = damper_laws(values, self.lookup, no_map_reason=self._no_model)
            self.controller = DamperController(
                self.laws.settings, self.laws.schedule, self.laws.gain_schedule
            )
        except (OSError, KeyError, ValueError, ShimmyError) as exc:
            raise NodeConfigError(f"damper settings rejected: {exc}") from exc
        self.commands_sent = 0
        self.rejected_states = 0
        self.states_without_rate = 0  # no velocity and no rate differenced yet (first after a gap)
        # A difference over more than the watchdog's timeout is no rate: the state is stale by then.
        self._rate = BackwardDifference(self.controller.settings.watchdog_timeout)
        self.estimates_received = 0
        self.malformed_estimates = 0
        self.auto_events: list[AutoEvent] = []
        self._labels = ""
        self._columns: tuple[int, int, int] | None = None  # level, amplitude_rad, region_code (-1: none)
        self._command_msg = WrenchStamped()
        self._command_msg.header.frame_id = "kingpin"
        self._state_stamp = Time()  # of the last state answered: the watchdog's commands carry it
        self._unnamed: tuple[AutoEvent, float] | None = None  # a change awaiting the rules; deadline [s]
        self.monitor_status = MonitorStatus(self, "monitor/estimate", self._on_monitor_rules)
        qos = QoSProfile(depth=100)
        self.command_pub = self.managed_publisher(WrenchStamped, "damper/torque_command", qos)
        self.diag_pub = self.managed_publisher(DiagnosticArray, "/diagnostics", 10)
        # A short queue: a burst of states is answered in order, but no long backlog can build up.
        self.managed_subscription(JointState, "caster/state", self._on_state, state_qos)
        vehicle_io.subscribe_towing_speed(self, speed_type, self._on_speed)
        self.managed_subscription(Float64MultiArray, "monitor/estimate", self._on_estimate, 10)
        self.get_logger().info(
            f"damper mode {values['mode']}, torque limit {values['torque_limit']:g} N m; answering "
            f"{self.resolve_topic_name('caster/state')} on {self.resolve_topic_name('damper/torque_command')}"
            + f", schedule {self.schedule_source}"
            + (f" {self.laws.schedule_file}" if self.laws.schedule_file else "")
            + (f", gains {self.laws.gains_file}" if self.laws.gains_file else "")
        )

    def _activate(self) -> None:
        steady = Clock(clock_type=ClockType.STEADY_TIME)
        self.activation_timer(0.01, self._on_watchdog, clock=steady)
        self.activation_timer(1.0, self._publish_diagnostics, clock=steady)

    @property
    def effective_mode(self) -> str:
        """The law of the last command: off, passive, scheduled, active, floor or fallback."""
        return self.controller.effective_mode

    @property
    def lookup(self) -> MapLookup | None:
        """The map of the followed model (None until known), which the map schedule answers from."""
        return self.follower.lookup

    @property
    def schedule_source(self) -> str:
        """Where the damping schedule comes from: table or map."""
        return self.laws.schedule_source

    @property
    def schedule(self):
        """The damping schedule of the scheduled law (None: none)."""
        return self.laws.schedule

    @property
    def gain_schedule(self):
        """The active law's gain table (None: the fixed gains)."""
        return self.laws.gain_schedule

    # -- following the sim's model -------------------------------------------------------------

    def _on_model(self, lookup: MapLookup | None) -> None:
        """Rebuild the map schedule on the sim's model, now known (``lookup``) or refused (None)."""
        if lookup is None:
            self._no_model = self.follower.error
        else:
            self.get_logger().info(
                f"map schedule following {self.follower.sim_fqn}: {self.follower.model_text}: "
                f"{lookup.reason or lookup.path}"
            )
        self.laws = self.laws.with_map(lookup, self._no_model)
        self.controller = self.controller.with_settings(
            self.controller.settings, self.laws.schedule, self.laws.gain_schedule
        )

    def _on_sim_parameters(self, changed: dict[str, float]) -> None:
        if "towing_speed" in changed and not self._speed_from_topic:
            self.speed = changed["towing_speed"]

    # -- parameters ----------------------------------------------------------------------------

    def _on_set_parameters(self, params) -> SetParametersResult:
        if not self.configured:  # unconfigured (or configuring): configure validates the values
            return SetParametersResult(successful=True)
        values = {}
        speed = self.speed
        for p in params:
            if p.name.startswith("params."):
                continue
            if p.name in ("model", "parameter_set", "sim_node", "autostart"):
                reason = f"{p.name} is read at configure only (cleanup, set, configure)"
                return SetParametersResult(successful=False, reason=reason)
            if p.name == "towing_speed":
                if not math.isfinite(p.value):
                    return SetParametersResult(successful=False, reason="towing_speed must be finite")
                speed = p.value
            else:
                values[p.name] = p.value
        try:
            laws = damper_laws(values, self.lookup, previous=self.laws, no_map_reason=self._no_model)
            # The new controller continues from the last command, so a mode switch respects the slew limit.
            controller = self.controller.with_settings(laws.settings, laws.schedule, laws.gain_schedule)
        except (TypeError, ValueError, OSError, KeyError, ShimmyError) as exc:
            return SetParametersResult(successful=False, reason=str(exc))
        result = self.model_parameters.on_set(params, self.follower)  # takes them if valid
        if not result.successful:
            return result
        self.controller, self.laws, self.speed = controller, laws, speed
        return SetParametersResult(successful=True)

    def _on_speed(self, speed: float) -> None:
        if math.isfinite(speed):
            self.speed = speed
            self._speed_from_topic = True

    def _estimate_columns(self, label: str) -> tuple[int, int, int] | None:
        """Return the indices of level, amplitude_rad and region_code (-1: absent) in ``label``'s names."""
        if label != self._labels:
            names = [n.strip() for n in label.split(",")]
            self._labels = label
            if "level" in names and "amplitude_rad" in names:
                region = names.index("region_code") if "region_code" in names else -1
                self._columns = (names.index("level"), names.index("amplitude_rad"), region)
            else:
                self._columns = None
        return self._columns

    def _on_estimate(self, msg: Float64MultiArray) -> None:
        if not self.active:
            return
        now = time.monotonic()
        self.estimates_received += 1
        columns = self._estimate_columns(msg.layout.dim[0].label if msg.layout.dim else "")
        data = msg.data
        if columns is None or max(columns) >= len(data) or not math.isfinite(data[columns[0]]):
            self.malformed_estimates += 1
            return
        level, amplitude, region_code = (data[i] if i >= 0 else math.nan for i in columns)
        code = int(region_code) if math.isfinite(region_code) else -1
        region = REGION_CODES[code] if 0 <= code < len(REGION_CODES) else ""
        rules = self.monitor_status.rules_at(int(level))
        estimate = MonitorEstimate(time.monotonic_ns(), int(level), float(amplitude), region, rules)
        event = self.controller.on_estimate(now, estimate)
        if event is None:
            return
        if not event.rules_known:
            self._report_unnamed()  # an earlier change still waiting: as it is, first
            self._unnamed = (event, now + RULES_WAIT_S)  # its status is on its way: name the rule
        else:
            self._report(event)

    def _on_monitor_rules(self, rules: tuple[str, ...]) -> None:
        if self._unnamed is None or not self.active:
            return
        event = self._unnamed[0]
        named = self.monitor_status.rules_at(event.level)
        if named is not None:
            self._unnamed = None
            auto = self.controller.auto
            self._report(auto.name_rules(event, named) if auto is not None else event)

    def _report_unnamed(self, now: float | None = None) -> None:
        """Report the change waiting for the monitor's rules without them (at once, or from ``now`` on)."""
        if self._unnamed is not None and (now is None or now >= self._unnamed[1]):
            event, self._unnamed = self._unnamed[0], None
            self._report(event)

    def _publish(self, torque: float, stamp) -> None:
        cmd = self._command_msg  # reused: building a message costs about half of this callback
        cmd.header.stamp.sec, cmd.header.stamp.nanosec = stamp.sec, stamp.nanosec
        cmd.wrench.torque.z = float(torque)
        self.command_pub.publish(cmd)
        self.commands_sent += 1

    def _on_state(self, msg: JointState) -> None:
        if not self.active:  # an inactive damper commands nothing
            return
        problem, angle, rate = read_joint(msg.name, msg.position, msg.velocity, self.joint)
        if problem:  # not this joint, or positions not one per name
            self.rejected_states += 1
            return
        differenced = self._rate.rate(vehicle_io.state_stamp_ns(self, msg, self.stamp_source), angle)
        if rate is None:
            if math.isfinite(angle) and not math.isfinite(differenced):
                self.states_without_rate += 1
                return
            rate = differenced
        torque = self.controller.on_state(time.monotonic(), angle, rate, self.speed)
        if torque is None:
            self.rejected_states += 1
            return
        self._state_stamp = msg.header.stamp
        self._publish(torque, msg.header.stamp)

    def _on_watchdog(self) -> None:
        if not self.active:  # a tick already queued when the timer was destroyed
            return
        now = time.monotonic()
        self.follower.ask()
        self._report_unnamed(now)
        self._report(self.controller.check_monitor(now))
        torque = self.controller.tick(now)
        if torque is not None and self.controller.has_state:
            # the last state's stamp, not this node's clock: a sim's stamps stand still while it
            # pauses, so a clock stamp here would be followed by older ones when it resumes
            self._publish(torque, self._state_stamp)

    def _report(self, event: AutoEvent | None) -> None:
        """Log an auto transition and publish it on /diagnostics at once (after one still waiting)."""
        if event is None:
            return
        self._report_unnamed()
        self.auto_events.append(event)
        level = LAW_LEVELS[event.level]
        # rclpy ties a severity to its call site: one call per severity
        if event.level:
            self.get_logger().warning(event.message())
        else:
            self.get_logger().info(event.message())
        status = self.health_status()
        status.level, status.message = level, event.message()
        publish_status(self.diag_pub, status, self.get_clock().now().to_msg())

    def health_status(self) -> DiagnosticStatus:
        """Return the damper's DiagnosticStatus (WARN while the state is stale or saturated)."""
        c = self.controller
        s = c.settings
        warnings = self.graph_warnings()
        if c.stale:
            warnings.insert(0, "caster state stale: commanding 0 N m")
        elif c.saturated:
            warnings.insert(0, "torque saturated")
        if c.effective_mode == "active" and not (c.gains[0] or c.gains[1]):
            source = self.laws.gains_file or "angle_gain, rate_gain"
            warnings.insert(0, f"active law empty: gains (0, 0) at {self.speed:g} m/s ({source})")
        if warnings:
            level, message = DiagnosticStatus.WARN, "; ".join(warnings)
        else:
            level, message = DiagnosticStatus.OK, f"mode {s.mode}"
        values = {
            "mode": s.mode,
            "effective_mode": c.effective_mode,
            "damping_Nms_per_rad": f"{c.damping:g}",
            "angle_gain_Nm_per_rad": f"{c.gains[0]:g}",
            "rate_gain_Nms_per_rad": f"{c.gains[1]:g}",
            "torque_Nm": f"{c.torque:g}",
            "stale": str(c.stale),
            "saturated": str(c.saturated),
            "commands_sent": str(self.commands_sent),
            "rejected_states": str(self.rejected_states),
            "states_without_rate": str(self.states_without_rate),
            "stamp_source": self.stamp_source,
            "towing_speed_mps": f"{self.speed:g}",
            "schedule_source": self.schedule_source,
            "estimates_received": str(self.estimates_received),
            "malformed_estimates": str(self.malformed_estimates),
        }
        if c.schedule_error:
            values["schedule_error"] = c.schedule_error
        if c.auto is not None:
            values["auto_reason"] = c.auto.reason
            values["monitor_silent"] = str(c.auto.silent)
        return node_status(self, "damper", level, message, values)

    def _publish_diagnostics(self) -> None:
        publish_status(self.diag_pub, self.health_status(), self.get_clock().now().to_msg())


def main() -> None:
    """Run damper_node until SIGINT."""
    main_for(DamperNode)


if __name__ == "__main__":
    main()
