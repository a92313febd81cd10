"""Nodes in subprocesses: cross-process messages, and SIGINT ends them cleanly and quickly."""

import subprocess
import time

from conftest import node_subprocess_env, python_module_command, spin_until, start_node_process, stop_process
from sensor_msgs.msg import JointState

# The promise: SIGINT ends a node process within 2 s. Measured 0.53-0.66 s with one CPU hog beside
# the test, up to 1.60 s on a machine loaded about 3.5 times over its two cores.
SHUTDOWN_LIMIT_S = 2.0


def test_sim_node_in_a_subprocess_reaches_a_subscriber_here(make_node, executor):
    ns = "/two_process"
    proc = start_node_process("shimmy_ros.nodes.sim_node", "--ros-args", "-r", f"__ns:={ns}")
    try:
        probe = make_node("probe")
        received = []
        probe.create_subscription(JointState, f"{ns}/caster/state", received.append, 10)
        wall = time.monotonic()
        # Start-up (imports, the model's compiled kernel) and discovery: measured 3.8 s with one CPU
        # hog beside the test, 13.1 s on a machine loaded about 3.5 times over its two cores.
        assert spin_until(executor, lambda: len(received) >= 50, timeout=60.0), "no messages across processes"
        first_s = time.monotonic() - wall
        stamps = [m.header.stamp.sec * 1_000_000_000 + m.header.stamp.nanosec for m in received]  # ns
        assert all(b > a for a, b in zip(stamps, stamps[1:], strict=False)), "stamps not increasing"
    finally:
        status, err, took = stop_process(proc)
    print(f"\nTIMING subprocess sim: 50 states after {first_s:.2f} s, stopped {took:.3f} s after SIGINT")
    assert status == 0, err
    assert "Traceback" not in err, err
    assert took < SHUTDOWN_LIMIT_S


def test_graph_sigint_ends_all_nodes_within_two_seconds(make_node, executor, tmp_path):
    args = [
        "--ros-args",
        "-r",
        "__ns:=/graph_sigint",
        "-p",
        f"output_dir:={tmp_path / 'bag'}",
    ]
    proc = start_node_process("shimmy_ros.nodes.graph", *args)
    try:
        probe = make_node("probe")
        expected = {"shimmy_sim", "shimmy_monitor", "shimmy_damper", "shimmy_recorder"}

        def all_up():
            found = {n for n, ns in probe.get_node_names_and_namespaces() if ns == "/graph_sigint"}
            return expected <= found

        wall = time.monotonic()
        # Measured 3.7 s with one CPU hog, 10.5 s on a machine loaded about 3.5 times over.
        assert spin_until(executor, all_up, timeout=60.0), "graph nodes not discovered"
        up_s = time.monotonic() - wall
    finally:
        status, err, took = stop_process(proc)
    print(f"\nTIMING graph: all nodes discovered after {up_s:.2f} s, stopped {took:.3f} s after SIGINT")
    assert status == 0, err
    assert "Traceback" not in err, err
    assert took < SHUTDOWN_LIMIT_S, f"graph took {took:.2f} s to stop"

    def all_gone():
        return not {n for n, ns in probe.get_node_names_and_namespaces() if ns == "/graph_sigint"}

    wall = time.monotonic()
    assert spin_until(executor, all_gone, timeout=10.0), "graph nodes still visible after exit"
    print(f"TIMING graph nodes gone from the graph {time.monotonic() - wall:.2f} s after exit")


def test_unknown_model_exits_nonzero_naming_the_known_models():
    proc = subprocess.run(
        python_module_command("shimmy_ros.nodes.sim_node", "--ros-args", "-p", "model:=no_such_model"),
        env=node_subprocess_env(),
        capture_output=True,
        text=True,
        timeout=30.0,
    )
    assert proc.returncode != 0
    assert "no_such_model" in proc.stderr and "rigid_caster" in proc.stderr
    assert "Traceback" not in proc.stderr


def _importing_numpy(pid: int) -> bool:
    """Return whether the process maps numpy's core (importing the node's modules, not yet running it)."""
    try:
        return "_multiarray_umath" in open(f"/proc/{pid}/maps").read()
    except OSError:
        return False


def test_a_stop_during_the_imports_ends_the_node_without_a_second_signal():
    # Before, Ctrl-C in the first second or so (rclpy, numpy, numba importing) was swallowed there and
    # the node ran on until a second one: a test that stopped a freshly started process hung.
    import signal

    proc = start_node_process("shimmy_ros.nodes.sim_node", "--ros-args", "-p", "publish_clock:=false")
    deadline = time.monotonic() + 20.0
    while not _importing_numpy(proc.pid) and proc.poll() is None and time.monotonic() < deadline:
        time.sleep(0.005)  # polling the process's memory map, not waiting for a result
    assert _importing_numpy(proc.pid), "the process never got to its imports"
    status, err, seconds = stop_process(proc, signal.SIGINT, timeout=30.0)
    print(f"\nTIMING stop during imports: ended {seconds:.2f} s after SIGINT")
    assert status == 0, err
    assert "stepping" not in err  # it never started stepping: the stop was honoured before the nodes
    assert "Traceback" not in err
