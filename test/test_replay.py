"""``shimmy replay``: a bag replayed in a subprocess arrives byte for byte, in order, paced by rate.

The bags are written here with known content: 2 s of a 500 Hz caster JointState (header stamp =
sample time, log time 150 us later), a tyre wrench on every 5th sample, a DiagnosticArray every
0.5 s (offered transient-local) and, in one bag, a 100 Hz /clock. A probe node in the test process
subscribes raw with the recorded QoS (depth 10000) before the replay starts; the replay waits for it.
Pacing is read from the DDS source timestamps of the received messages (the replaying process's
clock), so a slow test executor cannot distort it.

Fast DDS pads a serialized payload with zeros to a multiple of 4 bytes on the wire, so what a raw
subscription receives (and a recorder stores) is always such a multiple. The bag with /clock holds
messages in that wire form and must arrive byte-identical; the other holds serialize_message's
output as is and must arrive identical up to that zero padding.
"""

from __future__ import annotations

import json
import signal
import subprocess
import sys

import pytest
from conftest import REPO_ROOT, node_subprocess_env, spin_until
from rclpy.parameter import Parameter
from rclpy.qos import DurabilityPolicy, ReliabilityPolicy
from rclpy.serialization import deserialize_message
from test_bag_writer import serialize

from shimmy_ros.bag.writer import BagWriter
from shimmy_ros.nodes.ros_interop import message_class, qos_from_offered

T0 = 1_700_000_000_000_000_000  # ns, first sample time
PERIOD_NS = 2_000_000  # 500 Hz
LATENCY_NS = 150_000  # log time = stamp + 150 us
N_STATES = 1000  # 2 s
RATE = 4.0
STATE, WRENCH, DIAG, CLOCK = "/caster/state", "/caster/tyre_wrench", "/diagnostics", "/clock"
TYPES = {
    STATE: "sensor_msgs/msg/JointState",
    WRENCH: "geometry_msgs/msg/WrenchStamped",
    DIAG: "diagnostic_msgs/msg/DiagnosticArray",
    CLOCK: "rosgraph_msgs/msg/Clock",
}
QOS = {
    STATE: {"depth": 100},
    WRENCH: {"depth": 100},
    DIAG: {"depth": 10, "durability": "transient_local"},
    CLOCK: {"depth": 10},
}
LAST_LOG_NS = T0 + (N_STATES - 1) * PERIOD_NS + LATENCY_NS
BAG_DURATION_S = (N_STATES - 1) * PERIOD_NS / 1e9  # 1.998 s between the first and last log time
TIMEOUT_S = 60.0  # a replay: process start-up (up to 13 s measured under heavy load), 0.5 s of replay


def _stamped(msg, stamp_ns: int):
    msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(stamp_ns, 1_000_000_000)
    return msg


def _messages(i: int, with_clock: bool):
    """Return the messages of sample ``i`` as (topic, rclpy message)."""
    from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
    from geometry_msgs.msg import WrenchStamped
    from rosgraph_msgs.msg import Clock
    from sensor_msgs.msg import JointState

    stamp = T0 + i * PERIOD_NS
    out = []
    if with_clock and i % 5 == 0:
        clock = Clock()
        clock.clock.sec, clock.clock.nanosec = divmod(stamp, 1_000_000_000)
        out.append((CLOCK, clock))
    state = JointState(
        name=["caster", "wheel"],
        position=[1e-3 * i, 0.5 * i],
        velocity=[0.1, float("nan")],
        effort=[-0.01 * i, 0.0],
    )
    out.append((STATE, _stamped(state, stamp)))
    if i % 5 == 0:
        wrench = WrenchStamped()
        wrench.header.frame_id = "contact_patch"
        wrench.wrench.force.y, wrench.wrench.torque.z = -10.0 * i, 0.25 * i
        out.append((WRENCH, _stamped(wrench, stamp)))
    if i % 250 == 0:
        status = DiagnosticStatus(
            level=DiagnosticStatus.OK, name="/shimmy_sim: timing", values=[KeyValue(key="i", value=str(i))]
        )
        out.append((DIAG, _stamped(DiagnosticArray(status=[status]), stamp)))
    return out


def _wire(data: bytes) -> bytes:
    """Return ``data`` as it travels and arrives: zero-padded to a multiple of 4 bytes."""
    return data + bytes(-len(data) % 4)


def _make_bag(directory, with_clock: bool) -> dict[str, list[tuple[int, bytes]]]:
    """Write a bag; return per topic the (header stamp or clock [ns], CDR bytes) written, in order.

    The bag with /clock stores the wire form (as recorded from a raw subscription).
    """
    written: dict[str, list[tuple[int, bytes]]] = {t: [] for t in TYPES if with_clock or t != CLOCK}
    with BagWriter(directory, metadata={"model": "brush_sliding", "scenario_name": "replay_test"}) as writer:
        for topic in written:
            writer.add_topic(topic, TYPES[topic], QOS[topic])
        for i in range(N_STATES):
            for topic, msg in _messages(i, with_clock):
                data = bytes(serialize(msg))
                data = _wire(data) if with_clock else data
                writer.write(topic, data, T0 + i * PERIOD_NS + LATENCY_NS)
                written[topic].append((T0 + i * PERIOD_NS, data))
    return written


@pytest.fixture(scope="module")
def bags(tmp_path_factory):
    root = tmp_path_factory.mktemp("replay")
    return {
        "with_clock": (root / "with_clock", _make_bag(root / "with_clock", True)),
        "no_clock": (root / "no_clock", _make_bag(root / "no_clock", False)),
    }


def _stamp_ns(topic: str, data: bytes) -> int:
    msg = deserialize_message(data, message_class(TYPES[topic]))
    t = msg.clock if topic == CLOCK else msg.header.stamp
    return t.sec * 1_000_000_000 + t.nanosec


class Probe:
    """Raw subscriptions with the recorded QoS; keeps (bytes, DDS source timestamp [ns]) per topic."""

    def __init__(self, node, topics):
        self.node = node
        self.received: dict[str, list[tuple[bytes, int]]] = {t: [] for t in topics}
        for topic in topics:
            node.create_subscription(
                message_class(TYPES[topic]),
                topic,
                lambda data, info, topic=topic: self.received[topic].append((data, info["source_timestamp"])),
                qos_from_offered([QOS[topic]], depth=10000),
                raw=True,
            )

    def counts(self) -> dict[str, int]:
        return {t: len(v) for t, v in self.received.items()}


def _start_replay(bag_dir, *args: str) -> subprocess.Popen:
    return subprocess.Popen(
        [sys.executable, "-m", "shimmy_ros.cli.main", "replay", str(bag_dir), *args],
        cwd=REPO_ROOT,
        env=node_subprocess_env(),
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )


def _finish(executor, proc, done) -> dict:
    """Spin until the replay exited and ``done()``; return its JSON summary."""
    try:
        assert spin_until(executor, lambda: done() and proc.poll() is not None, timeout=TIMEOUT_S)
    finally:
        if proc.poll() is None:
            proc.kill()
        out, err = proc.communicate(timeout=10)
    assert proc.returncode == 0, err
    return json.loads(out)


def _check_identical(probe: Probe, written) -> None:
    for topic, expected in written.items():
        got = [data for data, _ in probe.received[topic]]
        assert len(got) == len(expected), topic
        assert got == [_wire(data) for _, data in expected], f"{topic}: bytes or order differ"
        assert [_stamp_ns(topic, data) for data in got] == [stamp for stamp, _ in expected], topic


def _check_pacing(probe: Probe) -> float:
    """Return the replay's wall time [s] from the first to the last state, checked against the rate."""
    sent = [ts for _, ts in probe.received[STATE]]
    span = (sent[-1] - sent[0]) / 1e9
    expected = BAG_DURATION_S / RATE
    assert 0.8 * expected <= span <= 3.0 * expected, (span, expected)
    middle = (sent[N_STATES // 2] - sent[0]) / 1e9  # half the log time: about half the wall time
    print(f"\nTIMING replay span={span:.4f} s (expected {expected:.4f} s) middle={middle / span:.4f} of it")
    assert 0.3 * span <= middle <= 0.7 * span, (middle, span)
    return span


def test_replay_republishes_every_topic_byte_for_byte_at_the_rate(bags, make_node, executor):
    bag_dir, written = bags["with_clock"]
    assert all(len(data) % 4 == 0 for msgs in written.values() for _, data in msgs)  # wire form: exact
    assert any(len(d) % 4 for _, d in bags["no_clock"][1][DIAG])  # the other bag needs the padding
    probe = Probe(make_node("probe"), written)
    proc = _start_replay(bag_dir, "--rate", str(RATE), "--wait-for-subscribers", "10")
    offered = {}

    def finished():
        # The replay's own offer: the graph may still list another /diagnostics publisher (a node of
        # an earlier test whose participant has not yet been dropped from discovery).
        replay = [i for i in probe.node.get_publishers_info_by_topic(DIAG) if i.node_name == "shimmy_replay"]
        if not offered and replay:
            offered.update(qos=replay[0].qos_profile)
        return probe.counts() == {t: len(v) for t, v in written.items()}

    summary = _finish(executor, proc, finished)
    _check_identical(probe, written)
    span = _check_pacing(probe)
    print(
        f"\nreplay of {BAG_DURATION_S} s at rate {RATE}: {span:.3f} s wall (summary {summary['wall_time_s']})"
    )
    assert summary["topics"] == {t: len(v) for t, v in written.items()}
    assert summary["unacknowledged_topics"] == []
    assert summary["clock"] == "recorded" and summary["clock_messages"] == 0
    assert offered["qos"].durability == DurabilityPolicy.TRANSIENT_LOCAL  # the recorded offer
    assert offered["qos"].reliability == ReliabilityPolicy.RELIABLE


def test_use_sim_time_node_follows_the_generated_clock(bags, make_node, executor):
    bag_dir, written = bags["no_clock"]
    probe = Probe(make_node("probe"), written)
    follower = make_node("follower", parameter_overrides=[Parameter("use_sim_time", value=True)])
    seen = []

    def finished():
        now = follower.get_clock().now().nanoseconds
        if now and (not seen or seen[-1] != now):
            seen.append(now)
        return probe.counts() == {t: len(v) for t, v in written.items()} and now == LAST_LOG_NS

    proc = _start_replay(bag_dir, "--rate", str(RATE), "--wait-for-subscribers", "10")
    summary = _finish(executor, proc, finished)
    _check_identical(probe, written)
    _check_pacing(probe)
    assert summary["clock"] == "generated" and summary["clock_messages"] > 10
    first_log = T0 + LATENCY_NS
    print(f"\nfollower saw {len(seen)} distinct clock values, last {seen[-1] - first_log} ns after the start")
    assert seen == sorted(seen) and all(first_log <= t <= LAST_LOG_NS for t in seen)
    assert len([t for t in seen if first_log < t < LAST_LOG_NS]) >= 10  # it followed, not just the end
    assert seen[-1] == LAST_LOG_NS


def test_topics_filter_replays_only_the_chosen_topics(bags, make_node, executor):
    bag_dir, written = bags["with_clock"]
    probe = Probe(make_node("probe"), written)
    want = {WRENCH: len(written[WRENCH]), DIAG: len(written[DIAG])}

    # /clock is recorded but not selected: a clock is generated from the log time instead.
    proc = _start_replay(
        bag_dir, "--rate", str(RATE), "--topics", WRENCH, DIAG, "--wait-for-subscribers", "10"
    )
    last_selected = T0 + (N_STATES - 5) * PERIOD_NS + LATENCY_NS  # the last wrench

    def clock_at_end():
        return bool(probe.received[CLOCK]) and _stamp_ns(CLOCK, probe.received[CLOCK][-1][0]) >= last_selected

    summary = _finish(
        executor, proc, lambda: all(probe.counts()[t] == n for t, n in want.items()) and clock_at_end()
    )
    assert summary["topics"] == want and summary["clock"] == "generated"
    assert probe.counts()[STATE] == 0
    for topic in want:
        assert [d for d, _ in probe.received[topic]] == [d for _, d in written[topic]]  # exact
    clocks = [_stamp_ns(CLOCK, d) for d, _ in probe.received[CLOCK]]
    # generated: the recorded clock never reads a log time (its values are sample times)
    assert clocks == sorted(clocks) and clocks[-1] == last_selected

    # --clock-rate 0: nothing at all on /clock. --subscribers 2 with only the probe listening: the
    # replay waits the whole --wait-for-subscribers, then replays to the one it has.
    before = probe.counts()
    wait_s = 6.0
    proc = _start_replay(
        bag_dir, "--rate", "8", "--topics", WRENCH, "--clock-rate", "0",
        "--wait-for-subscribers", str(wait_s), "--subscribers", "2",
    )  # fmt: skip
    summary = _finish(executor, proc, lambda: probe.counts()[WRENCH] == before[WRENCH] + want[WRENCH])
    assert summary["clock"] == "off" and summary["topics"] == {WRENCH: want[WRENCH]}
    assert summary["waited_for_subscribers_s"] >= wait_s
    assert probe.counts() == {**before, WRENCH: before[WRENCH] + want[WRENCH]}


_FROZEN_SUBSCRIBER = """
import sys, rclpy
from geometry_msgs.msg import WrenchStamped
rclpy.init()
node = rclpy.create_node("frozen_subscriber")
node.create_subscription(WrenchStamped, sys.argv[1], lambda m: print("got", flush=True), 100)
rclpy.spin(node)
"""


def test_replay_waits_for_acknowledgements_and_names_a_subscriber_that_never_gives_them(
    bags, make_node, executor
):
    """The replay exits only once reliable subscribers acknowledged everything, or reports who did not.

    A subscriber process is frozen (SIGSTOP) after its first message: its DDS reader never
    acknowledges again, so the replay waits out ``--ack-timeout`` and lists the topic.
    """
    bag_dir, written = bags["with_clock"]
    probe = Probe(make_node("probe"), written)
    frozen = subprocess.Popen(
        [sys.executable, "-c", _FROZEN_SUBSCRIBER, WRENCH],
        env=node_subprocess_env(),
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    try:
        assert spin_until(executor, lambda: probe.node.count_subscribers(WRENCH) >= 2, timeout=TIMEOUT_S)
        ack_timeout_s = 3.0
        # rate 0.5: 4 s of replay, long enough to freeze the subscriber after its first message
        proc = _start_replay(
            bag_dir,
            "--rate",
            "0.5",
            "--topics",
            WRENCH,
            "--ack-timeout",
            str(ack_timeout_s),
            "--wait-for-subscribers",
            "10",
            "--subscribers",
            "2",  # both are discovered by the test, but the replay may find one first
        )
        assert frozen.stdout.readline().strip() == "got"
        frozen.send_signal(signal.SIGSTOP)
        summary = _finish(executor, proc, lambda: probe.counts()[WRENCH] == len(written[WRENCH]))
        assert summary["unacknowledged_topics"] == [WRENCH]
        tail_s = summary["total_wall_time_s"] - summary["waited_for_subscribers_s"] - summary["wall_time_s"]
        assert tail_s >= ack_timeout_s
        assert [d for d, _ in probe.received[WRENCH]] == [d for _, d in written[WRENCH]]  # the live one
    finally:
        frozen.send_signal(signal.SIGCONT)
        frozen.kill()
        frozen.communicate()


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["--topics", "/caster/stat"], "/caster/stat not in bag"),
        (["--rate", "0"], "rate must be > 0"),
        (["--clock-rate", "-1"], "clock rate must be >= 0"),
        (["--subscribers", "0"], "subscribers must be an integer >= 1"),
    ],
)
def test_bad_replay_options_are_one_line_errors(bags, args, message):
    bag_dir, _ = bags["with_clock"]
    proc = subprocess.run(
        [sys.executable, "-m", "shimmy_ros.cli.main", "replay", str(bag_dir), *args],
        cwd=REPO_ROOT,
        env=node_subprocess_env(),
        capture_output=True,
        text=True,
        timeout=30,
    )
    assert proc.returncode == 2
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("shimmy replay: error: ") and message in lines[0], (
        proc.stderr
    )
    if "--topics" in args:
        assert all(t in lines[0] for t in TYPES)  # the error lists the bag's topics


def test_missing_or_unfinished_bag_is_a_one_line_error(tmp_path):
    (tmp_path / "half").mkdir()
    (tmp_path / "half" / "half_0.mcap").write_bytes(b"\x89MCAP0\r\n")
    for bag_dir, message in (
        (tmp_path / "nowhere", "not a bag directory"),
        (tmp_path / "half", "bag recover"),
    ):
        proc = subprocess.run(
            [sys.executable, "-m", "shimmy_ros.cli.main", "replay", str(bag_dir)],
            cwd=REPO_ROOT,
            env=node_subprocess_env(),
            capture_output=True,
            text=True,
            timeout=30,
        )
        assert proc.returncode == 2
        lines = proc.stderr.strip().splitlines()
        assert len(lines) == 1 and message in lines[0], proc.stderr
