"""Model parameters given at start-up are what the sim steps, reports and records.

The check is physical: the shopping trolley (takacs2005_trolley, rigid caster on an elastic king pin) is
linearly stable for caster lengths above l_cr = 0.04603 m at any speed and unstable below (thesis ch. 4).
Each path of giving start-up parameters (parameter_overrides in-process, ``-p`` and ``--params-file`` on
a sim_node process, ``-p`` on the graph) sets the caster length on either side of l_cr together with a
towing speed different from the set's 5 m/s; the test measures the growth rate of the caster angle that
arrives on ``caster/state`` after a reset to a small initial angle. Linear roots at 4 m/s (shimmy
stability): l = 0.03 m grows at +2.57 1/s, l = 0.06 m decays at -0.60 1/s; the set's own l = 0.05 m
would decay at a different rate, and the set's 5 m/s gives other rates again.
"""

import json
import signal

import numpy as np
import pytest
import yaml
from conftest import spin_until, spin_until_future, start_node_process, stop_process
from diagnostic_msgs.msg import DiagnosticArray
from rclpy.parameter import Parameter
from rclpy.qos import QoSProfile
from sensor_msgs.msg import JointState
from std_srvs.srv import Trigger

from shimmy_ros.bag.reader import read_bag
from shimmy_ros.nodes.recorder_node import RecorderNode
from shimmy_ros.nodes.runner import NodeConfigError
from shimmy_ros.nodes.sim_node import SimNode

UNSTABLE_LENGTH_M, STABLE_LENGTH_M = 0.03, 0.06  # either side of l_cr = 0.04603 m
SPEED_MPS = 4.0
INITIAL_ANGLE_RAD = 0.002  # small: the growth over the window stays in the linear range (< 0.1 rad)
WINDOW_S = 1.5  # simulated seconds after the reset over which the growth rate is measured
CHUNK_S = 0.3  # about two periods of the 7.7 Hz shimmy: one envelope sample per chunk
# Bounds on the measured envelope growth rate [1/s]: the linear roots are +2.57 and -0.60 and the
# chunked-maximum estimate measures +2.56 and -0.56 (it depends on simulated time only, not on load),
# so these bounds separate the two sides of l_cr with room.
GROWS_ABOVE, DECAYS_BELOW = 1.0, -0.2
STARTUP = {
    "model": "rigid_caster",
    "parameter_set": "takacs2005_trolley",
    "publish_rate": 100.0,
    "publish_clock": False,
    "initial_caster_angle": INITIAL_ANGLE_RAD,
}


class StateProbe:
    """Collect (stamp [ns], caster angle [rad]) from caster/state and the sim's diagnostics values."""

    def __init__(self, node):
        self.node = node
        self.samples: list[tuple[int, float]] = []
        self.diagnostics: list[dict[str, str]] = []
        node.create_subscription(JointState, "caster/state", self._on_state, QoSProfile(depth=1000))
        node.create_subscription(DiagnosticArray, "/diagnostics", self._on_diag, 10)
        self.reset_client = node.create_client(Trigger, "shimmy_sim/reset")

    def _on_state(self, msg):
        i = list(msg.name).index("caster")
        self.samples.append(
            (msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec, msg.position[i])
        )

    def _on_diag(self, msg):
        for status in msg.status:
            if status.name.endswith("shimmy_sim: simulation"):
                self.diagnostics.append({kv.key: kv.value for kv in status.values})

    def growth_rate_after_reset(self, executor) -> float:
        """Reset the sim to its initial state, then return the envelope growth rate [1/s] on the wire."""
        assert spin_until(executor, lambda: len(self.samples) > 10, timeout=30.0), "no caster/state arrived"
        assert self.reset_client.wait_for_service(timeout_sec=10.0)
        spin_until_future(executor, self.reset_client.call_async(Trigger.Request()))
        start = len(self.samples)
        # The first states after the response may still be from before the reset: skip 0.1 s.
        assert spin_until(executor, lambda: self._span_s(start) >= WINDOW_S + 0.1, timeout=30.0)
        stamps = np.array([s for s, _ in self.samples[start:]], dtype=np.int64)
        angles = np.array([a for _, a in self.samples[start:]])
        t = (stamps - stamps[0]) * 1e-9
        keep = (t >= 0.1) & (t < WINDOW_S + 0.1)
        t, angles = t[keep] - 0.1, angles[keep]
        chunks = np.floor(t / CHUNK_S).astype(int)
        env = np.array([np.max(np.abs(angles[chunks == c])) for c in range(int(WINDOW_S / CHUNK_S))])
        centres = (np.arange(env.size) + 0.5) * CHUNK_S
        return float(np.polyfit(centres, np.log(env), 1)[0])

    def _span_s(self, start: int) -> float:
        if len(self.samples) - start < 2:
            return 0.0
        return (self.samples[-1][0] - self.samples[start][0]) * 1e-9


def assert_side_of_boundary(rate: float, length: float) -> None:
    if length < 0.04603:
        assert rate > GROWS_ABOVE, f"l = {length} m should grow (root +2.57 1/s), measured {rate:.3f} 1/s"
    else:
        assert rate < DECAYS_BELOW, f"l = {length} m should decay (root -0.60 1/s), measured {rate:.3f} 1/s"


@pytest.mark.parametrize("length", [UNSTABLE_LENGTH_M, STABLE_LENGTH_M])
def test_parameter_overrides_in_process_reach_the_physics_diagnostics_and_bag(
    length, make_node, executor, tmp_path
):
    overrides = {**STARTUP, "params.caster_length": length, "params.towing_speed": SPEED_MPS}
    sim = make_node(SimNode, parameter_overrides=[Parameter(k, value=v) for k, v in overrides.items()])
    recorder = make_node(
        RecorderNode,
        parameter_overrides=[Parameter("output_dir", value=str(tmp_path / "bag"))],
        run_config=sim.run_config,
    )
    probe = StateProbe(make_node("probe"))
    assert_side_of_boundary(probe.growth_rate_after_reset(executor), length)
    assert spin_until(executor, lambda: probe.diagnostics, timeout=5.0)
    assert float(probe.diagnostics[-1]["towing_speed_mps"]) == pytest.approx(SPEED_MPS)
    executor.remove_node(recorder)
    recorder.destroy_node()  # finalises the bag
    stored = read_bag(tmp_path / "bag").run_config["parameters"]
    assert stored["caster_length"] == pytest.approx(length)
    assert stored["towing_speed"] == pytest.approx(SPEED_MPS)


def _sim_process(*ros_args: str):
    return start_node_process("shimmy_ros.nodes.sim_node", "--ros-args", *ros_args)


def _finish(proc) -> str:
    status, err, _ = stop_process(proc, signal.SIGINT)
    assert status == 0, err
    return err


@pytest.mark.parametrize("length", [UNSTABLE_LENGTH_M, STABLE_LENGTH_M])
def test_dash_p_on_a_sim_node_process_reaches_the_physics(length, make_node, executor):
    args = [
        a for k, v in STARTUP.items() for a in ("-p", f"{k}:={str(v).lower() if isinstance(v, bool) else v}")
    ]
    proc = _sim_process(
        *args, "-p", f"params.caster_length:={length}", "-p", f"params.towing_speed:={SPEED_MPS}"
    )
    try:
        probe = StateProbe(make_node("probe"))
        assert_side_of_boundary(probe.growth_rate_after_reset(executor), length)
        assert spin_until(executor, lambda: probe.diagnostics, timeout=5.0)
        assert float(probe.diagnostics[-1]["towing_speed_mps"]) == pytest.approx(SPEED_MPS)
    finally:
        _finish(proc)


@pytest.mark.parametrize("length", [UNSTABLE_LENGTH_M, STABLE_LENGTH_M])
def test_params_file_on_a_sim_node_process_reaches_the_physics(length, make_node, executor, tmp_path):
    # Model parameters nested under `params:`, as a user writes them in a stack's params file.
    values = {**STARTUP, "params": {"caster_length": length, "towing_speed": SPEED_MPS}}
    path = tmp_path / "sim.yaml"
    path.write_text(yaml.safe_dump({"shimmy_sim": {"ros__parameters": values}}))
    proc = _sim_process("--params-file", str(path))
    try:
        probe = StateProbe(make_node("probe"))
        assert_side_of_boundary(probe.growth_rate_after_reset(executor), length)
        assert spin_until(executor, lambda: probe.diagnostics, timeout=5.0)
        assert float(probe.diagnostics[-1]["towing_speed_mps"]) == pytest.approx(SPEED_MPS)
    finally:
        _finish(proc)


def test_dash_p_on_the_graph_is_what_its_bag_records(make_node, executor, tmp_path):
    bag = tmp_path / "bag"
    proc = start_node_process(
        "shimmy_ros.nodes.graph",
        "--ros-args",
        "-p", f"params.caster_length:={UNSTABLE_LENGTH_M}",
        "-p", f"params.towing_speed:={SPEED_MPS}",
        "-p", f"initial_caster_angle:={INITIAL_ANGLE_RAD}",
        "-p", f"output_dir:={bag}",
    )  # fmt: skip
    err = ""
    try:
        probe = StateProbe(make_node("probe"))
        assert_side_of_boundary(probe.growth_rate_after_reset(executor), UNSTABLE_LENGTH_M)
    finally:
        err = _finish(proc)
    # One start-up line per node says what it runs and what it waits for.
    assert "stepping rigid_caster (takacs2005_trolley) at 500 Hz" in err
    assert f"towing speed {SPEED_MPS:g} m/s" in err
    assert "damper mode off" in err and "answering /caster/state" in err
    assert "monitoring joint 'caster' of /caster/state" in err
    assert f"into {bag}" in err
    stored = read_bag(bag).run_config
    assert stored["parameters"]["caster_length"] == pytest.approx(UNSTABLE_LENGTH_M)
    assert stored["parameters"]["towing_speed"] == pytest.approx(SPEED_MPS)
    json.dumps(stored)  # the stored configuration is plain JSON


@pytest.mark.parametrize(
    "args, reason",
    [
        (["-p", "params.caster_length:=-0.1"], "caster_length' = -0.1 m is outside the allowed range"),
        (["-p", "params.caster_lenght:=0.3"], "has no parameter params.caster_lenght"),
        (["-p", "params.caster_length:=1"], "must be of type float"),
        (["-p", "model:=brush_sliding", "-p", "parameter_set:=beregi_table1",
          "-p", "params.patch_nodes:=2.0"], "params.patch_nodes"),
    ],
    ids=["infinite-bound range", "misspelt name", "integer for a double", "finite-bound range"],
)  # fmt: skip
def test_bad_start_up_model_parameter_ends_the_process_with_status_2_and_the_reason(args, reason):
    proc = _sim_process(*args)
    try:
        _, err = proc.communicate(timeout=30)
    finally:
        proc.kill()
    assert proc.returncode == 2, err
    assert reason in err
    assert "Traceback" not in err


def test_bad_start_up_model_parameter_in_process_raises_with_the_reason(ros_context):
    with pytest.raises(NodeConfigError, match=r"caster_length' = -0.1 m is outside"):
        SimNode(context=ros_context, parameter_overrides=[Parameter("params.caster_length", value=-0.1)])
