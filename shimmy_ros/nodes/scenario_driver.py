"""scenario_driver: plays a scenario on an in-process graph (speed profile, kicks, damper switches).

It follows the sim's simulated time, publishes ``towing/velocity`` (the sim's ``speed_msg_type``) and
``caster/kick`` (std_msgs/Float64), switches the damper's parameters at the scenario's times and
records the caster angle from ``caster/state``, the monitor's level from ``monitor/estimate`` and the
damper's effective mode (sampled on its timer) for the run summary.
"""

from __future__ import annotations

import numpy as np
from rclpy.context import Context
from rclpy.node import Node
from rclpy.parameter import Parameter
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64, Float64MultiArray

from shimmy_ros.config_paths import file_sha256
from shimmy_ros.nodes import vehicle_io
from shimmy_ros.nodes.damper_node import DamperNode
from shimmy_ros.nodes.graph import GroupNodes, group_factories, run_graph
from shimmy_ros.nodes.monitor_node import MonitorNode
from shimmy_ros.nodes.recorder_node import RecorderNode
from shimmy_ros.nodes.runner import RunResult
from shimmy_ros.nodes.sim_node import SimNode
from shimmy_ros.scenario import Scenario, WheelGroup

# Wall-clock slack beyond the scenario's duration for start-up and kernel compilation.
STARTUP_SLACK_S = 30.0

NODE_NAME = "shimmy_scenario"


def node_parameters(settings: dict) -> list[Parameter]:
    """Return node parameters for one scenario entry (a damper switch, the monitor settings)."""
    # YAML writes 1 for 1.0; double parameters refuse an integer.
    return [
        Parameter(k, value=float(v) if isinstance(v, int) and not isinstance(v, bool) else v)
        for k, v in settings.items()
    ]


class ScenarioDriver(Node):
    """Drive one scenario against the sim and damper nodes of the same process."""

    def __init__(self, context: Context, scenario: Scenario, sim, damper, monitor=None, **kwargs):
        super().__init__(NODE_NAME, context=context, **kwargs)
        self.scenario, self.sim, self.damper, self.monitor = scenario, sim, damper, monitor
        self._impulses = list(scenario.impulses)
        self._switches = [(t, s) for t, s in scenario.damper if t > 0.0]
        self.applied: list[dict] = []
        self.samples: list[tuple[float, float]] = []
        # the sim's own input type and joint name, so a scenario drives a sim set up for a vehicle too
        self._speed_type, self._joint = sim.speed_msg_type, sim.naming.joint_name
        self.speed_pub = self.create_publisher(
            vehicle_io.SPEED_MSG_TYPES[self._speed_type], "towing/velocity", 10
        )
        self.kick_pub = self.create_publisher(Float64, "caster/kick", 10)
        state_qos = vehicle_io.state_subscription_qos(sim.state_qos, 1000)
        self.create_subscription(JointState, "caster/state", self._on_state, state_qos)
        self.levels: list[tuple[float, float]] = []  # (simulated time [s], monitor level) at arrival
        self.create_subscription(Float64MultiArray, "monitor/estimate", self._on_estimate, 100)
        self.modes: list[tuple[float, str]] = []  # (simulated time [s], damper mode) at each change
        self.rules: list[tuple[float, tuple[str, ...]]] = []  # (simulated time [s], raised monitor rules)
        self._last_speed: float | None = None
        self.create_timer(0.01, self._on_timer)

    @property
    def done(self) -> bool:
        """True once the sim has passed the scenario's duration."""
        return self.sim.stepper.sim_time >= self.scenario.duration

    def _on_state(self, msg: JointState) -> None:
        i = vehicle_io.joint_index(msg.name, self._joint)
        if i is None:
            return
        stamp_ns = vehicle_io.state_stamp_ns(self, msg, "header")
        self.samples.append(((stamp_ns - self.sim.clock_origin_ns) * 1e-9, msg.position[i]))

    def _on_estimate(self, msg: Float64MultiArray) -> None:
        names = msg.layout.dim[0].label.split(",") if msg.layout.dim else []
        if "level" in names and len(msg.data) == len(names):
            self.levels.append((self.sim.stepper.sim_time, msg.data[names.index("level")]))

    def _on_timer(self) -> None:
        t = self.sim.stepper.sim_time
        speed = self.scenario.speed_at(t)
        # Each new speed rebuilds the model in the sim: send it only when it moved by 1 mm/s.
        if speed is not None and (self._last_speed is None or abs(speed - self._last_speed) >= 1e-3):
            self._last_speed = speed
            stamp = self.get_clock().now().to_msg()
            self.speed_pub.publish(vehicle_io.speed_message(self._speed_type, speed, stamp))
        while self._impulses and self._impulses[0][0] <= t:
            at, kick = self._impulses.pop(0)
            self.kick_pub.publish(Float64(data=kick))
            self.applied.append({"t_s": round(t, 4), "scheduled_s": at, "kick_rad_per_s": kick})
        while self._switches and self._switches[0][0] <= t:
            at, settings = self._switches.pop(0)
            results = self.damper.set_parameters(node_parameters(settings))
            refused = [r.reason for r in results if not r.successful]
            entry = {"t_s": round(t, 4), "scheduled_s": at, "damper": settings, "refused": refused}
            self.applied.append(entry)
        # After the switches, so a switch at t counts from t: ``auto`` says which mode it is in.
        mode = str(getattr(self.damper, "effective_mode", self.damper.controller.settings.mode))
        if not self.modes or self.modes[-1][1] != mode:
            self.modes.append((t, mode))
        state = getattr(self.monitor, "state", None)
        if state is not None:
            raised = tuple(sorted(r.rule for r in state.verdict.reasons))
            if not self.rules or self.rules[-1][1] != raised:
                self.rules.append((t, raised))

    def recorded(self) -> tuple[np.ndarray, np.ndarray]:
        """Return the recorded (simulated time [s], caster angle [rad]) samples."""
        data = np.array(self.samples) if self.samples else np.zeros((0, 2))
        return data[:, 0], data[:, 1]

    def monitor_levels(self) -> tuple[np.ndarray, np.ndarray]:
        """Return the monitor's levels (0 OK, 1 WARN, 2 ERROR) by simulated time [s] of arrival."""
        data = np.array(self.levels) if self.levels else np.zeros((0, 2))
        return data[:, 0], data[:, 1]

    def monitor_rules(self) -> tuple[np.ndarray, list[tuple[str, ...]]]:
        """Return the monitor's raised rules by simulated time [s]: the first sample and every change."""
        return np.array([t for t, _ in self.rules], dtype=float), [r for _, r in self.rules]

    def damper_modes(self) -> tuple[np.ndarray, list[str]]:
        """Return the damper's modes by simulated time [s]: the first sample and every change."""
        return np.array([t for t, _ in self.modes], dtype=float), [m for _, m in self.modes]


class PublishCounts:
    """Messages published per topic by a set of nodes (wraps each publisher's ``publish``)."""

    def __init__(self):
        self.counts: dict[str, int] = {}

    def attach(self, nodes) -> None:
        """Count every later ``publish`` on every publisher the ``nodes`` have now."""
        for node in nodes:
            for publisher in node.publishers:
                self._wrap(publisher)

    def _wrap(self, publisher) -> None:
        topic, publish = publisher.topic_name, publisher.publish
        self.counts.setdefault(topic, 0)

        def counted(msg):
            publish(msg)
            self.counts[topic] += 1

        publisher.publish = counted


def run_scenario(
    scenario: Scenario, ros_args=(), bag_dir: str | None = None, extra_run_config: dict | None = None
) -> tuple[RunResult, dict]:
    """Play ``scenario`` on the in-process graph until its end; return the run and the nodes by role.

    The scenario's model, parameter set, options, overrides and first damper settings override
    config/graph.yaml and ``ros_args``. The recorder writes the bag into ``bag_dir`` with the run
    configuration (scenario, sim, damper, package version). At the end every node but the recorder
    stops publishing and the graph spins until the recorder holds every message that was published;
    ``nodes["published"]`` is the :class:`PublishCounts` of the run.

    A scenario with groups runs :func:`run_groups` instead.
    """
    if scenario.groups:
        return run_groups(scenario, ros_args, bag_dir, extra_run_config)
    sim_params = [
        Parameter("model", value=scenario.model),
        Parameter("parameter_set", value=scenario.parameter_set),
        Parameter("model_options", value=[f"{k}={v}" for k, v in scenario.options.items()] or [""]),
        Parameter("initial_caster_angle", value=scenario.initial_caster_angle),
    ]
    sim_params += [Parameter(f"params.{k}", value=v) for k, v in scenario.overrides.items()]
    start_speed = scenario.speed_at(0.0)
    if start_speed is not None:  # the sim steps before the driver's first speed message arrives
        sim_params.append(Parameter("params.towing_speed", value=start_speed))
    first_damper = next((s for t, s in scenario.damper if t == 0.0), {})
    recorder_params = [Parameter("output_dir", value=str(bag_dir))] if bag_dir else []
    nodes: dict = {"published": PublishCounts()}

    def make(name, cls, overrides=()):
        def factory(context):
            nodes[name] = cls(context=context, parameter_overrides=list(overrides))
            return nodes[name]

        return factory

    def run_config() -> dict:
        config = nodes["sim"].run_config()
        files = dict(config.get("config_files", {}))
        if scenario.path:
            files[scenario.path] = file_sha256(scenario.path)
        config.update(
            scenario_name=scenario.name,
            scenario=scenario.as_dict(),
            damper=first_damper,
            config_files=files,
            map_file=None,
            map_sha256=None,
            **(extra_run_config or {}),
        )
        return config

    def make_recorder(context):
        nodes["recorder"] = RecorderNode(
            context=context, run_config=run_config, parameter_overrides=recorder_params
        )
        return nodes["recorder"]

    def make_driver(context):
        nodes["driver"] = ScenarioDriver(
            context, scenario, nodes["sim"], nodes["damper"], monitor=nodes.get("monitor")
        )
        return nodes["driver"]

    def quiesce(graph_nodes):
        return _quiesce(graph_nodes, nodes["recorder"], nodes["published"])

    factories = [
        make("sim", SimNode, sim_params),
        make("monitor", MonitorNode, node_parameters(scenario.monitor)),
        make("damper", DamperNode, node_parameters(first_damper)),
        make_recorder,
        make_driver,
    ]
    result = run_graph(
        ["shimmy_run", *ros_args],
        duration=scenario.duration + STARTUP_SLACK_S,
        factories=factories,
        on_started=nodes["published"].attach,
        until=lambda: "driver" in nodes and nodes["driver"].done,
        on_stopping=quiesce,
    )
    return result, nodes


def _quiesce(graph_nodes, recorder: RecorderNode, published: PublishCounts):
    """Stop every timer but the recorder's writing; return: the recorder holds everything published."""
    for node in graph_nodes:
        for timer in node.timers if node is not recorder else [recorder.diagnostics_timer]:
            timer.cancel()
    recorded = set(recorder.topics)
    return lambda: all(
        recorder.message_counts.get(topic, 0) >= n
        for topic, n in published.counts.items()
        if topic in recorded
    )


def wheel_group(scenario: Scenario) -> WheelGroup:
    """Return the graph's wheel group of one scenario group: its sim, first damper and monitor settings."""
    params = dict(scenario.overrides)
    start_speed = scenario.speed_at(0.0)
    if start_speed is not None:  # the sim steps before the driver's first speed message arrives
        params["towing_speed"] = start_speed
    return WheelGroup(
        namespace=scenario.namespace,
        model=scenario.model,
        parameter_set=scenario.parameter_set,
        params=params,
        options=dict(scenario.options),
        sim={"initial_caster_angle": scenario.initial_caster_angle},
        damper=next((s for t, s in scenario.damper if t == 0.0), {}),
        monitor=dict(scenario.monitor),
    )


def run_groups(
    scenario: Scenario, ros_args=(), bag_dir: str | None = None, extra_run_config: dict | None = None
) -> tuple[RunResult, dict]:
    """Play a scenario with groups on one graph: a sim, monitor, damper and driver per group, one bag.

    Each group's driver plays the group's speed profile, kicks and damper switches in its namespace
    against its own sim and damper. ``nodes["groups"]`` maps each namespace to its nodes by role
    (sim, monitor, damper, driver); the recorder and the :class:`PublishCounts` are shared. The bag's
    run configuration holds the scenario and, under ``groups`` by namespace, each group's sim
    configuration with its scenario entry, first damper settings and monitor settings.
    """
    groups = [wheel_group(g) for g in scenario.groups]
    made: list[GroupNodes] = []
    nodes: dict = {"published": PublishCounts(), "groups": {}}

    def run_config(made_groups, origin_ns) -> dict:
        files = {}
        by_namespace = {}
        for g, played in zip(made_groups, scenario.groups, strict=True):
            config = g.run_config()
            files.update(config.get("config_files", {}))
            config.update(scenario=played.as_dict(), map_file=None, map_sha256=None)
            by_namespace[g.group.namespace or "/"] = config
        if scenario.path:
            files[scenario.path] = file_sha256(scenario.path)
        return {
            "scenario_name": scenario.name,
            "scenario": scenario.as_dict(),
            "config_files": files,
            "groups": by_namespace,
            "clock_origin_ns": origin_ns,
            **(extra_run_config or {}),
        }

    recorder_params = [Parameter("output_dir", value=str(bag_dir))] if bag_dir else []
    factories = group_factories(groups, made, recorder_params, run_config)

    def make_recorder(context):
        nodes["recorder"] = factories[-1](context)
        return nodes["recorder"]

    def make_driver(g: GroupNodes, played: Scenario):
        def factory(context):
            ns = {"namespace": played.namespace} if played.namespace else {}
            driver = ScenarioDriver(context, played, g.sim, g.damper, monitor=g.monitor, **ns)
            nodes["groups"][played.namespace or "/"] = {
                "sim": g.sim,
                "monitor": g.monitor,
                "damper": g.damper,
                "driver": driver,
                "scenario": played,
            }
            return driver

        return factory

    drivers = [make_driver(g, played) for g, played in zip(made, scenario.groups, strict=True)]

    def done() -> bool:
        roles = nodes["groups"].values()
        return len(roles) == len(groups) and all(r["driver"].done for r in roles)

    result = run_graph(
        ["shimmy_run", *ros_args],
        duration=scenario.duration + STARTUP_SLACK_S,
        factories=[*factories[:-1], make_recorder, *drivers],
        on_started=nodes["published"].attach,
        until=done,
        on_stopping=lambda graph_nodes: _quiesce(graph_nodes, nodes["recorder"], nodes["published"]),
    )
    return result, nodes
