"""monitor_node and damper_node honest about their input, as separate processes fed as a vehicle feeds them.

Five node processes start once for the module, each case in its namespace, with no sim: the input is a
probe node here (on the package's executor) publishing JointState as a vehicle's driver does.

- ``/mi_vehicle``: monitor and damper (mode ``auto``) started with ``config/params/vehicle_nose_gear.yaml``
  and the integrator's remaps; best-effort ``joint_states`` at 100 Hz with ``velocity=[]``. The rate is
  differenced (monitor: rate amplitude; damper: torque answering it), then the stream stops (STALE,
  estimates NaN, the damper's auto as with a silent monitor) and resumes (recovery).
- ``/mi_zero``: two monitors on one unstamped stream (header.stamp = 0): ``stamp_source`` header warns
  and names the fix, ``receive`` estimates the oscillation.
- ``/mi_drops``: a scripted stream of bad messages: each drop counter equals what was sent.

Latencies are wall times at the probe (printed as TIMING).
"""

from __future__ import annotations

import math
import re
import time
from dataclasses import dataclass, field

import pytest
from conftest import REPO_ROOT, spin_until, start_node_process
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import WrenchStamped
from rclpy.qos import QoSProfile, qos_profile_sensor_data
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray
from test_joint_input import bad_input_messages
from test_monitor_processes import _stop_all

from shimmy_ros.estimation.joint_input import INPUT_COUNT_KEYS
from shimmy_ros.estimation.monitor import ESTIMATE_FIELDS

STALE = 3
NS = 1_000_000_000
VEHICLE_FILE = str(REPO_ROOT / "config" / "params" / "vehicle_nose_gear.yaml")
# Five node processes importing rclpy and numpy on two loaded cores, one loading the trolley's map
# (test_monitor_processes measured up to 28 s for three monitors with two CPU hogs beside it).
STARTUP_TIMEOUT_S = 90.0
INPUT_TIMEOUT_S = 0.5  # the default at estimate_rate 20 Hz: max(3 / 20 Hz, 0.5 s)
# From the last state published to STALE at the probe: the timeout, a check every 0.1 s and the
# status's way back, with room for a process starved for a few seconds on two loaded cores.
STALE_TOLERANCE_S = 3.0
DAMPING = 0.05  # N m s/rad: every law of the vehicle damper's auto, so T = -c psi' whichever it picks
F_HZ, AMPLITUDE = 2.0, 0.05  # the vehicle's shimmy: ERROR (sustained) after six cycles


@dataclass
class Watched:
    """What the probe saw of one node: statuses (level, message, key-values, arrival) and estimates."""

    status_name: str
    statuses: list[tuple[int, str, dict[str, str], float]] = field(default_factory=list)
    estimates: list[tuple[dict[str, float], float]] = field(default_factory=list)

    def first(self, predicate, after: float = 0.0):
        return next((s for s in self.statuses if s[3] >= after and predicate(s)), None)

    def last_estimate(self) -> dict[str, float]:
        return self.estimates[-1][0] if self.estimates else {}


def _monitor(ns: str, *args: str):
    return start_node_process("shimmy_ros.nodes.monitor_node", "--ros-args", "-r", f"__ns:={ns}",
                              "-p", "startup_wait:=0.0", *args)  # fmt: skip


@pytest.fixture(scope="module")
def node_processes():
    """Start every case's node processes at once (one start-up for the module); check they end cleanly."""
    vehicle = (
        "--params-file",
        VEHICLE_FILE,
        "-r",
        "caster/state:=joint_states",
        "-r",
        "towing/velocity:=odom",
    )
    procs = [
        _monitor("/mi_vehicle", *vehicle),
        start_node_process(
            "shimmy_ros.nodes.damper_node",
            "--ros-args",
            "-r",
            "__ns:=/mi_vehicle",
            *vehicle,
            "-p",
            "mode:=auto",
            "-p",  # the file's auto (map schedule, gains table) replaced by one law for every level
            "schedule_source:=table",
            "-p",
            "gains_file:=''",
            "-p",
            "angle_gain:=0.0",
            "-p",
            f"rate_gain:={DAMPING}",
            "-p",
            f"auto_floor_damping:={DAMPING}",
            "-p",
            f"auto_fallback_damping:={DAMPING}",
            "-p",
            "torque_limit:=1000000.0",
            "-p",
            "torque_rate_limit:=1000000000.0",
        ),
        _monitor("/mi_zero", "-r", "__node:=zero_header", "-p", "estimator.sample_rate_hz:=100.0"),
        # receive times jitter with the load: a longer max_gap_s keeps a late sample from restarting
        _monitor(
            "/mi_zero",
            "-r",
            "__node:=zero_receive",
            "-r",
            "monitor/estimate:=receive/estimate",
            "-p",
            "stamp_source:=receive",
            "-p",
            "estimator.sample_rate_hz:=100.0",
            "-p",
            "estimator.max_gap_s:=0.25",
        ),
        _monitor("/mi_drops"),
    ]
    yield procs
    ended = _stop_all(procs)
    for command, status, err in ended:
        assert status == 0, (command, status, err[-3000:])
        assert "Traceback" not in err, (command, err[-3000:])


def _watch(probe, watched: Watched, estimate_topic: str | None = None) -> Watched:
    def on_diag(msg):
        for s in msg.status:
            if s.name == watched.status_name:
                values = {kv.key: kv.value for kv in s.values}
                watched.statuses.append((s.level[0], s.message, values, time.monotonic()))

    probe.create_subscription(DiagnosticArray, "/diagnostics", on_diag, 100)
    if estimate_topic:
        probe.create_subscription(
            Float64MultiArray,
            estimate_topic,
            lambda m: watched.estimates.append(
                (dict(zip(ESTIMATE_FIELDS, m.data, strict=True)), time.monotonic())
            ),
            100,
        )
    return watched


def _await_subscribers(executor, probe, topic: str, n: int) -> None:
    assert spin_until(executor, lambda: probe.count_subscribers(topic) >= n, timeout=STARTUP_TIMEOUT_S), (
        f"{n} subscribers of {topic} not up"
    )


class Stream:
    """A driver publishing the caster at 100 Hz from a timer: angle A sin(2 pi f t) of its own stamps."""

    def __init__(self, probe, topic, joint, qos, *, zero_stamps=False, velocity=True):
        self.probe, self.joint, self.zero_stamps, self.velocity = probe, joint, zero_stamps, velocity
        self.pub = probe.create_publisher(JointState, topic, qos)
        self.sent: dict[int, float] = {}  # stamp [ns] -> angle, of the stamped messages
        self.last_publish = math.nan
        self.t0_ns = probe.get_clock().now().nanoseconds
        self.timer = None

    def start(self):
        self.timer = self.probe.create_timer(0.01, self._publish)

    def stop(self):
        self.probe.destroy_timer(self.timer)
        self.timer = None

    def _publish(self):
        now_ns = self.probe.get_clock().now().nanoseconds
        t = (now_ns - self.t0_ns) / NS
        angle = AMPLITUDE_OF[self.joint] * math.sin(2 * math.pi * FREQUENCY_OF[self.joint] * t)
        msg = JointState(name=["nose_wheel", self.joint], position=[0.0, angle])
        if self.velocity:
            w = 2 * math.pi * FREQUENCY_OF[self.joint]
            msg.velocity = [0.0, AMPLITUDE_OF[self.joint] * w * math.cos(w * t)]
        if not self.zero_stamps:
            msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(now_ns, NS)
            self.sent[now_ns] = angle
        self.pub.publish(msg)
        self.last_publish = time.monotonic()


ZERO_F_HZ, ZERO_AMPLITUDE = 1.5, 0.16  # the integrator's 0.16 rad swing
AMPLITUDE_OF = {"nose_caster": AMPLITUDE, "caster": ZERO_AMPLITUDE}
FREQUENCY_OF = {"nose_caster": F_HZ, "caster": ZERO_F_HZ}


def _number(text: str) -> float:
    return float(re.search(r"for (\d+(?:\.\d+)?) s", text).group(1))


def test_empty_velocity_is_differenced_then_a_stopped_stream_is_stale_and_recovers(
    node_processes, make_package_node, package_executor
):
    probe = make_package_node("probe")
    monitor = _watch(
        probe, Watched("/mi_vehicle/shimmy_monitor: shimmy nose_caster"), "/mi_vehicle/monitor/estimate"
    )
    damper = _watch(probe, Watched("/mi_vehicle/shimmy_damper: damper"))
    commands: list[WrenchStamped] = []
    probe.create_subscription(WrenchStamped, "/mi_vehicle/damper/torque_command", commands.append, 1000)
    _await_subscribers(package_executor, probe, "/mi_vehicle/joint_states", 2)
    # best effort at 100 Hz, velocity=[]: what the integrator's driver sends
    stream = Stream(probe, "/mi_vehicle/joint_states", "nose_caster", qos_profile_sensor_data, velocity=False)
    stream.start()
    rate_amplitude = AMPLITUDE * 2 * math.pi * F_HZ

    def estimating():
        row = monitor.last_estimate()
        return (
            row.get("level") == 2
            and row["estimate_valid"] == 1.0
            and abs(row["rate_amplitude_rad_s"] / rate_amplitude - 1) < 0.03
            and damper.first(lambda s: s[2].get("effective_mode") == "active" and s[2]["stale"] == "False")
        )

    assert spin_until(package_executor, estimating, timeout=STARTUP_TIMEOUT_S), (
        monitor.estimates[-1:],
        monitor.statuses[-1:],
        damper.statuses[-1:],
    )
    row = monitor.last_estimate()
    print(f"\nrate amplitude {row['rate_amplitude_rad_s']:.4f} rad/s (truth {rate_amplitude:.4f}), "
          f"frequency {row['frequency_hz']:.4f} Hz")  # fmt: skip
    # The damper answers each state with T = -c psi', psi' the backward difference of the positions
    # over the stamps: to the sample before (or an earlier one when best effort lost some).
    stamps = sorted(stream.sent)
    index = {s: i for i, s in enumerate(stamps)}
    # The first command of each stamp: a watchdog command (no state for watchdog_timeout, under load)
    # repeats the last state's stamp with its own ramped torque.
    first: dict[int, object] = {}
    for c in commands:
        first.setdefault(_ns(c), c)
    answered = [c for stamp, c in first.items() if stamp in index and index[stamp] > 10]
    assert len(answered) >= 50, len(answered)
    for cmd in answered[-100:]:
        k = index[_ns(cmd)]
        chords = [
            -DAMPING
            * (stream.sent[stamps[k]] - stream.sent[stamps[k - j]])
            * NS
            / (stamps[k] - stamps[k - j])
            for j in range(1, 10)
        ]
        assert any(math.isclose(cmd.wrench.torque.z, c, rel_tol=1e-6, abs_tol=1e-12) for c in chords), (
            cmd.wrench.torque.z,
            chords[:3],
        )
    assert max(abs(c.wrench.torque.z) for c in answered) > 0.5 * DAMPING * rate_amplitude
    assert damper.statuses[-1][2]["rejected_states"] == "0"
    assert "stale" not in damper.statuses[-1][1]

    # The driver stops: STALE within the timeout (and the tolerance), estimates invalid.
    stream.stop()
    stopped = stream.last_publish
    assert spin_until(
        package_executor, lambda: monitor.first(lambda s: s[0] == STALE, after=stopped), timeout=20.0
    ), monitor.statuses[-2:]
    level, message, values, arrived = monitor.first(lambda s: s[0] == STALE, after=stopped)
    latency = arrived - stopped
    print(f"TIMING last state -> STALE {latency:.2f} s: {message}")
    assert message.startswith("no caster state for ") and INPUT_TIMEOUT_S <= _number(message) < latency + 0.5
    assert latency < INPUT_TIMEOUT_S + STALE_TOLERANCE_S
    assert values["estimate_valid"] == "0" and values["frequency_hz"] == "nan"
    assert spin_until(package_executor, lambda: monitor.estimates[-1][1] > arrived, timeout=10.0)
    row = monitor.last_estimate()
    assert row["level"] == STALE and row["estimate_valid"] == 0.0
    for name in ("frequency_hz", "amplitude_rad", "rate_amplitude_rad_s", "growth_rate_1_s", "rms_rad"):
        assert math.isnan(row[name]), (name, row)
    # the damper's auto: as for a silent monitor, the safe scheduled law at once
    assert spin_until(
        package_executor,
        lambda: damper.first(lambda s: "auto: active -> scheduled: monitor STALE" in s[1], after=stopped),
        timeout=10.0,
    ), damper.statuses[-3:]
    assert spin_until(
        package_executor,
        lambda: damper.first(lambda s: s[2].get("monitor_silent") == "True", after=arrived),
        timeout=10.0,
    ), damper.statuses[-2:]

    # The driver resumes: the level comes back from the rules, the estimates too.
    resumed = time.monotonic()
    stream.start()

    def recovered():
        back = monitor.first(lambda s: s[0] != STALE, after=resumed)
        return (
            back
            and monitor.last_estimate()["estimate_valid"] == 1.0
            and monitor.last_estimate()["level"] != STALE
        )

    assert spin_until(package_executor, recovered, timeout=30.0), (
        monitor.statuses[-2:],
        monitor.estimates[-1:],
    )
    back = monitor.first(lambda s: s[0] != STALE, after=resumed)
    print(f"TIMING resumed -> level {back[0]} {back[3] - resumed:.2f} s: {back[1]}")
    # the gap is counted when the estimator takes the first samples after it, which may be after the
    # first status back (published on the level's change)
    assert spin_until(
        package_executor,
        lambda: monitor.first(lambda s: int(s[2].get("gap_restarts", 0)) >= 1, after=resumed),
        timeout=10.0,
    ), monitor.statuses[-2:]
    assert spin_until(
        package_executor,
        lambda: damper.first(lambda s: s[2].get("monitor_silent") == "False", after=resumed),
        timeout=10.0,
    ), damper.statuses[-2:]
    stream.stop()


def _ns(cmd: WrenchStamped) -> int:
    return cmd.header.stamp.sec * NS + cmd.header.stamp.nanosec


def test_zero_stamps_warn_by_name_and_receive_stamps_estimate_the_swing(
    node_processes, make_package_node, package_executor
):
    probe = make_package_node("probe")
    header = _watch(probe, Watched("/mi_zero/zero_header: shimmy caster"), "/mi_zero/monitor/estimate")
    receive = _watch(probe, Watched("/mi_zero/zero_receive: shimmy caster"), "/mi_zero/receive/estimate")
    _await_subscribers(package_executor, probe, "/mi_zero/caster/state", 2)
    stream = Stream(probe, "/mi_zero/caster/state", "caster", QoSProfile(depth=100), zero_stamps=True)
    stream.start()
    warning = "caster state stamps are zero: set stamp_source to receive"

    def seen():
        row = receive.last_estimate()
        return (
            header.first(lambda s: s[0] >= 1 and warning in s[1])
            and row.get("estimate_valid") == 1.0
            and abs(row["frequency_hz"] / ZERO_F_HZ - 1) < 0.03
        )

    assert spin_until(package_executor, seen, timeout=STARTUP_TIMEOUT_S), (
        header.statuses[-1:],
        receive.estimates[-1:],
    )
    stream.stop()
    message = header.first(lambda s: s[0] >= 1 and warning in s[1])[1]
    # all but the first dropped as repeated (the last status: a tick's samples may still wait to be fed)
    values = header.statuses[-1][2]
    assert int(values["dropped_repeated_stamp"]) > 0.8 * int(values["states_received"]) >= 16, values
    row = receive.last_estimate()
    print(f"\nreceive stamps: {row['frequency_hz']:.4f} Hz (truth {ZERO_F_HZ}), amplitude "
          f"{row['amplitude_rad']:.4f} rad (truth {ZERO_AMPLITUDE}); header stamps: {message}")  # fmt: skip
    assert abs(row["amplitude_rad"] / ZERO_AMPLITUDE - 1) < 0.05
    assert not any("stamp" in s[1] for s in receive.statuses), receive.statuses[-1:]
    assert receive.statuses[-1][2]["stamp_source"] == "receive"


def test_each_drop_counter_equals_what_was_sent(node_processes, make_package_node, package_executor):
    probe = make_package_node("probe")
    monitor = _watch(probe, Watched("/mi_drops/shimmy_monitor: shimmy caster"))
    on_wire: list[JointState] = []
    probe.create_subscription(JointState, "/mi_drops/caster/state", on_wire.append, QoSProfile(depth=1000))
    _await_subscribers(package_executor, probe, "/mi_drops/caster/state", 2)
    messages, sent = bad_input_messages(seconds=3.0, gap_at_s=1.5)
    pub = probe.create_publisher(JointState, "/mi_drops/caster/state", QoSProfile(depth=1000))
    # reliable, keep-last 1000 on both sides: the whole script (a few hundred) arrives, in order
    for stamp_ns, names, positions in messages:
        msg = JointState(name=names, position=positions, velocity=[0.0] * len(names))
        msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(stamp_ns, NS)
        pub.publish(msg)
    assert spin_until(package_executor, lambda: len(on_wire) == len(messages), timeout=20.0), len(on_wire)

    def counted():
        values = monitor.statuses[-1][2] if monitor.statuses else {}
        return values.get("states_received") == str(len(messages)) and all(
            values.get(k) == str(v) for k, v in sent.items()
        )

    assert spin_until(package_executor, counted, timeout=15.0), (sent, monitor.statuses[-1:])
    values = monitor.statuses[-1][2]
    counts = {k: values[k] for k in INPUT_COUNT_KEYS}
    print(f"\nsent {len(messages)}: {sent}\nmonitor: {counts}")
