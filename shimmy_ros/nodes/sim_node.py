"""sim_node: a shimmy model stepped at a fixed step, paced by the wall clock, published over ROS 2.

Topics (relative names, so namespaces and remaps apply; units SI):
- pub ``caster/state`` (sensor_msgs/JointState): the model's joints (``caster``: position = caster
  angle [rad], velocity = caster rate [rad/s], effort = king-pin yaw torque applied [N m]); other
  joints per model (``Model.joints``), velocity NaN where the model has none.
- pub ``caster/tyre_wrench`` (geometry_msgs/WrenchStamped): tyre/contact force [N] and moment [N m]
  (fields per ``Model.wrench_outputs``, others 0).
- pub ``/clock`` (rosgraph_msgs/Clock) when ``publish_clock``; pub ``/diagnostics``.
- sub ``damper/torque_command`` (geometry_msgs/WrenchStamped, torque.z = yaw torque [N m]).
- sub ``towing/velocity``: towing speed [m/s] (linear.x), type by ``speed_msg_type``: TwistStamped,
  Twist or nav_msgs/Odometry (:mod:`shimmy_ros.nodes.vehicle_io`).
- sub ``caster/kick`` (std_msgs/Float64): impulsive caster-rate change [rad/s] (a hammer blow).
Services: ``~/reset`` (std_srvs/Trigger): state back to the initial one, clears a stop.
On a vehicle: ``joint_name`` names the caster joint, ``joint_prefix`` the others, ``frame_id`` and
``wrench_frame_id`` the headers; ``state_qos`` ``sensor_data`` publishes the states best effort.
Message stamps are simulated time on a clock that starts at the wall time of configure, so at
real_time_factor 1 they read like wall time and ``use_sim_time`` nodes follow ``/clock``; while the
node is inactive simulated time stands still and resumes, without a jump, on activate.
"""

from __future__ import annotations

import math
import time
from array import array

import numpy as np
from builtin_interfaces.msg import Time
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from geometry_msgs.msg import WrenchStamped
from rcl_interfaces.msg import SetParametersResult
from rclpy.clock import Clock, ClockType
from rclpy.context import Context
from rclpy.parameter import Parameter
from rclpy.qos import QoSProfile
from rosgraph_msgs.msg import Clock as ClockMsg
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64
from std_srvs.srv import Trigger

from shimmy_ros.config_paths import file_sha256
from shimmy_ros.integrate.realtime import RealTimeStepper
from shimmy_ros.integrate.settings import RUN_TIME_SETTINGS, SimSettings
from shimmy_ros.models import ParameterError
from shimmy_ros.models.parameter_sets import get_parameter_set
from shimmy_ros.nodes import vehicle_io
from shimmy_ros.nodes.base import ShimmyNode, fully_qualified
from shimmy_ros.nodes.diagnostics import node_status, publish_status
from shimmy_ros.nodes.model_parameters import ModelParameters
from shimmy_ros.nodes.runner import NodeConfigError, main_for

NODE_NAME = "shimmy_sim"
# In as-fast-as-possible mode one timer callback integrates at most this many periods, so the
# executor keeps serving the other callbacks.
FAST_PERIODS_PER_CALL = 50


def _stamp(ns: int) -> Time:
    return Time(sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000)


def _options(entries: list[str]) -> dict[str, str]:
    out = {}
    for entry in entries:
        name, sep, value = entry.partition("=")
        if not sep:
            raise NodeConfigError(f"model_options entries must be NAME=VALUE, got '{entry}'")
        out[name.strip()] = value.strip()
    return out


class SimNode(ShimmyNode):
    """Step one model in real time (or faster) and publish its state, wrench, clock and health."""

    CHECKED_AT_CONFIGURE = ("params.",)  # named by the model, checked as it is built

    def __init__(self, context: Context | None = None, **kwargs):
        super().__init__(NODE_NAME, context=context, **kwargs)
        self.declare("model", "rigid_caster", "model name (shimmy models); while unconfigured only")
        self.declare(
            "parameter_set", "takacs2005_trolley", "parameter set in config/models; while unconfigured only"
        )
        self.declare(
            "model_options",
            [""],
            "model variants NAME=VALUE, e.g. contact_law=linear_creep; while unconfigured only",
        )
        for name, spec in SimSettings.descriptions().items():
            self.declare(name, *spec)
        vehicle_io.declare_joint_naming(self)
        vehicle_io.declare_state_qos(
            self,
            "QoS of caster/state and caster/tyre_wrench: reliable or sensor_data (best effort); "
            "start-up only",
        )
        vehicle_io.declare_speed_msg_type(self)
        self.model = None  # built by configure, dropped by cleanup
        self.clock_origin_ns: int | None = None
        self._given_clock_origin_ns: int | None = None  # start_clock's, kept for a later configure
        self.model_parameters = ModelParameters(self)
        try:  # so params.* can be set before configure; a model that cannot be built waits for it
            self.model_parameters.declare(*self._model_choice())
        except NodeConfigError:
            pass
        self.add_on_set_parameters_callback(self._on_set_parameters)
        self.start()

    def _model_choice(self) -> tuple[str, str, dict[str, str]]:
        options = _options([o for o in self.value("model_options") if o])
        return self.value("model"), self.value("parameter_set"), options

    def _configure(self) -> None:
        # the vehicle settings first: a bad one is refused before the model compiles
        self.naming = vehicle_io.joint_naming(self)
        self.state_qos = qos_kind = vehicle_io.state_qos(self)
        self.speed_msg_type = speed_type = vehicle_io.speed_msg_type(self)
        model_name, pset, self.model_options = self._model_choice()
        given = {name: self.value(name) for name in SimSettings.descriptions()}
        settings = SimSettings(**given)  # ParameterError: configure fails with the reason
        self.model_name, self.parameter_set = model_name, pset
        model = self._startup_model()

        time_step, steps = settings.stepping(model.default_time_step)
        angle = settings.initial_caster_angle
        initial = {"caster_angle": angle} if "caster_angle" in model.state_names() else {}
        model.checked_initial_state(**initial)  # refuse a start outside the model's validity
        self.stepper = RealTimeStepper(model, time_step, steps, initial)
        self._rng = np.random.default_rng(settings.noise_seed)
        self._joint_idx = [
            (name, model.state_index(pos), None if vel is None else model.state_index(vel))
            for name, pos, vel in model.joints
        ]
        self.model = model
        self.settings = settings
        self._build_messages()
        # Compile the model's kernel before any publisher exists (a few seconds on a first start with
        # numba's cache cold), so the node does not show in the graph long before it publishes.
        self.get_logger().info(f"preparing {model_name} ({pset or 'defaults'}): compiling the model")
        self.model.advance(self.stepper.state, self.stepper.time_step, 1)
        self.rejected_commands = 0
        self.commands_received = 0  # every torque command taken, finite or not
        self.rejected_speeds = 0
        self.rejected_kicks = 0
        self.published = 0
        self._command_torque = 0.0
        self._last_command_wall: float | None = None
        self._rejected_reported = (0, 0, 0)

        qos = QoSProfile(depth=settings.qos_depth)
        state_qos = vehicle_io.state_publisher_qos(qos_kind, settings.qos_depth)
        self.state_pub = self.managed_publisher(JointState, "caster/state", state_qos)
        self.wrench_pub = self.managed_publisher(WrenchStamped, "caster/tyre_wrench", state_qos)
        self.clock_pub = self.managed_publisher(ClockMsg, "/clock", qos) if settings.publish_clock else None
        self.diag_pub = self.managed_publisher(DiagnosticArray, "/diagnostics", 10)
        # Depth 1: only the newest command matters; a queue of old ones would add latency to the loop.
        # Depth 10, not 1: the newest command is applied either way, but with depth 1 a command that
        # arrived while the executor was busy was overwritten unseen by the next (at 1 kHz with the
        # monitor in the process, 30-40 % of the damper's answers never reached this callback).
        self.managed_subscription(WrenchStamped, "damper/torque_command", self._on_command, 10)
        vehicle_io.subscribe_towing_speed(self, speed_type, self._on_speed)
        self.managed_subscription(Float64, "caster/kick", self._on_kick, 10)
        self.managed_service(Trigger, "~/reset", self._on_reset)

        self._steady = Clock(clock_type=ClockType.STEADY_TIME)
        # Stamps are origin + simulated time: a pause (deactivate) holds them, it does not jump them.
        given = self._given_clock_origin_ns
        self.clock_origin_ns = time.time_ns() if given is None else given
        published = ["caster/state", "caster/tyre_wrench"] + (["/clock"] if settings.publish_clock else [])
        inputs = ["towing/velocity", "damper/torque_command", "caster/kick"]
        self.get_logger().info(
            f"stepping {model_name} ({pset or 'defaults'}) at {settings.publish_rate:g} Hz, step "
            f"{self.stepper.time_step * 1e3:g} ms, real-time factor {settings.real_time_factor:g}, "
            f"towing speed {float(self.model.p['towing_speed']):g} m/s; publishing "
            f"{', '.join(self.resolve_topic_name(t) for t in published)}; listening to "
            f"{', '.join(self.resolve_topic_name(t) for t in inputs)} (none needed to run)"
        )

    def _activate(self) -> None:
        # Simulated time resumes where it stopped, however long the node was inactive.
        self._rebase()
        self.timer = self.activation_timer(self.stepper.period, self._on_timer)
        self.activation_timer(1.0, self._publish_diagnostics, clock=self._steady)

    def _cleanup(self) -> None:
        self.model = None

    def run_config(self) -> dict:
        """Return what reproduces this sim: model, options, parameters [SI] and the files they came from."""
        if self.model is None:  # not configured (yet): what its parameters name
            model_name, pset, options = self._model_choice()
            return {"model": model_name, "parameter_set": pset, "model_options": options, "parameters": {}}
        files = {}
        if self.parameter_set:
            path = get_parameter_set(self.parameter_set).path
            files[path] = file_sha256(path)
        return {
            "model": self.model_name,
            "parameter_set": self.parameter_set,
            "model_options": dict(self.model_options),
            "parameters": self.model.params,
            "sim": {
                "node": self.get_fully_qualified_name(),
                "publish_rate_hz": self.settings.publish_rate,
                "time_step_s": self.stepper.time_step,
                "real_time_factor": self.settings.real_time_factor,
                "clock_origin_ns": self.clock_origin_ns,
            },
            "config_files": files,
        }

    # ----------------------------------------------------------------- parameters
    def _build_messages(self) -> None:
        """Create the published messages once; each period only their numbers change."""
        self._state_msg = JointState(name=self.naming.wire_names([j[0] for j in self._joint_idx]))
        self._state_msg.header.frame_id = self.naming.frame_id
        self._clock_msg = ClockMsg()
        self._wrench_msg = WrenchStamped()
        self._wrench_msg.header.frame_id = self.naming.wrench_frame_id
        self._wrench_fields = [
            (getattr(self._wrench_msg.wrench, field.split(".")[0]), field.split(".")[1], name)
            for field, name in self.model.wrench_outputs.items()
        ]

    def _startup_model(self):
        """Build the model from its set, then its ``params.<name>`` values, validated by the model.

        Every model parameter is declared as ``params.<name>`` (SI units, range in the descriptor) with
        the set's value as default; what the command line, a params file, ``parameter_overrides`` or a
        ``ros2 param set`` before configure gave instead is what the model is built with, so the
        physics, the diagnostics and the run configuration all use it. A value the model refuses, or a
        name it does not have, fails the configure (NodeConfigError).
        """
        return self.model_parameters.build(self.model_name, self.parameter_set, self.model_options)

    def _on_set_parameters(self, params: list[Parameter]) -> SetParametersResult:
        if self.model is None:  # unconfigured: configure validates the values
            return SetParametersResult(successful=True)
        model_changes, setting_changes = {}, {}
        for p in params:
            if p.name.startswith("params."):
                model_changes[p.name[len("params.") :]] = p.value
            elif p.name in RUN_TIME_SETTINGS:
                setting_changes[p.name] = p.value
            else:
                reason = f"'{p.name}' is set while unconfigured only (cleanup, set, configure)"
                return SetParametersResult(successful=False, reason=reason)
        try:  # validate everything before changing anything
            model = self.model.with_params(**model_changes) if model_changes else self.model
            settings = self.settings.with_changes(**setting_changes)
        except (ParameterError, TypeError, ValueError) as exc:
            return SetParametersResult(successful=False, reason=str(exc))
        if model is not self.model:
            self.model = model
            self.stepper.set_model(model)
        if settings.real_time_factor != self.settings.real_time_factor:
            self._rebase()
        self.settings = settings
        return SetParametersResult(successful=True)

    # ----------------------------------------------------------------- inputs
    def _on_command(self, msg: WrenchStamped) -> None:
        self.commands_received += 1
        torque = msg.wrench.torque.z
        if not math.isfinite(torque):
            self.rejected_commands += 1
            return
        self._command_torque = torque
        self._last_command_wall = time.monotonic()

    def _on_speed(self, speed: float) -> None:
        if not math.isfinite(speed):
            self.rejected_speeds += 1
            return
        if speed == float(self.model.p["towing_speed"]):
            return
        try:
            self.model = self.model.with_params(towing_speed=speed)
        except ParameterError as exc:
            self.rejected_speeds += 1
            self.get_logger().warning(f"towing speed rejected: {exc}", throttle_duration_sec=1.0)
            return
        self.stepper.set_model(self.model)

    def _on_kick(self, msg: Float64) -> None:
        if not math.isfinite(msg.data):
            self.rejected_kicks += 1
            return
        self.stepper.kick(msg.data)

    def _on_reset(self, request, response):
        self.stepper.reset_state()
        response.success = True
        response.message = f"state reset to the initial state at sim time {self.stepper.sim_time:.3f} s"
        return response

    # ----------------------------------------------------------------- stepping
    def _rebase(self) -> None:
        """Tie the current simulated time to now, so a new real_time_factor applies from here on."""
        self._wall_origin = time.monotonic()
        self._sim_origin = self.stepper.sim_time

    def wall_target(self) -> float:
        """Return the simulated time [s] the wall clock asks for now."""
        return self._sim_origin + (time.monotonic() - self._wall_origin) * self.settings.real_time_factor

    def _torque_for_period(self) -> float:
        last = self._last_command_wall
        stale = last is None or time.monotonic() - last > self.settings.command_timeout
        torque = 0.0 if stale else self._command_torque
        if self.settings.torque_noise_std > 0:
            torque += float(self._rng.normal(0.0, self.settings.torque_noise_std))
        self.stepper.yaw_torque = torque
        return torque

    def _on_timer(self) -> None:
        if not self.active:  # a tick already queued when the timer was destroyed: time stays paused
            return
        if self.settings.real_time_factor > 0:
            target = self.wall_target()
        else:
            target = self.stepper.sim_time + FAST_PERIODS_PER_CALL * self.stepper.period
        self.stepper.catch_up(target, self._publish, torque_for_period=self._torque_for_period)

    def start_clock(self, origin_ns: int) -> None:
        """Start simulated time 0 now at ROS time ``origin_ns`` [ns]: the sims of one graph, one timeline."""
        self._given_clock_origin_ns = self.clock_origin_ns = int(origin_ns)
        if self.model is not None:  # configured: time 0 from now; else configure takes the origin
            self._rebase()

    def sim_stamp_ns(self) -> int:
        """Return the ROS time [ns] of the current simulated instant."""
        return self.clock_origin_ns + round(self.stepper.sim_time * 1e9)

    def _publish(self) -> None:
        ns = self.sim_stamp_ns()
        sec, nanosec = divmod(ns, 1_000_000_000)
        if self.clock_pub is not None:
            self._clock_msg.clock.sec, self._clock_msg.clock.nanosec = sec, nanosec
            self.clock_pub.publish(self._clock_msg)
        if not self.stepper.running:
            return
        x = self.stepper.state
        torque = self.stepper.yaw_torque
        msg = self._state_msg
        msg.header.stamp.sec, msg.header.stamp.nanosec = sec, nanosec
        msg.position = array("d", (x[pos] for _, pos, _ in self._joint_idx))
        msg.velocity = array("d", (math.nan if vel is None else x[vel] for _, _, vel in self._joint_idx))
        msg.effort = array("d", (torque if name == "caster" else 0.0 for name, _, _ in self._joint_idx))
        self.state_pub.publish(msg)
        self.published += 1
        if self._wrench_fields and self.published % self.settings.wrench_decimation == 0:
            out = self.model.output_values(x, torque)
            wrench = self._wrench_msg
            wrench.header.stamp.sec, wrench.header.stamp.nanosec = sec, nanosec
            for part, axis, name in self._wrench_fields:
                setattr(part, axis, float(out[name]))
            self.wrench_pub.publish(wrench)

    # ----------------------------------------------------------------- health
    def lag(self) -> float:
        """Return wall-requested minus simulated time [s] (positive: behind)."""
        return self.wall_target() - self.stepper.sim_time if self.settings.real_time_factor > 0 else 0.0

    def health_status(self) -> DiagnosticStatus:
        """Return the node's DiagnosticStatus (ERROR when stopped, WARN on lateness or bad input)."""
        h, st = self.stepper.health, self.stepper
        warnings = []
        values = {
            "model": self.model_name,
            "parameter_set": self.parameter_set,
            "sim_time_s": f"{st.sim_time:.6f}",
            "lag_s": f"{self.lag():.6f}",
            "real_time_factor": f"{self.settings.real_time_factor:g}",
            "periods": str(h.periods),
            "late_callbacks": str(h.late_calls),
            "caught_up_periods": str(h.caught_up_periods),
            "max_burst_periods": str(h.max_burst),
            "commands_received": str(self.commands_received),
            "rejected_commands": str(self.rejected_commands),
            "rejected_speeds": str(self.rejected_speeds),
            "rejected_kicks": str(self.rejected_kicks),
            "towing_speed_mps": f"{float(self.model.p['towing_speed']):g}",
            "yaw_torque_Nm": f"{st.yaw_torque:g}",
            "stopped_reason": st.stopped_reason,
        }
        if st.running and self.model.diagnostic_outputs:
            out = self.model.output_values(st.state, st.yaw_torque)
            for name in self.model.diagnostic_outputs:
                values[name] = f"{float(out[name]):g}"
            warnings += self.model.assumption_warnings(out)
        warnings += self.graph_warnings()
        if self.lag() > 5 * st.period:
            warnings.append(f"behind real time by {self.lag():.3f} s")
        rejected = (self.rejected_commands, self.rejected_speeds, self.rejected_kicks)
        if rejected != self._rejected_reported:
            warnings.append("non-finite or out-of-range inputs were ignored since the last report")
            self._rejected_reported = rejected
        if not st.running:
            level, message = DiagnosticStatus.ERROR, f"integration stopped: {st.stopped_reason}; call ~/reset"
        elif warnings:
            level, message = DiagnosticStatus.WARN, "; ".join(warnings)
        else:
            level, message = DiagnosticStatus.OK, "running"
        return node_status(self, "simulation", level, message, values, hardware_id=self.model_name)

    def _publish_diagnostics(self) -> None:
        publish_status(self.diag_pub, self.health_status(), _stamp(self.sim_stamp_ns()))

    def extra_graph_warnings(self) -> list[str]:
        """Warn when another node publishes /clock too: nodes on sim time would see time jump back."""
        if not self.settings.publish_clock:
            return []
        me = (self.get_name(), self.get_namespace())
        entries = [(i.node_name, i.node_namespace) for i in self.get_publishers_info_by_topic("/clock")]
        others = [fully_qualified(*e) for e in entries if e != me]
        others += [fully_qualified(*me)] * max(0, entries.count(me) - 1)  # a namesake publishing too
        if not others:
            return []
        return [
            f"/clock is also published by {', '.join(sorted(others))}: run one clock source and set "
            "publish_clock:=false on the other sims"
        ]


def main() -> None:
    """Run sim_node until SIGINT."""
    main_for(SimNode)


if __name__ == "__main__":
    main()
