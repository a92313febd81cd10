"""A vehicle's stack as processes on the vehicle params file, no sim: parameters and laws on the wire.

As an integrator runs them (``config/params/vehicle_nose_gear.yaml`` and its remaps): the vehicle is
a probe here, publishing the caster joint ``nose_caster`` in ``/joint_states`` and nav_msgs/Odometry on
``/odom`` at the trolley's speed, and watching ``/diagnostics`` and the damper's commands. Two
monitors judge the same wire, one at the file's caster length and one given ``-p
params.caster_length:=0.03`` (linearly unstable on the trolley's map), with the damper beside the
second. The start-up checks (misspelt, out-of-range and unfollowed parameters, an empty active law)
are processes that must end at once with one line naming the parameter, started side by side.
"""

from __future__ import annotations

import math
import subprocess
import time

import yaml
from builtin_interfaces.msg import Time
from conftest import REPO_ROOT, spin_until, start_node_process
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from geometry_msgs.msg import WrenchStamped
from nav_msgs.msg import Odometry
from sensor_msgs.msg import JointState
from test_monitor_processes import _stop_all

from shimmy_ros.control.laws import load_gains
from shimmy_ros.maps.lookup import MapLookup
from shimmy_ros.models import create_model

OK, WARN, ERROR = (int(x[0]) for x in (DiagnosticStatus.OK, DiagnosticStatus.WARN, DiagnosticStatus.ERROR))
PARAMS_DIR = REPO_ROOT / "config" / "params"
VEHICLE_FILE = PARAMS_DIR / "vehicle_nose_gear.yaml"
REMAPS = ("-r", "caster/state:=/joint_states", "-r", "towing/velocity:=/odom")
# parameters ROS itself gives a node: never refused as unknown
ROS_OWN = (
    "-p", "use_sim_time:=false", "-p", "start_type_description_service:=true",
    "-p", "qos_overrides./odom.subscription.depth:=10",
)  # fmt: skip
SPEED_M_S = 5.0  # the trolley's (its set's towing speed)
UNSTABLE_LENGTH_M = 0.03  # below l_cr = 0.046 m: linearly unstable on the trolley's map
RATE_RAD_S = 0.2  # the probe's caster rate, at angle 0: the torque of every law is -c * rate
STATE_PERIOD_NS = 10_000_000  # 100 Hz, the file's joint_states rate
DAMPER_TOPIC = "/veh_unstable/damper/torque_command"
# Start-up on two cores shared with other tests: imports, the map, discovery; measured 4-9 s (TIMING)
STARTUP_TIMEOUT_S = 60.0


def _vehicle(module: str, ns: str, *extra: str) -> subprocess.Popen:
    args = ("--ros-args", "-r", f"__ns:={ns}", "--params-file", str(VEHICLE_FILE), *REMAPS, *ROS_OWN, *extra)
    return start_node_process(f"shimmy_ros.nodes.{module}", *args)


def _ns(stamp) -> int:
    return stamp.sec * 1_000_000_000 + stamp.nanosec


class Vehicle:
    """The probe: the vehicle's joint_states and odometry, and what comes back on the wire."""

    def __init__(self, node):
        self.node = node
        self.statuses: dict[str, list[tuple[int, str, dict[str, str]]]] = {}
        self.commands: list[tuple[int, float, float]] = []  # (stamp [ns], torque [N m], arrival [s])
        self.stamps: list[int] = []  # [ns] of the states published
        self.publishing = False  # until every process is discovered: none misses the first answers
        # a paused sim's clock, or a vehicle's clock far from the damper's: stamps an hour behind
        self._origin_ns = time.time_ns() - 3600 * 1_000_000_000
        self._states = node.create_publisher(JointState, "/joint_states", 10)
        self._odom = node.create_publisher(Odometry, "/odom", 10)
        node.create_subscription(DiagnosticArray, "/diagnostics", self._on_diag, 100)
        node.create_subscription(WrenchStamped, DAMPER_TOPIC, self._on_command, 1000)
        node.create_timer(STATE_PERIOD_NS / 1e9, self._publish_state)
        node.create_timer(0.05, self._publish_odom)

    def _publish_state(self) -> None:
        if not self.publishing:
            return
        ns = self.stamps[-1] + STATE_PERIOD_NS if self.stamps else self._origin_ns
        msg = JointState(name=["nose_kingpin_lateral", "nose_caster"])
        msg.header.stamp = Time(sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000)
        msg.position, msg.velocity, msg.effort = [0.0, 0.0], [0.0, RATE_RAD_S], [0.0, 0.0]
        self._states.publish(msg)
        self.stamps.append(ns)

    def _publish_odom(self) -> None:
        msg = Odometry()
        msg.twist.twist.linear.x = SPEED_M_S
        self._odom.publish(msg)

    def _on_diag(self, msg: DiagnosticArray) -> None:
        for s in msg.status:
            values = {kv.key: kv.value for kv in s.values}
            self.statuses.setdefault(s.name, []).append((s.level[0], s.message, values))

    def _on_command(self, msg: WrenchStamped) -> None:
        self.commands.append((_ns(msg.header.stamp), msg.wrench.torque.z, time.monotonic()))

    def status(self, name: str, level: int, *, rule: str = "", text: str = ""):
        """Return the first status of ``name`` at ``level``, its rules starting ``rule``, saying ``text``."""
        for lv, message, values in self.statuses.get(name, []):
            if lv == level and values.get("rules", "").startswith(rule) and text in message:
                return lv, message, values
        return None


def test_vehicle_stack_judges_its_own_caster_length_and_auto_damps_with_the_rule_and_the_states_stamps(
    make_package_node, package_executor
):
    file = yaml.safe_load(VEHICLE_FILE.read_text())
    monitor_file = file["/**/shimmy_monitor"]["ros__parameters"]
    damper_file = file["/**/shimmy_damper"]["ros__parameters"]
    model, pset = monitor_file["model"], monitor_file["parameter_set"]
    file_length = monitor_file["params"]["caster_length"]
    assert damper_file["params"]["caster_length"] == file_length and damper_file["mode"] == "auto"

    def map_answer(length: float) -> dict:
        parameters = {k: float(v) for k, v in create_model(model, pset, {"caster_length": length}).p.items()}
        return MapLookup(model, pset, parameters).answer(towing_speed=SPEED_M_S)

    at_file, at_unstable = map_answer(file_length), map_answer(UNSTABLE_LENGTH_M)
    assert at_file["linearly_stable"] and at_file["region"] == "bistable"  # a WARN there
    assert not at_unstable["linearly_stable"]
    kp, kd = load_gains(damper_file["gains_file"]).gains_at(SPEED_M_S)
    assert kd > 0  # the active law at the probe's state (angle 0): T = -kd * rate

    unstable = ("-p", f"params.caster_length:={UNSTABLE_LENGTH_M}")
    wall = time.monotonic()
    procs = [
        _vehicle("monitor_node", "/veh_unstable", *unstable),
        _vehicle("monitor_node", "/veh_file"),
        _vehicle("damper_node", "/veh_unstable", *unstable),
    ]
    monitor_u = "/veh_unstable/shimmy_monitor: shimmy nose_caster"
    monitor_f = "/veh_file/shimmy_monitor: shimmy nose_caster"
    damper = "/veh_unstable/shimmy_damper: damper"
    try:
        vehicle = Vehicle(make_package_node("vehicle"))
        node = vehicle.node
        topics = ("/veh_unstable/monitor/estimate", "/veh_file/monitor/estimate", DAMPER_TOPIC)
        assert spin_until(
            package_executor,
            lambda: (
                all(node.count_publishers(t) for t in topics)
                and node.count_publishers("/diagnostics") >= 3
                and node.count_subscribers("/joint_states") >= 3
                and node.count_subscribers("/odom") >= 3
            ),
            timeout=STARTUP_TIMEOUT_S,
        ), [(t, node.count_publishers(t)) for t in topics]
        print(f"\nTIMING processes up after {time.monotonic() - wall:.2f} s")
        vehicle.publishing = True
        active = "auto: scheduled -> active"

        def went_active() -> str | None:
            """Return the reason of the change to active: its one-off status, else the 1 Hz one's.

            The one-off status can go out before this probe's subscription matched the damper's
            publisher (a loaded machine); the periodic status repeats the reason as auto_reason.
            """
            event = vehicle.status(damper, ERROR, text=active)
            if event:
                return event[1].removeprefix(f"{active}: ")
            for _, _, values in vehicle.statuses.get(damper, []):
                if values.get("effective_mode") == "active" and values.get("auto_reason"):
                    return values["auto_reason"]
            return None

        assert spin_until(
            package_executor,
            lambda: (
                vehicle.status(monitor_u, ERROR, rule="linearly_unstable")
                and vehicle.status(monitor_f, WARN, rule="bistable")
                and went_active()
            ),
            timeout=STARTUP_TIMEOUT_S,
        ), {name: statuses[-2:] for name, statuses in vehicle.statuses.items()}
        print(f"TIMING first ERROR, WARN and the damper's change in {time.monotonic() - wall:.2f} s")

        # (a) the physics of each caster length, on the wire: the map's verdict at each
        _, message, values = vehicle.status(monitor_u, ERROR, rule="linearly_unstable")
        assert values["region"] == at_unstable["region"] and "linearly unstable" in message, (message, values)
        assert math.isclose(float(values["towing_speed_m_s"]), SPEED_M_S, rel_tol=1e-6)
        _, message, values = vehicle.status(monitor_f, WARN, rule="bistable")
        assert values["region"] == at_file["region"] and "bistable" in message, (message, values)
        assert all(lv != ERROR for lv, _, _ in vehicle.statuses[monitor_f])

        # (e) the change names the rule that fired, not the map region
        assert went_active() == "monitor ERROR (linearly_unstable)", went_active()
        assert any(v.get("effective_mode") == "active" for _, _, v in vehicle.statuses[damper])

        # (c) the active law of the file's gain table: non-zero, opposing the caster rate
        def active_commands():
            return [t for _, t, _ in vehicle.commands if math.isclose(t, -kd * RATE_RAD_S, rel_tol=1e-6)]

        assert spin_until(package_executor, lambda: len(active_commands()) >= 20, timeout=10.0), (
            vehicle.commands[-5:],
            -kd * RATE_RAD_S,
        )
        assert all(t < 0 for t in active_commands())  # RATE_RAD_S > 0

        # (d) the states pause: the watchdog's commands carry the last state's stamp, then the states
        # resume one period later (as a sim does after a pause) and no stamp ever runs back
        vehicle.publishing = False
        paused = time.monotonic()
        last = vehicle.stamps[-1]

        def at_last():  # the answer to the last state, then the watchdog's
            return [c for c in vehicle.commands if c[0] == last]

        assert spin_until(package_executor, lambda: len(at_last()) >= 6, timeout=10.0), (
            vehicle.commands[-5:],
            last,
        )
        first = vehicle.commands.index(at_last()[0])
        assert all(c[0] == last for c in vehicle.commands[first:]), vehicle.commands[first:]
        assert math.isclose(at_last()[-1][1], 0.0, abs_tol=1e-12)  # ramped to the safe command
        print(f"TIMING watchdog commands {len(at_last()) - 1} within {time.monotonic() - paused:.2f} s")
        vehicle.publishing = True
        assert spin_until(package_executor, lambda: vehicle.commands[-1][0] > last, timeout=10.0)
        stamps = [c[0] for c in vehicle.commands]
        assert all(b >= a for a, b in zip(stamps, stamps[1:], strict=False)), "a command stamp ran back"
        assert set(stamps) <= set(vehicle.stamps)  # every command carries a state's stamp
        print(f"TIMING checks done after {time.monotonic() - wall:.2f} s")
    finally:
        ended = _stop_all(procs)
    for command, status, err in ended:
        assert status == 0, (command, status, err[-3000:])
        assert "Traceback" not in err, (command, err[-3000:])


# (module, arguments, words the one error line must hold)
REFUSED = [
    ("sim_node", ("-p", "publsh_rate:=100.0"), ("'publsh_rate'", "did you mean 'publish_rate'")),
    ("sim_node", ("-p", "params.caster_lenght:=0.03"), ("params.caster_lenght", "params.caster_length")),
    ("monitor_node", ("-p", "estimator.band_lo_hz:=1.0"),
     ("'estimator.band_lo_hz'", "did you mean 'estimator.band_low_hz'")),
    ("monitor_node", ("--params-file", str(VEHICLE_FILE), "-p", "params.caster_lenght:=0.03"),
     ("params.caster_lenght", "did you mean 'params.caster_length'")),
    ("damper_node", ("-p", "torque_limt:=1.0"), ("'torque_limt'", "did you mean 'torque_limit'")),
    ("damper_node", ("--params-file", str(VEHICLE_FILE), "-p", "params.caster_lenght:=0.03"),
     ("params.caster_lenght", "did you mean 'params.caster_length'")),
    ("damper_node", ("-p", "mode:=auto"), ("mode 'auto' needs an active law", "gains_file")),
]  # fmt: skip
# nodes with their shipped params file and ROS's own parameters: each must start (the monitor and the
# damper do so with the vehicle file above; every shipped file loads in test_vehicle_io)
STARTED = [("sim_node", "sim.yaml"), ("recorder_node", "recorder.yaml")]


def test_unknown_misspelt_and_refused_parameters_end_the_process_with_one_line_and_ros_own_ones_start(
    make_package_node, package_executor, tmp_path
):
    wall = time.monotonic()
    refused = [
        start_node_process(f"shimmy_ros.nodes.{module}", "--ros-args", *args) for module, args, _ in REFUSED
    ]
    bag = tmp_path / "bag"
    started = []
    for module, file_name in STARTED:
        ns = "/own_" + module.split("_")[0]
        extra = ("-p", f"output_dir:={bag}") if module == "recorder_node" else ()
        args = (
            "--ros-args",
            "-r",
            f"__ns:={ns}",
            "--params-file",
            str(PARAMS_DIR / file_name),
            *ROS_OWN,
            *extra,
        )
        started.append(start_node_process(f"shimmy_ros.nodes.{module}", *args))
    try:
        for (module, args, words), proc in zip(REFUSED, refused, strict=True):
            try:
                _, err = proc.communicate(timeout=STARTUP_TIMEOUT_S)
            except subprocess.TimeoutExpired:
                proc.kill()
                raise AssertionError(f"{module} {args} still running: not refused") from None
            lines = [line for line in err.splitlines() if line.startswith("error:")]
            assert proc.returncode == 2 and len(lines) == 1, (module, args, proc.returncode, err[-2000:])
            assert all(w in lines[0] for w in words), (module, args, lines[0])
            assert "Traceback" not in err, err[-2000:]
        refused_s = time.monotonic() - wall
        probe = make_package_node("probe")
        assert spin_until(
            package_executor,
            lambda: probe.count_publishers("/own_sim/caster/state") and bag.is_dir(),
            timeout=STARTUP_TIMEOUT_S,
        ), [proc.poll() for proc in started]
        print(f"\nTIMING refused in {refused_s:.2f} s, the others up after {time.monotonic() - wall:.2f} s")
    finally:
        ended = _stop_all(started)
    for command, status, err in ended:
        assert status == 0, (command, status, err[-3000:])
        assert "Traceback" not in err and "error:" not in err, (command, err[-3000:])


def test_out_of_range_unfollowed_params_and_an_empty_active_law_are_refused_in_process(ros_context):
    from rclpy.parameter import Parameter

    from shimmy_ros.nodes.damper_node import DamperNode
    from shimmy_ros.nodes.monitor_node import MonitorNode
    from shimmy_ros.nodes.runner import NodeConfigError

    def params(**values):
        return [Parameter(k, value=v) for k, v in values.items()]

    trolley = {"model": "rigid_caster", "parameter_set": "takacs2005_trolley"}
    refusals = [
        (MonitorNode, {**trolley, "params.caster_length": -0.03}, "'caster_length' = -0.03 m is outside"),
        (MonitorNode, {"params.caster_length": 0.03}, "model is empty, so the map follows the sim"),
        (DamperNode, {"mode": "active"}, "mode 'active' needs an active law"),
    ]
    for node_cls, given, reason in refusals:
        try:
            node_cls(context=ros_context, parameter_overrides=params(**given)).destroy_node()
        except NodeConfigError as exc:
            assert reason in str(exc), (given, str(exc))
        else:
            raise AssertionError(f"{node_cls.__name__} {given} started")

    # at run time: the monitor's own caster length moves its operating point; gains (0, 0) are refused
    monitor = MonitorNode(context=ros_context, parameter_overrides=params(**trolley))
    damper = DamperNode(context=ros_context, parameter_overrides=params(mode="active", rate_gain=0.01))
    try:
        assert monitor.lookup.answer(towing_speed=SPEED_M_S)["linearly_stable"]
        assert monitor.set_parameters(params(**{"params.caster_length": UNSTABLE_LENGTH_M}))[0].successful
        assert not monitor.lookup.answer(towing_speed=SPEED_M_S)["linearly_stable"]
        refused = monitor.set_parameters(params(**{"params.caster_length": -1.0}))[0]
        assert not refused.successful and "caster_length" in refused.reason
        refused = damper.set_parameters(params(rate_gain=0.0))[0]
        assert not refused.successful and "needs an active law" in refused.reason, refused.reason
    finally:
        monitor.destroy_node()
        damper.destroy_node()


def test_a_process_of_several_nodes_refuses_only_what_none_of_them_takes(capsys, monkeypatch):
    from rclpy.node import Node

    from shimmy_ros.nodes.runner import run_nodes

    def factory(name: str, parameter: str):
        def make(context):
            node = Node(name, context=context)
            node.declare_parameter(parameter, 0.0)
            return node

        return make

    factories = [factory("first", "alpha"), factory("second", "beta")]
    monkeypatch.setenv("SHIMMY_ROS_EXECUTOR", "single")  # the EventsExecutor needs a real stderr
    # a global -p reaches every node of the process (the in-process graph): one taking it is enough
    assert run_nodes(factories, ["x", "--ros-args", "-p", "alpha:=1.0"], duration=0.0).status == 0
    assert run_nodes(factories, ["x", "--ros-args", "-p", "alpah:=1.0"], duration=0.0).status == 2
    err = capsys.readouterr().err
    assert "error: no node of this process has parameter 'alpah' (did you mean 'alpha'?)" in err, err
