"""recover_bag: a bag whose writer was SIGKILLed (or whose file was cut anywhere) becomes readable again.

Loss bound under test: only the chunk open in the writer's memory is lost. With the defaults
(``chunk_interval_s=1``, ``chunk_size=768 KiB``) the open chunk holds messages within 1 s of log time
of its first message: at 1 kHz JointState + 100 Hz Clock at most 1000 + 100 messages.
"""

from __future__ import annotations

import hashlib
import json
import os
import select
import shutil
import signal
import subprocess
import sys
import time

import pytest
import yaml
from conftest import REPO_ROOT, node_subprocess_env
from mcap.data_stream import ReadDataStream
from mcap.reader import make_reader
from mcap.records import Chunk, Message
from mcap.stream_reader import breakup_chunk
from rosbags.rosbag2 import Reader
from test_bag_writer import JAZZY, T0, clock, joint_state, rosbags_decode, serialize

from shimmy_ros.bag.metadata import TopicRecord, bag_metadata, write_metadata_file
from shimmy_ros.bag.reader import read_bag
from shimmy_ros.bag.recover import recover_bag
from shimmy_ros.bag.writer import BagError, BagWriter

MAX_LOST = {"/joint_states": 1000, "/clock": 100}  # 1 s of log time at 1 kHz / 100 Hz

CHILD = r"""
import json, sys
from rclpy.serialization import serialize_message
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from shimmy_ros.bag.writer import BagWriter

bag_dir, mode = sys.argv[1], sys.argv[2]
writer = BagWriter(bag_dir, metadata={"model": "rigid_caster", "towing_speed": 3.0, "mode": mode})
writer.add_topic("/joint_states", "sensor_msgs/msg/JointState")
writer.add_topic("/clock", "rosgraph_msgs/msg/Clock")

def report():
    counts = {"written": writer.message_counts, "flushed": writer.flushed_message_counts}
    print(json.dumps(counts), flush=True)

chunks = 0
for i in range(10**7):
    t = 10**18 + i * 10**6
    js = JointState(name=["steer"], position=[float(i)], velocity=[0.5])
    js.header.stamp.sec, js.header.stamp.nanosec = i // 1000, i % 1000 * 10**6
    writer.write("/joint_states", serialize_message(js), t)
    if i % 10 == 0:
        c = Clock()
        c.clock.sec, c.clock.nanosec = i // 1000, i % 1000 * 10**6
        writer.write("/clock", serialize_message(c), t)
    if mode == "pause":
        if i == 2500:
            writer.flush()  # an explicit flush between the 1 s chunks
        if i == 4321:
            report()
            sys.stdin.read()  # recording stays open with 0.3 s in the open chunk until the kill
    elif writer.chunks_flushed != chunks:
        chunks = writer.chunks_flushed
        report()
"""


def _start_child(bag_dir, mode):
    env = node_subprocess_env()
    env["PYTHONPATH"] = str(REPO_ROOT)
    return subprocess.Popen(
        [sys.executable, "-c", CHILD, str(bag_dir), mode],
        cwd=REPO_ROOT,
        env=env,
        stdin=subprocess.PIPE,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        bufsize=0,
    )


def _read_report(proc, buffer: bytearray, timeout: float = 20.0) -> dict:
    """Next JSON line from the child's stdout within ``timeout`` [s]."""
    deadline = time.monotonic() + timeout
    while b"\n" not in buffer:
        remaining = deadline - time.monotonic()
        assert remaining > 0, "child did not report in time"
        ready, _, _ = select.select([proc.stdout], [], [], remaining)
        if ready:
            chunk = os.read(proc.stdout.fileno(), 65536)
            assert chunk, f"child exited: {proc.wait()} {proc.stderr.read().decode()}"
            buffer += chunk
    line, _, rest = bytes(buffer).partition(b"\n")
    buffer[:] = rest
    return json.loads(line)


def _kill(proc):
    proc.send_signal(signal.SIGKILL)
    assert proc.wait(timeout=10) == -signal.SIGKILL
    proc.stdin.close()
    proc.stdout.close()
    proc.stderr.close()


def _recovered_sequences(bag_dir):
    """Per topic: (JointState positions | clock times [ns]) decoded by rosbags, and MCAP sequence numbers."""
    values = {"/joint_states": [], "/clock": []}
    with Reader(bag_dir) as reader:
        for conn, _, raw in reader.messages():
            msg = rosbags_decode(JAZZY, raw, conn.msgtype)
            if conn.topic == "/joint_states":
                values[conn.topic].append(msg.position[0])
            else:
                values[conn.topic].append(msg.clock.sec * 10**9 + msg.clock.nanosec)
    sequences = {"/joint_states": [], "/clock": []}
    with open(next(bag_dir.glob("*.mcap")), "rb") as f:
        for _, channel, message in make_reader(f).iter_messages():
            sequences[channel.topic].append(message.sequence)
    return values, sequences


def test_sigkill_loses_only_the_open_chunk(tmp_path):
    bag_dir = tmp_path / "killed"
    proc = _start_child(bag_dir, "pause")
    report = _read_report(proc, bytearray())
    _kill(proc)
    written, flushed = report["written"], report["flushed"]
    assert written == {"/joint_states": 4322, "/clock": 433}
    lost = {topic: written[topic] - flushed[topic] for topic in written}
    print(f"\nSIGKILL: written {written}, flushed {flushed}, lost {lost}")
    assert all(0 < lost[topic] <= MAX_LOST[topic] for topic in lost)  # the stated bound; > 0 here by design

    assert not (bag_dir / "metadata.yaml").exists()
    with pytest.raises(BagError, match="shimmy bag recover"):
        read_bag(bag_dir)
    # a stale metadata.yaml (e.g. from an earlier snapshot) must not mislead the recovery
    write_metadata_file(
        bag_dir, bag_metadata("killed_0.mcap", [TopicRecord("/joint_states", "x/msg/Y")], 0, 0)
    )

    start = time.perf_counter()
    result = recover_bag(bag_dir)
    print(
        f"recover_bag: {result.message_counts} in {time.perf_counter() - start:.3f} s ({result.stop_reason})"
    )
    assert result.message_counts == flushed
    assert not result.was_complete and result.damaged_chunks == 0

    info = yaml.safe_load((bag_dir / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    assert {
        x["topic_metadata"]["name"]: x["message_count"] for x in info["topics_with_message_count"]
    } == flushed
    values, sequences = _recovered_sequences(bag_dir)
    n_js, n_clock = flushed["/joint_states"], flushed["/clock"]
    assert values["/joint_states"] == [float(k) for k in range(n_js)]
    assert values["/clock"] == [k * 10**7 for k in range(n_clock)]
    assert sequences == {"/joint_states": list(range(1, n_js + 1)), "/clock": list(range(1, n_clock + 1))}
    bag = read_bag(bag_dir)
    assert bag.run_config == {"model": "rigid_caster", "towing_speed": 3.0, "mode": "pause"}
    assert recover_bag(bag_dir).was_complete  # a second run finds a complete file


def test_sigkill_while_writing_at_full_speed(tmp_path):
    bag_dir = tmp_path / "racing"
    proc = _start_child(bag_dir, "run")
    buffer = bytearray()
    report = _read_report(proc, buffer)
    while report["flushed"]["/joint_states"] < 3000:
        report = _read_report(proc, buffer)
    _kill(proc)  # the child is writing: the file may end inside a chunk
    result = recover_bag(bag_dir)
    print(
        f"\nkilled after {report['flushed']} flushed; recovered {result.message_counts} "
        f"({result.stop_reason})"
    )
    assert all(result.message_counts[t] >= report["flushed"][t] for t in MAX_LOST)
    values, sequences = _recovered_sequences(bag_dir)
    n_js = result.message_counts["/joint_states"]
    assert values["/joint_states"] == [float(k) for k in range(n_js)]  # a gap-free prefix
    assert sequences["/joint_states"] == list(range(1, n_js + 1))
    assert len(values["/clock"]) == result.message_counts["/clock"]


@pytest.fixture(scope="module")
def finished_bag(tmp_path_factory):
    """Write a bag of 5 one-second chunks; return its bytes, chunk indexes and per-chunk counts."""
    bag_dir = tmp_path_factory.mktemp("finished") / "whole"
    with BagWriter(bag_dir, metadata={"model": "towed_wheel"}) as writer:
        writer.add_topic("/joint_states", "sensor_msgs/msg/JointState")
        writer.add_topic("/clock", "rosgraph_msgs/msg/Clock")
        for i in range(5000):
            writer.write("/joint_states", serialize(joint_state(i)), T0 + i * 10**6)
            if i % 10 == 0:
                writer.write("/clock", serialize(clock(i // 10)), T0 + i * 10**6)
    path = bag_dir / "whole_0.mcap"
    data = path.read_bytes()
    chunks = []
    with open(path, "rb") as f:
        summary = make_reader(f).get_summary()
        topic_of = {c.id: c.topic for c in summary.channels.values()}
        for index in summary.chunk_indexes:
            f.seek(index.chunk_start_offset + 9)
            counts = {"/joint_states": 0, "/clock": 0}
            for record in breakup_chunk(Chunk.read(ReadDataStream(f))):
                if isinstance(record, Message):
                    counts[topic_of[record.channel_id]] += 1
            chunks.append((index, counts))
    assert len(chunks) == 5
    return {
        "data": data,
        "chunks": chunks,
        "summary_start": max(
            i.chunk_start_offset + i.chunk_length + i.message_index_length for i, _ in chunks
        ),
    }


def _cut_copy(tmp_path, name, data: bytes):
    bag_dir = tmp_path / name
    bag_dir.mkdir()
    (bag_dir / f"{name}_0.mcap").write_bytes(data)
    return bag_dir


def _first(chunks, n):
    return {topic: sum(c[topic] for _, c in chunks[:n]) for topic in ("/joint_states", "/clock")}


def test_a_file_cut_anywhere_recovers_every_complete_chunk(tmp_path, finished_bag):
    data, chunks = finished_bag["data"], finished_bag["chunks"]
    c2 = chunks[2][0]
    cuts = {
        "header_only": (chunks[0][0].chunk_start_offset, 0),
        "mid_chunk2": (c2.chunk_start_offset + c2.chunk_length // 2, 2),
        "chunk2_without_index": (c2.chunk_start_offset + c2.chunk_length, 3),
        "mid_chunk2_index": (c2.chunk_start_offset + c2.chunk_length + c2.message_index_length // 2, 3),
        "mid_summary": (finished_bag["summary_start"] + 40, 5),
        "footer_damaged": (len(data) - 1, 5),
    }
    for name, (cut, complete_chunks) in cuts.items():
        bag_dir = _cut_copy(tmp_path, name, data[:cut])
        result = recover_bag(bag_dir)
        expected = _first(chunks, complete_chunks)
        assert {t: result.message_counts.get(t, 0) for t in expected} == expected, name
        assert result.chunks == complete_chunks, name
        with Reader(bag_dir) as reader:
            positions = [
                rosbags_decode(JAZZY, raw, c.msgtype).position[0]
                for c, _, raw in reader.messages()
                if c.topic == "/joint_states"
            ]
        assert positions == [float(k) for k in range(expected["/joint_states"])], name
        assert read_bag(bag_dir).run_config == {"model": "towed_wheel"}, name


def test_a_damaged_chunk_is_skipped_and_later_chunks_kept(tmp_path, finished_bag):
    data, chunks = bytearray(finished_bag["data"]), finished_bag["chunks"]
    c2 = chunks[2][0]
    middle = c2.chunk_start_offset + c2.chunk_length // 2
    data[middle] ^= 0xFF
    bag_dir = _cut_copy(tmp_path, "damaged", bytes(data[: finished_bag["summary_start"]]))
    result = recover_bag(bag_dir, keep_original=True)
    expected = {t: _first(chunks, 5)[t] - chunks[2][1][t] for t in ("/joint_states", "/clock")}
    assert result.message_counts == expected and result.damaged_chunks == 1
    assert (bag_dir / "damaged_0.mcap.orig").read_bytes() == bytes(data[: finished_bag["summary_start"]])
    with Reader(bag_dir) as reader:
        assert sum(c.msgcount for c in reader.connections) == sum(expected.values())


def test_a_complete_bag_keeps_its_file_and_gets_metadata_back(tmp_path, finished_bag):
    bag_dir = _cut_copy(tmp_path, "complete", finished_bag["data"])
    digest = hashlib.sha256(finished_bag["data"]).hexdigest()
    result = recover_bag(bag_dir)
    assert result.was_complete
    assert result.message_counts == _first(finished_bag["chunks"], 5)
    assert hashlib.sha256((bag_dir / "complete_0.mcap").read_bytes()).hexdigest() == digest
    with Reader(bag_dir) as reader:
        assert reader.message_count == 5500


def test_not_a_bag_raises_bag_error(tmp_path):
    with pytest.raises(BagError, match="not a bag directory"):
        recover_bag(tmp_path / "missing")
    (tmp_path / "empty").mkdir()
    with pytest.raises(BagError, match="no .mcap file"):
        recover_bag(tmp_path / "empty")
    bag_dir = _cut_copy(tmp_path, "garbage", b"this is not an MCAP file at all")
    with pytest.raises(BagError, match="not an MCAP file"):
        recover_bag(bag_dir)
    assert (bag_dir / "garbage_0.mcap").read_bytes() == b"this is not an MCAP file at all"
    assert not any(p.name.endswith(".recovering") for p in bag_dir.iterdir())
    shutil.rmtree(bag_dir)
