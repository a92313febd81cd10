"""Every node starts on a fresh context, is discoverable by name, and shuts down cleanly."""

import pytest
from conftest import spin_until
from rclpy.parameter import Parameter
from sensor_msgs.msg import JointState

from shimmy_ros.bag.reader import read_bag
from shimmy_ros.nodes.damper_node import DamperNode
from shimmy_ros.nodes.graph import GRAPH_NODES, run_graph
from shimmy_ros.nodes.monitor_node import MonitorNode
from shimmy_ros.nodes.recorder_node import RecorderNode
from shimmy_ros.nodes.sim_node import SimNode


@pytest.mark.parametrize("node_cls", [SimNode, MonitorNode, DamperNode, RecorderNode])
def test_node_is_discoverable_by_name(make_node, executor, node_cls, tmp_path):
    overrides = [Parameter("output_dir", value=str(tmp_path / "bag"))] if node_cls is RecorderNode else []
    node = make_node(node_cls, parameter_overrides=overrides)
    probe = make_node("probe")
    name = node.get_name()

    def seen():
        return (name, "/") in probe.get_node_names_and_namespaces()

    assert spin_until(executor, seen, timeout=10.0), f"{name} not discovered"


def test_sim_node_publishes_state_to_a_subscriber(make_node, executor):
    make_node(SimNode)
    probe = make_node("probe")
    received = []
    probe.create_subscription(JointState, "caster/state", received.append, 10)
    assert spin_until(executor, lambda: len(received) >= 20, timeout=10.0)
    assert received[0].name == ["caster", "kingpin_lateral"]
    assert len(received[-1].position) == 2 and len(received[-1].effort) == 2


def test_graph_runs_in_one_process_and_returns_its_nodes(tmp_path):
    bag = tmp_path / "bag"
    result = run_graph(args=["graph", "--ros-args", "-p", f"output_dir:={bag}"], duration=1.0)
    assert result.status == 0
    assert [type(n) for n in result.nodes] == list(GRAPH_NODES)
    assert result.names == ["/shimmy_sim", "/shimmy_monitor", "/shimmy_damper", "/shimmy_recorder"]
    sim, monitor, damper, recorder = result.nodes
    print(
        f"\nTIMING graph 1 s: sim {sim.published}, monitor {monitor.states_received}, "
        f"damper {damper.commands_sent}, recorder {recorder.received}"
    )
    assert sim.published > 100  # 500 Hz for 1 s, allowing for start-up
    assert monitor.states_received > 0 and damper.commands_sent > 0 and recorder.received > 0
    # The graph's recorder finalised its bag on shutdown, with the sim's configuration in it.
    recorded = read_bag(bag)
    assert recorded.topics["/caster/state"].message_count == recorder.message_counts["/caster/state"] > 100
    assert (
        recorded.run_config["model"] == sim.model_name
        and recorded.run_config["parameters"] == sim.model.params
    )
