"""recorder_node: zero loss at 1 kHz, SIGKILL then recovery, bad output directories, late topics."""

from __future__ import annotations

import signal
import subprocess
import sys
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
    proc = start_node_process("shimmy_ros.nodes.graph", *args)
    try:
        diagnostics = DiagnosticsProbe(make_node("probe"))

        def sim_time():
            return float(diagnostics.value(f"{ns}/shimmy_sim", "sim_time_s", 0.0))

        assert spin_until(executor, lambda: sim_time() > 0.0, timeout=30.0), "graph did not start"
        assert spin_until(executor, lambda: sim_time() >= 60.0, timeout=90.0), f"sim at {sim_time()} s"
    finally:
        status, err, _ = stop_process(proc)
    assert status == 0, err
    assert "Traceback" not in err, err

    # SIGINT finalised the bag: it opens through its summary, no recovery needed.
    summary = read_bag(bag)
    messages = read_with_rosbags(bag)
    assert {t: len(m) for t, m in messages.items()} == {t: r.message_count for t, r in summary.topics.items()}
    states = messages[f"{ns}/caster/state"]
    assert len(states) >= 59_000  # 60 s at 1 kHz less start-up
    assert_contiguous(states, 1 * MS, "caster/state")
    assert_contiguous(messages["/clock"], 1 * MS, "/clock")
    assert_contiguous(messages[f"{ns}/caster/tyre_wrench"], 5 * MS, "caster/tyre_wrench")
    # Damper commands carry the stamp of the state they answer (or, from its watchdog, the time of a
    # stale state); the damper keeps only its newest states, so check order and count, not a grid.
    commands = messages[f"{ns}/damper/torque_command"]
    state_stamps = {stamp_ns(s) for s in states}
    answered = np.array([stamp_ns(c) for c in commands if stamp_ns(c) in state_stamps])
    assert len(answered) >= 0.9 * len(commands) and np.all(np.diff(answered) > 0)
    damper_reports = [
        s for m in messages["/diagnostics"] for s in m.status if s.name.startswith(f"{ns}/shimmy_damper")
    ]
    sent = int(next(kv.value for kv in damper_reports[-1].values if kv.key == "commands_sent"))
    assert len(commands) >= sent > 50_000
    per_node = Counter(s.name.split(":")[0] for m in messages["/diagnostics"] for s in m.status)
    for node in ("shimmy_sim", "shimmy_monitor", "shimmy_damper", "shimmy_recorder"):
        assert per_node[f"{ns}/{node}"] >= 55, per_node  # 1 Hz each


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
        last_state_ns = []
        probe.create_subscription(
            JointState, f"{ns}/caster/state", lambda m: last_state_ns.append(stamp_ns(m)), 1000
        )

        def on_disk():
            return int(diagnostics.value(f"{ns}/shimmy_recorder", "messages_on_disk", 0))

        assert spin_until(executor, lambda: on_disk() >= 5000, timeout=40.0), "recorder did not record"
        reported_on_disk = on_disk()
        recorder.send_signal(signal.SIGKILL)
        recorder.wait(timeout=10.0)
        killed_at_ns = last_state_ns[-1]  # the newest state the sim had sent when the recorder died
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
    # and flush period), plus what the recorder had not yet taken from its queue (0.25 s allowed).
    lost_s = (killed_at_ns - stamp_ns(states[-1])) * 1e-9
    assert 0.0 <= lost_s <= 1.25, f"recovered states end {lost_s:.3f} s before the kill"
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
        assert spin_until(executor, lambda: diagnostics.count[status().name] >= reports + 2, timeout=5.0)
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

        assert spin_until(executor, lambda: sim_time() >= 3.0, timeout=40.0)
    finally:
        status, err, _ = stop_process(graph)
    assert status == 0, err
    # Take what is still queued from the live run before the replay starts.
    counts = None
    while counts != (counts := [len(m) for m in received.values()]):
        executor.spin_once(timeout_sec=0.2)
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
        assert spin_until(executor, replayed_all, timeout=40.0), {t: len(m) for t, m in received.items()}
    finally:
        if replay.poll() is None:
            replay.kill()
        _, replay_err = replay.communicate()
    assert replay.returncode == 0, replay_err
    for topic in topics:
        assert received[topic] == in_bag[topic], topic  # the bag, byte for byte and in order
        # Every message the probe saw live is replayed, in the live order. The probe joined after
        # the recorder and may see a last message the recorder no longer took: those are excluded.
        position = {data: i for i, data in enumerate(received[topic])}
        inside = [position[m] for m in live[topic] if m in position]
        assert len(inside) >= len(live[topic]) - 2 and len(inside) > 100, topic
        assert inside == sorted(inside) and len(set(inside)) == len(inside), topic
