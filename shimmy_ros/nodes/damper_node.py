"""damper_node: closes the loop, turning the caster state into a king-pin yaw torque command.

Topics (relative; SI units):
- sub ``caster/state`` (sensor_msgs/JointState, joint ``caster``: angle [rad], rate [rad/s]).
- sub ``towing/velocity`` (geometry_msgs/TwistStamped, twist.linear.x [m/s]) for the schedule.
- sub ``monitor/estimate`` (std_msgs/Float64MultiArray of the monitor, names in ``layout.dim[0].label``):
  level, ``amplitude_rad`` and ``region_code`` drive mode ``auto``; an array without those names is
  counted (``malformed_estimates``) and ignored.
- sub ``/parameter_events`` with ``schedule_source`` ``map``: the sim's ``params.*`` (the map's
  operating point; the towing speed too until a ``towing/velocity`` message arrives).
- pub ``damper/torque_command`` (geometry_msgs/WrenchStamped, torque.z [N m], stamped with the state's
  stamp so the loop latency can be measured); pub ``/diagnostics`` once a second and at once on every
  change of the auto law (message ``auto: from -> to: reason``, level the monitor's that caused it).
Parameters: ``mode`` (off | passive | scheduled | active | auto), gains, limits, the watchdog and the
auto settings (see :class:`shimmy_ros.control.damper.DamperSettings`); ``schedule_source`` ``table``
(``schedule_file``: YAML from ``shimmy schedule``, relative paths under config/damping/) or ``map``
(:class:`~shimmy_ros.control.schedules.MapDampingSchedule` of the sim's model and set, asked from
``sim_node`` unless ``model`` is given; ``map_field``, ``safety_factor``); ``gains_file`` (a
:class:`~shimmy_ros.control.schedules.GainTable`, relative paths under config/damping/);
``towing_speed`` [m/s] until a speed arrives. All but ``model``, ``parameter_set`` and ``sim_node``
can be changed at run time; invalid values are refused with a reason.
"""

from __future__ import annotations

import math
import time
from pathlib import Path

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from geometry_msgs.msg import TwistStamped, WrenchStamped
from rcl_interfaces.msg import ParameterEvent, ParameterType, SetParametersResult
from rcl_interfaces.srv import GetParameters
from rclpy.clock import Clock, ClockType
from rclpy.context import Context
from rclpy.qos import QoSProfile
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray

from shimmy_ros.analysis.damping_schedule import ScheduleTable
from shimmy_ros.config_paths import config_dir
from shimmy_ros.control.auto import AutoEvent, MonitorEstimate
from shimmy_ros.control.damper import DamperController, DamperSettings, TableSchedule
from shimmy_ros.control.schedules import GainTable, MapDampingSchedule
from shimmy_ros.errors import ParameterError, ShimmyError
from shimmy_ros.estimation.monitor import REGION_CODES
from shimmy_ros.maps.lookup import MapLookup
from shimmy_ros.models import create_model
from shimmy_ros.nodes.base import ShimmyNode
from shimmy_ros.nodes.diagnostics import node_status, publish_status
from shimmy_ros.nodes.runner import NodeConfigError, main_for

NODE_NAME = "shimmy_damper"
SETTING_PARAMETERS = (
    ("mode", "off", "off | passive | scheduled | active | auto"),
    ("passive_damping", 0.0, "viscous yaw damping of the passive mode [N m s/rad]"),
    ("angle_gain", 0.0, "active mode: torque per caster angle [N m/rad]"),
    ("rate_gain", 0.0, "active mode: torque per caster rate [N m s/rad]"),
    ("torque_limit", 10.0, "saturation of the commanded torque [N m]"),
    ("torque_rate_limit", 1000.0, "slew limit of the commanded torque [N m/s]"),
    ("watchdog_timeout", 0.1, "state older than this [s] makes the command ramp to 0"),
    ("auto_floor_damping", 0.0, "auto: damping where the monitor says OK [N m s/rad]"),
    ("auto_release_amplitude", 2e-3, "auto: active is released below this amplitude [rad] ..."),
    ("auto_release_hold", 2.0, "auto: ... held this long [s] (also OK this long before floor)"),
    ("auto_monitor_timeout", 0.5, "auto: no monitor estimate for this long [s]: scheduled"),
    ("auto_fallback_damping", 0.0, "the scheduled law without a usable schedule [N m s/rad]"),
)
SCHEDULE_SOURCES = ("table", "map")
PARAM_PREFIX = "params."
LAW_LEVELS = {0: DiagnosticStatus.OK, 1: DiagnosticStatus.WARN, 2: DiagnosticStatus.ERROR}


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


def load_gains(path_text: str) -> GainTable | None:
    """Load a gain table; relative paths are under config/damping/. Empty text: none."""
    if not path_text:
        return None
    path = Path(path_text)
    if not path.is_absolute():
        path = config_dir() / "damping" / path
    return GainTable.from_yaml(path)


class _NoMapYet:
    """The map schedule before the sim named its model: cannot answer (the controller falls back)."""

    def __init__(self, reason: str):
        self.reason = reason

    def damping_at(self, speed: float) -> float:
        raise ParameterError(f"map schedule: {self.reason}")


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
        self.schedule_source = self.declare("schedule_source", "table", "table (schedule_file) | map")
        self.map_field = self.declare(
            "map_field", "required_damping", "required_damping | required_damping_linear"
        )
        self.safety_factor = float(
            self.declare("safety_factor", 1.5, "map schedule: factor on the map's damping")
        )
        gains_file = self.declare("gains_file", "", "active gains over speed, YAML (config/damping/)")
        model = self.declare("model", "", "map schedule: model; empty: the sim's (asked from sim_node)")
        parameter_set = self.declare("parameter_set", "", "map schedule: its parameter set")
        self.sim_node = self.declare(
            "sim_node", "shimmy_sim", "node whose model and params.* the map follows"
        )
        self.speed = float(self.declare("towing_speed", 1.0, "speed for the schedule [m/s]"))
        self._speed_from_topic = False
        self.lookup: MapLookup | None = None
        self._sim_fqn = self.resolve_topic_name(self.sim_node)
        self._no_model = f"waiting for the model of {self._sim_fqn}"
        try:
            if model:
                self._use_model(model, parameter_set)
            self.schedule_files = (schedule_file, gains_file)
            self.schedule = self._schedule(self.schedule_source, schedule_file)
            self.gain_schedule = load_gains(gains_file)
            self.controller = DamperController(DamperSettings(**values), self.schedule, self.gain_schedule)
        except (OSError, KeyError, ValueError, ShimmyError) as exc:
            raise NodeConfigError(f"damper settings rejected: {exc}") from exc
        self.commands_sent = 0
        self.rejected_states = 0
        self.estimates_received = 0
        self.malformed_estimates = 0
        self.auto_events: list[AutoEvent] = []
        self._labels = ""
        self._columns: tuple[int, int, int] | None = None  # level, amplitude_rad, region_code (-1: none)
        self._command_msg = WrenchStamped()
        self._command_msg.header.frame_id = "kingpin"
        qos = QoSProfile(depth=100)
        self.command_pub = self.create_publisher(WrenchStamped, "damper/torque_command", qos)
        self.diag_pub = self.create_publisher(DiagnosticArray, "/diagnostics", 10)
        # A short queue: a burst of states is answered in order, but no long backlog can build up.
        self.create_subscription(JointState, "caster/state", self._on_state, 10)
        self.create_subscription(TwistStamped, "towing/velocity", self._on_speed, 10)
        self.create_subscription(Float64MultiArray, "monitor/estimate", self._on_estimate, 10)
        self.create_subscription(ParameterEvent, "/parameter_events", self._on_parameter_event, 100)
        self._param_client = self.create_client(GetParameters, f"{self._sim_fqn}/get_parameters")
        self._asked = False
        self.add_on_set_parameters_callback(self._on_set_parameters)
        steady = Clock(clock_type=ClockType.STEADY_TIME)
        self.create_timer(0.01, self._on_watchdog, clock=steady)
        self.create_timer(1.0, self._publish_diagnostics, clock=steady)
        self.get_logger().info(
            f"damper mode {values['mode']}, torque limit {values['torque_limit']:g} N m; answering "
            f"{self.resolve_topic_name('caster/state')} on {self.resolve_topic_name('damper/torque_command')}"
            + (f", schedule {self.schedule_source}" + (f" {schedule_file}" if schedule_file else ""))
            + (f", gains {gains_file}" if gains_file else "")
        )

    @property
    def effective_mode(self) -> str:
        """The law of the last command: off, passive, scheduled, active, floor or fallback."""
        return self.controller.effective_mode

    # -- schedules -----------------------------------------------------------------------------

    def _use_model(self, model: str, parameter_set: str) -> None:
        """Take the model's parameter values and find its map (raises ShimmyError for a bad model)."""
        defaults = create_model(model, parameter_set or None)
        parameters = {n: float(v) for n, v in defaults.p.items()}
        self.lookup = MapLookup(model, parameter_set, parameters)

    def _schedule(
        self, source: str, schedule_file: str, field: str | None = None, factor: float | None = None
    ):
        """Return the damping schedule of ``source``; ValueError for a bad source, field or factor."""
        if source not in SCHEDULE_SOURCES:
            raise ParameterError(
                f"schedule_source must be one of {', '.join(SCHEDULE_SOURCES)}, not {source!r}"
            )
        field = self.map_field if field is None else field
        factor = self.safety_factor if factor is None else factor
        if source == "table":
            return load_schedule(schedule_file)
        if self.lookup is None:
            MapDampingSchedule(None, field, factor)  # refuses a bad field or factor now
            return _NoMapYet(self._no_model)
        return MapDampingSchedule(self.lookup, field, factor)

    def _take_parameters(self, named_values) -> None:
        """Take (name, rcl_interfaces ParameterValue) pairs of the sim's parameters."""
        changed = {}
        for name, value in named_values:
            if name.startswith(PARAM_PREFIX) and value.type == ParameterType.PARAMETER_DOUBLE:
                changed[name[len(PARAM_PREFIX) :]] = value.double_value
        if changed and self.lookup is not None:
            self.lookup.update_parameters(changed)
        if "towing_speed" in changed and not self._speed_from_topic and self.schedule_source == "map":
            self.speed = changed["towing_speed"]

    def _on_parameter_event(self, event: ParameterEvent) -> None:
        if event.node == self._sim_fqn and self.schedule_source == "map":
            self._take_parameters(
                (p.name, p.value) for p in [*event.new_parameters, *event.changed_parameters]
            )

    def _ask_sim(self) -> None:
        """Ask the sim for its model and set (when not given), then once for its ``params.*``."""
        if self.schedule_source != "map" or self._asked or not self._param_client.service_is_ready():
            return
        self._asked = True
        if self.lookup is None:
            names = ["model", "parameter_set"]
        else:
            names = [PARAM_PREFIX + n for n in self.lookup.parameters]
        future = self._param_client.call_async(GetParameters.Request(names=names))

        def done(f) -> None:
            result = f.result() if f.exception() is None else None
            if result is None or len(result.values) != len(names):
                self._asked = False  # no answer (the sim went away): ask again once it is back
                return
            if self.lookup is not None:
                self._take_parameters(zip(names, result.values, strict=False))
                return
            model, parameter_set = (v.string_value for v in result.values)
            try:
                if not model:
                    raise ParameterError(f"{self._sim_fqn} names no model")
                self._use_model(model, parameter_set)
            except (ShimmyError, ValueError, OSError) as exc:
                self._no_model = f"the sim's model {model!r} / set {parameter_set!r}: {exc}"
                self.schedule = _NoMapYet(self._no_model)
            else:
                self.schedule = MapDampingSchedule(self.lookup, self.map_field, self.safety_factor)
                self._asked = False  # next tick: its params.*
                self.get_logger().info(
                    f"map schedule following {self._sim_fqn}: {model} / {parameter_set}: "
                    f"{self.lookup.reason or self.lookup.path}"
                )
            self.controller = self.controller.with_settings(
                self.controller.settings, self.schedule, self.gain_schedule
            )

        future.add_done_callback(done)

    def _on_set_parameters(self, params) -> SetParametersResult:
        settings = dict(vars(self.controller.settings))
        speed = self.speed
        source, field, factor = self.schedule_source, self.map_field, self.safety_factor
        schedule_file, gains_file = self.schedule_files
        for p in params:
            if p.name == "mode":
                settings["mode"] = _mode_name(p.value)
            elif p.name in settings:
                settings[p.name] = p.value
            elif p.name == "schedule_file":
                schedule_file = p.value
            elif p.name == "schedule_source":
                source = p.value
            elif p.name == "map_field":
                field = p.value
            elif p.name == "safety_factor":
                factor = p.value
            elif p.name == "gains_file":
                gains_file = p.value
            elif p.name in ("model", "parameter_set", "sim_node"):
                return SetParametersResult(successful=False, reason=f"{p.name} is read at start-up only")
            elif p.name == "towing_speed":
                if not math.isfinite(p.value):
                    return SetParametersResult(successful=False, reason="towing_speed must be finite")
                speed = p.value
        try:
            schedule = self.schedule
            if (source, field, factor, schedule_file) != (
                self.schedule_source,
                self.map_field,
                self.safety_factor,
                self.schedule_files[0],
            ):
                schedule = self._schedule(source, schedule_file, field, factor)
            gain_schedule = (
                self.gain_schedule if gains_file == self.schedule_files[1] else load_gains(gains_file)
            )
            # The new controller continues from the last command, so a mode switch respects the slew limit.
            controller = self.controller.with_settings(DamperSettings(**settings), schedule, gain_schedule)
        except (TypeError, ValueError, OSError, KeyError, ShimmyError) as exc:
            return SetParametersResult(successful=False, reason=str(exc))
        self.controller, self.schedule, self.gain_schedule, self.speed = (
            controller,
            schedule,
            gain_schedule,
            speed,
        )
        self.schedule_source, self.map_field, self.safety_factor = source, field, factor
        self.schedule_files = (schedule_file, gains_file)
        return SetParametersResult(successful=True)

    def _on_speed(self, msg: TwistStamped) -> None:
        if math.isfinite(msg.twist.linear.x):
            self.speed = msg.twist.linear.x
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
        estimate = MonitorEstimate(time.monotonic_ns(), int(level), float(amplitude), region)
        self._report(self.controller.on_estimate(now, estimate))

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
        now = time.monotonic()
        self._ask_sim()
        self._report(self.controller.check_monitor(now))
        torque = self.controller.tick(now)
        if torque is not None and self.controller.has_state:
            self._publish(torque, self.get_clock().now().to_msg())

    def _report(self, event: AutoEvent | None) -> None:
        """Log an auto transition and publish it on /diagnostics at once."""
        if event is None:
            return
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
