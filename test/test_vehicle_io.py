"""A vehicle's inputs and outputs: speed message types, joint names and frames, state QoS, params files.

The physics check: the sim's towing speed is the model's parameter, so a speed sent as Twist or
Odometry must give the same ``towing_speed_mps`` on the wire and the same caster trajectory as the
TwistStamped one, and the trajectory the core model gives at that speed. The trolley (rigid_caster,
takacs2005_trolley) publishes its whole state (angle, rate, king-pin displacement), so a state on the
wire stepped one period by the core model must give the next state on the wire: that tells which
parameters the sim steps with.
"""

from __future__ import annotations

import math
import signal

import numpy as np
import pytest
import yaml
from conftest import REPO_ROOT, spin_until, start_node_process, stop_process
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import WrenchStamped
from nav_msgs.msg import Odometry
from rclpy.parameter import Parameter
from rclpy.qos import QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import JointState

from shimmy_ros.control.laws import load_schedule
from shimmy_ros.integrate.settings import SimSettings
from shimmy_ros.models import create_model
from shimmy_ros.nodes.damper_node import DamperNode
from shimmy_ros.nodes.monitor_node import MonitorNode
from shimmy_ros.nodes.recorder_node import RecorderNode
from shimmy_ros.nodes.runner import NodeConfigError
from shimmy_ros.nodes.sim_node import SimNode
from shimmy_ros.nodes.vehicle_io import SPEED_MSG_TYPES, speed_message

PARAMS_DIR = REPO_ROOT / "config" / "params"
VEHICLE_FILE = PARAMS_DIR / "vehicle_nose_gear.yaml"
FROZEN = 1e-9  # real_time_factor at which no period falls due during a test
PERIOD_NS = 10_000_000  # 100 Hz
# One period of the trolley stepped by the sim and by the core model: the same compiled RK4 on the same
# doubles (measured: equal to the last bit); parameters off by the tested change differ by > 1e-6.
SAME_STATE = 1e-10


def params(**values):
    return [Parameter(k, value=v) for k, v in values.items()]


def _ns(stamp) -> int:
    return stamp.sec * 1_000_000_000 + stamp.nanosec


class Wire:
    """A probe's view of one sim: states (by stamp), wrenches, commands, the sim's diagnostics values."""

    def __init__(self, node, ns: str = "", reliability=ReliabilityPolicy.RELIABLE):
        qos = QoSProfile(depth=5000, reliability=reliability)
        self.states: list[JointState] = []
        self.wrenches: list[WrenchStamped] = []
        self.commands: list[WrenchStamped] = []
        self.diagnostics: list[dict[str, str]] = []
        self.ns = ns
        node.create_subscription(JointState, f"{ns}/caster/state", self.states.append, qos)
        node.create_subscription(WrenchStamped, f"{ns}/caster/tyre_wrench", self.wrenches.append, qos)
        node.create_subscription(WrenchStamped, f"{ns}/damper/torque_command", self.commands.append, 1000)
        node.create_subscription(DiagnosticArray, "/diagnostics", self._on_diag, 50)

    def _on_diag(self, msg):
        for status in msg.status:
            if status.name == f"{self.ns}/shimmy_sim: simulation":
                self.diagnostics.append({kv.key: kv.value for kv in status.values})

    def reports_speed(self, speed: float) -> bool:
        return bool(self.diagnostics) and math.isclose(float(self.diagnostics[-1]["towing_speed_mps"]), speed)


def core_trajectory(parameters: dict, initial_angle: float, periods: int) -> np.ndarray:
    """Return the trolley's public state after each of ``periods`` 100 Hz periods, stepped as the sim does."""
    model = create_model("rigid_caster", "takacs2005_trolley", parameters)
    dt, steps = SimSettings(publish_rate=100.0).stepping(model.default_time_step)
    x = model.initial_state(caster_angle=initial_angle)
    out = []
    for _ in range(periods):
        x = model.advance(x, dt, steps, 0.0)
        out.append(np.array(x, dtype=float))
    return np.array(out)


def trolley_next_state_error(states: list[JointState], parameters: dict) -> tuple[float, int]:
    """Return the largest difference between a state on the wire and the core model's step of the one before.

    The difference [rad, rad/s, m] is taken over pairs of consecutive stamps; return it and the pairs.
    """
    model = create_model("rigid_caster", "takacs2005_trolley", parameters)
    dt, steps = SimSettings(publish_rate=100.0).stepping(model.default_time_step)
    worst, pairs = 0.0, 0
    for before, after in zip(states, states[1:], strict=False):
        if _ns(after.header.stamp) - _ns(before.header.stamp) != PERIOD_NS:
            continue
        x = np.array([before.position[0], before.velocity[0], before.position[1]])
        stepped = model.advance(x, dt, steps, 0.0)
        wire = np.array([after.position[0], after.velocity[0], after.position[1]])
        worst = max(worst, float(np.max(np.abs(stepped - wire))))
        pairs += 1
    return worst, pairs


SIM_FAST = {"publish_rate": 100.0, "publish_clock": False, "qos_depth": 5000}


def test_twist_and_odometry_drive_the_sim_exactly_as_twist_stamped(make_node, executor):
    speed, angle, periods = 3.0, 0.05, 150
    sims = {
        t: make_node(
            SimNode,
            namespace=t.lower(),
            parameter_overrides=params(
                **SIM_FAST, speed_msg_type=t, real_time_factor=FROZEN, initial_caster_angle=angle
            ),
        )
        for t in SPEED_MSG_TYPES
    }
    probe = make_node("probe")
    wires = {t: Wire(probe, f"/{t.lower()}") for t in sims}
    pubs = {t: probe.create_publisher(SPEED_MSG_TYPES[t], f"/{t.lower()}/towing/velocity", 10) for t in sims}
    assert spin_until(executor, lambda: all(p.get_subscription_count() >= 1 for p in pubs.values()))
    for t, pub in pubs.items():
        pub.publish(speed_message(t, speed))
    # the model's speed, and what the sim says on the wire
    assert spin_until(executor, lambda: all(w.reports_speed(speed) for w in wires.values()), timeout=10.0)
    for sim in sims.values():
        assert float(sim.model.p["towing_speed"]) == pytest.approx(speed)
        assert sim.stepper.period_count == 0  # frozen: every sim starts stepping from its initial state
    for sim in sims.values():  # 5 x real time: 1.5 s of simulated time in 0.3 s
        sim.set_parameters(params(real_time_factor=5.0))
    assert spin_until(executor, lambda: all(len(w.states) >= periods for w in wires.values()), timeout=20.0)
    for sim in sims.values():
        sim.set_parameters(params(real_time_factor=FROZEN))
    expected = core_trajectory({"towing_speed": speed}, angle, periods)
    at_set_speed = core_trajectory({}, angle, periods)  # the set's 5 m/s: what no input would give
    assert np.max(np.abs(expected[:, 0] - at_set_speed[:, 0])) > 1e-3
    for t, wire in wires.items():
        states = wire.states[:periods]
        steps = [(_ns(s.header.stamp) - sims[t].clock_origin_ns) // PERIOD_NS for s in states]
        assert steps == list(range(1, periods + 1)), t  # none lost, from the first period on
        on_wire = np.array([[s.position[0], s.velocity[0], s.position[1]] for s in states])
        np.testing.assert_allclose(on_wire, expected, rtol=0, atol=SAME_STATE, err_msg=t)


def test_damper_follows_the_odometry_speed(make_node, executor):
    schedule_file = "takacs2005_trolley.yaml"
    damper = make_node(
        DamperNode,
        parameter_overrides=params(
            mode="scheduled", schedule_file=schedule_file, speed_msg_type="Odometry", watchdog_timeout=1.0
        ),
    )
    probe = make_node("probe")
    commands, diagnostics = [], []
    probe.create_subscription(WrenchStamped, "damper/torque_command", commands.append, 100)
    probe.create_subscription(
        DiagnosticArray,
        "/diagnostics",
        lambda m: diagnostics.extend(
            {kv.key: kv.value for kv in s.values} for s in m.status if "damper" in s.name
        ),
        50,
    )
    odom = probe.create_publisher(Odometry, "towing/velocity", 10)
    states = probe.create_publisher(JointState, "caster/state", 10)
    assert spin_until(executor, lambda: odom.get_subscription_count() and states.get_subscription_count())
    speed, rate = 6.5, 0.2  # m/s, between two rows of the schedule; rad/s
    odom.publish(speed_message("Odometry", speed))
    assert spin_until(executor, lambda: damper.speed == pytest.approx(speed))
    state = JointState(name=["caster"], position=[0.01], velocity=[rate], effort=[0.0])
    state.header.stamp = probe.get_clock().now().to_msg()  # every command answering it carries it
    damping = load_schedule(schedule_file).damping_at(speed)
    assert damping != pytest.approx(load_schedule(schedule_file).damping_at(1.0))  # the default speed's
    probe.create_timer(0.02, lambda: states.publish(state))
    answers = lambda: [c for c in commands if _ns(c.header.stamp) == _ns(state.header.stamp)]  # noqa: E731
    assert spin_until(executor, lambda: len(answers()) >= 5)
    assert answers()[-1].wrench.torque.z == pytest.approx(-damping * rate, rel=1e-9)
    # a report after the first command (before it, no law has answered: damping nan)
    reported = lambda: diagnostics and diagnostics[-1]["damping_Nms_per_rad"] != "nan"  # noqa: E731
    assert spin_until(executor, reported, timeout=5.0)
    assert float(diagnostics[-1]["towing_speed_mps"]) == pytest.approx(speed)
    assert float(diagnostics[-1]["damping_Nms_per_rad"]) == pytest.approx(damping, rel=1e-5)


def test_joint_names_and_frames_arrive_and_the_damper_and_monitor_follow_the_named_joint(make_node, executor):
    naming = {"joint_name": "nose_caster", "joint_prefix": "nose_", "frame_id": "nose_gear"}
    make_node(
        SimNode,
        parameter_overrides=params(
            **SIM_FAST, **naming, wrench_frame_id="nose_contact", initial_caster_angle=0.005
        ),
    )
    c = 0.05  # N m s/rad; from 5 mrad the trolley (l = 0.05 m, 5 m/s: bistable) rings down
    damper = make_node(
        DamperNode,
        # slew and torque limits out of the way: every command is the law's answer to its state, also
        # if the loop's latency on a loaded machine lets the bistable trolley reach its cycle (a fresh
        # clone saw 218 rad/s, so the 10 N m limit cut the answer)
        parameter_overrides=params(
            mode="passive",
            passive_damping=c,
            joint_name="nose_caster",
            torque_rate_limit=1e6,
            torque_limit=1e6,
        ),
    )
    # another damper on the same states, looking for the default joint name: nothing to answer
    blind = make_node(
        DamperNode,
        parameter_overrides=params(mode="passive", passive_damping=c),
        cli_args=["--ros-args", "-r", "__node:=blind_damper", "-r", "damper/torque_command:=blind/command"],
    )
    # best effort on a reliable publisher: matches as well
    monitor = make_node(
        MonitorNode, parameter_overrides=params(joint_name="nose_caster", state_qos="sensor_data")
    )
    wire = Wire(make_node("probe"))

    def answered():  # (command, the state it answers): the watchdog's commands on a late state answer none
        by_stamp = {_ns(s.header.stamp): s for s in wire.states}
        return [
            (cmd, by_stamp[_ns(cmd.header.stamp)])
            for cmd in wire.commands
            if _ns(cmd.header.stamp) in by_stamp
        ]

    assert spin_until(executor, lambda: len(answered()) >= 50 and len(wire.wrenches) >= 5, timeout=15.0)
    state = wire.states[-1]
    assert list(state.name) == ["nose_caster", "nose_kingpin_lateral"]
    assert state.header.frame_id == "nose_gear"
    assert wire.wrenches[-1].header.frame_id == "nose_contact"
    # each command answers the state of its stamp with T = -c psi'
    for cmd, answered_state in answered():
        assert cmd.wrench.torque.z == pytest.approx(-c * answered_state.velocity[0], rel=1e-9, abs=1e-12)
    # the sim applies it: the caster joint's effort is the torque commanded
    assert any(abs(s.effort[0]) > 0 for s in wire.states[-20:])
    assert damper.rejected_states == 0 and damper.commands_sent >= 50
    assert blind.commands_sent == 0 and blind.rejected_states >= 50
    assert monitor.states_received >= 50 and monitor.malformed == 0


def test_sensor_data_states_reach_best_effort_subscribers_only(make_node, executor):
    probe = make_node("probe")
    best_effort = Wire(probe, reliability=ReliabilityPolicy.BEST_EFFORT)
    reliable = Wire(probe)
    sensor_monitor = make_node(MonitorNode, parameter_overrides=params(state_qos="sensor_data"))
    reliable_monitor = make_node(MonitorNode, cli_args=["--ros-args", "-r", "__node:=reliable_monitor"])
    make_node(SimNode, parameter_overrides=params(**SIM_FAST, state_qos="sensor_data"))
    window = lambda: len(best_effort.states) >= 100 and len(best_effort.wrenches) >= 10  # noqa: E731
    assert spin_until(executor, window, timeout=15.0)
    assert spin_until(executor, lambda: sensor_monitor.states_received >= 100, timeout=5.0)
    assert reliable.states == [] and reliable.wrenches == []
    assert reliable_monitor.states_received == 0


@pytest.mark.parametrize(
    ("node_cls", "parameter", "value"),
    [
        (SimNode, "speed_msg_type", "Imu"),
        (DamperNode, "speed_msg_type", "odom"),
        (MonitorNode, "state_qos", "best"),
    ],
)
def test_a_bad_speed_type_or_qos_refuses_start_up_with_the_choices(ros_context, node_cls, parameter, value):
    with pytest.raises(NodeConfigError, match=f"{parameter} must be one of .*not '{value}'"):
        node_cls(context=ros_context, parameter_overrides=params(**{parameter: value}))


def test_a_bad_state_qos_ends_a_monitor_process_with_status_2_and_the_reason():
    proc = start_node_process("shimmy_ros.nodes.monitor_node", "--ros-args", "-p", "state_qos:=best_effort")
    try:
        _, err = proc.communicate(timeout=30)
    finally:
        proc.kill()
    assert proc.returncode == 2, err
    assert "state_qos must be one of reliable, sensor_data, not 'best_effort'" in err
    assert "Traceback" not in err


def _flat(tree: dict, prefix: str = "") -> dict:
    out = {}
    for key, value in tree.items():
        if isinstance(value, dict):
            out.update(_flat(value, f"{prefix}{key}."))
        else:
            out[f"{prefix}{key}"] = value
    return out


@pytest.mark.parametrize(
    ("file_name", "node_cls"),
    [
        ("sim.yaml", SimNode),
        ("damper.yaml", DamperNode),
        ("monitor.yaml", MonitorNode),
        ("recorder.yaml", RecorderNode),
    ],
)
def test_each_params_file_loads_and_gives_every_parameter_its_default(
    ros_context, tmp_path, file_name, node_cls
):
    path = PARAMS_DIR / file_name
    section = next(iter(yaml.safe_load(path.read_text()).values()))["ros__parameters"]
    in_file = _flat(section)
    bag = ["-p", f"output_dir:={tmp_path / 'bag'}"] if node_cls is RecorderNode else []
    loaded = node_cls(context=ros_context, cli_args=["--ros-args", "--params-file", str(path), *bag])
    names = [n for n in loaded._parameters if n != "start_type_description_service"]
    declared = {n: loaded.get_parameter(n).value for n in names if not n.startswith("params.")}
    loaded.destroy_node()
    overrides = params(output_dir=str(tmp_path / "bag2")) if node_cls is RecorderNode else []
    default = node_cls(context=ros_context, parameter_overrides=overrides)
    defaults = {n: default.get_parameter(n).value for n in declared}
    default.destroy_node()
    assert sorted(in_file) == sorted(declared), "the file lists every parameter the node declares"
    for name, value in declared.items():
        if name == "output_dir":
            continue
        assert (
            value == pytest.approx(defaults[name]) if isinstance(value, float) else value == defaults[name]
        ), name


def test_sim_process_with_the_params_files_steps_their_values_and_reads_odometry(
    make_node, executor, tmp_path
):
    override = tmp_path / "trolley.yaml"
    given = {
        "caster_length": 0.03,
        "towing_speed": 4.0,
    }  # unstable side of l_cr = 0.046 m, not the set's 5 m/s
    override.write_text(
        yaml.safe_dump(
            {
                "/**/shimmy_sim": {
                    "ros__parameters": {
                        "params": given,
                        "initial_caster_angle": 0.001,  # grows at 2.57 1/s: still small after 5 s
                        "publish_rate": 100.0,
                        "publish_clock": False,
                    }
                }
            }
        )
    )
    proc = start_node_process(
        "shimmy_ros.nodes.sim_node",
        "--ros-args",
        "--params-file",
        str(PARAMS_DIR / "sim.yaml"),
        "--params-file",
        str(VEHICLE_FILE),
        "--params-file",
        str(override),
    )
    try:
        probe = make_node("probe")
        wire = Wire(probe, reliability=ReliabilityPolicy.BEST_EFFORT)  # the vehicle file's sensor_data
        odom = probe.create_publisher(Odometry, "towing/velocity", 10)
        assert spin_until(executor, lambda: len(wire.states) >= 30 and wire.diagnostics, timeout=20.0), (
            proc.args
        )
        assert wire.reports_speed(4.0)
        assert list(wire.states[-1].name) == ["nose_caster", "nose_kingpin_lateral"]
        assert wire.states[-1].header.frame_id == "nose_gear"
        error, pairs = trolley_next_state_error(wire.states, given)
        assert pairs >= 10 and error < SAME_STATE
        error_set_length, _ = trolley_next_state_error(wire.states, {"towing_speed": 4.0})
        assert error_set_length > 1e3 * SAME_STATE
        assert spin_until(executor, lambda: odom.get_subscription_count() >= 1)
        odom.publish(speed_message("Odometry", 2.5))
        assert spin_until(executor, lambda: wire.reports_speed(2.5), timeout=5.0)
        count = len(wire.states)
        assert spin_until(executor, lambda: len(wire.states) >= count + 30, timeout=5.0)
        # from a few states on: the ones in flight when the speed changed were stepped at 4 m/s
        error, pairs = trolley_next_state_error(wire.states[count + 5 :], {**given, "towing_speed": 2.5})
        assert pairs >= 10 and error < SAME_STATE
    finally:
        status, err, _ = stop_process(proc, signal.SIGINT)
    assert status == 0, err


def test_vehicle_example_monitor_on_joint_states_with_odometry(make_node, executor):
    remaps = ["-r", "caster/state:=/joint_states", "-r", "towing/velocity:=/odom"]
    vehicle = ["--ros-args", "--params-file", str(VEHICLE_FILE), *remaps]
    sim = make_node(SimNode, cli_args=vehicle)
    monitor = make_node(MonitorNode, cli_args=vehicle)
    damper = make_node(DamperNode, cli_args=vehicle)
    probe = make_node("probe")
    odom = probe.create_publisher(Odometry, "/odom", 10)
    assert spin_until(executor, lambda: odom.get_subscription_count() >= 3)
    odom.publish(speed_message("Odometry", 3.5))
    assert spin_until(
        executor, lambda: monitor.state is not None and monitor.speed == pytest.approx(3.5), timeout=15.0
    )
    assert float(sim.model.p["towing_speed"]) == pytest.approx(3.5)
    assert damper.speed == pytest.approx(3.5) and damper.commands_sent > 0 and damper.rejected_states == 0
    assert monitor.malformed == 0 and monitor.state.towing_speed == pytest.approx(3.5)
    assert monitor.lookup is not None and monitor.lookup.reason == ""


@pytest.mark.parametrize("speed_type", ["Odometry", "Twist"])
def test_the_recorder_records_a_speed_topic_of_another_type(make_node, executor, tmp_path, speed_type):
    # The recorder subscribes towing/velocity as TwistStamped before anything is published; a stack
    # publishing Odometry or Twist there must still end up in the bag, with its own type.
    import rclpy
    from rclpy.context import Context
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.serialization import deserialize_message

    from shimmy_ros.bag.reader import read_bag

    bag = tmp_path / "bag"
    recorder = make_node(RecorderNode, parameter_overrides=params(output_dir=str(bag), discovery_period=0.1))
    # The stack is another process on a vehicle: its own DDS participant (one participant refuses a
    # publisher of another type on a topic it already subscribes with TwistStamped).
    other = Context()
    rclpy.init(context=other)
    try:
        stack_executor = SingleThreadedExecutor(context=other)
        stack = rclpy.create_node("stack", context=other)
        stack_executor.add_node(stack)
        pub = stack.create_publisher(SPEED_MSG_TYPES[speed_type], "/towing/velocity", 10)

        def both(condition):
            stack_executor.spin_once(timeout_sec=0.0)
            return condition()

        assert spin_until(executor, lambda: both(lambda: pub.get_subscription_count() >= 1), timeout=10.0)
        speeds = [1.0, 2.0, 3.0]
        for speed in speeds:
            pub.publish(speed_message(speed_type, speed))
        recorded = lambda: recorder.message_counts.get("/towing/velocity", 0) >= 3  # noqa: E731
        assert spin_until(executor, lambda: both(recorded), timeout=10.0)
        stack_executor.remove_node(stack)
        stack.destroy_node()
        stack_executor.shutdown(timeout_sec=2.0)
    finally:
        rclpy.try_shutdown(context=other)
    executor.remove_node(recorder)
    recorder.destroy_node()  # closes the bag
    reader = read_bag(bag)
    got = [
        deserialize_message(m.data, SPEED_MSG_TYPES[speed_type])
        for m in reader.messages(["/towing/velocity"])
    ]
    assert [speed_message_value(m, speed_type) for m in got] == speeds


def speed_message_value(msg, type_name: str) -> float:
    twist = msg if type_name == "Twist" else msg.twist if type_name == "TwistStamped" else msg.twist.twist
    return twist.linear.x


def test_a_scenario_drives_a_sim_set_up_for_a_vehicle(tmp_path):
    # Odometry speed, a renamed caster joint and best-effort states on every node of the graph: the
    # scenario's speed profile and kick still reach the sim, and the driver still reads the caster.
    from shimmy_ros.nodes.scenario_driver import run_scenario
    from shimmy_ros.scenario import Scenario

    scenario = Scenario(
        name="vehicle",
        duration=2.0,
        model="rigid_caster",
        parameter_set="takacs2005_trolley",
        speed_profile=((0.0, 2.0), (1.0, 2.0), (1.2, 3.0)),
        impulses=((0.5, 5.0),),
    )
    vehicle = [
        "-p",
        "speed_msg_type:=Odometry",
        "-p",
        "joint_name:=nose_caster",
        "-p",
        "state_qos:=sensor_data",
    ]
    result, nodes = run_scenario(scenario, ros_args=["--ros-args", *vehicle], bag_dir=str(tmp_path / "bag"))
    assert result.status == 0
    sim, driver = nodes["sim"], nodes["driver"]
    assert sim.speed_msg_type == "Odometry" and sim.state_qos == "sensor_data"
    assert float(sim.model.p["towing_speed"]) == pytest.approx(3.0)  # the profile's last speed arrived
    assert [a["kick_rad_per_s"] for a in driver.applied] == [5.0]
    angles = np.array([a for _, a in driver.samples])
    assert angles.size > 500  # 2 s at 500 Hz, best effort on loopback
    assert np.max(np.abs(angles)) > 1e-3  # the kick moved the caster the driver reads by its new name
    from shimmy_ros.bag.reader import read_bag

    speed_topic = read_bag(tmp_path / "bag").topics["/towing/velocity"]  # recorded with the sim's type
    assert speed_topic.type_name == "nav_msgs/msg/Odometry" and speed_topic.message_count >= 2
