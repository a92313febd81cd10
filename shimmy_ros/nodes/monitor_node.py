"""monitor_node: online shimmy estimation of one caster joint and risk flags from the risk map.

Topics (relative; SI units):
- sub ``caster/state`` (sensor_msgs/JointState): the joint named by ``joint_name`` (position = angle
  [rad], velocity = rate [rad/s]; without a velocity the rate is the backward difference of the
  positions, :class:`~shimmy_ros.estimation.joint_input.BackwardDifference`); other joints are
  ignored (counted as ``other_joint``), so it works on a vehicle's ``joint_states`` (remap
  ``caster/state:=/joint_states``). Stamps are the header's (integer ns), or with ``stamp_source``
  ``receive`` the node clock's at reception. QoS ``state_qos``: reliable, or sensor_data (best
  effort: matches a best-effort publisher too).
- sub ``towing/velocity``: the towing speed [m/s], type by ``speed_msg_type``: ``TwistStamped``
  (twist.linear.x), ``Twist`` (linear.x) or ``Odometry`` (twist.twist.linear.x).
- sub ``/parameter_events``: changes of the sim's ``params.*`` (the map's operating point and the
  parameters the map must have been built for); at start the sim node ``sim_node`` is asked for its
  model and parameter set (unless ``model`` is given: a vehicle without a sim), then its ``params.*``.
  Given ``model``, the node takes ``params.*`` of its own (declared and validated as the sim's: a
  vehicle's caster length), which a sim's do not replace; without, ``params.*`` are refused (the
  followed sim's are the operating point: set them there). See :mod:`shimmy_ros.nodes.model_parameters`.
- pub ``monitor/estimate`` (std_msgs/Float64MultiArray) at ``estimate_rate``: the values of
  :data:`shimmy_ros.estimation.monitor.ESTIMATE_FIELDS` in that order; ``layout.dim[0].label`` holds
  the comma-separated names. One array rather than one topic per quantity: the numbers of one instant
  arrive together (the damper needs level and amplitude of the same estimate), and PlotJuggler and
  Foxglove plot array elements.
- pub ``/diagnostics``: one status per joint, ``<node>: shimmy <joint>``, with the rules' level and
  message and the estimate as key-values, once a second and at once when the level changes.

The input is checked: no usable caster state (the joint with a finite position) for ``input_timeout``
makes the level STALE ("no caster state for N s") and every published estimate invalid until states
return; header stamps that are mostly zero or repeating raise the level to WARN, naming the fix
(``stamp_source`` ``receive``). Dropped samples are counted by reason
(:func:`~shimmy_ros.estimation.joint_input.input_counts`).

The estimator and rules are :mod:`shimmy_ros.estimation` (parameters ``estimator.<name>`` and
``rules.<name>`` for every field of their settings); the map is :class:`shimmy_ros.maps.lookup.MapLookup`
(``map_file``, which must exist, or the shipped map of ``model`` and ``parameter_set``). Without a
valid map (a shipped one missing, or one built for other parameters) the node
keeps estimating and says why (WARN "no valid map"). The towing speed is unknown (so is the operating
point) until a ``towing/velocity`` message or the sim's ``params.towing_speed`` arrives.
"""

from __future__ import annotations

import math
import time
from dataclasses import fields
from pathlib import Path

from diagnostic_msgs.msg import DiagnosticArray
from rcl_interfaces.msg import SetParametersResult
from rclpy.clock import Clock, ClockType
from rclpy.context import Context
from rclpy.qos import QoSProfile
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray, MultiArrayDimension

from shimmy_ros.errors import ShimmyError
from shimmy_ros.estimation.estimator import EstimatorSettings
from shimmy_ros.estimation.joint_input import (
    OTHER_JOINT,
    BackwardDifference,
    InputWatch,
    StampCheck,
    default_input_timeout,
    input_counts,
    read_joint,
)
from shimmy_ros.estimation.monitor import ESTIMATE_FIELDS, STALE, JointMonitor, MonitorState
from shimmy_ros.estimation.rules import RuleSettings
from shimmy_ros.maps.lookup import MapLookup
from shimmy_ros.nodes import vehicle_io
from shimmy_ros.nodes.base import ShimmyNode
from shimmy_ros.nodes.diagnostics import node_status, publish_status
from shimmy_ros.nodes.model_parameters import ModelParameters
from shimmy_ros.nodes.runner import NodeConfigError, main_for
from shimmy_ros.nodes.sim_follower import SimFollower

NODE_NAME = "shimmy_monitor"


def _declare_settings(node: ShimmyNode, prefix: str, cls) -> None:
    for name, (default, text) in cls.descriptions().items():
        node.declare(f"{prefix}.{name}", float(default), text)


def _settings(node: ShimmyNode, prefix: str, cls):
    values = {f.name: node.value(f"{prefix}.{f.name}") for f in fields(cls)}
    try:
        return cls(**values)
    except ShimmyError as exc:
        raise NodeConfigError(f"{prefix} settings rejected: {exc}") from exc


class MonitorNode(ShimmyNode):
    """Estimate the caster's oscillation, judge it with the map, publish estimate and diagnostics."""

    CHECKED_AT_CONFIGURE = ("params.",)  # named by the given model, checked as it is built

    def __init__(self, context: Context | None = None, **kwargs):
        super().__init__(NODE_NAME, context=context, **kwargs)
        self.declare(
            "joint_name", "caster", "JointState joint to monitor; others are ignored, counted as other_joint"
        )
        vehicle_io.declare_speed_msg_type(self)
        vehicle_io.declare_state_qos(self)
        self.declare(
            "model",
            "",
            "model whose risk map is used; empty: the sim's model and set (asked from sim_node); set it "
            "on a vehicle without a sim",
        )
        self.declare("parameter_set", "", "its parameter set; with model empty: the sim's")
        self.declare(
            "map_file",
            "",
            "risk map (.nc); empty: config/maps/<model>_<set>.nc; a given one must exist (else the "
            "configure fails)",
        )
        self.declare(
            "sim_node",
            "shimmy_sim",
            "node whose model, set and params.* are the map's operating point and checked parameters",
        )
        self.declare("estimate_rate", 20.0, "judging and monitor/estimate rate [Hz]")
        self.declare(
            "startup_wait",
            3.0,
            "wall time after the first caster state given to the sim's answer and the towing speed "
            'before judging without them (until then /diagnostics says STALE "starting") [s]',
        )
        self.declare(
            "input_timeout",
            0.0,
            "no usable caster state (the joint with a finite position) this long: level STALE [s]; 0 = "
            "three estimate periods or 0.5 s, whichever is longer (0.5 s at 20 Hz); negative: the configure "
            "fails",
        )
        vehicle_io.declare_stamp_source(
            self,
            "sample stamps: header (header.stamp), or receive (the node clock at reception, for a driver "
            "that leaves header.stamp 0; reception jitter is then in the stamps: raise estimator.max_gap_s "
            "if the states arrive in bursts); another value fails the configure; start-up only",
        )
        _declare_settings(self, "estimator", EstimatorSettings)
        _declare_settings(self, "rules", RuleSettings)
        self.model_parameters = ModelParameters(self)
        self.model_parameters.declare_given_model()
        self.add_on_set_parameters_callback(self._on_set_parameters)
        self.start()

    def _configure(self) -> None:
        self.joint = self.value("joint_name")
        speed_type = vehicle_io.speed_msg_type(self)
        state_qos = vehicle_io.state_subscription_qos(vehicle_io.state_qos(self), 1000)
        model, parameter_set = self.value("model"), self.value("parameter_set")
        self.map_file, self.sim_node = self.value("map_file"), self.value("sim_node")
        if self.map_file and not Path(self.map_file).is_file():
            raise NodeConfigError(f"map_file {self.map_file!r} does not exist")
        self.estimate_rate = estimate_rate = self.value("estimate_rate")
        if not (math.isfinite(estimate_rate) and estimate_rate > 0):
            raise NodeConfigError(f"estimate_rate must be > 0 Hz, not {estimate_rate}")
        self.startup_wait = self.value("startup_wait")
        if not (math.isfinite(self.startup_wait) and self.startup_wait >= 0):
            raise NodeConfigError(f"startup_wait must be >= 0 s, not {self.startup_wait}")
        input_timeout = self.value("input_timeout")
        if not (math.isfinite(input_timeout) and input_timeout >= 0):
            raise NodeConfigError(f"input_timeout must be >= 0 s (0: the default), not {input_timeout}")
        self.input_timeout = input_timeout or default_input_timeout(estimate_rate)
        self.stamp_source = vehicle_io.stamp_source(self)
        estimator = _settings(self, "estimator", EstimatorSettings)
        rules = _settings(self, "rules", RuleSettings)
        given = self.model_parameters.given_model_values(model, parameter_set, self.sim_node)
        try:
            self.follower = SimFollower(
                self,
                self.sim_node,
                model,
                parameter_set,
                self.map_file,
                on_model=self._on_model,
                on_parameters=self._on_sim_parameters,
                parameters=given,
            )
        except (ShimmyError, ValueError, OSError) as exc:
            raise NodeConfigError(f"model {model!r} / parameter set {parameter_set!r}: {exc}") from exc
        self._no_model = (
            f"no valid map: the model is not known until {self.follower.sim_fqn} answers (no sim: set the "
            "parameters model and parameter_set)"
        )
        self.monitor = JointMonitor(estimator, rules)
        # [m/s] from towing/velocity, else the sim's (or its own) params.towing_speed; until then unknown
        self.speed = given.get("towing_speed", math.nan)
        self._speed_from_topic = False
        self._pending: tuple[list[int], list[float], list[float]] = ([], [], [])
        self.states_received = 0
        self.other_joint = 0  # messages without the joint (a shared joint_states): no error
        self.malformed = 0  # messages naming the joint whose position cannot be read
        self._rate = BackwardDifference(estimator.max_gap_s)  # the estimator's restart rule
        # The timeout runs on steady time, not the node clock: what stops the input (a driver or a
        # sim that died, a paused sim) often stops /clock too, and on the node clock the timeout
        # would stop with it, hiding the failure when it matters. On a replayed bag a recorded
        # dropout shows only if it lasts input_timeout of wall time at the replay's rate.
        self.watch = InputWatch(self.input_timeout)
        self.stamp_check = StampCheck()
        self.stale = False  # no usable caster state for input_timeout
        self.state: MonitorState | None = None
        self._published_level: int | None = None
        self._last_check_s: float | None = None

        qos = QoSProfile(depth=10)
        self.estimate_pub = self.managed_publisher(Float64MultiArray, "monitor/estimate", qos)
        self.diag_pub = self.managed_publisher(DiagnosticArray, "/diagnostics", 10)
        self.managed_subscription(JointState, "caster/state", self._on_state, state_qos)
        vehicle_io.subscribe_towing_speed(self, speed_type, self._on_speed)
        self._estimate_msg = Float64MultiArray()
        self._estimate_msg.layout.dim = [
            MultiArrayDimension(label=",".join(ESTIMATE_FIELDS), size=len(ESTIMATE_FIELDS), stride=1)
        ]
        self._first_state_wall: float | None = None  # [s] monotonic, when the first state arrived
        self.get_logger().info(
            f"monitoring joint '{self.joint}' of {self.resolve_topic_name('caster/state')}; map: "
            f"{self._map_text()}"
        )

    def _activate(self) -> None:
        self.activation_timer(1.0 / self.estimate_rate, self._on_tick)
        # Steady time like the input timeout, so a stopped /clock still gets its STALE said.
        steady = Clock(clock_type=ClockType.STEADY_TIME)
        self._check_period_s = min(0.1, self.input_timeout / 4)
        self.activation_timer(self._check_period_s, self._check_input, clock=steady)
        self.activation_timer(1.0, self._publish_diagnostics, clock=steady)

    @property
    def lookup(self) -> MapLookup | None:
        """The map of the followed model (None until known)."""
        return self.follower.lookup

    @property
    def parameters(self) -> dict[str, float]:
        """The followed model's current parameter values (empty until known)."""
        return self.follower.parameters

    def _map_text(self) -> str:
        if self.lookup is None:
            return self._no_model
        return self.lookup.reason or str(self.lookup.path)

    # -- inputs --------------------------------------------------------------------------------

    def _on_state(self, msg: JointState) -> None:
        if not self.active:  # an inactive monitor judges nothing: no stale window on activate
            return
        self.states_received += 1
        now = time.monotonic()
        if self._first_state_wall is None:
            self._first_state_wall = now
        problem, angle, rate = read_joint(msg.name, msg.position, msg.velocity, self.joint)
        if problem:
            if problem == OTHER_JOINT:
                self.other_joint += 1
            else:
                self.malformed += 1
            return
        stamp = vehicle_io.state_stamp_ns(self, msg, self.stamp_source)
        if self.stamp_source == "header":
            self.stamp_check.add(stamp)
        differenced = self._rate.rate(stamp, angle)
        if math.isfinite(angle):
            self.watch.heard(now)
            self.stale = False
        stamps, angles, rates = self._pending
        stamps.append(stamp)
        angles.append(angle)
        rates.append(differenced if rate is None else rate)

    def _on_speed(self, speed: float) -> None:
        if math.isfinite(speed):
            self.speed = speed
            self._speed_from_topic = True

    def _on_sim_parameters(self, changed: dict[str, float]) -> None:
        if self.lookup is not None and "towing_speed" in changed and not self._speed_from_topic:
            self.speed = changed["towing_speed"]

    def _on_set_parameters(self, params) -> SetParametersResult:
        return self.model_parameters.on_set(params, self.configured and self.follower)

    def _on_model(self, lookup: MapLookup | None) -> None:
        """Say which model is followed now (``lookup``), or why the sim's could not be (None)."""
        if lookup is None:
            self._no_model = f"no valid map: {self.follower.error}"
            return
        self.get_logger().info(
            f"following {self.follower.sim_fqn}: {self.follower.model_text}; map: {self._map_text()}"
        )

    # -- judging and output --------------------------------------------------------------------

    def _on_tick(self) -> None:
        if not self.active:  # a tick already queued when the timer was destroyed
            return
        self.follower.ask()
        stamps, angles, rates = self._pending
        if stamps:
            self._pending = ([], [], [])
            self.monitor.feed(stamps, angles, rates)
        if self.lookup is None:
            answer, reason = None, self._no_model
        else:
            known = math.isfinite(self.speed)
            answer = self.lookup.answer(towing_speed=self.speed) if known else None
            unknown = "" if answer is not None else "no valid map: towing speed unknown"
            reason = self.lookup.reason or unknown
        if self._waiting():
            return  # a verdict without the operating point would flash a WARN at every start
        if not self.stale:
            state = self.monitor.judge(answer, reason, self.speed)
            if state is None:
                return
            self.state = state
        self._publish_estimate()

    def _level(self) -> int:
        """Return the published level: STALE without input, at least WARN with unusable stamps."""
        if self.stale:
            return STALE
        level = int(self.state.verdict.level)
        return max(level, 1) if self.stamp_check.problem() else level

    def _publish_estimate(self) -> None:
        state, level = self.state, self._level()
        row = (state.without_estimates() if self.stale else state).row()
        self._estimate_msg.data = [float(level), *(float(v) for v in row[1:])]
        self.estimate_pub.publish(self._estimate_msg)
        if level != self._published_level:
            self._publish_diagnostics()

    def _check_input(self) -> None:
        """Say STALE at once when the input stopped (steady time, between the estimate ticks)."""
        if not self.active:
            return
        now = time.monotonic()
        late = self._last_check_s is not None and now - self._last_check_s > 3 * self._check_period_s + 0.1
        self._last_check_s = now
        # A check that ran late found the process stalled: states that came meanwhile may still wait
        # in the queue, so give them a turn before calling the input gone.
        if late or self.stale or self.state is None or not self.watch.stopped(now):
            return
        self.stale = True
        self.get_logger().warning(f"no caster state for {self.watch.silent_s(now):.1f} s: estimates invalid")
        self._publish_estimate()

    def _waiting(self) -> bool:
        """Tell whether the model or the speed may still come (``startup_wait`` after the first state)."""
        unknown = self.lookup is None or not math.isfinite(self.speed)
        first = self._first_state_wall
        return unknown and (first is None or time.monotonic() - first < self.startup_wait)

    def _publish_diagnostics(self) -> None:
        state = self.state
        warnings = self.graph_warnings()
        if state is None and self.states_received and self._waiting():
            level, message, values = 3, "starting: waiting for the sim's model and towing speed", {}
        elif state is None:
            level, message, values = 1, "no caster state received", {}
        elif self.stale:
            silent = self.watch.silent_s(time.monotonic())
            level, message = STALE, f"no caster state for {silent:.1f} s"
            values = {**state.without_estimates().key_values(), "rules": "none"}
        else:
            level, message, values = self._level(), state.verdict.message, state.key_values()
            stamps = self.stamp_check.problem()
            message = "; ".join([stamps, message]) if stamps else message
        counts = input_counts(self.monitor.angle.stats, self.other_joint, self.malformed)
        values = {
            **values,
            "states_received": str(self.states_received),
            **{k: str(v) for k, v in counts.items()},
            "stamp_source": self.stamp_source,
            "input_timeout_s": f"{self.input_timeout:g}",
            "map_file": str(self.lookup.path) if self.lookup is not None else "",
        }
        if warnings:
            level, message = max(level, 1), "; ".join([message, *warnings])
        status = node_status(self, f"shimmy {self.joint}", bytes([level]), message, values)
        publish_status(self.diag_pub, status, self.get_clock().now().to_msg())
        self._published_level = self._level() if state is not None else None


def main() -> None:
    """Run monitor_node until SIGINT."""
    main_for(MonitorNode)


if __name__ == "__main__":
    main()
