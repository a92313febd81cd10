"""Recording benchmark: our bag writer and recorder_node against the rosbags writer, and bag sizes.

Peer: rosbags (PyPI, the third-party rosbag2 writer with MCAP storage), fed the same messages.

1. Writers on the same messages: the messages of a 60 s run of the main job's scenario
   (`shimmy run --duration 60`, 500 Hz states plus every other topic of the graph) are loaded into
   memory and written again, best of 3, by shimmy_ros.bag.BagWriter (zstd, lz4, no compression)
   and by rosbags' Writer (MCAP storage, uncompressed and with per-message zstd, rosbags' only
   compression for MCAP): CPU seconds, messages/s, MB/s of message payload, bag size.
2. recorder_node process CPU: sim_node at 1 kHz in one process, recorder_node in another
   recording everything for a 20 s window, once with our writer and once with the same node
   writing through rosbags' Writer (an adapter swapped in for BagWriter); CPU per core from
   /proc/<pid>/stat, and the recorded states checked for gaps by their stamps.
3. Bag size per simulated minute, from part 1's bags (the run is one simulated minute).

Run: ``.venv/bin/python bench/bench_recording.py`` (after ``source scripts/env.sh``); writes
bench/results/recording.json.
"""

from __future__ import annotations

import json
import os
import shutil
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from bench_node_graph import cpu_seconds  # noqa: E402
from peer_compare import write_result  # noqa: E402

from shimmy_ros.bag.reader import read_bag  # noqa: E402
from shimmy_ros.bag.writer import BagWriter  # noqa: E402

REPO = Path(__file__).resolve().parent.parent
RUN_S = 60.0
WINDOW_S = 20.0
REPEAT = 3


def record_source_run(out: Path) -> Path:
    """Run the main job's scenario for one simulated minute; return its bag directory."""
    subprocess.run(
        [sys.executable, "-m", "shimmy_ros.cli.main", "run", "--duration", str(RUN_S), "--output", str(out)],
        check=True,
        stdout=subprocess.DEVNULL,
        cwd=REPO,
    )
    return out / "bag"


def load_messages(bag_dir: Path):
    """Return (topics {name: TopicRecord}, [(topic, log_time_ns, data)]) of a bag, in log-time order."""
    bag = read_bag(bag_dir)
    return bag.topics, [(m.topic, m.log_time_ns, m.data) for m in bag.messages()]


def write_ours(directory: Path, topics, messages, compression: str) -> None:
    """Write ``messages`` with BagWriter."""
    with BagWriter(directory, compression=compression) as writer:
        for name, record in topics.items():
            writer.add_topic(name, record.type_name, record.offered_qos_profiles)
        for topic, t, data in messages:
            writer.write(topic, data, t)


def write_rosbags(directory: Path, topics, messages, compressed: bool) -> None:
    """Write ``messages`` with rosbags' rosbag2 Writer, MCAP storage."""
    from rosbags.rosbag2 import Writer
    from rosbags.rosbag2.writer import CompressionFormat, CompressionMode, StoragePlugin
    from rosbags.typesys import Stores, get_typestore

    typestore = get_typestore(Stores.ROS2_JAZZY)
    writer = Writer(directory, version=9, storage_plugin=StoragePlugin.MCAP)
    if compressed:
        writer.set_compression(CompressionMode.MESSAGE, CompressionFormat.ZSTD)
    with writer:
        conns = {
            name: writer.add_connection(name, r.type_name, typestore=typestore) for name, r in topics.items()
        }
        for topic, t, data in messages:
            writer.write(conns[topic], t, data)


def bag_bytes(directory: Path) -> int:
    """Return the size of the bag's files [bytes]."""
    return sum(p.stat().st_size for p in directory.rglob("*") if p.is_file())


def time_writer(name, fn, topics, messages, scratch: Path) -> dict:
    """Best-of-REPEAT CPU and wall time of one writer over all messages."""
    payload = sum(len(d) for _, _, d in messages)
    best_cpu = best_wall = float("inf")
    size = 0
    for i in range(REPEAT):
        target = scratch / f"{name}_{i}"
        cpu, wall = time.process_time(), time.perf_counter()
        fn(target, topics, messages)
        cpu, wall = time.process_time() - cpu, time.perf_counter() - wall
        best_cpu, best_wall = min(best_cpu, cpu), min(best_wall, wall)
        size = bag_bytes(target)
        shutil.rmtree(target)
    return {
        "cpu_s": round(best_cpu, 4),
        "wall_s": round(best_wall, 4),
        "messages_per_s": round(len(messages) / best_wall),
        "payload_MB_per_s": round(payload / best_wall / 1e6, 2),
        "bag_bytes": size,
    }


ROSBAGS_RECORDER = """
import sys
from rosbags.rosbag2 import Writer
from rosbags.rosbag2.writer import StoragePlugin
from rosbags.typesys import Stores, get_typestore
import shimmy_ros.nodes.recorder_node as recorder_node

class RosbagsBagWriter:
    # The recorder's view of a bag writer, implemented with rosbags' rosbag2 Writer (MCAP).
    def __init__(self, directory, compression="zstd", chunk_size=None, metadata=None):
        self._store = get_typestore(Stores.ROS2_JAZZY)
        self._writer = Writer(directory, version=9, storage_plugin=StoragePlugin.MCAP)
        self._writer.open()
        self._conns, self._counts = {}, {}
        self.failed, self.closed = None, False
    def add_topic(self, name, type_name, qos=None):
        self._conns[name] = self._writer.add_connection(name, type_name, typestore=self._store)
        self._counts[name] = 0
    def write(self, topic, data, log_time_ns):
        self._writer.write(self._conns[topic], log_time_ns, data)
        self._counts[topic] += 1
    def flush(self):
        pass
    @property
    def message_counts(self):
        return dict(self._counts)
    flushed_message_counts = message_counts
    def close(self):
        if not self.closed:
            self._writer.close()
            self.closed = True

recorder_node.BagWriter = RosbagsBagWriter
sys.argv = ["recorder_node", *sys.argv[1:]]
recorder_node.main()
"""


def recorder_cpu(writer: str, scratch: Path) -> dict:
    """CPU of a recorder_node process recording a 1 kHz sim_node over WINDOW_S, and its gaps."""
    ns = f"/bench_{writer}"
    bag = scratch / f"node_{writer}"
    ros = ["--ros-args", "-r", f"__ns:={ns}"]
    sim = subprocess.Popen(
        [sys.executable, "-m", "shimmy_ros.nodes.sim_node", *ros, "-p", "publish_rate:=1000.0"], cwd=REPO
    )
    rec_args = [*ros, "-p", f"output_dir:={bag}"]
    if writer == "shimmy_ros":
        cmd = [sys.executable, "-m", "shimmy_ros.nodes.recorder_node", *rec_args]
    else:
        cmd = [sys.executable, "-c", ROSBAGS_RECORDER, *rec_args]
    recorder = subprocess.Popen(cmd, cwd=REPO)
    try:
        time.sleep(8.0)  # start-up: imports, kernel compilation, discovery
        c0, t0 = cpu_seconds(recorder.pid), time.monotonic()
        time.sleep(WINDOW_S)
        c1, t1 = cpu_seconds(recorder.pid), time.monotonic()
    finally:
        recorder.send_signal(signal.SIGINT)
        recorder.wait(timeout=30)
        sim.send_signal(signal.SIGINT)
        sim.wait(timeout=30)
    from rosbags.rosbag2 import Reader
    from rosbags.typesys import Stores, get_typestore

    store = get_typestore(Stores.ROS2_JAZZY)
    stamps = []
    with Reader(bag) as reader:
        conns = [c for c in reader.connections if c.topic == f"{ns}/caster/state"]
        for conn, _, raw in reader.messages(connections=conns):
            st = store.deserialize_cdr(raw, conn.msgtype).header.stamp
            stamps.append(st.sec * 1_000_000_000 + st.nanosec)
    steps = [round((b - a) / 1e6) for a, b in zip(stamps, stamps[1:], strict=False)]
    return {
        "cpu_fraction_of_one_core": round((c1 - c0) / (t1 - t0), 4),
        "states_recorded": len(stamps),
        "state_gaps": sum(1 for s in steps if s != 1),
        "bag_bytes": bag_bytes(bag),
    }


def main() -> None:
    """Run all parts and write bench/results/recording.json."""
    os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    os.environ.setdefault("ROS_DOMAIN_ID", "87")
    scratch = Path(tempfile.mkdtemp(prefix="shimmy_bench_rec_"))
    try:
        source = record_source_run(scratch / "source")
        topics, messages = load_messages(source)
        counts = {t: r.message_count for t, r in topics.items()}
        writers = {
            "shimmy_ros_zstd": lambda d, t, m: write_ours(d, t, m, "zstd"),
            "shimmy_ros_lz4": lambda d, t, m: write_ours(d, t, m, "lz4"),
            "shimmy_ros_none": lambda d, t, m: write_ours(d, t, m, "none"),
            "rosbags_none": lambda d, t, m: write_rosbags(d, t, m, compressed=False),
            "rosbags_message_zstd": lambda d, t, m: write_rosbags(d, t, m, compressed=True),
        }
        timed = {name: time_writer(name, fn, topics, messages, scratch) for name, fn in writers.items()}
        for name, r in timed.items():
            print(
                f"{name:22s} {r['messages_per_s']:>9} msg/s {r['payload_MB_per_s']:>7} MB/s "
                f"cpu {r['cpu_s']:.3f} s  {r['bag_bytes'] / 1e6:.2f} MB"
            )
        nodes = {w: recorder_cpu(w, scratch) for w in ("shimmy_ros", "rosbags")}
        for w, r in nodes.items():
            print(f"recorder_node with {w}: {r}")
        ours, peer = timed["shimmy_ros_none"], timed["rosbags_none"]
        result = {
            "source": f"shimmy run --duration {RUN_S:g} (default scenario, 500 Hz states)",
            "messages": len(messages),
            "payload_bytes": sum(len(d) for _, _, d in messages),
            "messages_per_topic": counts,
            "writers_best_of": REPEAT,
            "writers": timed,
            "ratios": {
                "throughput_ours_none_over_rosbags_none": round(
                    ours["messages_per_s"] / peer["messages_per_s"], 3
                ),
                "throughput_ours_zstd_over_rosbags_none": round(
                    timed["shimmy_ros_zstd"]["messages_per_s"] / peer["messages_per_s"], 3
                ),
                "throughput_ours_zstd_over_rosbags_message_zstd": round(
                    timed["shimmy_ros_zstd"]["messages_per_s"]
                    / timed["rosbags_message_zstd"]["messages_per_s"],
                    3,
                ),
                "recorder_cpu_ours_over_rosbags": round(
                    nodes["shimmy_ros"]["cpu_fraction_of_one_core"]
                    / nodes["rosbags"]["cpu_fraction_of_one_core"],
                    3,
                ),
            },
            "bag_MB_per_simulated_minute": {
                name: round(r["bag_bytes"] / 1e6 * 60.0 / RUN_S, 3) for name, r in timed.items()
            },
            "recorder_node_1khz_window_s": WINDOW_S,
            "recorder_node": nodes,
        }
        print(json.dumps(result["ratios"], indent=2))
        print(json.dumps(result["bag_MB_per_simulated_minute"], indent=2))
        write_result("recording", result)
    finally:
        shutil.rmtree(scratch, ignore_errors=True)


if __name__ == "__main__":
    main()
