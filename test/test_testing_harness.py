"""The public test harness shimmy_ros.testing: nodes, the wire, bounded waits, clean shutdown."""

import math
import subprocess
import sys
import threading
import time

import numpy as np
import pytest
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import Twist
from rclpy.lifecycle import LifecycleNode, TransitionCallbackReturn
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64

from shimmy_ros.errors import ShimmyError
from shimmy_ros.testing import HarnessError, HarnessTimeoutError, LeakedThreadsError, RosHarness

EXECUTORS = ["single", "events"]
KICK_RAD_S = 2.0
# The sim's state rate is 500 Hz: 50 states are 0.1 s of simulated time.
SIM = {"params.caster_length": 0.06, "params.towing_speed": 4.0, "publish_clock": False}


def caster(msg: JointState) -> tuple[float, float]:
    """Return (angle [rad], rate [rad/s]) of the joint ``caster``."""
    i = list(msg.name).index("caster")
    return msg.position[i], msg.velocity[i]


def sim_diagnostics(messages, sim) -> list[dict[str, str]]:
    """Return the key-values of every status the sim published, oldest first."""
    name = f"{sim.get_fully_qualified_name()}:"
    return [
        {kv.key: kv.value for kv in status.values}
        for msg in messages
        for status in msg.status
        if status.name.startswith(name)
    ]


@pytest.mark.parametrize("kind", EXECUTORS)
def test_sim_with_parameters_states_on_the_wire_a_kick_and_a_speed(kind):
    with RosHarness(executor=kind) as harness:
        sim = harness.node("sim", parameters=SIM)
        assert math.isclose(float(sim.model.p["caster_length"]), 0.06, rel_tol=1e-12)
        states = harness.collect("caster/state", JointState)
        diagnostics = harness.collect("/diagnostics", DiagnosticArray, qos=100)
        assert states.wait_for(50, timeout=10.0), f"{len(states)} states"
        at_rest = np.array([caster(m) for m in states])
        assert np.all(np.abs(at_rest) < 1e-9)  # straight rolling from the exact equilibrium

        harness.kick(KICK_RAD_S)
        first_after = len(states)
        assert states.wait_for(first_after + 50, timeout=10.0)
        # States already queued when the kick arrived are still at rest: look at all after it.
        kicked = np.array([caster(m) for m in states[first_after:]])
        assert np.max(np.abs(kicked[:, 1])) > 0.5 * KICK_RAD_S
        assert np.max(np.abs(kicked[:, 0])) > 1e-3

        harness.set_speed(3.0)
        assert harness.spin_until(lambda: math.isclose(float(sim.model.p["towing_speed"]), 3.0), timeout=10.0)
        # ... and what the sim reports on /diagnostics (1 Hz) says so too
        assert diagnostics.wait_until(
            lambda msgs: any(v.get("towing_speed_mps") == "3" for v in sim_diagnostics(msgs, sim)),
            timeout=5.0,
        ), sim_diagnostics(diagnostics, sim)
    assert not harness.context.ok()
    assert not harness.nodes


def test_speed_as_twist_reaches_a_monitor_that_takes_twist(ros_harness):
    monitor = ros_harness.node("monitor", parameters={"speed_msg_type": "Twist"})
    ros_harness.set_speed(2.5, msg_type=Twist)
    assert ros_harness.spin_until(lambda: monitor.speed is not None and math.isclose(monitor.speed, 2.5), 5.0)


@pytest.mark.parametrize("kind", EXECUTORS)
def test_a_second_harness_works_after_the_first_closed_and_shares_the_domain(kind):
    domains = []
    for _ in range(2):
        with RosHarness(executor=kind) as harness:
            talker = harness.node("talker", namespace="/h")
            pub = talker.create_publisher(Float64, "value", 10)
            got = harness.collect("/h/value", Float64)
            assert harness.wait_for_subscribers("/h/value", 1, timeout=0.2) is False  # only its own
            assert harness.wait_for_publishers("/h/value", 1, timeout=5.0)
            pub.publish(Float64(data=1.5))
            assert got.wait_for(1, timeout=5.0)
            domains.append(harness.context.get_domain_id())
            env = harness.process_env()
            assert env["ROS_DOMAIN_ID"] == str(harness.domain_id)
            assert env["ROS_AUTOMATIC_DISCOVERY_RANGE"] == "LOCALHOST"
    assert domains[0] == domains[1] == harness.domain_id


def test_a_predicate_that_never_holds_returns_false_at_its_timeout(ros_events_harness):
    silent = ros_events_harness.collect("nobody/publishes", Float64)
    start = time.monotonic()
    assert ros_events_harness.spin_until(lambda: False, timeout=0.3) is False
    assert silent.wait_for(1, timeout=0.3) is False
    elapsed = time.monotonic() - start
    # Bounded: both waits together take their 0.6 s, with ample room for a loaded machine.
    assert 0.6 <= elapsed < 3.0, elapsed


def test_an_input_nobody_listens_to_is_a_timeout_error(ros_harness):
    with pytest.raises(HarnessTimeoutError, match="caster/kick"):
        ros_harness.kick(1.0, namespace="/nowhere", timeout=0.2)


def test_a_thread_left_running_is_named_when_the_harness_closes():
    release = threading.Event()
    harness = RosHarness(executor="single")
    worker = threading.Thread(target=release.wait, name="forgotten_worker", daemon=True)
    worker.start()
    try:
        with pytest.raises(LeakedThreadsError, match="forgotten_worker") as raised:
            harness.close()
        assert isinstance(raised.value, ShimmyError)
        assert not harness.context.ok()
    finally:
        release.set()
        worker.join()


def test_closed_harness_and_unknown_node_names_are_harness_errors():
    with RosHarness(executor="events") as harness:
        with pytest.raises(HarnessError, match="damper"):
            harness.node_class("dampr")
    with pytest.raises(HarnessError, match="closed"):
        harness.node("late")
    with pytest.raises(HarnessError, match="MultiThreaded|'multi'"):
        RosHarness(executor="multi")


class _Lifecycle(LifecycleNode):
    def __init__(self, context=None, **kwargs):
        super().__init__("lifecycle_probe", context=context, **kwargs)
        self.transitions = []

    def on_configure(self, state):
        self.transitions.append("configure")
        return TransitionCallbackReturn.SUCCESS

    def on_activate(self, state):
        self.transitions.append("activate")
        return super().on_activate(state)


def test_a_lifecycle_node_is_driven_through_its_transitions(ros_harness):
    node = ros_harness.node(_Lifecycle, name="stack_lifecycle")
    assert node.get_name() == "stack_lifecycle"
    ros_harness.transition(node, "configure", "activate")
    assert node.transitions == ["configure", "activate"]
    with pytest.raises(HarnessError, match="configure"):
        ros_harness.transition(node, "configure")  # not a transition of an active node


def test_the_harness_imports_without_pytest():
    code = "import sys; sys.modules['pytest'] = None; import shimmy_ros.testing; print('ok')"
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert proc.returncode == 0 and proc.stdout.strip() == "ok", proc.stderr
