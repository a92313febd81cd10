"""What the nodes say about the graph they are in: a second /clock, a namesake, missing topics, bad names.

Each check reads what arrives on /diagnostics (or in a process's log), as a user integrating the
package would see it.
"""

import signal

import pytest
from conftest import spin_until, spin_until_future, start_node_process, stop_process
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from rcl_interfaces.msg import Parameter as ParameterMsg
from rcl_interfaces.msg import ParameterType, ParameterValue
from rcl_interfaces.srv import SetParameters
from rclpy.parameter import Parameter

from shimmy_ros.nodes.damper_node import DamperNode
from shimmy_ros.nodes.recorder_node import RecorderNode
from shimmy_ros.nodes.sim_node import SimNode

WARN = DiagnosticStatus.WARN


class DiagnosticsProbe:
    """Keep the newest status per name from /diagnostics."""

    def __init__(self, node):
        self.latest: dict[str, DiagnosticStatus] = {}
        node.create_subscription(DiagnosticArray, "/diagnostics", self._on, 50)

    def _on(self, msg):
        for status in msg.status:
            self.latest[status.name] = status

    def saying(self, name: str, text: str, level=WARN):
        """Return a predicate: the status ``name`` is at ``level`` and its message contains ``text``."""

        def check():
            s = self.latest.get(name)
            return s is not None and s.level == level and text in s.message

        return check


def sim_params(**values):
    return [Parameter(k, value=v) for k, v in {"publish_rate": 100.0, **values}.items()]


def test_two_sims_publishing_clock_warn_naming_each_other_in_diagnostics_and_log(make_node, executor):
    # As a user starts two casters without reading the README: two processes, both with /clock.
    args = ("--ros-args", "-p", "publish_rate:=100.0", "-r")
    procs = [
        start_node_process("shimmy_ros.nodes.sim_node", *args, f"__ns:={ns}") for ns in ("/front", "/rear")
    ]
    errs = []
    try:
        probe = DiagnosticsProbe(make_node("probe"))
        for me, other in (("/front", "/rear"), ("/rear", "/front")):
            said = probe.saying(
                f"{me}/shimmy_sim: simulation", f"/clock is also published by {other}/shimmy_sim"
            )
            assert spin_until(executor, said, timeout=20.0), probe.latest.get(f"{me}/shimmy_sim: simulation")
    finally:
        errs = [stop_process(p, signal.SIGINT)[1] for p in procs]
    assert "/clock is also published by /rear/shimmy_sim" in errs[0]
    assert "/clock is also published by /front/shimmy_sim" in errs[1]
    assert errs[0].count("/clock is also published") == 1  # logged once, not every second


def test_one_clock_source_gives_no_clock_warning(make_node, executor):
    front = make_node(SimNode, namespace="/front", parameter_overrides=sim_params())
    rear = make_node(SimNode, namespace="/rear", parameter_overrides=sim_params(publish_clock=False))
    probe = DiagnosticsProbe(make_node("probe"))
    names = ("/front/shimmy_sim: simulation", "/rear/shimmy_sim: simulation")
    # Two reports from each: the graph has been discovered by the time of the second.
    assert spin_until(executor, lambda: all(n in probe.latest for n in names), timeout=10.0)
    for name in names:
        probe.latest.pop(name)
    assert spin_until(executor, lambda: all(n in probe.latest for n in names), timeout=10.0)
    for name in names:
        assert probe.latest[name].level == DiagnosticStatus.OK, probe.latest[name].message
    assert front.extra_graph_warnings() == [] and rear.extra_graph_warnings() == []


def test_a_namesake_node_in_the_same_namespace_is_a_warning_with_its_name(make_node, executor):
    make_node(DamperNode)
    make_node(DamperNode)
    probe = DiagnosticsProbe(make_node("probe"))
    said = probe.saying("/shimmy_damper: damper", "2 nodes are named 'shimmy_damper' in namespace '/'")
    assert spin_until(executor, said, timeout=10.0), probe.latest.get("/shimmy_damper: damper")


def test_recorder_names_configured_topics_that_never_appear(make_node, executor, tmp_path):
    overrides = [
        Parameter("output_dir", value=str(tmp_path / "bag")),
        Parameter("topics", value=["caster/stat", "/nope", "/diagnostics"]),
        Parameter("topic_wait_timeout", value=1.0),
    ]
    recorder = make_node(RecorderNode, parameter_overrides=overrides)
    probe = DiagnosticsProbe(make_node("probe"))
    said = probe.saying(
        "/shimmy_recorder: recorder", "configured topics not seen after 1 s: /caster/stat, /nope"
    )
    assert spin_until(executor, said, timeout=10.0), probe.latest.get("/shimmy_recorder: recorder")
    message = probe.latest["/shimmy_recorder: recorder"].message
    assert "/diagnostics" not in message.split("not seen")[1]  # it has a publisher (the recorder itself)
    assert recorder.topics_not_seen() == ["/caster/stat", "/nope"]


def test_recorder_with_its_default_topics_does_not_warn_about_optional_inputs(make_node, executor, tmp_path):
    make_node(SimNode, parameter_overrides=sim_params())
    recorder = make_node(
        RecorderNode,
        parameter_overrides=[
            Parameter("output_dir", value=str(tmp_path / "bag")),
            Parameter("topic_wait_timeout", value=0.5),
        ],
    )
    probe = DiagnosticsProbe(make_node("probe"))
    name = "/shimmy_recorder: recorder"
    assert spin_until(executor, lambda: name in probe.latest and recorder.message_counts, timeout=10.0)
    probe.latest.pop(name)
    assert spin_until(executor, lambda: name in probe.latest, timeout=5.0)
    status = probe.latest[name]
    assert status.level == DiagnosticStatus.OK, status.message
    not_seen = {kv.key: kv.value for kv in status.values}["topics_not_seen"]
    assert "/caster/kick" in not_seen and "/caster/state" not in not_seen


@pytest.mark.parametrize("node_class", [SimNode, DamperNode])
def test_setting_an_undeclared_parameter_is_refused_naming_it(node_class, make_node, executor):
    node = make_node(node_class, parameter_overrides=sim_params() if node_class is SimNode else [])
    client = make_node("client").create_client(
        SetParameters, f"{node.get_fully_qualified_name()}/set_parameters"
    )
    assert client.wait_for_service(timeout_sec=10.0)
    value = ParameterValue(type=ParameterType.PARAMETER_DOUBLE, double_value=1.0)
    request = SetParameters.Request(parameters=[ParameterMsg(name="params.nope", value=value)])
    result = spin_until_future(executor, client.call_async(request)).results[0]
    assert not result.successful
    assert "'params.nope'" in result.reason and node.get_fully_qualified_name() in result.reason
