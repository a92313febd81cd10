"""sim_node and monitor_node as separate processes, started as a user starts them: levels on the wire.

Each case is one sim process and one monitor process in their own namespace, the sim given the model
and parameter set with ``-p``. The bistable case's monitor is given neither: it asks the sim process for
them (the default, README); the others are given them with ``-p`` (as on a vehicle without a sim).
Either way the monitor opens the shipped map of that pair and follows the sim's ``params.*`` across
processes. A probe node
here, on the package's executor, watches ``/diagnostics`` and ``monitor/estimate``, and publishes the
towing speed and the kick. The three cases run side by side, so the module's wall time is about one
start-up rather than three. Latencies are wall times at the probe, from the first caster state it
receives (or from publishing the kick) to the arrival of the level (printed as TIMING).
"""

from __future__ import annotations

import math
import re
import signal
import subprocess
import time
from dataclasses import dataclass, field

from conftest import spin_until, start_node_process
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from geometry_msgs.msg import TwistStamped
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64, Float64MultiArray

from shimmy_ros.estimation.monitor import ESTIMATE_FIELDS, REGION_CODES
from shimmy_ros.maps.lookup import MapLookup
from shimmy_ros.models import create_model

OK, WARN, ERROR = (int(x[0]) for x in (DiagnosticStatus.OK, DiagnosticStatus.WARN, DiagnosticStatus.ERROR))

# Start-up of three monitors, then three sims, on two cores: imports, the map, the models' compiled
# kernels, discovery. Measured with other work on the machine throughout (load average 3-11 over its
# two cores): until the monitors were up / every first level was in / the module's wall time,
# 9.7-15.7 / 13.8-23.8 / 19.9-32.0 s with no CPU hog (`python3 -c "while True: pass"`) beside the
# test, 3.7-15.7 / 7.6-27.0 / 12.6-38.5 s with one, 15.7-27.8 / 25.7-45.1 / 36-70 s with two.
STARTUP_TIMEOUT_S = 90.0
# Latencies over 34 runs (11 with no CPU hog beside the test, 15 with one, 8 with two; no trend with
# the hogs). Negative: the monitor saw the sim before the probe did, the probe's first state being
# the reference.
#   first caster state -> WARN bistable naming the kick threshold: -0.37 to 0.53 s (1.21 s once in an
#     earlier form of this test that started sim and monitor together: the sim's speed reached the
#     monitor after its first state, and the message names the threshold from the next 1 Hz status)
#   first caster state -> OK (stable point): -0.43 to 0.06 s
#   first caster state -> WARN no valid map: -0.61 to 0.72 s (the monitor discovering the sim's publisher)
#   kick -> ERROR: 0.27-0.66 s (growth, RMS or sustained-shimmy rule, whichever fires first)
# The bounds leave room above those: the first level within the 1 s periodic status plus discovery,
# and an ERROR even if only the slowest rule fired (six cycles of the 2.5 Hz shimmy, 2.4 s, after the
# estimator's window of a few periods).
FIRST_LEVEL_LIMIT_S = 5.0
KICK_TO_ERROR_LIMIT_S = 8.0

BISTABLE_SPEED_M_S = 2.0  # the trolley at its set's l = 0.05 m: bistable, a kick above about 7 rad/s
KICK_RAD_S = 15.0  # twice the map's threshold
STABLE_SPEED_M_S = 2.0  # the creep tyre at its set's l = 0.1 m: stable (the set's own speed is 1 m/s)


@dataclass
class Case:
    """One sim + monitor pair in namespace ``ns`` and what the probe saw of it."""

    ns: str
    model: str
    parameter_set: str
    sim_args: tuple[str, ...] = ()
    follow: bool = False  # the monitor finds the model and set from the sim
    procs: list[subprocess.Popen] = field(default_factory=list)
    # (level, message, key-values, arrival wall time [s]) of the monitor's status
    statuses: list[tuple[int, str, dict[str, str], float]] = field(default_factory=list)
    estimates: list[dict[str, float]] = field(default_factory=list)
    labels: str = ""
    first_state: float | None = None
    _state_sub: object = None

    def _args(self) -> tuple[str, ...]:
        return ("--ros-args", "-r", f"__ns:={self.ns}", "-p", f"model:={self.model}",
                "-p", f"parameter_set:={self.parameter_set}")  # fmt: skip

    def start_monitor(self) -> None:
        args = ("--ros-args", "-r", f"__ns:={self.ns}") if self.follow else self._args()
        self.procs.append(start_node_process("shimmy_ros.nodes.monitor_node", *args))

    def start_sim(self) -> None:
        # One clock source or none (README, several casters): these sims share the test's domain.
        args = (*self._args(), "-p", "publish_clock:=false", *self.sim_args)
        self.procs.append(start_node_process("shimmy_ros.nodes.sim_node", *args))

    def watch(self, probe) -> None:
        name = f"{self.ns}/shimmy_monitor: shimmy caster"

        def on_diag(msg):
            for s in msg.status:
                if s.name == name:
                    values = {kv.key: kv.value for kv in s.values}
                    self.statuses.append((s.level[0], s.message, values, time.monotonic()))

        def on_estimate(msg):
            self.labels = msg.layout.dim[0].label
            self.estimates.append(dict(zip(ESTIMATE_FIELDS, msg.data, strict=True)))

        def on_state(msg):
            if self.first_state is None:
                self.first_state = time.monotonic()

        probe.create_subscription(DiagnosticArray, "/diagnostics", on_diag, 50)
        probe.create_subscription(Float64MultiArray, f"{self.ns}/monitor/estimate", on_estimate, 50)
        self._state_sub = probe.create_subscription(JointState, f"{self.ns}/caster/state", on_state, 10)

    def seen_state(self, probe) -> bool:
        """Whether a caster state arrived; then stop taking 500 Hz states here (the monitor's CPU)."""
        if self.first_state is not None and self._state_sub is not None:
            probe.destroy_subscription(self._state_sub)
            self._state_sub = None
        return self.first_state is not None

    def first(self, level: int, *words: str, after: float = 0.0):
        """Return the first status at ``level`` whose message has all ``words``, arriving after ``after``."""
        for status in self.statuses:
            lv, message, _, t = status
            if lv == level and t >= after and all(w in message for w in words):
                return status
        return None

    def since(self, t0: float) -> list[tuple[int, str, dict[str, str], float]]:
        return [s for s in self.statuses if s[3] >= t0]


def _stop_all(procs: list[subprocess.Popen]) -> list[tuple[list[str], int, str]]:
    """SIGINT every process at once, then collect (command, exit status, stderr) of each."""
    for proc in procs:
        if proc.poll() is None:
            proc.send_signal(signal.SIGINT)
    ended = []
    for proc in procs:
        try:
            _, err = proc.communicate(timeout=20.0)
        except subprocess.TimeoutExpired:
            proc.kill()
            _, err = proc.communicate()
            err += "\n(killed: did not end within 20 s of SIGINT)"
        ended.append((proc.args, proc.returncode, err))
    return ended


def _numbers(text: str) -> list[float]:
    return [float(x) for x in re.findall(r"[-+]?\d+(?:\.\d+)?(?:e[-+]?\d+)?", text)]


def _map_answer(model: str, parameter_set: str, speed: float) -> dict:
    """Return the shipped map's answer at ``speed`` for the set's own parameters (what the monitor asks)."""
    parameters = {k: float(v) for k, v in create_model(model, parameter_set).p.items()}
    lookup = MapLookup(model, parameter_set, parameters)
    assert not lookup.reason, lookup.reason
    return lookup.answer(towing_speed=speed)


def test_separate_processes_bistable_warns_then_errors_stable_is_ok_no_map_warns(
    make_package_node, package_executor
):
    at_bistable = _map_answer("rigid_caster", "takacs2005_trolley", BISTABLE_SPEED_M_S)
    assert at_bistable["region"] == "bistable" and at_bistable["kick_threshold"] < KICK_RAD_S / 1.5
    threshold = at_bistable["kick_threshold"]  # rad/s
    assert _map_answer("creep_tyre", "creep_brush_table1", STABLE_SPEED_M_S)["region"] == "stable"

    bistable = Case(
        "/mp_bistable",
        "rigid_caster",
        "takacs2005_trolley",
        ("-p", f"params.towing_speed:={BISTABLE_SPEED_M_S}"),
        follow=True,
    )
    stable = Case("/mp_stable", "creep_tyre", "creep_brush_table1")
    no_map = Case("/mp_no_map", "towed_wheel", "towed_wheel_figs9_11")
    cases = (bistable, stable, no_map)
    wall = time.monotonic()
    try:
        probe = make_package_node("probe")
        for case in cases:
            case.watch(probe)
        # The monitors first, so that the latencies from the first caster state are the monitor's
        # and not its start-up: each is up once its estimate publisher shows in the graph.
        for case in cases:
            case.start_monitor()
        assert spin_until(
            package_executor,
            lambda: all(probe.count_publishers(f"{c.ns}/monitor/estimate") for c in cases),
            timeout=STARTUP_TIMEOUT_S,
        ), "monitor processes not up"
        monitors_s = time.monotonic() - wall
        for case in cases:
            case.start_sim()
        kick = probe.create_publisher(Float64, f"{bistable.ns}/caster/kick", 10)
        # The stable case's speed comes from a towing-speed stream (as from a vehicle), to sim and
        # monitor alike; the bistable case's from the sim's start-up parameter, which the monitor reads
        # from the sim process (at the set's own 5 m/s the map has no kick threshold).
        speed_pub = probe.create_publisher(TwistStamped, f"{stable.ns}/towing/velocity", 10)
        speed_msg = TwistStamped()
        speed_msg.twist.linear.x = STABLE_SPEED_M_S
        probe.create_timer(0.1, lambda: speed_pub.publish(speed_msg))

        def warned_bistable():
            """Return the first WARN saying bistable and naming the map's kick threshold (text and value)."""
            for status in bistable.statuses:
                level, message, values, _ = status
                listed = float(values.get("kick_threshold_rad_s", "nan"))  # key-values: 6 digits
                if (
                    level == WARN
                    and "bistable" in message
                    and "kick" in message
                    and any(math.isclose(x, threshold, rel_tol=0.05) for x in _numbers(message))
                    and math.isclose(listed, threshold, rel_tol=1e-5)
                ):
                    return status
            return None

        def first_levels_in():
            return (
                all([c.seen_state(probe) for c in cases])
                and warned_bistable() is not None
                and stable.first(OK) is not None
                and no_map.first(WARN, "no valid map") is not None
            )

        assert spin_until(package_executor, first_levels_in, timeout=STARTUP_TIMEOUT_S), [
            (c.ns, c.first_state, c.statuses[-2:]) for c in cases
        ]
        up_s = time.monotonic() - wall
        latency = {
            "WARN bistable": warned_bistable()[3] - bistable.first_state,
            "OK (stable point)": stable.first(OK)[3] - stable.first_state,
            "WARN no valid map": no_map.first(WARN, "no valid map")[3] - no_map.first_state,
        }
        print(f"\nTIMING monitors up after {monitors_s:.2f} s, every first level in after {up_s:.2f} s")
        for what, seconds in latency.items():
            print(f"TIMING first caster state -> {what} {seconds:.2f} s")
        assert all(seconds < FIRST_LEVEL_LIMIT_S for seconds in latency.values()), latency

        # Bistable, before any kick: the estimate carries the map's answer at the sim's speed.
        assert spin_until(
            package_executor,
            lambda: (
                bistable.estimates
                and math.isclose(bistable.estimates[-1]["towing_speed_m_s"], BISTABLE_SPEED_M_S, rel_tol=1e-9)
            ),
            timeout=10.0,
        ), bistable.estimates[-1:]
        row = bistable.estimates[-1]
        assert bistable.labels.split(",") == list(ESTIMATE_FIELDS)
        assert row["level"] == WARN and row["region_code"] == REGION_CODES.index("bistable")
        assert math.isclose(row["kick_threshold_rad_s"], threshold, rel_tol=1e-6)

        assert spin_until(package_executor, lambda: kick.get_subscription_count() > 0, timeout=10.0)
        assert all(s[0] != ERROR for s in bistable.statuses), bistable.statuses
        kicked = time.monotonic()
        kick.publish(Float64(data=KICK_RAD_S))

        # Meanwhile the other two stay where they are: the stable point OK at the streamed speed,
        # the point without a map WARN, estimating on.
        def settled():
            return (
                bistable.first(ERROR, after=kicked) is not None
                and bistable.estimates[-1]["level"] == ERROR
                and len(stable.since(stable.first(OK)[3])) >= 3
                and math.isclose(stable.estimates[-1]["towing_speed_m_s"], STABLE_SPEED_M_S, rel_tol=1e-9)
                and len(no_map.estimates) >= 20
            )

        assert spin_until(package_executor, settled, timeout=KICK_TO_ERROR_LIMIT_S + 20.0), (
            bistable.statuses[-2:],
            stable.statuses[-2:],
            len(no_map.estimates),
        )
        erred = bistable.first(ERROR, after=kicked)
        print(f"TIMING kick -> ERROR {erred[3] - kicked:.2f} s: {erred[1]}")
        assert erred[3] - kicked < KICK_TO_ERROR_LIMIT_S

        # The stable point: nothing but OK once OK (before its first state the monitor says it has none).
        assert all(s[0] == OK for s in stable.since(stable.first(OK)[3])), stable.statuses
        assert stable.estimates[-1]["level"] == OK
        assert stable.estimates[-1]["region_code"] == REGION_CODES.index("stable")

        # No map: WARN saying why (no file for this model and set), and the estimates keep coming.
        warned = no_map.first(WARN, "no valid map")
        assert "towed_wheel_towed_wheel_figs9_11.nc" in warned[1], warned[1]
        assert warned[2]["region"] == "none"
        assert all(s[0] == WARN for s in no_map.since(warned[3])), no_map.statuses
        row = no_map.estimates[-1]
        assert row["region_code"] == -1 and row["level"] == WARN
        assert int(no_map.statuses[-1][2]["states_received"]) > 0
    finally:
        stopping = time.monotonic()
        ended = _stop_all([p for c in cases for p in c.procs])
        stopped_s = time.monotonic() - stopping
        print(f"TIMING checks done after {stopping - wall:.2f} s, all stopped {stopped_s:.2f} s later")
    for command, status, err in ended:
        assert status == 0, (command, status, err[-3000:])
        assert "Traceback" not in err, (command, err[-3000:])
