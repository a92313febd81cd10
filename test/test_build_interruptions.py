"""Stopped, broken and concurrent builds and charts: what they keep, what they say, how they resume.

Every command runs as a subprocess of this checkout; a test waits for chunk files to appear in the
checkpoint (polling with a deadline), then signals, kills or disturbs the command.
"""

from __future__ import annotations

import os
import re
import select
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from conftest import REPO_ROOT

from shimmy_ros.analysis.chart_files import read_chart
from shimmy_ros.analysis.sweep import GridAxis, SweepSpec, run_sweep
from shimmy_ros.analysis.sweep_guard import CheckpointLock
from shimmy_ros.maps import read_map
from shimmy_ros.maps.build import default_chunk_points

STOP_S = 5.0  # a stop must end the command within this (the brief of a supervisor's SIGTERM)
START_S = 120.0  # to the first chunks on a loaded machine (imports, numba compiling in each worker)

# The brush tyre: a chunk of one point takes about 0.7 s, and its compiled stepping comes from numba's
# disk cache (the trolley's is compiled anew in every process, 3 s each).
MAP_POINTS = 4
MAP_AXIS = f"towing_speed=0.05:0.3:{MAP_POINTS}"
MAP_MODEL = [
    "brush_sliding", "--params", "beregi_table1", "--grid", MAP_AXIS,
    "--kick-max", "1", "--kick-tolerance", "0.3",
]  # fmt: skip
# The delayed tyre's roots take ensembles: 400 points per chunk, about 1.2 s each.
CHART_X, CHART_Y = GridAxis("towing_speed", 0.1, 1.0, 40), GridAxis("caster_length", 0.005, 0.25, 40)
CHART_CHUNKS = 4


def _sigint_default() -> None:
    # A suite started in the background of a non-interactive shell passes SIGINT on ignored, and the
    # command (like Python itself) leaves an ignored SIGINT ignored: reset it, as at a terminal.
    signal.signal(signal.SIGINT, signal.SIG_DFL)


class Command:
    """One ``shimmy`` subprocess with its stderr in a file (readable while it runs)."""

    def __init__(self, args: list[str], log: Path, env: dict[str, str] | None = None):
        self.log = log
        with open(log, "w") as err:
            self.proc = subprocess.Popen(
                [sys.executable, "-m", "shimmy_ros.cli.main", *args],
                cwd=REPO_ROOT,
                stdout=subprocess.DEVNULL,
                stderr=err,
                text=True,
                env={**os.environ, **(env or {})},
                preexec_fn=_sigint_default,
            )

    @property
    def stderr(self) -> str:
        return self.log.read_text()

    def wait_for(self, predicate, what: str, timeout: float = START_S) -> None:
        """Poll ``predicate`` until true; fail if the command ends first or ``timeout`` [s] passes."""
        deadline = time.monotonic() + timeout
        while not predicate():
            if self.proc.poll() is not None:
                pytest.fail(f"the command ended (exit {self.proc.returncode}) before {what}:\n{self.stderr}")
            if time.monotonic() > deadline:
                self.proc.kill()
                self.proc.wait(timeout=30)
                pytest.fail(f"no {what} within {timeout} s:\n{self.stderr}")
            time.sleep(0.05)  # polling the file system: no event to wait on

    def stop(self, sig: int) -> float:
        """Send ``sig``; return the seconds until the command ended (failing beyond STOP_S)."""
        children = _children(self.proc.pid)
        start = time.monotonic()
        self.proc.send_signal(sig)
        try:
            self.proc.wait(timeout=STOP_S)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            self.proc.wait(timeout=30)
            pytest.fail(
                f"{signal.Signals(sig).name} did not end the command within {STOP_S} s:\n{self.stderr}"
            )
        elapsed = time.monotonic() - start
        _assert_gone(children)
        return elapsed

    def finish(self, timeout: float = 300.0) -> int:
        """Wait for the command to end by itself; return its exit status."""
        return self.proc.wait(timeout=timeout)


@pytest.fixture
def shimmy():
    """Start ``shimmy`` commands (``shimmy(args, log, env)``); kill any still running after the test."""
    started: list[Command] = []

    def start(args: list[str], log: Path, env: dict[str, str] | None = None) -> Command:
        started.append(Command(args, log, env))
        return started[-1]

    yield start
    for command in started:
        if command.proc.poll() is None:
            command.proc.kill()
            command.proc.wait(timeout=30)


def _children(pid: int) -> list[int]:
    """PIDs whose parent is ``pid`` (from /proc: the worker processes of a command)."""
    found = []
    for stat in Path("/proc").glob("[0-9]*/stat"):
        try:
            fields = stat.read_text().rsplit(")", 1)[1].split()
        except OSError:
            continue
        if int(fields[1]) == pid:
            found.append(int(stat.parent.name))
    return found


def _assert_gone(pids: list[int], timeout: float = 10.0) -> None:
    """Fail unless every process of ``pids`` has ended (or is a zombie) within ``timeout`` [s]."""
    deadline = time.monotonic() + timeout
    for pid in pids:
        while True:
            try:
                state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
            except OSError:
                break
            if state in ("Z", "X"):
                break
            assert time.monotonic() < deadline, f"worker process {pid} still runs after the stop"
            time.sleep(0.05)  # polling /proc: no event to wait on


def _text(path: Path) -> str:
    try:
        return path.read_text()
    except OSError:
        return ""


def _chunks(checkpoint: Path) -> int:
    return len(list(checkpoint.glob("*/chunk_*[0-9].npz")))


def _from_checkpoint(stderr: str) -> tuple[int, int]:
    match = re.search(r"(\d+) of (\d+) chunks from the checkpoint, (\d+) to compute", stderr)
    assert match, stderr
    assert int(match[1]) + int(match[3]) == int(match[2])
    return int(match[1]), int(match[2])


def _resume_and_terminate(
    shimmy, command: list[str], log: Path, name: str, checkpoint: Path, kept: int, total: int
) -> int:
    """Rerun a stopped build (it says what it resumes), SIGTERM after a chunk more; return the chunks kept."""
    again = shimmy(command, log)
    again.wait_for(lambda: "to compute" in again.stderr, "checkpoint line")
    assert _from_checkpoint(again.stderr) == (kept, total)
    again.wait_for(lambda: _chunks(checkpoint) > kept, "one more chunk")
    again.stop(signal.SIGTERM)
    return _assert_stopped(again, signal.SIGTERM, name, checkpoint, total)


def _assert_stopped(command: Command, sig: int, name: str, checkpoint: Path, total: int) -> int:
    """Check the stop's exit status and its one line; return the chunks the checkpoint keeps."""
    assert command.proc.returncode == 128 + sig, command.stderr
    err = command.stderr
    assert "Traceback" not in err, err
    kept = _chunks(checkpoint)
    assert 1 <= kept <= total
    line = (
        f"shimmy {name}: interrupted; finished chunks are kept in {checkpoint} ({kept} of {total} chunks): "
        "the same command resumes"
    )
    assert line in err.splitlines(), err
    assert not (checkpoint / "lock").exists()  # released on the way out
    return kept


def _map_command(out: Path, workers: int) -> list[str]:
    return ["maps", "build", *MAP_MODEL, "--chunk-points", "1", "--workers", str(workers), "--out", str(out)]


# Two busy worker processes: never beside the real-time ROS tests (as test_maps' cluster build).
@pytest.mark.xdist_group("ros")
def test_a_stopped_or_broken_map_build_keeps_its_chunks_and_the_same_command_resumes(tmp_path, shimmy):
    """SIGINT (2 workers), SIGTERM (in process) and a killed worker, then the build that finishes.

    While the first build runs, a second one into the same --out is refused; the last rerun takes
    over the lock a dead build left behind. The result equals an uninterrupted build bit for bit.
    """
    out = tmp_path / "map.nc"
    checkpoint = tmp_path / "map.nc.partial"
    # The uninterrupted build runs beside the others, on the core their single processes leave idle.
    reference = shimmy(_map_command(tmp_path / "reference.nc", 1), tmp_path / "reference.log")

    first = shimmy(_map_command(out, 2), tmp_path / "first.log")
    first.wait_for(lambda: _text(checkpoint / "lock") == f"{first.proc.pid}\n", "lock file with its PID")
    second = subprocess.run(
        [sys.executable, "-m", "shimmy_ros.cli.main", *_map_command(out, 1)],
        cwd=REPO_ROOT, capture_output=True, text=True, timeout=120,
    )  # fmt: skip
    assert second.returncode == 2, second.stderr
    assert f"is in use by another build (PID {first.proc.pid})" in second.stderr
    assert "Traceback" not in second.stderr and len(second.stderr.splitlines()) == 1
    first.wait_for(lambda: _chunks(checkpoint) >= 1, "first chunk")
    first.stop(signal.SIGINT)
    kept = _assert_stopped(first, signal.SIGINT, "maps build", checkpoint, MAP_POINTS)
    assert kept < MAP_POINTS, "the build finished before it could be stopped"

    # In this process (1 worker): the signal may arrive while compiled code runs.
    again = _map_command(out, 1)
    kept = _resume_and_terminate(
        shimmy, again, tmp_path / "again.log", "maps build", checkpoint, kept, MAP_POINTS
    )
    assert kept < MAP_POINTS, "the build finished before it could be stopped"

    broken = shimmy(_map_command(out, 2), tmp_path / "broken.log")
    broken.wait_for(lambda: _children(broken.proc.pid), "a worker process")
    os.kill(_children(broken.proc.pid)[0], signal.SIGKILL)
    assert broken.finish(timeout=60) == 1, broken.stderr
    kept = _chunks(checkpoint)
    lines = broken.stderr.splitlines()
    assert "Traceback" not in broken.stderr and len(lines) == 2, lines  # the checkpoint line, the loss
    assert lines[-1] == (
        "shimmy maps build: error: lost a worker process (it ended abruptly: killed, or out of memory); "
        f"{kept} of {MAP_POINTS} chunks are kept in {checkpoint}: a rerun resumes"
    )

    # A build killed outright leaves its lock file: the next one takes it over.
    (checkpoint / "lock").write_text(f"{first.proc.pid}\n")
    done = shimmy(_map_command(out, 1), tmp_path / "done.log")
    assert done.finish() == 0, done.stderr
    assert _from_checkpoint(done.stderr) == (kept, MAP_POINTS)
    assert f"note: took over the stale lock of PID {first.proc.pid}" in done.stderr
    assert not checkpoint.exists()
    assert reference.finish() == 0, reference.stderr
    result = read_map(out)
    for name, data in read_map(tmp_path / "reference.nc").fields.items():
        assert np.array_equal(result.fields[name], data, equal_nan=True), name


def _chart_command(out: Path, workers: int) -> list[str]:
    return [
        "chart", "delayed_tyre", "--params", "beregi_table1",
        "--x", f"towing_speed={CHART_X.lo}:{CHART_X.hi}:{CHART_X.n}",
        "--y", f"caster_length={CHART_Y.lo}:{CHART_Y.hi}:{CHART_Y.n}",
        "--workers", str(workers), "--out", str(out),
    ]  # fmt: skip


@pytest.mark.xdist_group("ros")
def test_a_stopped_chart_keeps_its_chunks_and_the_same_command_resumes(tmp_path, shimmy):
    out = tmp_path / "chart.nc"
    checkpoint = tmp_path / "chart.nc.partial"
    reference = shimmy(_chart_command(tmp_path / "reference.nc", 1), tmp_path / "reference.log")
    first = shimmy(_chart_command(out, 2), tmp_path / "first.log")
    first.wait_for(lambda: _chunks(checkpoint) >= 1, "first chunk")
    first.stop(signal.SIGINT)
    kept = _assert_stopped(first, signal.SIGINT, "chart", checkpoint, CHART_CHUNKS)
    assert kept < CHART_CHUNKS, "the chart's grid was done before it could be stopped"

    again = _chart_command(out, 1)
    kept = _resume_and_terminate(
        shimmy, again, tmp_path / "again.log", "chart", checkpoint, kept, CHART_CHUNKS
    )

    done = shimmy(_chart_command(out, 2), tmp_path / "done.log")
    assert done.finish() == 0, done.stderr
    assert _from_checkpoint(done.stderr) == (kept, CHART_CHUNKS)
    assert not checkpoint.exists()
    assert reference.finish() == 0, reference.stderr
    chart, expected = read_chart(out), read_chart(tmp_path / "reference.nc")
    assert np.array_equal(chart.max_real, expected.max_real)
    assert np.array_equal(chart.omega, expected.omega)
    assert len(chart.boundaries) == len(expected.boundaries) > 0
    for b, e in zip(chart.boundaries, expected.boundaries, strict=True):
        assert np.array_equal(b.x, e.x) and np.array_equal(b.y, e.y)


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def test_an_unreachable_scheduler_is_one_line_and_leaves_no_checkpoint(tmp_path, shimmy):
    pytest.importorskip("distributed")
    address = f"tcp://127.0.0.1:{_free_port()}"  # nothing listens there
    args = ["maps", "build", *MAP_MODEL, "--scheduler", address, "--out", str(tmp_path / "map.nc")]
    # Dask's connect timeout (30 s by default) shortened for the test
    command = shimmy(args, tmp_path / "err.log", env={"DASK_DISTRIBUTED__COMM__TIMEOUTS__CONNECT": "2s"})
    assert command.finish(timeout=120) == 2, command.stderr
    (line,) = command.stderr.splitlines()
    assert line.startswith(f"shimmy maps build: error: cannot reach the Dask scheduler at {address}: "), line
    assert sorted(p.name for p in tmp_path.iterdir()) == ["err.log"]  # no map.nc.partial


def test_a_stale_lock_is_taken_over_with_a_note_and_a_released_lock_leaves_no_directory(tmp_path):
    directory = tmp_path / "map.nc.partial"
    dead = subprocess.run(
        [sys.executable, "-c", "import os; print(os.getpid())"], capture_output=True, text=True
    )
    directory.mkdir()
    (directory / "lock").write_text(dead.stdout)
    notes: list[str] = []
    with CheckpointLock(directory, note=notes.append):
        assert (directory / "lock").read_text() == f"{os.getpid()}\n"
    assert notes == [
        f"note: took over the stale lock of PID {int(dead.stdout)} (no longer running) in {directory}"
    ]
    assert directory.exists() and not (directory / "lock").exists()  # not created by this lock: kept
    fresh = tmp_path / "fresh"
    with CheckpointLock(fresh):
        assert (fresh / "lock").exists()
    assert not fresh.exists()


@pytest.mark.parametrize(("total", "workers", "points"), [(260, 2, 4), (12, 2, 2), (6, 2, 1), (1, 4, 1)])
def test_default_chunks_give_every_worker_several_and_stay_small(total, workers, points):
    assert default_chunk_points(total, workers) == points


def _double(model):
    return {"v": np.asarray(model.p["towing_speed"]) * 2}


def test_a_sweep_on_a_cluster_chunks_for_its_worker_threads(tmp_path):
    distributed = pytest.importorskip("distributed")
    spec = SweepSpec("rigid_caster", "takacs2005_trolley", {}, {}, (GridAxis("towing_speed", 1, 5, 24),))
    slots = []

    def chunk_points(n: int) -> int:
        slots.append(n)
        return default_chunk_points(24, n)

    with distributed.LocalCluster(
        n_workers=2, threads_per_worker=1, processes=False, dashboard_address=None
    ) as cluster:
        result = run_sweep(
            spec,
            _double,
            "double/1",
            chunk_points,
            scheduler=cluster.scheduler_address,
            checkpoint_dir=tmp_path,
        )
    assert slots == [2]
    assert len(list(tmp_path.glob("*/chunk_*[0-9].npz"))) == 8  # 4 per worker thread, 3 points each
    assert np.allclose(result["v"], 2 * np.linspace(1, 5, 24))


CLUSTER = """
import sys
from distributed import LocalCluster
cluster = LocalCluster(
    n_workers=1, threads_per_worker=2, processes=False, protocol="tcp", host="127.0.0.1",
    dashboard_address=None,
)
print(cluster.scheduler_address, flush=True)
sys.stdin.read()
"""


@pytest.mark.xdist_group("ros")
def test_a_build_chunks_for_the_cluster_and_a_lost_scheduler_is_one_line(tmp_path, shimmy):
    """Without --workers the grid is cut for the cluster's 2 threads; killing the scheduler ends it."""
    pytest.importorskip("distributed")
    # Scheduler and worker threads in one process: a SIGKILL takes them all.
    cluster = subprocess.Popen(
        [sys.executable, "-c", CLUSTER], stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True
    )
    try:
        ready, _, _ = select.select([cluster.stdout], [], [], START_S)
        assert ready, f"no Dask cluster within {START_S} s"
        address = cluster.stdout.readline().strip()
        assert address.startswith("tcp://127.0.0.1:"), "the Dask cluster did not start"
        checkpoint = tmp_path / "map.nc.partial"
        # 8 points: 8 chunks for the cluster's 2 threads (4 each), where one worker would get 4 of 2 points.
        args = [a if a != MAP_AXIS else "towing_speed=0.05:0.3:8" for a in MAP_MODEL]
        args = ["maps", "build", *args, "--scheduler", address, "--out", str(tmp_path / "map.nc")]
        build = shimmy(args, tmp_path / "build.log")
        build.wait_for(lambda: _chunks(checkpoint) >= 1, "first chunk")
        assert _from_checkpoint(build.stderr) == (0, 8)
        cluster.kill()
        assert build.finish(timeout=60) == 1, build.stderr
    finally:
        cluster.kill()
        cluster.wait(timeout=30)
    kept = _chunks(checkpoint)
    lines = build.stderr.splitlines()
    assert "Traceback" not in build.stderr and len(lines) == 2, lines
    assert lines[-1] == (
        f"shimmy maps build: error: lost the Dask scheduler at {address} (connection closed); "
        f"{kept} of 8 chunks are kept in {checkpoint}: a rerun resumes"
    )
    assert kept >= 1
