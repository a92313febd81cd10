"""The sim, monitor, damper and recorder as managed nodes, driven as a lifecycle manager drives them.

Every transition goes through the node's standard services (``~/change_state``, ``~/get_state``) and
parameters through ``~/set_parameters``, as ``ros2 lifecycle`` / ``ros2 param`` or a Nav2-style manager
do; a probe node watches what arrives on the nodes' topics.
"""

from __future__ import annotations

import math
import time

import pytest
from conftest import spin_until, spin_until_future
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import TwistStamped, WrenchStamped
from lifecycle_msgs.msg import State, Transition, TransitionEvent
from lifecycle_msgs.srv import ChangeState, GetAvailableTransitions, GetState
from rcl_interfaces.srv import SetParameters
from rclpy.parameter import Parameter
from rclpy.qos import QoSProfile
from rclpy.serialization import deserialize_message
from rosgraph_msgs.msg import Clock as ClockMsg
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64, Float64MultiArray

from shimmy_ros.bag.reader import read_bag
from shimmy_ros.nodes.damper_node import DamperNode
from shimmy_ros.nodes.monitor_node import MonitorNode
from shimmy_ros.nodes.recorder_node import RecorderNode
from shimmy_ros.nodes.runner import NodeConfigError
from shimmy_ros.nodes.sim_node import SimNode

MANUAL = Parameter("autostart", value=False)
# How long "nothing arrives" is watched [s]: many periods of every timer of the nodes but the 1 Hz ones.
QUIET_S = 0.5
PRIMARY = {
    State.PRIMARY_STATE_UNCONFIGURED,
    State.PRIMARY_STATE_INACTIVE,
    State.PRIMARY_STATE_ACTIVE,
    State.PRIMARY_STATE_FINALIZED,
}


def stamp_ns(stamp) -> int:
    return stamp.sec * 1_000_000_000 + stamp.nanosec


class Manager:
    """A lifecycle manager's view of one node: its lifecycle services, transition events and parameters."""

    def __init__(self, make_node, executor, fqn: str):
        self.node = make_node(f"manager_{fqn.strip('/').replace('/', '_')}")
        self.executor = executor
        self.change_client = self.node.create_client(ChangeState, f"{fqn}/change_state")
        self.state_client = self.node.create_client(GetState, f"{fqn}/get_state")
        self.transitions_client = self.node.create_client(
            GetAvailableTransitions, f"{fqn}/get_available_transitions"
        )
        self.params_client = self.node.create_client(SetParameters, f"{fqn}/set_parameters")
        self.events: list[TransitionEvent] = []
        self.node.create_subscription(TransitionEvent, f"{fqn}/transition_event", self.events.append, 50)
        for client in (self.change_client, self.state_client, self.transitions_client, self.params_client):
            assert spin_until(executor, client.service_is_ready), f"{client.srv_name} not offered"
        # the transition_event publisher is matched before the first transition is asked for
        assert spin_until(executor, lambda: self.node.count_publishers(f"{fqn}/transition_event") > 0)

    def change(self, transition_id: int) -> bool:
        request = ChangeState.Request(transition=Transition(id=transition_id))
        return spin_until_future(self.executor, self.change_client.call_async(request), 60.0).success

    def state(self) -> str:
        response = spin_until_future(self.executor, self.state_client.call_async(GetState.Request()))
        return response.current_state.label

    def available(self) -> set[str]:
        future = self.transitions_client.call_async(GetAvailableTransitions.Request())
        return {t.transition.label for t in spin_until_future(self.executor, future).available_transitions}

    def set(self, name: str, value) -> None:
        request = SetParameters.Request(parameters=[Parameter(name, value=value).to_parameter_msg()])
        results = spin_until_future(self.executor, self.params_client.call_async(request)).results
        assert results[0].successful, results[0].reason


class Probe:
    """Count what arrives on topics; keep the stamps of the stamped ones."""

    def __init__(self, node, topics: dict[str, type], diagnostics_of: str | None = None):
        self.node = node
        self.stamps: dict[str, list[int]] = {t: [] for t in topics}
        qos = QoSProfile(depth=1000)
        for topic, msg_type in topics.items():
            node.create_subscription(msg_type, topic, lambda m, t=topic: self._on(t, m), qos)
        self.diagnostics = 0
        if diagnostics_of is not None:
            node.create_subscription(
                DiagnosticArray, "/diagnostics", lambda m: self._on_diag(m, diagnostics_of), 100
            )

    def _on(self, topic, msg) -> None:
        header = getattr(msg, "header", None)
        clock = getattr(msg, "clock", None)
        stamp = stamp_ns(header.stamp) if header is not None else stamp_ns(clock) if clock is not None else 0
        self.stamps[topic].append(stamp)

    def _on_diag(self, msg, fqn: str) -> None:
        self.diagnostics += sum(1 for s in msg.status if s.name.startswith(f"{fqn}:"))

    def count(self) -> int:
        return sum(len(s) for s in self.stamps.values()) + self.diagnostics

    def all_topics_seen(self) -> bool:
        return all(self.stamps.values())


def quiet(executor, probe: Probe, seconds: float = QUIET_S) -> int:
    """Spin ``seconds`` and return how many messages arrived meanwhile (the bounded wait of a 'nothing')."""
    before = probe.count()
    spin_until(executor, lambda: False, seconds)
    return probe.count() - before


def deactivate_and_drain(manager: Manager, probe: Probe) -> None:
    """Deactivate; let what was in flight at the response arrive, then check nothing more comes."""
    assert manager.change(Transition.TRANSITION_DEACTIVATE)
    assert manager.state() == "inactive"
    quiet(manager.executor, probe)  # in flight at the response
    assert quiet(manager.executor, probe) == 0


def test_sim_publishes_only_while_active_and_its_time_pauses_without_a_jump(
    make_package_node, package_executor
):
    sim = make_package_node(SimNode, parameter_overrides=[MANUAL])
    executor = package_executor
    probe_node = make_package_node("probe_sim")
    probe = Probe(
        probe_node,
        {"caster/state": JointState, "caster/tyre_wrench": WrenchStamped, "/clock": ClockMsg},
        diagnostics_of="/shimmy_sim",
    )
    manager = Manager(make_package_node, executor, "/shimmy_sim")
    assert manager.state() == "unconfigured"
    assert "configure" in manager.available()
    assert quiet(executor, probe) == 0

    assert manager.change(Transition.TRANSITION_CONFIGURE)
    assert manager.state() == "inactive"
    # the publishers exist (a manager's subscribers match them) but nothing is published
    assert spin_until(executor, lambda: probe_node.count_publishers("/caster/state") == 1)
    assert quiet(executor, probe) == 0

    assert manager.change(Transition.TRANSITION_ACTIVATE)
    assert manager.state() == "active"
    states = probe.stamps["caster/state"]
    assert spin_until(executor, lambda: len(states) > 100 and probe.all_topics_seen() and probe.diagnostics)

    assert manager.change(Transition.TRANSITION_DEACTIVATE)
    published, sim_time_s = sim.published, sim.stepper.sim_time  # at the response
    paused_from = time.monotonic()
    quiet(executor, probe)  # what was in flight at the response arrives
    assert quiet(executor, probe, 1.0) == 0
    assert sim.published == published and sim.stepper.sim_time == pytest.approx(sim_time_s, abs=1e-12)
    before = list(states)

    assert manager.change(Transition.TRANSITION_ACTIVATE)
    assert spin_until(executor, lambda: len(states) > len(before) + 10)
    paused_s = time.monotonic() - paused_from
    after = states[len(before) :]
    gap_ns = min(after) - max(before)
    period_ns = round(sim.stepper.period * 1e9)
    print(f"\nTIMING pause {paused_s:.2f} s: stamp gap {gap_ns} ns, period {period_ns} ns")
    # One period after the last stamp before the pause (two if the probe lost one), not the second or
    # more the pause lasted.
    assert period_ns - 1000 <= gap_ns <= 2 * period_ns and paused_s > 1.0
    assert after == sorted(after)
    assert manager.change(Transition.TRANSITION_DEACTIVATE)


def test_sim_configure_fails_on_a_bad_model_and_succeeds_once_it_is_fixed(make_node, executor):
    sim = make_node(SimNode, parameter_overrides=[MANUAL, Parameter("model", value="no_such_model")])
    manager = Manager(make_node, executor, "/shimmy_sim")
    assert not manager.change(Transition.TRANSITION_CONFIGURE)
    assert manager.state() == "unconfigured"
    assert "no_such_model" in sim.configure_error

    manager.set("model", "rigid_caster")
    assert manager.change(Transition.TRANSITION_CONFIGURE)
    assert manager.state() == "inactive" and sim.configure_error is None
    assert sim.model_name == "rigid_caster"

    # back to unconfigured, a model parameter (declared since that configure) is set, and it holds
    assert manager.change(Transition.TRANSITION_CLEANUP)
    assert manager.state() == "unconfigured" and sim.model is None
    manager.set("params.caster_length", 0.3)
    assert manager.change(Transition.TRANSITION_CONFIGURE)
    assert float(sim.model.p["caster_length"]) == pytest.approx(0.3)
    assert {"activate", "cleanup", "shutdown"} <= manager.available()
    assert manager.change(Transition.TRANSITION_INACTIVE_SHUTDOWN)
    assert manager.state() == "finalized"


class StateFeeder:
    """Publish a decaying caster oscillation on caster/state at 100 Hz, as a sim would."""

    def __init__(self, node):
        self.pub = node.create_publisher(JointState, "caster/state", 100)
        self.speed_pub = node.create_publisher(TwistStamped, "towing/velocity", 10)
        self.clock = node.get_clock()
        self.t0_ns = self.clock.now().nanoseconds
        node.create_timer(0.01, self._tick)

    def _tick(self) -> None:
        now = self.clock.now()
        t = (now.nanoseconds - self.t0_ns) * 1e-9
        angle = 0.05 * math.exp(-0.2 * t) * math.sin(2 * math.pi * 3.0 * t)
        rate = 0.05 * 2 * math.pi * 3.0 * math.exp(-0.2 * t) * math.cos(2 * math.pi * 3.0 * t)
        msg = JointState(name=["caster"], position=[angle], velocity=[rate], effort=[0.0])
        msg.header.stamp = now.to_msg()
        self.pub.publish(msg)
        speed = TwistStamped()
        speed.header.stamp = msg.header.stamp
        speed.twist.linear.x = 1.0
        self.speed_pub.publish(speed)


def walk_with_feeder(make_node, executor, fqn: str, probe: Probe, received) -> None:
    """Configure, activate, deactivate ``fqn`` under a fed caster state; check what ``probe`` sees."""
    manager = Manager(make_node, executor, fqn)
    assert quiet(executor, probe) == 0
    assert manager.change(Transition.TRANSITION_CONFIGURE)
    assert manager.state() == "inactive"
    assert quiet(executor, probe) == 0 and received() == 0  # states arrive, but are not taken
    assert manager.change(Transition.TRANSITION_ACTIVATE)
    assert spin_until(executor, lambda: probe.all_topics_seen() and received() > 0)
    deactivate_and_drain(manager, probe)
    taken = received()
    assert quiet(executor, probe) == 0 and received() == taken


def test_monitor_estimates_only_while_active(make_node, executor):
    feeder = StateFeeder(make_node("feeder_monitor"))
    monitor = make_node(
        MonitorNode,
        parameter_overrides=[
            MANUAL,
            Parameter("model", value="rigid_caster"),
            Parameter("parameter_set", value="takacs2005_trolley"),
            Parameter("estimate_rate", value=50.0),
            Parameter("startup_wait", value=0.0),
        ],
    )
    probe = Probe(make_node("probe_monitor"), {"monitor/estimate": Float64MultiArray})
    walk_with_feeder(make_node, executor, "/shimmy_monitor", probe, lambda: monitor.states_received)
    assert feeder.pub.get_subscription_count() >= 1


def test_monitor_configure_fails_on_a_missing_map_file_and_succeeds_once_it_is_fixed(
    make_node, executor, ros_context, tmp_path
):
    missing = tmp_path / "no_such_map.nc"
    monitor = make_node(MonitorNode, parameter_overrides=[MANUAL, Parameter("map_file", value=str(missing))])
    manager = Manager(make_node, executor, "/shimmy_monitor")
    assert not manager.change(Transition.TRANSITION_CONFIGURE)
    assert manager.state() == "unconfigured"
    assert str(missing) in monitor.configure_error and "does not exist" in monitor.configure_error
    manager.set("map_file", "")  # the shipped map of the sim's model
    assert manager.change(Transition.TRANSITION_CONFIGURE)
    assert manager.state() == "inactive" and monitor.configure_error is None
    # with autostart (ros2 run, the graph) the same reason ends the node at once
    with pytest.raises(NodeConfigError, match="does not exist"):
        MonitorNode(context=ros_context, parameter_overrides=[Parameter("map_file", value=str(missing))])


def test_damper_commands_only_while_active(make_node, executor):
    StateFeeder(make_node("feeder_damper"))
    damper = make_node(DamperNode, parameter_overrides=[MANUAL, Parameter("mode", value="passive")])
    probe = Probe(make_node("probe_damper"), {"damper/torque_command": WrenchStamped})
    walk_with_feeder(make_node, executor, "/shimmy_damper", probe, lambda: damper.commands_sent)


def test_recorder_full_walk_records_only_while_active_and_closes_its_bag(make_node, executor, tmp_path):
    bag = tmp_path / "bag"
    node = make_node("kicker")
    kick_pub = node.create_publisher(Float64, "caster/kick", 100)
    kicks = {"next": 0}

    def kick():
        kick_pub.publish(Float64(data=float(kicks["next"])))
        kicks["next"] += 1

    node.create_timer(0.01, kick)
    recorder = make_node(
        RecorderNode,
        parameter_overrides=[
            MANUAL,
            Parameter("output_dir", value=str(bag)),
            Parameter("flush_period", value=0.2),
        ],
    )
    probe = Probe(make_node("probe_recorder"), {}, diagnostics_of="/shimmy_recorder")
    manager = Manager(make_node, executor, "/shimmy_recorder")
    assert not bag.exists()
    assert manager.change(Transition.TRANSITION_CONFIGURE)
    assert quiet(executor, probe) == 0 and recorder.received == 0
    assert manager.change(Transition.TRANSITION_ACTIVATE)
    first_active = kicks["next"]
    assert spin_until(executor, lambda: probe.diagnostics > 0 and recorder.received > 20)
    assert manager.change(Transition.TRANSITION_DEACTIVATE)
    last_active = kicks["next"]
    received = recorder.recorded["/caster/kick"].received
    assert quiet(executor, probe, 1.2) == 0  # no 1 Hz diagnostics either
    assert recorder.recorded["/caster/kick"].received == received
    assert manager.change(Transition.TRANSITION_CLEANUP)
    assert manager.state() == "unconfigured"
    assert manager.change(Transition.TRANSITION_UNCONFIGURED_SHUTDOWN)
    assert manager.state() == "finalized"

    # the bag was finalised at cleanup; its kicks are those published while active (and a few in
    # flight at the activation), none of the half second before nor any after the deactivation
    values = [deserialize_message(m.data, Float64).data for m in read_bag(bag).messages(["/caster/kick"])]
    print(f"\nTIMING recorder: kicks {first_active}..{last_active}, recorded {values[0]:g}..{values[-1]:g}")
    assert len(values) == received
    assert first_active - 10 <= min(values) and max(values) <= last_active
    # every transition was announced on ~/transition_event, ending in each primary state in turn
    assert spin_until(executor, lambda: len(manager.events) >= 10)
    reached = [
        e.goal_state.id
        for e in manager.events
        if e.goal_state.id in PRIMARY | {State.PRIMARY_STATE_FINALIZED}
    ]
    assert reached == [
        State.PRIMARY_STATE_INACTIVE,
        State.PRIMARY_STATE_ACTIVE,
        State.PRIMARY_STATE_INACTIVE,
        State.PRIMARY_STATE_UNCONFIGURED,
        State.PRIMARY_STATE_FINALIZED,
    ]


def test_graph_recorder_configured_after_its_sim_stores_the_sims_run_configuration(tmp_path):
    import rclpy
    from rclpy.context import Context
    from rclpy.executors import SingleThreadedExecutor

    from shimmy_ros.nodes.graph import graph_factories

    bag = tmp_path / "bag"
    context = Context()
    rclpy.init(
        args=["graph", "--ros-args", "-p", "autostart:=false", "-p", f"output_dir:={bag}"], context=context
    )
    executor = SingleThreadedExecutor(context=context)
    made = []

    def make_node(name):
        node = rclpy.create_node(name, context=context)
        executor.add_node(node)
        made.append(node)
        return node

    try:
        sim_factory, _, _, recorder_factory = graph_factories()
        sim, recorder = sim_factory(context), recorder_factory(context)
        for node in (sim, recorder):
            executor.add_node(node)
            made.append(node)
        sim_manager = Manager(make_node, executor, "/shimmy_sim")
        recorder_manager = Manager(make_node, executor, "/shimmy_recorder")
        assert sim_manager.state() == recorder_manager.state() == "unconfigured"
        # set after both were constructed: the bag has what the sim was configured with
        sim_manager.set("params.caster_length", 0.3)
        for manager in (sim_manager, recorder_manager):
            assert manager.change(Transition.TRANSITION_CONFIGURE)
        for manager in (sim_manager, recorder_manager):
            assert manager.change(Transition.TRANSITION_ACTIVATE)
        assert spin_until(executor, lambda: recorder.message_counts.get("/caster/state", 0) > 10)
        assert recorder_manager.change(Transition.TRANSITION_DEACTIVATE)
        assert recorder_manager.change(Transition.TRANSITION_CLEANUP)  # closes the bag
        stored = read_bag(bag).run_config
        assert stored["model"] == sim.model_name and stored["parameters"] == sim.model.params
        assert stored["parameters"]["caster_length"] == pytest.approx(0.3)
        assert stored["sim"]["clock_origin_ns"] == sim.clock_origin_ns
    finally:
        for node in made:
            executor.remove_node(node)
            node.destroy_node()
        executor.shutdown(timeout_sec=2.0)
        rclpy.try_shutdown(context=context)


def test_a_destroyed_managed_node_leaves_the_graph(make_node, executor, ros_context, tmp_path):
    watcher = make_node("watcher")
    recorder = RecorderNode(
        context=ros_context, parameter_overrides=[Parameter("output_dir", value=str(tmp_path / "b"))]
    )

    def listed() -> bool:
        return ("shimmy_recorder", "/") in watcher.get_node_names_and_namespaces()

    assert spin_until(executor, listed)
    recorder.destroy_node()  # still referenced: only the destruction can take it off the graph
    assert spin_until(executor, lambda: not listed())
    assert recorder.writer.closed


def test_a_transition_the_state_does_not_offer_is_answered_with_failure(make_node, executor):
    # rclpy's own ~/change_state raised inside its callback for these and never answered (a manager
    # waiting on it hung); the node answers success = false at once and stays where it was.
    make_node(SimNode, parameter_overrides=[MANUAL])
    manager = Manager(make_node, executor, "/shimmy_sim")
    for transition in (Transition.TRANSITION_ACTIVATE, Transition.TRANSITION_DEACTIVATE):
        request = ChangeState.Request(transition=Transition(id=transition))
        assert not spin_until_future(executor, manager.change_client.call_async(request), 5.0).success
    by_label = ChangeState.Request(transition=Transition(label="activate"))
    assert not spin_until_future(executor, manager.change_client.call_async(by_label), 5.0).success
    assert manager.state() == "unconfigured"
    assert manager.change(Transition.TRANSITION_CONFIGURE)
    by_label = ChangeState.Request(transition=Transition(label="activate"))
    assert spin_until_future(executor, manager.change_client.call_async(by_label), 5.0).success
    assert manager.state() == "active"


def test_destroying_a_managed_node_twice_is_harmless(make_node, executor):
    # A test (or a stack) destroys a node itself and the harness destroys what it made afterwards:
    # the second call must not touch the state machine the first one released.
    probe = make_node("probe")
    sim = make_node(SimNode)
    executor.remove_node(sim)
    sim.destroy_node()
    sim.destroy_node()  # before, a segmentation fault here
    assert spin_until(executor, lambda: "shimmy_sim" not in probe.get_node_names(), timeout=10.0)
