"""recorder_node: zero loss at 1 kHz, SIGKILL then recovery, bad output directories, late topics."""

from __future__ import annotations

import signal
import subprocess
import sys
import time
from collections import Counter

import numpy as np
from conftest import (
    REPO_ROOT,
    node_subprocess_env,
    python_module_command,
    spin_until,
    start_node_process,
    stop_process,
)
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from geometry_msgs.msg import WrenchStamped
from rclpy.parameter import Parameter
from rclpy.qos import QoSProfile, ReliabilityPolicy
from rosbags.rosbag2 import Reader
from rosbags.typesys import Stores, get_typestore
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64, String

from shimmy_ros.bag.reader import read_bag
from shimmy_ros.nodes.recorder_node import RecorderNode
from shimmy_ros.nodes.sim_node import SimNode

TYPESTORE = get_typestore(Stores.ROS2_JAZZY)
MS = 1_000_000  # ns


def read_with_rosbags(bag_dir) -> dict[str, list]:
    """Every message of the bag deserialised by rosbags, per topic, in log-time order."""
    out: dict[str, list] = {}
    with Reader(bag_dir) as reader:
        for conn, _, raw in reader.messages():
            out.setdefault(conn.topic, []).append(TYPESTORE.deserialize_cdr(raw, conn.msgtype))
    return out


def stamp_ns(msg) -> int:
    stamp = msg.clock if hasattr(msg, "clock") else msg.header.stamp
    return stamp.sec * 1_000_000_000 + stamp.nanosec


def assert_contiguous(messages, period_ns: int, topic: str) -> None:
    """Assert the stamps are one period apart, without a gap or a repeat: nothing lost in between."""
    stamps = np.array([stamp_ns(m) for m in messages])
    index = (stamps - stamps[0]) / period_ns
    assert np.allclose(index, np.round(index), atol=1e-3), f"{topic}: stamps off the {period_ns} ns grid"
    steps = np.diff(np.round(index).astype(int))
    gaps = np.flatnonzero(steps != 1)
    assert gaps.size == 0, f"{topic}: {gaps.size} gaps, first after message {gaps[0]}: step {steps[gaps[0]]}"


def stamp_of(data: bytes) -> int:
    """Header stamp [ns] of a serialized stamped message (CDR: 4-byte encapsulation, then sec, nanosec)."""
    sec, nanosec = int.from_bytes(data[4:8], "little", signed=True), int.from_bytes(data[8:12], "little")
    return sec * 1_000_000_000 + nanosec


def spin_until_quiet(executor, counts, quiet_s: float, timeout: float) -> None:
    """Spin until ``counts()`` has not changed for ``quiet_s`` [s] of spinning; fail after ``timeout`` [s]."""
    deadline = time.monotonic() + timeout
    last, changed = counts(), time.monotonic()
    while time.monotonic() - changed < quiet_s:
        assert time.monotonic() < deadline, f"still receiving after {timeout} s: {last}"
        executor.spin_once(timeout_sec=0.05)
        if (now := counts()) != last:
            last, changed = now, time.monotonic()


class DiagnosticsProbe:
    """The newest DiagnosticStatus per status name seen on /diagnostics."""

    def __init__(self, node):
        self.latest: dict[str, DiagnosticStatus] = {}
        self.count: Counter = Counter()
        node.create_subscription(DiagnosticArray, "/diagnostics", self._on, 50)

    def _on(self, msg: DiagnosticArray) -> None:
        for status in msg.status:
            self.latest[status.name] = status
            self.count[status.name] += 1

    def value(self, name_part: str, key: str, default=None):
        for name, status in self.latest.items():
            if name_part in name:
                return next((kv.value for kv in status.values if kv.key == key), default)
        return default

    def status(self, name_part: str) -> DiagnosticStatus | None:
        return next((s for n, s in self.latest.items() if name_part in n), None)


def test_graph_records_sixty_seconds_at_1khz_without_loss(tmp_path, make_node, executor):
    bag = tmp_path / "bag"
    ns = "/lossless"
    args = ["--ros-args", "-r", f"__ns:={ns}", "-p", "publish_rate:=1000.0"]
    args += ["-p", f"output_dir:={bag}"]
    t0 = time.monotonic()
    proc = start_node_process("shimmy_ros.nodes.graph", *args)
    try:
        diagnostics = DiagnosticsProbe(make_node("probe"))

        def sim_time():
            return float(diagnostics.value(f"{ns}/shimmy_sim", "sim_time_s", 0.0))

        # Start-up of the graph process: measured 9.2 s with one CPU hog, 15.7 s with heavier load.
        assert spin_until(executor, lambda: sim_time() > 0.0, timeout=60.0), "graph did not start"
        started_s = time.monotonic() - t0
        # What is tested is the recording of 60 s of simulated time at 1 kHz; the sim's pacing is
        # test_sim_node's. The graph needs about one core at 1 kHz: with less it lags behind real time
        # (measured 59.3 s simulated in 90 s with one CPU hog and other tests beside it), so allow
        # it to run at 0.4 times real time.
        assert spin_until(executor, lambda: sim_time() >= 60.0, timeout=150.0), f"sim at {sim_time()} s"
        run_s = time.monotonic() - t0
    finally:
        status, err, _ = stop_process(proc)
    assert status == 0, err
    assert "Traceback" not in err, err

    # SIGINT finalised the bag: it opens through its summary, no recovery needed.
    summary = read_bag(bag)
    messages = read_with_rosbags(bag)
    states = messages[f"{ns}/caster/state"]
    commands = messages[f"{ns}/damper/torque_command"]
    state_stamps = {stamp_ns(s) for s in states}
    answered = np.array([stamp_ns(c) for c in commands if stamp_ns(c) in state_stamps])
    damper_reports = [
        s for m in messages["/diagnostics"] for s in m.status if s.name.startswith(f"{ns}/shimmy_damper")
    ]
    sim_reports = [
        s for m in messages["/diagnostics"] for s in m.status if s.name.startswith(f"{ns}/shimmy_sim")
    ]
    sent_series = [
        int(next(kv.value for kv in r.values if kv.key == "commands_sent")) for r in damper_reports
    ]
    sent = sent_series[-1]
    per_second = np.diff(sent_series)
    per_node = Counter(s.name.split(":")[0] for m in messages["/diagnostics"] for s in m.status)
    origin_ns = summary.run_config["sim"]["clock_origin_ns"]
    print(
        f"\nTIMING 1khz started={started_s:.2f} s run={run_s:.2f} s states={len(states)} "
        f"first_state_period={(stamp_ns(states[0]) - origin_ns) // MS} commands={len(commands)} sent={sent} "
        f"answered={len(answered)} answered_fraction={len(answered) / len(commands):.4f} "
        f"sent_per_state={sent / len(states):.3f} answers_per_second=[min {per_second.min()}, median "
        f"{int(np.median(per_second))}, max {per_second.max()}] diagnostics={dict(per_node)} "
        f"sim_lag={[kv.value for kv in sim_reports[-1].values if kv.key == 'lag_s']}"
    )
    assert {t: len(m) for t, m in messages.items()} == {t: r.message_count for t, r in summary.topics.items()}
    # 60 s at 1 kHz less what the recorder had not taken at SIGINT: measured 59,300-60,999 states,
    # recorded from the sim's first period on.
    assert len(states) >= 59_000
    assert_contiguous(states, 1 * MS, "caster/state")
    assert_contiguous(messages["/clock"], 1 * MS, "/clock")
    assert_contiguous(messages[f"{ns}/caster/tyre_wrench"], 5 * MS, "caster/tyre_wrench")
    # Damper commands carry the stamp of the state they answer (or, from its watchdog, the time of a
    # stale state); the damper keeps only its newest states, so check order and count, not a grid.
    # Answers were 0.99-0.996 of the commands (watchdog commands only when the graph falls behind).
    assert len(answered) >= 0.9 * len(commands) and np.all(np.diff(answered) > 0)
    # The recorder lost none of the commands the damper sent: the bag holds at least as many as its
    # last report counted (it sent more after it).
    assert len(commands) >= sent
    # The damper keeps answering. Its state queue is 10 deep by design, so it skips states whenever
    # the graph process is late and the sim publishes a burst (at most 50 states): 10 of 50 is the
    # least it answers while it runs at all. Measured 0.20-0.90 answers per state (0.20 with one CPU
    # hog and other tests beside it, the sim then behind real time; 0.83 in CI); bound: 0.1.
    assert sent >= 0.1 * len(states), (sent, len(states))
    # Every node reports once a second: measured 56-59 reports per node over the 60 s (timer
    # callbacks that come late skip a tick); 45 still means reporting all along.
    for node in ("shimmy_sim", "shimmy_monitor", "shimmy_damper", "shimmy_recorder"):
        assert per_node[f"{ns}/{node}"] >= 45, per_node


def test_sigkill_then_bag_recover_keeps_all_but_the_last_flush_period(tmp_path, make_node, executor):
    ns = "/killed"
    bag = tmp_path / "bag"
    env = node_subprocess_env()
    sim = start_node_process(
        "shimmy_ros.nodes.sim_node", "--ros-args", "-r", f"__ns:={ns}", "-p", "publish_rate:=1000.0"
    )
    rec_args = ["--ros-args", "-r", f"__ns:={ns}", "-p", f"output_dir:={bag}", "-p", "flush_period:=1.0"]
    recorder = start_node_process("shimmy_ros.nodes.recorder_node", *rec_args)
    try:
        probe = make_node("probe")
        diagnostics = DiagnosticsProbe(probe)
        sent = []  # (DDS source timestamp = the sim's wall clock at publication [ns], stamp [ns])
        probe.create_subscription(
            JointState,
            f"{ns}/caster/state",
            lambda m, info: sent.append((info["source_timestamp"], stamp_ns(m))),
            10_000,  # 10 s at 1 kHz: the probe may lag behind the sim, it must not drop
        )

        def on_disk():
            return int(diagnostics.value(f"{ns}/shimmy_recorder", "messages_on_disk", 0))

        assert spin_until(executor, lambda: on_disk() >= 5000, timeout=40.0), "recorder did not record"
        reported_on_disk = on_disk()
        kill_wall_ns, taken_at_kill = time.time_ns(), len(sent)
        recorder.send_signal(signal.SIGKILL)
        recorder.wait(timeout=10.0)
        # The newest state the sim had sent when the recorder died, by the sim's own send time: the
        # probe may be behind the sim, so take what it has queued until it holds a later state.
        assert spin_until(executor, lambda: sent and sent[-1][0] > kill_wall_ns, timeout=20.0)
        killed_at_ns = max(stamp for source, stamp in sent if source <= kill_wall_ns)
        probe_backlog = sum(1 for source, _ in sent[taken_at_kill:] if source <= kill_wall_ns)
    finally:
        if recorder.poll() is None:
            recorder.kill()
        stop_process(sim)
        recorder.communicate()
    assert recorder.returncode == -signal.SIGKILL
    assert not (bag / "metadata.yaml").exists()  # the writer died before finishing the bag

    proc = subprocess.run(
        python_module_command("shimmy_ros.cli.main", "bag", "recover", str(bag)),
        env=env,
        cwd=REPO_ROOT,
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert proc.returncode == 0, proc.stderr
    messages = read_with_rosbags(bag)
    states = messages[f"{ns}/caster/state"]
    assert_contiguous(states, 1 * MS, "recovered caster/state")
    # Everything the recorder reported on disk before the kill is back.
    assert sum(len(m) for m in messages.values()) >= reported_on_disk
    # What may be lost: the open chunk, which never spans more than 1 s of log time (chunk interval
    # and flush period), plus what the recorder had not yet taken from its queue. The latter is the
    # recorder's delay behind the sim, read from the bag (log time minus stamp of its last recovered
    # state): measured 0.01-1.02 s lost in all, the 1.02 s with two CPU hogs beside the test; 0.25 s
    # more is allowed for the delay changing in the last second.
    with Reader(bag) as reader:
        last_log_ns = max(t for conn, t, _ in reader.messages() if conn.topic == f"{ns}/caster/state")
    recorder_delay_s = max(0.0, (last_log_ns - stamp_ns(states[-1])) * 1e-9)
    lost_s = (killed_at_ns - stamp_ns(states[-1])) * 1e-9
    print(
        f"\nTIMING sigkill lost={lost_s:.3f} s recorder_delay={recorder_delay_s:.3f} s "
        f"on_disk={reported_on_disk} probe_backlog={probe_backlog}"
    )
    assert 0.0 <= lost_s <= 1.0 + recorder_delay_s + 0.25, (
        f"recovered states end {lost_s:.3f} s before the kill"
    )
    assert read_bag(bag).topics[f"{ns}/caster/state"].message_count == len(states)


def test_unwritable_output_directory_is_an_error_on_diagnostics_and_the_graph_keeps_running(
    tmp_path, make_node, executor
):
    blocker = tmp_path / "a_file"
    blocker.write_text("not a directory")
    recorder = make_node(
        RecorderNode, parameter_overrides=[Parameter("output_dir", value=str(blocker / "bag"))]
    )
    make_node(SimNode)
    probe = make_node("probe")
    diagnostics = DiagnosticsProbe(probe)
    states = []
    probe.create_subscription(JointState, "caster/state", states.append, 100)

    def error_reported():
        status = diagnostics.status("/shimmy_recorder")
        return status is not None and status.level == DiagnosticStatus.ERROR

    assert spin_until(executor, error_reported, timeout=10.0)
    message = diagnostics.status("/shimmy_recorder").message
    assert str(blocker) in message and "Not a directory" in message, message
    n = len(states)
    assert spin_until(executor, lambda: len(states) > n + 100 and recorder.dropped > 100)
    assert recorder.message_counts == {}


FULL_DISK_RECORDER = """
import resource, signal, sys
signal.signal(signal.SIGXFSZ, signal.SIG_IGN)  # a write past the limit then fails with EFBIG
resource.setrlimit(resource.RLIMIT_FSIZE, (int(sys.argv[1]), int(sys.argv[1])))
from shimmy_ros.nodes.recorder_node import main
sys.argv = ["recorder_node", *sys.argv[2:]]
main()
"""


def test_full_disk_is_an_error_on_diagnostics_and_the_recorder_stays_up(tmp_path, make_node, executor):
    ns = "/full"
    bag = tmp_path / "bag"
    args = ["--ros-args", "-r", f"__ns:={ns}", "-p", f"output_dir:={bag}", "-p", "flush_period:=0.2"]
    args += ["-p", "compression:=none"]  # fills the 150 kB "disk" in a few seconds
    recorder = subprocess.Popen(
        [sys.executable, "-c", FULL_DISK_RECORDER, str(150_000), *args],
        env=node_subprocess_env(),
        cwd=REPO_ROOT,
        stderr=subprocess.PIPE,
        text=True,
    )
    try:
        make_node(SimNode, namespace=ns, parameter_overrides=[Parameter("publish_clock", value=False)])
        diagnostics = DiagnosticsProbe(make_node("probe"))

        def status():
            return diagnostics.status(f"{ns}/shimmy_recorder")

        assert spin_until(
            executor, lambda: status() is not None and status().level == DiagnosticStatus.ERROR, timeout=40.0
        )
        assert "File too large" in status().message, status().message
        reports = diagnostics.count[status().name]
        # Still alive and reporting, counting what it cannot record.
        wall = time.monotonic()
        assert spin_until(executor, lambda: diagnostics.count[status().name] >= reports + 2, timeout=5.0)
        print(f"\nTIMING full disk: two more reports after {time.monotonic() - wall:.2f} s")
        assert int(diagnostics.value(f"{ns}/shimmy_recorder", "dropped")) > 0
        on_disk = int(diagnostics.value(f"{ns}/shimmy_recorder", "messages_on_disk"))
    finally:
        code, err, _ = stop_process(recorder)
    assert code == 0, err
    assert "Traceback" not in err, err
    assert bag.joinpath("bag_0.mcap").stat().st_size <= 150_000
    proc = subprocess.run(
        python_module_command("shimmy_ros.cli.main", "bag", "recover", str(bag)),
        env=node_subprocess_env(),
        cwd=REPO_ROOT,
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert proc.returncode == 0, proc.stderr
    recovered = read_with_rosbags(bag)
    assert sum(len(m) for m in recovered.values()) == on_disk > 0
    assert_contiguous(recovered[f"{ns}/caster/state"], 2 * MS, "caster/state before the disk filled")


def test_topics_appearing_later_are_recorded_from_their_first_message(tmp_path, make_node, executor):
    bag = tmp_path / "bag"
    overrides = [
        Parameter("output_dir", value=str(bag)),
        Parameter("topics", value=["caster/kick", "/late/chatter"]),
        Parameter("discovery_period", value=0.1),
    ]
    recorder = make_node(RecorderNode, parameter_overrides=overrides)
    probe = make_node("probe")
    assert spin_until(executor, lambda: recorder.count_subscribers("/caster/kick") == 1)
    # A topic of unknown type: subscribed once the graph shows it, with its publisher's type.
    chatter = probe.create_publisher(String, "/late/chatter", 10)
    assert spin_until(executor, lambda: chatter.get_subscription_count() == 1, timeout=5.0)
    # A best-effort publisher does not match a reliable subscription: the recorder re-subscribes.
    kick = probe.create_publisher(
        Float64, "/caster/kick", QoSProfile(depth=10, reliability=ReliabilityPolicy.BEST_EFFORT)
    )
    assert spin_until(executor, lambda: kick.get_subscription_count() == 1, timeout=5.0)
    for i in range(10):
        chatter.publish(String(data=str(i)))
    for v in (0.5, 1.0, 1.5):
        kick.publish(Float64(data=v))
    expected = {"/late/chatter": 10, "/caster/kick": 3}
    assert spin_until(executor, lambda: recorder.message_counts == expected)
    recorder.close()
    messages = read_with_rosbags(bag)
    assert [m.data for m in messages["/late/chatter"]] == [str(i) for i in range(10)]
    assert [m.data for m in messages["/caster/kick"]] == [0.5, 1.0, 1.5]
    kick_topic = read_bag(bag).topics["/caster/kick"]
    assert kick_topic.type_name == "std_msgs/msg/Float64"
    assert [p["reliability"] for p in kick_topic.offered_qos_profiles] == ["best_effort"]


def test_bad_recorder_parameters_are_refused_at_start(tmp_path):
    proc = subprocess.run(
        python_module_command(
            "shimmy_ros.nodes.recorder_node",
            "--ros-args",
            "-p",
            f"output_dir:={tmp_path}/b",
            "-p",
            "compression:=rar",
        ),
        env=node_subprocess_env(),
        capture_output=True,
        text=True,
        timeout=30,
    )
    assert proc.returncode == 2
    assert "compression must be one of" in proc.stderr and "Traceback" not in proc.stderr


def test_replay_of_a_live_run_delivers_the_live_messages_in_order(tmp_path, make_node, executor):
    ns = "/live"
    bag = tmp_path / "bag"
    topics = (f"{ns}/caster/state", f"{ns}/caster/tyre_wrench", f"{ns}/damper/torque_command")
    graph = start_node_process(
        "shimmy_ros.nodes.graph", "--ros-args", "-r", f"__ns:={ns}", "-p", f"output_dir:={bag}"
    )
    probe = make_node("probe")
    received: dict[str, list[bytes]] = {t: [] for t in topics}
    types = {topics[0]: JointState, topics[1]: WrenchStamped, topics[2]: WrenchStamped}
    for topic in topics:
        probe.create_subscription(
            types[topic], topic, lambda data, t=topic: received[t].append(bytes(data)), 10_000, raw=True
        )
    try:
        diagnostics = DiagnosticsProbe(probe)

        def sim_time():
            return float(diagnostics.value(f"{ns}/shimmy_sim", "sim_time_s", 0.0))

        assert spin_until(executor, lambda: sim_time() >= 3.0, timeout=60.0)  # start-up, as above, + 3 s
    finally:
        status, err, _ = stop_process(graph)
    assert status == 0, err
    # Take what is still queued from the live run before the replay starts. The graph has exited, so
    # nothing new comes; the probe may be seconds behind on a loaded machine, and one spin_once that
    # took nothing (or a diagnostics message) does not mean its queues are empty: a second of
    # spinning that brings no message does.
    behind_s = time.monotonic()
    spin_until_quiet(executor, lambda: [len(m) for m in received.values()], quiet_s=1.0, timeout=30.0)
    behind_s = time.monotonic() - behind_s - 1.0
    live = {t: list(m) for t, m in received.items()}
    for messages in received.values():
        messages.clear()

    recorded = read_bag(bag)
    in_bag = {t: [m.data for m in recorded.messages([t])] for t in topics}
    replay = subprocess.Popen(
        python_module_command(
            "shimmy_ros.cli.main",
            "replay",
            str(bag),
            "--rate",
            "2",
            "--topics",
            *topics,
            "--wait-for-subscribers",
            "10",
        ),
        env=node_subprocess_env(),
        cwd=REPO_ROOT,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )

    def replayed_all():
        return all(len(received[t]) >= len(in_bag[t]) for t in topics) and replay.poll() is not None

    try:
        assert spin_until(executor, replayed_all, timeout=60.0), (
            {t: len(m) for t, m in received.items()},
            {t: len(m) for t, m in in_bag.items()},
            replay.poll(),
        )
    finally:
        if replay.poll() is None:
            replay.kill()
        _, replay_err = replay.communicate()
    assert replay.returncode == 0, replay_err
    missing = {}
    for topic in topics:
        position = {data: i for i, data in enumerate(in_bag[topic])}
        missing[topic] = [i for i, m in enumerate(live[topic]) if m not in position]
    print(
        f"\nTIMING live_replay probe_drain={behind_s:.2f} s live={ {t: len(m) for t, m in live.items()} } "
        f"bag={ {t: len(m) for t, m in in_bag.items()} } "
        f"not_in_bag={ {t: (len(m), m[:3]) for t, m in missing.items()} }"
    )
    for topic in topics:
        assert len(received[topic]) == len(in_bag[topic]), (topic, len(received[topic]), len(in_bag[topic]))
        pairs = zip(received[topic], in_bag[topic], strict=True)
        first = next(
            (i for i, (got, want) in enumerate(pairs) if got != want), None
        )  # the bag, byte for byte
        assert first is None, (
            f"{topic}: message {first} differs, stamps {stamp_of(received[topic][first])} != "
            + (f"{stamp_of(in_bag[topic][first])} ns")
        )
        # Every message the probe saw live is replayed, in the live order, but for the two ends: the
        # probe may have subscribed before the recorder, and at SIGINT the recorder stops without
        # taking what is still queued for it, which the probe (another process) may have had.
        # Identical messages can repeat (the damper's watchdog commands carry the last state's stamp),
        # so the live messages must be a subsequence of the replayed ones, matched in turn.
        position = set(received[topic])
        inside = [m for m in live[topic] if m in position]
        assert len(inside) > 100, topic
        rest = iter(received[topic])
        assert all(any(m == r for r in rest) for m in inside), topic
        present = [i for i, m in enumerate(live[topic]) if m in position]
        assert present == list(range(present[0], present[-1] + 1)), (
            f"{topic}: live messages missing in between"
        )
        # The tail the recorder had not taken: measured 0-14 messages, at most 28 ms of stamps, on a
        # loaded 2-core machine (two CPU hogs); allowed the SIGKILL test's 0.25 s of queue.
        tail = live[topic][present[-1] :]
        assert (stamp_of(tail[-1]) - stamp_of(tail[0])) * 1e-9 <= 0.25, (topic, len(tail) - 1)
