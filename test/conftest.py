"""The project's test fixtures, thin wrappers of the public harness ``shimmy_ros.testing``.

The environment is fixed at import, before any rclpy context exists, so every node in the test
process and every subprocess a test starts inherits it: discovery stays on loopback, the domain
is private to this test run and logs go to a temporary directory. Each ROS fixture is one
``RosHarness`` per test: a fresh Context, one executor, nodes destroyed and no threads leaked after.
"""

from __future__ import annotations

import itertools
import math
import signal
import subprocess
import sys
import time
from collections.abc import Callable
from pathlib import Path

import pytest

from shimmy_ros.testing import RosHarness, isolate_process, process_env, spin_executor_until

REPO_ROOT = Path(__file__).resolve().parent.parent

# At import, before any rclpy context: loopback discovery, a log directory and a domain no other
# process on the host uses (an explicit ROS_DOMAIN_ID is kept), exported in this process so every
# subprocess a test starts (the shimmy command, node processes) inherits it.
isolate_process()

pytest_plugins = ["shimmy_ros.testing.pytest_plugin"]

DEFAULT_TIMEOUT_S = 10.0


def spin_until(executor, predicate: Callable[[], bool], timeout: float = DEFAULT_TIMEOUT_S) -> bool:
    """Spin ``executor`` until ``predicate()`` is true or ``timeout`` [s] passes; return the predicate."""
    return spin_executor_until(executor, predicate, timeout)


def spin_until_future(executor, future, timeout: float = DEFAULT_TIMEOUT_S):
    """Spin until ``future`` is done (or ``timeout`` [s]); return its result, failing the test on timeout."""
    executor.spin_until_future_complete(future, timeout_sec=timeout)
    assert future.done(), f"future not done within {timeout} s"
    return future.result()


def _package_executor(context):
    from shimmy_ros.nodes.runner import make_executor

    return make_executor(context)


@pytest.fixture
def _harness(request):
    """Yield the test's RosHarness: on the package's executor if the test asks for it, else single."""
    wants_package = {"package_executor", "make_package_node"} & set(request.fixturenames)
    with RosHarness(executor=_package_executor if wants_package else "single") as harness:
        yield harness


@pytest.fixture
def ros_context(_harness):
    """Return a fresh, initialised rclpy Context; shut it down after the test and check no threads leak."""
    return _harness.context


@pytest.fixture
def executor(_harness):
    """Return a SingleThreadedExecutor on the test's context; destroy the nodes added to it afterwards."""
    return _harness.executor


@pytest.fixture
def make_node(_harness):
    """Create a node on the test's context, add it to the executor and return it."""
    return _harness.node


@pytest.fixture
def package_executor(_harness):
    """Return the executor the package's executables spin (``runner.make_executor``: the EventsExecutor).

    A 500 Hz publisher and its subscriber on one SingleThreadedExecutor lose samples on a loaded
    machine: it takes one message per subscription per wait cycle, while a late timer callback
    publishes every period that is due. Tests of zero loss in one process run on this executor,
    as the nodes do in production. Nodes added to it are destroyed afterwards.
    """
    return _harness.executor


@pytest.fixture
def make_package_node(_harness):
    """Like ``make_node``, but on :func:`package_executor`."""
    return _harness.node


def node_subprocess_env() -> dict[str, str]:
    """Environment for a node started in a subprocess: this test run's isolation settings."""
    return process_env()


def python_module_command(module: str, *args: str) -> list[str]:
    """Command line that runs ``python -m module args`` with this test's interpreter."""
    return [sys.executable, "-m", module, *args]


def start_node_process(module: str, *args: str) -> subprocess.Popen:
    """Start ``python -m module args`` with this run's isolation settings; stdout and stderr piped (text)."""
    return subprocess.Popen(
        python_module_command(module, *args),
        env=node_subprocess_env(),
        cwd=REPO_ROOT,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )


def stop_process(
    proc: subprocess.Popen, sig: int = signal.SIGINT, timeout: float = 20.0
) -> tuple[int, str, float]:
    """Send ``sig``; return (exit status, stderr, seconds until the process ended); fail if it hangs."""
    start = time.monotonic()
    proc.send_signal(sig)
    try:
        _, err = proc.communicate(timeout=timeout)
    except subprocess.TimeoutExpired:
        proc.kill()
        _, err = proc.communicate()
        pytest.fail(f"process did not end within {timeout} s of signal {sig}; stderr:\n{err}")
    return proc.returncode, err, time.monotonic() - start


# Real-time tests of a minute or more each: `./scripts/test -m "not slow"` leaves them out for a quick
# loop while changing code; CI and the README's test command run everything.
SLOW_TESTS = {
    "test_sixty_seconds_at_500_hz_no_drift_no_loss_and_a_stall_is_caught_up",
    "test_graph_records_sixty_seconds_at_1khz_without_loss",
    "test_default_scenario_tells_the_story_bistable_warn_shimmy_error_active_suppression_margin_warn",
    "test_trolley_isola_scenario_tells_the_same_story",
    "test_sigkill_then_bag_recover_keeps_all_but_the_last_flush_period",
}


# Modules whose tests start ROS nodes, processes or real-time runs. With pytest-xdist
# (`-n 2 --dist loadgroup`, what scripts/test does) they all run one after another in one worker, as
# in a serial run, while the CPU-bound analysis tests share the other core.
ROS_MODULES = {
    "test_bag_cli",
    "test_bag_recover",
    "test_bag_writer",
    "test_damper_auto",
    "test_docs_parameters",
    "test_graph_checks",
    "test_groups",
    "test_identify_treadmill",
    "test_lifecycle",
    "test_main_job",
    "test_monitor_input",
    "test_monitor_node",
    "test_monitor_processes",
    "test_nodes_start",
    "test_processes",
    "test_recorder",
    "test_replay",
    "test_report_clock",
    "test_ros2_run",
    "test_sim_node",
    "test_sim_startup_parameters",
    "test_testing_harness",
    "test_vehicle_io",
    "test_vehicle_processes",
}


def pytest_collection_modifyitems(items):
    """Mark the tests of SLOW_TESTS ``slow`` and keep the ROS tests in one xdist group."""
    for item in items:
        if getattr(item, "originalname", item.name) in SLOW_TESTS:
            item.add_marker(pytest.mark.slow)
        if item.module.__name__.rpartition(".")[2] in ROS_MODULES:
            item.add_marker(pytest.mark.xdist_group("ros"))


class SharedRuns:
    """``shimmy run`` runs made once per test process and read by every test that needs the same one.

    The main job's 24 s and the treadmill test's 17.5 s of real time are checked by their own tests and
    by the documentation's commands alike (test_docs_run.py, ``<!-- doc-run: shared -->``): one run
    each. ``run(*args, output=NAME)`` runs ``shimmy run ARGS --output NAME`` in a directory of its own,
    so the paths it prints are the ones a user typing the command sees.
    """

    def __init__(self, root: Path):
        self.root = root
        self._runs: dict[tuple, tuple[Path, subprocess.CompletedProcess, float]] = {}

    def run(
        self, *args: str, output: str, timeout: float = 180
    ) -> tuple[Path, subprocess.CompletedProcess, float]:
        """Return (output directory, the finished process, its wall time [s]) of the run, made once."""
        key = (*args, output)
        if key not in self._runs:
            cwd = self.root / f"run{len(self._runs)}"
            cwd.mkdir()
            wall = time.monotonic()
            proc = subprocess.run(
                [sys.executable, "-m", "shimmy_ros.cli.main", "run", *args, "--output", output],
                env=node_subprocess_env(),
                capture_output=True,
                text=True,
                timeout=timeout,
                cwd=cwd,
            )
            self._runs[key] = (cwd / output, proc, time.monotonic() - wall)
        return self._runs[key]


@pytest.fixture(scope="session")
def shared_runs(tmp_path_factory) -> SharedRuns:
    """Return the test process's shared ``shimmy run`` runs (:class:`SharedRuns`)."""
    return SharedRuns(tmp_path_factory.mktemp("shared_runs"))


def run_shimmy(*args: str, cwd=None, timeout: float = 300) -> subprocess.CompletedProcess:
    """Run the ``shimmy`` command of this checkout in a fresh interpreter; capture its output."""
    command = [sys.executable, "-m", "shimmy_ros.cli.main", *args]
    return subprocess.run(command, capture_output=True, text=True, cwd=cwd, timeout=timeout)


def leaf_corners(risk_map, point: dict[str, float]) -> tuple[list[dict], float]:
    """Return the field values at the corners of the smallest cell holding ``point``, and its speed extent.

    Found afresh from a risk map's grid and refined points, without the query's code: the grid cell,
    then down the split cells (a split cell's centre is a refined point) to the leaf.
    """
    refined = risk_map.refinement
    scale = 2**refined.depth
    fields = risk_map.fields
    table = {}
    for grid_index in itertools.product(*(range(a.n) for a in risk_map.axes)):
        table[tuple(i * scale for i in grid_index)] = {k: fields[k][grid_index] for k in fields}
    for row, index in enumerate(refined.index.tolist()):
        table[tuple(index)] = {k: refined.fields[k][row] for k in refined.fields}
    active = [i for i, a in enumerate(risk_map.axes) if a.n > 1]
    u = [0.0] * len(risk_map.axes)
    lo = [0] * len(risk_map.axes)
    for i in active:
        axis = risk_map.axes[i]
        u[i] = (point[axis.name] - axis.lo) / ((axis.hi - axis.lo) / (axis.n - 1)) * scale
        lo[i] = min(max(math.floor(u[i] / scale), 0), axis.n - 2) * scale
    size = scale
    while size > 1:
        centre = tuple(lo[i] + (size // 2 if i in active else 0) for i in range(len(lo)))
        if centre not in table:
            break
        size //= 2
        for i in active:
            if u[i] - lo[i] >= size:
                lo[i] += size
    corners = []
    for bits in itertools.product((0, 1), repeat=len(active)):
        corner = list(lo)
        for bit, i in zip(bits, active, strict=True):
            corner[i] += bit * size
        at = {
            a.name: a.lo + corner[i] / scale * ((a.hi - a.lo) / (a.n - 1) if a.n > 1 else 0.0)
            for i, a in enumerate(risk_map.axes)
        }
        corners.append({**table[tuple(corner)], "_at": at})
    speed = next(a for a in risk_map.axes if a.name == "towing_speed")
    pocket = any(list(row[:-1]) == lo and row[-1] == size for row in refined.pockets.tolist())
    for corner in corners:
        corner["_pocket"] = pocket  # the cell holds a linear-stability pocket (maps.pockets)
    return corners, (speed.hi - speed.lo) / (speed.n - 1) * size / scale
