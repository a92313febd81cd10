"""damper_node in mode auto in a closed graph: sim + monitor + damper on one executor, laws on the wire.

Which law a torque command came from is read off the wire: each command carries the stamp of the
caster state it answers, so the test recomputes every candidate law from that state and takes the
one the command equals (the slew limit is set out of the way; the core tests check it). Latencies
are wall times from the arrival of the monitor's estimate with the new level to the arrival of the
first command of the new law; the bounds leave room for a loaded 2-core machine (measured: TIMING).
"""

from __future__ import annotations

import math
import time

from conftest import spin_until
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import WrenchStamped
from rclpy.parameter import Parameter
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64, Float64MultiArray, MultiArrayDimension

from shimmy_ros.control.laws import load_gains
from shimmy_ros.estimation.monitor import ESTIMATE_FIELDS
from shimmy_ros.nodes.damper_node import DamperNode
from shimmy_ros.nodes.monitor_node import MonitorNode
from shimmy_ros.nodes.sim_node import SimNode

OK, WARN, ERROR = 0, 1, 2
LEVEL = ESTIMATE_FIELDS.index("level")
AMPLITUDE = ESTIMATE_FIELDS.index("amplitude_rad")
# a new level to the new law's first command: measured 3-13 ms, 22 ms beside two CPU hogs; a silent
# monitor to the scheduled law: the timeout plus 3-100 ms, plus 140 ms beside the hogs
LATENCY_S = 0.5


def params(**values):
    return [Parameter(k, value=v) for k, v in values.items()]


def _ns(stamp) -> int:
    return stamp.sec * 1_000_000_000 + stamp.nanosec


class Wire:
    """What the probe sees: states by stamp, commands, the monitor's estimates, the damper's events."""

    def __init__(self, node, laws: dict):
        self.laws = laws  # name -> torque [N m] of (angle, rate)
        self.states: dict[int, tuple[float, float]] = {}
        self.commands: list[tuple[float, str | None]] = []  # (arrival, law)
        self.estimates: list[tuple[float, int, float]] = []  # (arrival, level, amplitude)
        self.events: list[tuple[float, int, str]] = []  # (arrival, level, message)
        self.effective_modes: list[str] = []
        node.create_subscription(JointState, "caster/state", self._on_state, 1000)
        node.create_subscription(WrenchStamped, "damper/torque_command", self._on_command, 1000)
        node.create_subscription(Float64MultiArray, "monitor/estimate", self._on_estimate, 50)
        node.create_subscription(DiagnosticArray, "/diagnostics", self._on_diag, 50)

    def _on_state(self, msg):
        self.states[_ns(msg.header.stamp)] = (msg.position[0], msg.velocity[0])

    def law_of(self, torque: float, angle: float, rate: float) -> str | None:
        """Return the one law the torque equals at this state (None: none, or several alike)."""
        fits = [
            name
            for name, law in self.laws.items()
            if math.isclose(torque, law(angle, rate), rel_tol=1e-9, abs_tol=1e-15)
        ]
        return fits[0] if len(fits) == 1 else None

    def _on_command(self, msg):
        state = self.states.get(_ns(msg.header.stamp))
        law = None if state is None else self.law_of(msg.wrench.torque.z, *state)
        self.commands.append((time.monotonic(), law))

    def _on_estimate(self, msg):
        self.estimates.append((time.monotonic(), int(msg.data[LEVEL]), msg.data[AMPLITUDE]))

    def _on_diag(self, msg):
        for s in msg.status:
            if s.name.endswith(": damper"):
                values = {kv.key: kv.value for kv in s.values}
                self.effective_modes.append(values["effective_mode"])
                if s.message.startswith("auto: "):
                    self.events.append((time.monotonic(), s.level[0], s.message))

    def first_level(self, level: int, after: float = 0.0) -> float | None:
        return next((t for t, lv, _ in self.estimates if lv == level and t > after), None)

    def first_law(self, law: str, after: float) -> float | None:
        return next((t for t, name in self.commands if name == law and t > after), None)

    def only_law_since(self, law: str, since: float) -> bool:
        named = [name for t, name in self.commands if t > since and name is not None]
        return bool(named) and set(named) == {law}

    def event(self, text: str) -> tuple[float, int, str] | None:
        return next((e for e in self.events if text in e[2]), None)


def _law(c: float):
    return lambda angle, rate: -c * rate


def test_trolley_warn_is_scheduled_a_kick_is_active_and_the_decay_steps_back(
    make_package_node, package_executor
):
    """The trolley in its isola (takacs2005_trolley_isola, l = 0.06 m, 4 m/s): bistable on its map.

    The damper finds the sim's model itself (schedule_source map) and applies on WARN the map's damping
    for linear stability (zero here: the linearisation is stable, so a 120 rad/s hit, above the map's
    threshold, starts the isola's shimmy). On ERROR the shipped gain table's PD law, designed for 20 ms
    of loop latency, ends the cycle within about a second (gains designed for one 2 ms period, or the
    2 and 0.1 of the undamped trolley, failed to with 10-30 ms of extra latency in offline plays).
    """
    speed, limit = 4.0, 10.0
    gains = load_gains("rigid_caster_takacs2005_trolley_isola_gains.yaml")
    kp, kd = gains.gains_at(speed)
    scheduled = 0.0  # N m s/rad: required_damping_linear at a linearly stable point
    laws = {
        "scheduled": _law(scheduled),
        "active": lambda angle, rate: min(max(-kp * angle - kd * rate, -limit), limit),
    }
    sim = {"model": "rigid_caster", "parameter_set": "takacs2005_trolley_isola", "publish_clock": False}
    sim.update({"params.towing_speed": speed, "initial_caster_angle": 0.02, "torque_noise_std": 1e-5})
    make_package_node(SimNode, parameter_overrides=params(**sim))
    make_package_node(MonitorNode)
    probe = make_package_node("probe")
    wire = Wire(probe, laws)
    damper = make_package_node(
        DamperNode,
        parameter_overrides=params(
            mode="auto", schedule_source="map", map_field="required_damping_linear",
            gains_file="rigid_caster_takacs2005_trolley_isola_gains.yaml",
            torque_limit=limit, torque_rate_limit=1e6, auto_release_hold=1.0, auto_release_amplitude=2e-3,
        ),
    )  # fmt: skip
    kick = probe.create_publisher(Float64, "caster/kick", 10)
    assert spin_until(package_executor, lambda: wire.first_level(WARN) is not None, timeout=30.0)
    warned = wire.first_level(WARN)
    # no estimate yet and WARN alike ask for the scheduled law: the map's damping, on the wire
    assert spin_until(package_executor, lambda: wire.first_law("scheduled", warned), timeout=5.0)
    assert damper.effective_mode == "scheduled" and math.isclose(damper.controller.damping, scheduled)
    assert math.isclose(damper.speed, speed)  # the sim's params.towing_speed
    assert wire.only_law_since("scheduled", 0.0) and not wire.events

    assert spin_until(package_executor, lambda: kick.get_subscription_count() > 0, timeout=10.0)
    kicked = time.monotonic()
    kick.publish(Float64(data=120.0))  # rad/s, above the map's 68 rad/s at 4 m/s
    assert spin_until(package_executor, lambda: wire.first_level(ERROR, kicked) is not None, timeout=30.0)
    erred = wire.first_level(ERROR, kicked)
    assert spin_until(package_executor, lambda: wire.first_law("active", erred), timeout=5.0)
    to_active = wire.first_law("active", erred) - erred
    print(
        f"\nTIMING kick -> ERROR {erred - kicked:.2f} s; "
        f"ERROR estimate -> active torque {to_active * 1e3:.1f} ms"
    )
    assert to_active < LATENCY_S
    _, level, message = wire.event("scheduled -> active")
    assert level == ERROR and "monitor ERROR (" in message and "rules not heard" not in message, message

    # suppressed: the monitor steps back to WARN (its hold), the damper to scheduled (its own hold)
    went_active = wire.first_law("active", erred)
    assert spin_until(
        package_executor,
        lambda: wire.event("active -> scheduled") and wire.first_law("scheduled", went_active),
        timeout=30.0,
    )
    back = wire.first_level(WARN, erred)
    stepped = wire.first_law("scheduled", went_active)
    assert back is not None and stepped is not None
    print(
        f"TIMING ERROR -> WARN on the monitor {back - erred:.2f} s; "
        f"WARN -> scheduled torque {(stepped - back) * 1e3:.1f} ms"
    )
    # the step down needs the amplitude below the release for the hold (counted from entering active),
    # and the level below ERROR
    loud = [t for t, _, a in wire.estimates if went_active < t < stepped and a >= 2e-3]
    quiet_since = max([went_active, *loud])
    print(f"TIMING active for {stepped - went_active:.2f} s, quiet for {stepped - quiet_since:.2f} s")
    assert stepped - quiet_since > 1.0 - 0.1 and stepped >= back
    assert stepped - max(back, quiet_since + 1.0) < LATENCY_S
    _, level, message = wire.event("active -> scheduled")
    assert level == WARN and "released" in message
    assert wire.first_law("active", stepped + LATENCY_S) is None  # no re-escalation
    assert [m for _, _, m in wire.events if "->" in m] == [
        wire.event("scheduled -> active")[2], wire.event("active -> scheduled")[2],
    ]  # fmt: skip
    assert {"scheduled", "active"} <= set(wire.effective_modes)


def test_creep_tyre_ok_is_floor_warn_is_the_fallback_and_a_silent_monitor_gives_scheduled(
    make_package_node, package_executor
):
    """The creep tyre at l = 0.1 m, 1 m/s: stable on its map (OK, the map needs no damping).

    A king-pin damping set on the sim makes the map (built without one) invalid: the monitor warns
    "no valid map" and the damper's map schedule cannot answer either, so the scheduled law is the
    fallback damping. Removing it again brings OK back; then the monitor is destroyed.
    """
    floor, fallback, hold, timeout = 0.02, 0.05, 1.0, 0.5
    laws = {"floor": _law(floor), "fallback": _law(fallback), "scheduled": _law(0.0)}
    sim_params = {"model": "creep_tyre", "parameter_set": "creep_brush_table1", "publish_clock": False}
    sim = make_package_node(SimNode, parameter_overrides=params(**sim_params, torque_noise_std=1e-4))
    monitor = make_package_node(MonitorNode)
    probe = make_package_node("probe")
    wire = Wire(probe, laws)
    damper = make_package_node(
        DamperNode,
        parameter_overrides=params(
            mode="auto", schedule_source="map", torque_rate_limit=1e6, auto_floor_damping=floor,
            auto_fallback_damping=fallback, auto_release_hold=hold, auto_monitor_timeout=timeout,
            rate_gain=0.01,  # an active law (never reached here): auto refuses an empty one
        ),
    )  # fmt: skip
    assert spin_until(package_executor, lambda: wire.first_level(OK) is not None, timeout=30.0)
    ok = wire.first_level(OK)
    assert spin_until(package_executor, lambda: wire.first_law("floor", ok), timeout=10.0)
    to_floor = wire.first_law("floor", ok) - ok
    print(f"\nTIMING first OK -> floor torque {to_floor:.3f} s (hold {hold} s)")
    assert hold - 0.1 < to_floor < hold + LATENCY_S
    assert wire.first_law("scheduled", 0.0) is not None  # before: the safe scheduled law (0 here)
    _, level, message = wire.event("scheduled -> floor")
    assert level == OK and "monitor OK for" in message

    sim.set_parameters(params(**{"params.yaw_damping": 1e-3}))
    changed = time.monotonic()
    assert spin_until(package_executor, lambda: wire.first_level(WARN, changed) is not None, timeout=10.0)
    warned = wire.first_level(WARN, changed)
    assert spin_until(package_executor, lambda: wire.first_law("fallback", warned), timeout=5.0)
    to_fallback = wire.first_law("fallback", warned) - warned
    print(f"TIMING WARN (no valid map) -> fallback torque {to_fallback * 1e3:.1f} ms")
    assert to_fallback < LATENCY_S
    assert damper.effective_mode == "fallback" and "no valid map" in damper.controller.schedule_error
    _, level, message = wire.event("floor -> scheduled")
    assert level == WARN

    sim.set_parameters(params(**{"params.yaw_damping": 0.0}))
    changed = time.monotonic()
    assert spin_until(package_executor, lambda: wire.first_law("floor", changed), timeout=10.0)
    floor_again = wire.first_law("floor", changed)
    assert floor_again - wire.first_level(OK, changed) > hold - 0.1
    assert spin_until(package_executor, lambda: time.monotonic() > floor_again + 0.3, timeout=1.0)
    assert wire.only_law_since("floor", floor_again)

    # the monitor stops publishing: the scheduled law (the map's, valid again) after the timeout
    for timer in monitor.timers:
        timer.cancel()
    last = wire.estimates[-1][0]
    assert spin_until(package_executor, lambda: wire.first_law("scheduled", last), timeout=5.0)
    to_scheduled = wire.first_law("scheduled", last) - last
    print(f"TIMING last estimate -> scheduled torque {to_scheduled:.3f} s (timeout {timeout} s)")
    assert timeout < to_scheduled < timeout + LATENCY_S
    _, level, message = wire.event("floor -> scheduled: monitor silent")
    assert level == WARN and damper.effective_mode == "scheduled"


def test_an_estimate_without_the_needed_labels_is_counted_and_ignored(make_package_node, package_executor):
    damper = make_package_node(DamperNode, parameter_overrides=params(mode="auto", rate_gain=0.01))
    probe = make_package_node("probe")
    pub = probe.create_publisher(Float64MultiArray, "monitor/estimate", 10)
    assert spin_until(package_executor, lambda: pub.get_subscription_count() > 0, timeout=10.0)
    bad = Float64MultiArray(data=[2.0, 0.3])
    bad.layout.dim = [MultiArrayDimension(label="frequency_hz,rms_rad", size=2, stride=1)]
    good = Float64MultiArray(data=[0.3, 2.0])  # another order, named: read by the names
    good.layout.dim = [MultiArrayDimension(label="amplitude_rad,level", size=2, stride=1)]
    for msg in (bad, Float64MultiArray(data=[2.0]), good):
        pub.publish(msg)
    assert spin_until(package_executor, lambda: damper.estimates_received == 3, timeout=10.0)
    assert damper.malformed_estimates == 2 and damper.effective_mode == "active"
    # no monitor's status names the rules: the change is reported without them once the wait is over
    assert spin_until(package_executor, lambda: damper.auto_events, timeout=10.0)
    assert damper.auto_events[0].to_law == "active" and "rules not heard" in damper.auto_events[0].reason
