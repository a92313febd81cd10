"""BagWriter / read_bag: rosbag2 MCAP bags that rosbags and mcap_ros2 read back message for message.

Messages are real ROS 2 messages serialised with rclpy; they are compared after decoding (never as
bytes: serialize_message is not byte-stable). Note: rclpy's serialize_message returns a buffer up to
8 bytes longer than the CDR content (uninitialised tail; the wire bytes of a raw subscription are
exact, see test_raw_subscription_bytes_are_read_by_rosbags_strictly). rosbags' deserialize_cdr rejects
more than 3 trailing bytes, so for serialize_message data the tests call rosbags' own message
deserialiser (typestore msgdef.deserialize_cdr_le) and check the content ends inside the buffer.
"""

from __future__ import annotations

import array
import errno
import math
import os
import time
import warnings
from contextlib import contextmanager
from pathlib import Path

import numpy as np
import pytest
import yaml
from conftest import spin_until
from mcap.reader import make_reader
from rosbags.interfaces import QosDurability, QosReliability
from rosbags.rosbag2 import Reader
from rosbags.typesys import Stores, get_types_from_msg, get_typestore

from shimmy_ros.bag.metadata import RUN_CONFIG_RECORD
from shimmy_ros.bag.reader import read_bag
from shimmy_ros.bag.schema import SEPARATOR, message_definition
from shimmy_ros.bag.writer import BagError, BagWriteError, BagWriter

with warnings.catch_warnings():  # importing mcap_ros2.reader warns that its docstring's example is old
    warnings.simplefilter("ignore", DeprecationWarning)
    from mcap_ros2.reader import read_ros2_messages

T0 = 1_700_000_000_000_000_000  # ns, a receive time in 2023
JAZZY = get_typestore(Stores.ROS2_JAZZY)


# -- helpers shared with test_bag_recover ------------------------------------------------------


def serialize(msg) -> bytes:
    from rclpy.serialization import serialize_message

    return serialize_message(msg)


def rosbags_decode(typestore, raw: bytes, type_name: str):
    """Decode with rosbags' CDR deserialiser, tolerating serialize_message's slack tail (see top)."""
    assert bytes(raw[:4]) == b"\x00\x01\x00\x00", "little-endian CDR encapsulation"
    msgdef = typestore.get_msgdef(type_name)
    msg, pos = msgdef.deserialize_cdr_le(raw[4:], 0, msgdef.cls, typestore)
    assert pos + 4 <= len(raw)
    return msg


def plain(obj, ref):
    """``obj`` as plain Python, walking the structure of the rclpy message ``ref`` (any decoder's object)."""
    if hasattr(ref, "get_fields_and_field_types"):
        return {
            name: plain(getattr(obj, name), getattr(ref, name)) for name in ref.get_fields_and_field_types()
        }
    if isinstance(ref, bytes):  # rclpy's `byte` fields; other decoders give int
        return list(obj) if isinstance(obj, (bytes, bytearray)) else [int(obj)]
    if isinstance(ref, (list, tuple, array.array, np.ndarray)):
        items = list(obj)
        if len(items) != len(ref):
            return ("length", len(items))
        return [plain(o, r) for o, r in zip(items, ref, strict=True)]
    return obj.item() if hasattr(obj, "item") else obj


def joint_state(i: int):
    from sensor_msgs.msg import JointState

    msg = JointState(
        name=["steer", "wheel"],
        position=[float(i), -0.001 * i],
        velocity=[math.sin(i), 2.0],
        effort=[0.5 * i, -1.25],
    )
    msg.header.stamp.sec = 1_700_000_000 + i // 1000
    msg.header.stamp.nanosec = (i % 1000) * 1_000_000
    msg.header.frame_id = "caster"
    return msg


def clock(i: int):
    from rosgraph_msgs.msg import Clock

    msg = Clock()
    msg.clock.sec = i // 100
    msg.clock.nanosec = (i % 100) * 10_000_000
    return msg


def wrench(i: int):
    from geometry_msgs.msg import WrenchStamped

    msg = WrenchStamped()
    msg.header.stamp.sec = i
    msg.header.frame_id = "contact_patch"
    msg.wrench.force.x, msg.wrench.force.y, msg.wrench.force.z = 1.0 * i, -2.5, 3000.0
    msg.wrench.torque.z = 0.01 * i
    return msg


def diagnostics(i: int):
    from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue

    msg = DiagnosticArray()
    msg.header.stamp.sec = i
    for level, name in ((DiagnosticStatus.OK, "sim"), (DiagnosticStatus.WARN, "monitor")):
        msg.status.append(
            DiagnosticStatus(
                level=level,
                name=f"shimmy/{name}",
                message=f"run {i}",
                hardware_id="caster-1",
                values=[KeyValue(key="amplitude", value=f"{0.1 * i:.3f}"), KeyValue(key="n", value=str(i))],
            )
        )
    return msg


def float64(i: int):
    from std_msgs.msg import Float64

    return Float64(data=0.125 * i)


TOPICS = {
    "/joint_states": ("sensor_msgs/msg/JointState", joint_state),
    "/contact/wrench": ("geometry_msgs/msg/WrenchStamped", wrench),
    "/diagnostics": ("diagnostic_msgs/msg/DiagnosticArray", diagnostics),
    "/clock": ("rosgraph_msgs/msg/Clock", clock),
    "/shimmy/amplitude": ("std_msgs/msg/Float64", float64),
}


def sample(counts: dict[str, int], period_ns: dict[str, int]):
    """Messages per topic as (log_time_ns, rclpy message), and all of them merged in log-time order."""
    per_topic = {
        topic: [(T0 + k * period_ns[topic] + 7, TOPICS[topic][1](k)) for k in range(n)]
        for topic, n in counts.items()
    }
    merged = sorted(((t, topic, m) for topic, ms in per_topic.items() for t, m in ms), key=lambda x: x[0])
    return per_topic, merged


def stored_schema_typestore(connections):
    """Build a rosbags typestore only from the schemas stored in the bag."""
    store = get_typestore(Stores.EMPTY)
    for conn in connections:
        store.register(get_types_from_msg(conn.msgdef.data, conn.msgtype))
    return store


# -- (a) third-party readers -------------------------------------------------------------------


def test_bag_is_read_by_rosbags_and_mcap_ros2_message_for_message(tmp_path):
    from rclpy.qos import QoSDurabilityPolicy, QoSProfile, QoSReliabilityPolicy

    counts = {
        "/joint_states": 300,
        "/contact/wrench": 100,
        "/diagnostics": 5,
        "/clock": 300,
        "/shimmy/amplitude": 30,
    }
    periods = {"/joint_states": 10**6, "/contact/wrench": 10**7, "/diagnostics": 10**8, "/clock": 10**6}
    periods["/shimmy/amplitude"] = 10**7
    per_topic, merged = sample(counts, periods)
    bag_dir = tmp_path / "run1"
    best_effort = QoSProfile(
        depth=5, reliability=QoSReliabilityPolicy.BEST_EFFORT, durability=QoSDurabilityPolicy.TRANSIENT_LOCAL
    )
    with BagWriter(bag_dir, chunk_size=16 * 1024) as writer:
        for topic, (type_name, _) in TOPICS.items():
            qos = best_effort if topic == "/joint_states" else {"depth": 1} if topic == "/clock" else None
            writer.add_topic(topic, type_name, qos)
        for t, topic, msg in merged:
            writer.write(topic, serialize(msg), t)
    assert writer.chunks_flushed > 3  # the test exercises several chunks

    assert (bag_dir / "run1_0.mcap").is_file()
    info = yaml.safe_load((bag_dir / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    assert info["storage_identifier"] == "mcap" and info["relative_file_paths"] == ["run1_0.mcap"]
    assert {
        x["topic_metadata"]["name"]: x["message_count"] for x in info["topics_with_message_count"]
    } == counts
    assert info["message_count"] == sum(counts.values())
    assert info["starting_time"]["nanoseconds_since_epoch"] == merged[0][0]
    assert info["duration"]["nanoseconds"] == merged[-1][0] - merged[0][0]

    with Reader(bag_dir) as reader:
        assert {c.topic: c.msgcount for c in reader.connections} == counts
        assert {c.topic: c.msgtype for c in reader.connections} == {k: v[0] for k, v in TOPICS.items()}
        assert reader.message_count == sum(counts.values())
        conn = next(c for c in reader.connections if c.topic == "/joint_states")
        (qos,) = conn.ext.offered_qos_profiles
        assert (qos.depth, qos.reliability, qos.durability) == (
            5,
            QosReliability.BEST_EFFORT,
            QosDurability.TRANSIENT_LOCAL,
        )
        assert conn.digest.startswith("RIHS01_")
        from_schemas = stored_schema_typestore(reader.connections)
        seen = {topic: 0 for topic in counts}
        last_t = 0
        for conn, t, raw in reader.messages():
            t_expected, expected = per_topic[conn.topic][seen[conn.topic]]
            assert t == t_expected and t >= last_t
            for store in (from_schemas, JAZZY):
                assert plain(rosbags_decode(store, raw, conn.msgtype), expected) == plain(expected, expected)
            seen[conn.topic] += 1
            last_t = t
        assert seen == counts

    seen = {topic: 0 for topic in counts}
    for item in read_ros2_messages(str(bag_dir / "run1_0.mcap")):
        topic = item.channel.topic
        t_expected, expected = per_topic[topic][seen[topic]]
        assert item.log_time_ns == t_expected
        assert plain(item.ros_msg, expected) == plain(expected, expected)
        seen[topic] += 1
    assert seen == counts


@pytest.mark.parametrize("compression", ["zstd", "lz4", "none"])
def test_mcap_file_follows_the_ros2_profile_with_compressed_indexed_chunks(tmp_path, compression):
    per_topic, merged = sample(
        {"/joint_states": 2500, "/clock": 250}, {"/joint_states": 10**6, "/clock": 10**7}
    )
    with BagWriter(tmp_path / "b", compression=compression, metadata={"model": "rigid_caster"}) as writer:
        writer.add_topic("/joint_states", "sensor_msgs/JointState")  # short spelling accepted
        writer.add_topic("/clock", "rosgraph_msgs/msg/Clock")
        for t, topic, msg in merged:
            writer.write(topic, serialize(msg), t, publish_time_ns=t - 1000)
    with open(tmp_path / "b" / "b_0.mcap", "rb") as f:
        reader = make_reader(f)
        assert reader.get_header().profile == "ros2"
        summary = reader.get_summary()
        assert {s.name: s.encoding for s in summary.schemas.values()} == {
            "sensor_msgs/msg/JointState": "ros2msg",
            "rosgraph_msgs/msg/Clock": "ros2msg",
        }
        assert {c.message_encoding for c in summary.channels.values()} == {"cdr"}
        assert all("offered_qos_profiles" in c.metadata for c in summary.channels.values())
        by_topic = {c.topic: c.id for c in summary.channels.values()}
        assert summary.statistics.channel_message_counts == {
            by_topic["/joint_states"]: 2500,
            by_topic["/clock"]: 250,
        }
        # 1 s chunks (the default chunk interval) over 2.5 s of log time
        assert len(summary.chunk_indexes) == 3
        if compression == "none":
            assert all(ci.compression == "" for ci in summary.chunk_indexes)
        else:
            assert all(
                ci.compression == compression and ci.compressed_size < ci.uncompressed_size
                for ci in summary.chunk_indexes
            )
        assert all(ci.message_index_length > 0 for ci in summary.chunk_indexes)
        assert [m.name for m in reader.iter_metadata()] == [RUN_CONFIG_RECORD, "rosbag2"]
        sequences = {"/joint_states": [], "/clock": []}
        for _, channel, message in reader.iter_messages(log_time_order=False):
            sequences[channel.topic].append(message.sequence)
            assert message.publish_time == message.log_time - 1000
        assert sequences == {"/joint_states": list(range(1, 2501)), "/clock": list(range(1, 251))}
    with Reader(tmp_path / "b") as reader:
        decoded = [rosbags_decode(JAZZY, raw, c.msgtype) for c, _, raw in reader.messages()]
    assert [m.position[0] for m in decoded if hasattr(m, "position")] == [float(k) for k in range(2500)]


def test_schema_holds_every_nested_definition_once_depth_first():
    text = message_definition("diagnostic_msgs/msg/DiagnosticArray")
    headers = [line for line in text.splitlines() if line.startswith("MSG: ")]
    assert headers == [
        "MSG: std_msgs/Header",
        "MSG: builtin_interfaces/Time",
        "MSG: diagnostic_msgs/DiagnosticStatus",
        "MSG: diagnostic_msgs/KeyValue",
    ]
    assert text.count(SEPARATOR + "\n") == 4
    assert "DiagnosticStatus[] status" in text.split(SEPARATOR)[0]
    wrench_text = message_definition("geometry_msgs/msg/WrenchStamped")
    assert [line for line in wrench_text.splitlines() if line.startswith("MSG: ")] == [
        "MSG: std_msgs/Header",
        "MSG: builtin_interfaces/Time",
        "MSG: geometry_msgs/Wrench",
        "MSG: geometry_msgs/Vector3",
    ]


def test_schema_search_honours_ament_prefix_path(tmp_path, monkeypatch):
    msg_dir = tmp_path / "prefix" / "share" / "caster_msgs" / "msg"
    msg_dir.mkdir(parents=True)
    (msg_dir / "Shimmy.msg").write_text("std_msgs/Header header\nMode mode\nfloat64[<=4] amplitude\n")
    (msg_dir / "Mode.msg").write_text("uint8 STABLE=0\nuint8 mode\nstring<=8 label\n")
    monkeypatch.setenv("AMENT_PREFIX_PATH", str(tmp_path / "prefix"))
    text = message_definition("caster_msgs/msg/Shimmy")
    assert [line for line in text.splitlines() if line.startswith("MSG: ")] == [
        "MSG: std_msgs/Header",
        "MSG: builtin_interfaces/Time",
        "MSG: caster_msgs/Mode",
    ]
    store = get_typestore(Stores.EMPTY)
    store.register(get_types_from_msg(text, "caster_msgs/msg/Shimmy"))  # rosbags parses it
    assert "caster_msgs/msg/Mode" in store.fielddefs


def test_raw_subscription_bytes_are_read_by_rosbags_strictly(tmp_path, make_node, executor):
    from diagnostic_msgs.msg import DiagnosticArray
    from sensor_msgs.msg import JointState

    node = make_node("bag_raw_probe")
    received: list[tuple[str, bytes]] = []
    node.create_subscription(JointState, "/js", lambda b: received.append(("/js", b)), 50, raw=True)
    node.create_subscription(DiagnosticArray, "/diag", lambda b: received.append(("/diag", b)), 50, raw=True)
    pub_js = node.create_publisher(JointState, "/js", 50)
    pub_diag = node.create_publisher(DiagnosticArray, "/diag", 50)
    assert spin_until(
        executor, lambda: pub_js.get_subscription_count() > 0 and pub_diag.get_subscription_count() > 0
    )
    sent = {"/js": [joint_state(i) for i in range(20)], "/diag": [diagnostics(i) for i in range(5)]}
    for i, msg in enumerate(sent["/js"]):
        pub_js.publish(msg)
        if i < len(sent["/diag"]):
            pub_diag.publish(sent["/diag"][i])
    assert spin_until(executor, lambda: len(received) == 25)
    with BagWriter(tmp_path / "wire") as writer:
        writer.add_topic("/js", "sensor_msgs/msg/JointState")
        writer.add_topic("/diag", "diagnostic_msgs/msg/DiagnosticArray")
        for k, (topic, data) in enumerate(received):
            writer.write(topic, data, T0 + k)
    got = {"/js": [], "/diag": []}
    with Reader(tmp_path / "wire") as reader:
        for conn, _, raw in reader.messages():
            got[conn.topic].append(JAZZY.deserialize_cdr(raw, conn.msgtype))  # the strict entry point
    for topic in sent:
        assert [plain(m, r) for m, r in zip(got[topic], sent[topic], strict=True)] == [
            plain(r, r) for r in sent[topic]
        ]


# -- (b) a minute at 1 kHz ---------------------------------------------------------------------


def test_sixty_thousand_joint_states_at_1khz_are_recorded_without_loss(tmp_path):
    counts = {"/joint_states": 60_000, "/clock": 6_000, "/shimmy/amplitude": 600, "/diagnostics": 60}
    periods = {"/joint_states": 10**6, "/clock": 10**7, "/shimmy/amplitude": 10**8, "/diagnostics": 10**9}
    _, merged = sample(counts, periods)
    payload = [(topic, serialize(msg), t) for t, topic, msg in merged]
    del merged
    raw_bytes = sum(len(data) for _, data, _ in payload)

    start = time.perf_counter()
    writer = BagWriter(tmp_path / "minute", metadata={"rate_hz": 1000.0})
    for topic in counts:
        writer.add_topic(topic, TOPICS[topic][0])
    for topic, data, t in payload:
        writer.write(topic, data, t)
    writer.close()
    elapsed = time.perf_counter() - start
    file_size = (tmp_path / "minute" / "minute_0.mcap").stat().st_size
    n = len(payload)
    print(
        f"\nBagWriter: {n} messages ({raw_bytes / 1e6:.2f} MB CDR) in {elapsed:.3f} s = "
        f"{n / elapsed:,.0f} msg/s, "
        f"{raw_bytes / 1e6 / elapsed:.2f} MB/s; MCAP file {file_size / 1e6:.2f} MB (zstd), "
        f"{writer.chunks_flushed} chunks"
    )

    info = yaml.safe_load((tmp_path / "minute" / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    assert {
        x["topic_metadata"]["name"]: x["message_count"] for x in info["topics_with_message_count"]
    } == counts
    positions, clock_ns, amplitude = [], [], []
    with Reader(tmp_path / "minute") as reader:
        for conn, _, raw in reader.messages():
            if conn.topic == "/joint_states":
                msg = rosbags_decode(JAZZY, raw, conn.msgtype)
                positions.append(msg.position[0])
                assert msg.header.stamp.nanosec == (len(positions) - 1) % 1000 * 1_000_000
            elif conn.topic == "/clock":
                msg = rosbags_decode(JAZZY, raw, conn.msgtype)
                clock_ns.append(msg.clock.sec * 10**9 + msg.clock.nanosec)
            elif conn.topic == "/shimmy/amplitude":
                amplitude.append(rosbags_decode(JAZZY, raw, conn.msgtype).data)
    # the sequence number carried in each message: position[0] = k, clock = k * 10 ms, data = k / 8
    assert positions == [float(k) for k in range(60_000)]
    assert clock_ns == [k * 10_000_000 for k in range(6_000)]
    assert amplitude == [0.125 * k for k in range(600)]
    bag = read_bag(tmp_path / "minute")
    assert bag.message_count == n and bag.run_config == {"rate_hz": 1000.0}
    assert bag.end_ns - bag.start_ns == 59_999 * 10**6


# -- (d) topics appearing late -----------------------------------------------------------------


def test_topic_added_late_is_recorded_from_its_first_message(tmp_path):
    with BagWriter(tmp_path / "late", chunk_interval_s=0.5, fsync=True) as writer:
        writer.add_topic("/joint_states", "sensor_msgs/msg/JointState")
        writer.add_topic("/never", "std_msgs/msg/Float64")
        for i in range(2000):  # 2 s, so the late topic starts in a later chunk
            writer.write("/joint_states", serialize(joint_state(i)), T0 + i * 10**6)
        assert writer.chunks_flushed >= 3
        writer.add_topic("/late/wrench", "geometry_msgs/msg/WrenchStamped")
        writer.add_topic("/late/wrench", "geometry_msgs/msg/WrenchStamped")  # again: no effect
        for i in range(2000, 3000):
            writer.write("/joint_states", serialize(joint_state(i)), T0 + i * 10**6)
            if i % 10 == 0:
                writer.write("/late/wrench", serialize(wrench(i)), T0 + i * 10**6 + 1)
    expected = {"/joint_states": 3000, "/never": 0, "/late/wrench": 100}
    with Reader(tmp_path / "late") as reader:
        assert {c.topic: c.msgcount for c in reader.connections} == expected
        late = [
            (t, rosbags_decode(JAZZY, raw, c.msgtype))
            for c, t, raw in reader.messages()
            if c.topic == "/late/wrench"
        ]
    assert [t for t, _ in late] == [T0 + i * 10**6 + 1 for i in range(2000, 3000, 10)]
    assert [m.header.stamp.sec for _, m in late] == list(range(2000, 3000, 10))
    bag = read_bag(tmp_path / "late")
    times = [m.log_time_ns for m in bag]
    assert times == sorted(times) and len(times) == 3100
    assert [m.topic for m in bag.messages(topics=["/late/wrench"])][:1] == ["/late/wrench"]


def test_misuse_raises_clear_errors(tmp_path):
    writer = BagWriter(tmp_path / "misuse")
    writer.add_topic("/a", "std_msgs/msg/Float64")
    with pytest.raises(BagError, match="/b was not added"):
        writer.write("/b", serialize(float64(1)), T0)
    with pytest.raises(BagError, match="recorded as std_msgs/msg/Float64"):
        writer.add_topic("/a", "sensor_msgs/msg/JointState")
    with pytest.raises(BagError, match="no Nope.msg"):
        writer.add_topic("/c", "std_msgs/msg/Nope")
    with pytest.raises(BagError, match="not a ROS 2 message type name"):
        writer.add_topic("/c", "Float64")
    with pytest.raises(ValueError, match="log_time_ns"):
        writer.write("/a", serialize(float64(1)), -5)
    writer.write("/a", serialize(float64(1)), T0)
    writer.close()
    writer.close()  # idempotent
    with pytest.raises(BagError, match="closed"):
        writer.write("/a", serialize(float64(2)), T0 + 1)
    assert read_bag(tmp_path / "misuse").message_count == 1
    with pytest.raises(BagError, match="cannot be stored"):
        BagWriter(tmp_path / "bad_meta", metadata={"f": object()})


# -- (e) unwritable or full output directory ----------------------------------------------------


@contextmanager
def _unprivileged():
    """Run the block as user nobody when root (root ignores directory permissions)."""
    if os.geteuid() != 0:
        yield
        return
    os.seteuid(65534)
    try:
        yield
    finally:
        os.seteuid(0)


def test_unwritable_directory_raises_a_clear_error(tmp_path):
    blocker = tmp_path / "a_file"
    blocker.write_text("not a directory")
    with pytest.raises(BagWriteError, match="cannot create bag in .*a_file/bag") as excinfo:
        BagWriter(blocker / "bag")
    assert excinfo.value.errno in (errno.ENOTDIR, errno.EEXIST)
    assert isinstance(excinfo.value, OSError)

    read_only = tmp_path / "read_only"
    read_only.mkdir(mode=0o555)
    read_only.chmod(0o555)
    with _unprivileged(), pytest.raises(BagWriteError, match="Permission denied") as excinfo:
        BagWriter(read_only / "bag")
    assert excinfo.value.errno == errno.EACCES
    assert not (read_only / "bag").exists()

    done = tmp_path / "done"
    with BagWriter(done):
        pass
    with pytest.raises(BagWriteError, match="already holds a bag"):
        BagWriter(done)


FULL_DISK_CHILD = r"""
import json, resource, signal, sys
from rclpy.serialization import serialize_message
from sensor_msgs.msg import JointState
from shimmy_ros.bag.writer import BagWriter, BagWriteError

signal.signal(signal.SIGXFSZ, signal.SIG_IGN)  # a write past the limit then fails with EFBIG
resource.setrlimit(resource.RLIMIT_FSIZE, (int(sys.argv[2]), int(sys.argv[2])))
writer = BagWriter(sys.argv[1], chunk_size=64 * 1024, metadata={"case": "full disk"})
writer.add_topic("/joint_states", "sensor_msgs/msg/JointState")
report = {}
min_size = 10**9
for i in range(1_000_000):
    data = serialize_message(JointState(name=["steer"], position=[float(i)], velocity=[float(i % 7)]))
    min_size = min(min_size, len(data))
    try:
        writer.write("/joint_states", data, 10**18 + i * 10**6)
    except BagWriteError as exc:
        report = {"written": i + 1, "error": str(exc), "errno": exc.errno, "min_size": min_size,
                  "on_disk": exc.messages_on_disk, "lost": exc.messages_lost}
        break
try:
    writer.write("/joint_states", serialize_message(JointState()), 2 * 10**18)
except BagWriteError as exc:
    report["later_write"] = str(exc)
try:
    writer.close()
    report["closed"] = "ok"
except BagWriteError as exc:
    report["closed"] = str(exc)
print(json.dumps(report))
"""


def test_full_output_file_keeps_everything_already_written(tmp_path):
    import json
    import subprocess
    import sys

    from conftest import REPO_ROOT, node_subprocess_env

    bag_dir = tmp_path / "full"
    limit = 300_000  # bytes: RLIMIT_FSIZE makes the disk "full" at this file size
    env = node_subprocess_env()
    env["PYTHONPATH"] = str(REPO_ROOT)
    proc = subprocess.run(
        [sys.executable, "-c", FULL_DISK_CHILD, str(bag_dir), str(limit)],
        cwd=REPO_ROOT,
        env=env,
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert proc.returncode == 0, proc.stderr
    report = json.loads(proc.stdout.strip().splitlines()[-1])
    print(f"\nfull disk: {report}")
    assert report["errno"] == errno.EFBIG
    assert "File too large" in report["error"] and str(bag_dir) in report["error"]
    assert report["on_disk"] + report["lost"] == report["written"]
    # only the chunk that did not fit is lost: < 64 KiB of records of >= 31 + min_size bytes each
    assert 0 < report["lost"] <= 64 * 1024 // (31 + report["min_size"]) + 1
    assert "stopped after a write error" in report["later_write"]
    assert report["closed"] == "ok"  # close() finished the bag from the valid prefix
    with Reader(bag_dir) as reader:
        positions = [rosbags_decode(JAZZY, raw, c.msgtype).position[0] for c, _, raw in reader.messages()]
    assert positions == [float(k) for k in range(report["on_disk"])]
    assert read_bag(bag_dir).run_config == {"case": "full disk"}
    assert (bag_dir / "full_0.mcap").stat().st_size <= limit


# -- (f) run configuration ---------------------------------------------------------------------


def test_run_configuration_round_trips_through_mcap_metadata(tmp_path):
    config = {
        "model": "delayed_tyre",
        "parameter_set": "besselink_table_2",
        "towing_speed": 12.5,
        "overrides": {"caster_length": 0.05, "damping": [0.1, 0.2], "flags": {"nonlinear": True}},
        "seed": 42,
        "dt": np.float64(1e-4),
        "ensemble": np.array([1.0, 2.0]),
        "label": "42",  # a string that looks like JSON stays a string
        "comment": None,
        "path": Path("/tmp/x.yaml"),
    }
    with BagWriter(tmp_path / "cfg", metadata=config):
        pass
    with open(tmp_path / "cfg" / "cfg_0.mcap", "rb") as f:
        (record,) = [m for m in make_reader(f).iter_metadata() if m.name == RUN_CONFIG_RECORD]
    assert all(isinstance(v, str) for v in record.metadata.values())
    assert record.metadata["model"] == "delayed_tyre"
    assert (
        record.metadata["overrides"]
        == '{"caster_length": 0.05, "damping": [0.1, 0.2], "flags": {"nonlinear": true}}'
    )
    expected = dict(config, dt=1e-4, ensemble=[1.0, 2.0], path="/tmp/x.yaml")
    assert read_bag(tmp_path / "cfg").run_config == expected
    assert read_bag(tmp_path / "cfg").message_count == 0
    with Reader(tmp_path / "cfg") as reader:  # an empty bag is still a valid bag
        assert reader.message_count == 0
