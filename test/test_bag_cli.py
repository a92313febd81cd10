"""``shimmy bag recover`` / ``shimmy bag info`` through the command line, on a bag left by a crashed writer.

The crash is made exactly: a live BagWriter's file is copied while messages wait in its open chunk
(what a SIGKILL leaves on disk), plus the first 100 bytes of the chunk it writes next (a write cut
short). Recovery must give back every message of the two flushed chunks and nothing else.
"""

from __future__ import annotations

import json
import subprocess
import sys

import pytest
from conftest import REPO_ROOT, node_subprocess_env
from rosbags.rosbag2 import Reader
from test_bag_writer import JAZZY, rosbags_decode, serialize

from shimmy_ros.bag.writer import BagWriter

T0 = 1_700_000_000_000_000_000  # ns
MS = 1_000_000
RUN_CONFIG = {
    "model": "brush_sliding",
    "parameters": {"towing_speed": 3.0, "caster_length": 0.1},
    "seed": None,
}
TAIL_BYTES = 100  # bytes of the half-written chunk at the end of the crashed file
FLUSHED = {"/chatter": 500, "/amplitude": 125}  # messages 0..499, /amplitude on every 4th


def shimmy(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "shimmy_ros.cli.main", *args],
        cwd=REPO_ROOT,
        env=node_subprocess_env(),
        capture_output=True,
        text=True,
        timeout=60,
    )


def _write(writer: BagWriter, indexes: range) -> None:
    from std_msgs.msg import Float64, String

    for i in indexes:
        writer.write("/chatter", serialize(String(data=f"message {i}")), T0 + i * MS)
        if i % 4 == 0:
            writer.write("/amplitude", serialize(Float64(data=0.5 * i)), T0 + i * MS)


@pytest.fixture
def crashed_bag(tmp_path):
    """Return a bag directory holding only the MCAP file a killed writer leaves (no metadata.yaml)."""
    writer = BagWriter(tmp_path / "live", compression="none", chunk_interval_s=None, metadata=RUN_CONFIG)
    writer.add_topic("/chatter", "std_msgs/msg/String")
    writer.add_topic("/amplitude", "std_msgs/msg/Float64", {"reliability": "best_effort", "depth": 5})
    _write(writer, range(0, 300))
    writer.flush()
    _write(writer, range(300, 500))
    writer.flush()
    _write(writer, range(500, 560))  # in the open chunk, in memory only
    on_disk = writer.path.read_bytes()
    writer.flush()  # the next chunk: the crash cuts it after TAIL_BYTES
    grown = writer.path.read_bytes()
    writer.close()
    assert writer.message_counts == {"/chatter": 560, "/amplitude": 140}
    assert len(grown) > len(on_disk) + 10 * TAIL_BYTES
    crashed = tmp_path / "crashed"
    crashed.mkdir()
    (crashed / "crashed_0.mcap").write_bytes(grown[: len(on_disk) + TAIL_BYTES])
    return crashed


def _one_line_error(proc, command: str) -> str:
    assert proc.returncode == 2, proc.stdout + proc.stderr
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith(f"shimmy {command}: error: "), proc.stderr
    return lines[0]


def test_recover_restores_every_flushed_message_and_rosbags_reads_them(crashed_bag):
    line = _one_line_error(shimmy("bag", "info", str(crashed_bag)), "bag info")
    assert "shimmy bag recover" in line  # the unfinished bag points at the fix

    proc = shimmy("bag", "recover", str(crashed_bag))
    assert proc.returncode == 0, proc.stderr
    out = proc.stdout
    print(out)
    assert "messages: 625 in 2 chunks" in out
    assert any(row.split() == ["/chatter", "500"] for row in out.splitlines())
    assert any(row.split() == ["/amplitude", "125"] for row in out.splitlines())
    assert "damaged chunks skipped: 0" in out
    assert f"bytes discarded: {TAIL_BYTES}" in out
    assert (crashed_bag / "metadata.yaml").is_file()

    with Reader(crashed_bag) as reader:
        assert {c.topic: c.msgcount for c in reader.connections} == FLUSHED
        texts, amplitudes, times = [], [], []
        for conn, t, raw in reader.messages():
            msg = rosbags_decode(JAZZY, raw, conn.msgtype)
            if conn.topic == "/chatter":
                texts.append(msg.data)
                times.append(t)
            else:
                amplitudes.append(msg.data)
    assert texts == [f"message {i}" for i in range(500)]
    assert amplitudes == [0.5 * i for i in range(0, 500, 4)]
    assert times == [T0 + i * MS for i in range(500)]

    again = shimmy("bag", "recover", "--json", str(crashed_bag))
    assert again.returncode == 0, again.stderr
    report = json.loads(again.stdout)
    assert report["was_complete"] and report["message_counts"] == FLUSHED and report["bytes_discarded"] == 0


def test_info_prints_topics_counts_time_range_and_run_configuration(crashed_bag):
    assert shimmy("bag", "recover", str(crashed_bag)).returncode == 0
    proc = shimmy("bag", "info", str(crashed_bag))
    assert proc.returncode == 0, proc.stderr
    print(proc.stdout)
    rows = [row.split() for row in proc.stdout.splitlines()]
    assert ["/chatter", "std_msgs/msg/String", "500"] in rows
    assert ["/amplitude", "std_msgs/msg/Float64", "125"] in rows
    assert ["messages:", "625"] in rows
    assert ["duration:", "0.499000000", "s"] in rows
    assert '"brush_sliding"' in proc.stdout and '"caster_length": 0.1' in proc.stdout

    info = json.loads(shimmy("bag", "info", "--json", str(crashed_bag)).stdout)
    assert info["start_ns"] == T0 and info["end_ns"] == T0 + 499 * MS
    assert info["duration_s"] == pytest.approx(0.499, abs=1e-12)
    assert info["start"] == "2023-11-14T22:13:20.000000000Z"
    assert {name: t["message_count"] for name, t in info["topics"].items()} == FLUSHED
    assert info["topics"]["/amplitude"]["offered_qos_profiles"][0]["reliability"] == "best_effort"
    assert info["run_config"] == RUN_CONFIG


def test_missing_or_empty_directory_is_a_one_line_error(tmp_path):
    for command in ("recover", "info"):
        line = _one_line_error(shimmy("bag", command, str(tmp_path / "nowhere")), f"bag {command}")
        assert "nowhere" in line and "not a bag directory" in line
    (tmp_path / "empty").mkdir()
    line = _one_line_error(shimmy("bag", "recover", str(tmp_path / "empty")), "bag recover")
    assert "no .mcap file" in line


def test_bag_commands_and_help_do_not_import_rclpy(crashed_bag):
    assert shimmy("bag", "recover", str(crashed_bag)).returncode == 0
    script = (
        "import sys\n"
        "from shimmy_ros.cli.main import main\n"
        f"assert main(['bag', 'info', {str(crashed_bag)!r}]) == 0\n"
        "loaded = [m for m in sys.modules if m.split('.')[0] in ('rclpy', 'std_msgs', 'rosgraph_msgs')]\n"
        "assert not loaded, loaded\n"
    )
    env = node_subprocess_env()
    proc = subprocess.run(
        [sys.executable, "-c", script], cwd=REPO_ROOT, env=env, capture_output=True, text=True
    )
    assert proc.returncode == 0, proc.stderr
    help_text = shimmy("--help").stdout
    assert "replay" in help_text and "bag" in help_text
