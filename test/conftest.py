"""Launch-free ROS 2 test harness: isolated discovery, a fresh Context per test, bounded waits.

The environment is fixed at import, before any rclpy context exists, so every node in the test
process and every subprocess a test starts inherits it: discovery stays on loopback, the domain
is private to this test run and logs go to a temporary directory.
"""

from __future__ import annotations

import os
import signal
import socket
import subprocess
import sys
import tempfile
import threading
import time
from collections.abc import Callable
from pathlib import Path

import pytest

REPO_ROOT = Path(__file__).resolve().parent.parent


def _domains_in_use() -> set[int]:
    """Return the DDS domains with a participant on this host: RTPS ports are 7400 + 250 * domain + offset."""
    used = set()
    for table in ("/proc/net/udp", "/proc/net/udp6"):
        try:
            rows = Path(table).read_text().splitlines()[1:]
        except OSError:
            continue
        for row in rows:
            port = int(row.split()[1].rsplit(":", 1)[1], 16)
            if port >= 7400:
                used.add((port - 7400) // 250)
    return used


def _claim_free_domain(first: int) -> tuple[int, socket.socket | None]:
    """Claim the first domain in 1-101, from ``first`` on (cyclically), that no process here uses.

    The claim is a socket bound to the domain's last RTPS port (offset 249, a participant's only
    from the 120th on), held for the session: another run sees the domain in use even between two
    tests, when this run has no participant, and two runs starting together cannot both bind it.
    """
    used = _domains_in_use()
    for k in range(101):
        domain = 1 + (first - 1 + k) % 101
        if domain in used:
            continue
        claim = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        try:
            claim.bind(("127.0.0.1", 7400 + 250 * domain + 249))
        except OSError:
            claim.close()
            continue
        return domain, claim
    return first, None


os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
# Domain IDs 0-101 are valid on Linux with default ports. Test runs in parallel on one machine
# (other engineers', a second checkout) must not see each other's nodes: two runs that shared a
# domain mixed their /caster/state streams. So start from a domain derived from the PID and claim
# the first free one; never 0 (the default of other ROS users). An explicit ROS_DOMAIN_ID is kept.
if "ROS_DOMAIN_ID" not in os.environ:
    _domain, _DOMAIN_CLAIM = _claim_free_domain(1 + os.getpid() % 100)
    os.environ["ROS_DOMAIN_ID"] = str(_domain)
os.environ.setdefault("ROS_LOG_DIR", tempfile.mkdtemp(prefix="shimmy_ros_log_"))
os.environ.pop("ROS_LOCALHOST_ONLY", None)

DEFAULT_TIMEOUT_S = 10.0


def spin_until(executor, predicate: Callable[[], bool], timeout: float = DEFAULT_TIMEOUT_S) -> bool:
    """Spin ``executor`` until ``predicate()`` is true or ``timeout`` [s] passes; return the predicate."""
    deadline = time.monotonic() + timeout
    while not predicate():
        remaining = deadline - time.monotonic()
        if remaining <= 0:
            return predicate()
        executor.spin_once(timeout_sec=min(0.05, remaining))
    return True


def spin_until_future(executor, future, timeout: float = DEFAULT_TIMEOUT_S):
    """Spin until ``future`` is done (or ``timeout`` [s]); return its result, failing the test on timeout."""
    executor.spin_until_future_complete(future, timeout_sec=timeout)
    assert future.done(), f"future not done within {timeout} s"
    return future.result()


@pytest.fixture
def ros_context():
    """Yield a fresh, initialised rclpy Context; shut it down after the test and check no threads leak."""
    import rclpy
    from rclpy.context import Context

    threads_before = {t.ident for t in threading.enumerate()}
    context = Context()
    rclpy.init(context=context)
    yield context
    rclpy.try_shutdown(context=context)
    assert not context.ok()
    leaked = [t for t in threading.enumerate() if t.ident not in threads_before and t.is_alive()]
    assert not leaked, f"threads leaked by the test: {leaked}"


def _spin_and_clean_up(ex):
    """Yield ``ex``; afterwards destroy the nodes added to it and shut it down."""
    yield ex
    for node in list(ex.get_nodes()):
        ex.remove_node(node)
        node.destroy_node()
    ex.shutdown(timeout_sec=2.0)


def _node_maker(executor, context):
    """Return ``make(cls_or_name, **kwargs)``: a node on ``context``, added to ``executor``."""

    def _make(cls_or_name, **kwargs):
        from rclpy.node import Node

        if isinstance(cls_or_name, str):
            node = Node(cls_or_name, context=context, **kwargs)
        else:
            node = cls_or_name(context=context, **kwargs)
        executor.add_node(node)
        return node

    return _make


@pytest.fixture
def executor(ros_context):
    """Yield a SingleThreadedExecutor on the test's context; destroy the nodes added to it afterwards."""
    from rclpy.executors import SingleThreadedExecutor

    yield from _spin_and_clean_up(SingleThreadedExecutor(context=ros_context))


@pytest.fixture
def make_node(executor, ros_context):
    """Create a node on the test's context, add it to the executor and return it."""
    return _node_maker(executor, ros_context)


@pytest.fixture
def package_executor(ros_context):
    """Yield the executor the package's executables spin (``runner.make_executor``: the EventsExecutor).

    A 500 Hz publisher and its subscriber on one SingleThreadedExecutor lose samples on a loaded
    machine: it takes one message per subscription per wait cycle, while a late timer callback
    publishes every period that is due. Tests of zero loss in one process run on this executor,
    as the nodes do in production. Nodes added to it are destroyed afterwards.
    """
    from shimmy_ros.nodes.runner import make_executor

    yield from _spin_and_clean_up(make_executor(ros_context))


@pytest.fixture
def make_package_node(package_executor, ros_context):
    """Like ``make_node``, but on :func:`package_executor`."""
    return _node_maker(package_executor, ros_context)


def node_subprocess_env() -> dict[str, str]:
    """Environment for a node started in a subprocess: this test run's isolation settings."""
    env = dict(os.environ)
    env["PYTHONUNBUFFERED"] = "1"
    return env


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
    "test_cli",
    "test_damper_auto",
    "test_graph_checks",
    "test_lifecycle",
    "test_main_job",
    "test_monitor_node",
    "test_monitor_processes",
    "test_nodes_start",
    "test_processes",
    "test_recorder",
    "test_replay",
    "test_report",
    "test_ros2_run",
    "test_sim_node",
    "test_sim_startup_parameters",
}


def pytest_collection_modifyitems(items):
    """Mark the tests of SLOW_TESTS ``slow`` and keep the ROS tests in one xdist group."""
    for item in items:
        if getattr(item, "originalname", item.name) in SLOW_TESTS:
            item.add_marker(pytest.mark.slow)
        if item.module.__name__.rpartition(".")[2] in ROS_MODULES:
            item.add_marker(pytest.mark.xdist_group("ros"))


def run_shimmy(*args: str, cwd=None, timeout: float = 300) -> subprocess.CompletedProcess:
    """Run the ``shimmy`` command of this checkout in a fresh interpreter; capture its output."""
    command = [sys.executable, "-m", "shimmy_ros.cli.main", *args]
    return subprocess.run(command, capture_output=True, text=True, cwd=cwd, timeout=timeout)
