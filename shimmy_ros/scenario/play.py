"""The offline play of a scenario: the sim's stepping with the damper and the monitor in the loop, no ROS.

:func:`play_offline` plays a scenario without ROS on the sim node's own stepping (the
:class:`~shimmy_ros.integrate.RealTimeStepper` and start-up settings of ``sim_node``), as fast as it
computes, with the damper (every mode, its laws built as damper_node builds them) and the monitor in
the loop, and returns what ``caster/state`` would have carried, the monitor's verdicts, the damper's
modes and the energy it dissipated.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass, field

import numpy as np
import yaml

from shimmy_ros.config_paths import config_dir
from shimmy_ros.control.auto import MonitorEstimate
from shimmy_ros.control.damper import DamperController
from shimmy_ros.control.laws import DamperLaws, damper_laws, mode_name
from shimmy_ros.errors import ParameterError, ShimmyError
from shimmy_ros.estimation.estimator import EstimatorSettings
from shimmy_ros.estimation.monitor import ESTIMATE_FIELDS, JointMonitor
from shimmy_ros.estimation.rules import RuleSettings
from shimmy_ros.integrate import RealTimeStepper, SimSettings
from shimmy_ros.maps.lookup import MapLookup
from shimmy_ros.models import create_model
from shimmy_ros.scenario.scenario_file import Scenario

# The sim checks the model's validity once per catch-up call (1 to 50 periods; the check can cost as much
# as the step); offline it is checked every this many periods.
VALIDITY_CHECK_PERIODS = 10
# The scenario driver sends a new towing speed when it moved by this much; each one rebuilds the model.
SPEED_RESOLUTION_M_S = 1e-3


@dataclass(frozen=True)
class PlayedScenario:
    """One joint's samples of an offline play, one per publish period as ``caster/state`` has them.

    ``stamps_ns`` are integer nanoseconds of simulated time (the first sample one period after 0, as the
    sim publishes after each period); angle [rad or m], rate [rad/s or m/s], the towing speed [m/s]
    and the king-pin torque [N m] applied over the period that ends at each stamp.

    The monitor's verdicts (one per 1/``estimate_rate``): ``monitor_t_s`` [s of simulated time],
    ``monitor_level`` (0 OK, 1 WARN, 2 ERROR), ``monitor_amplitude_rad`` (half peak-to-peak, NaN: none)
    and ``monitor_rules`` (raised rule names per verdict). The damper's effective mode after each
    period: ``damper_mode`` (off, passive, floor, scheduled, active, fallback). ``damper_work_j``
    [J] per period and :attr:`damper_energy_j` over the play: the energy the damper took out of the
    wheel's yaw motion, E = -integral of T psi' dt, exact per period as -T_k (psi_k - psi_(k-1)) since
    each command T_k is held over its period (an angle feedback, a spring, adds about 0 over a cycle;
    negative: the damper fed energy in).
    """

    joint: str
    stamps_ns: np.ndarray
    position: np.ndarray
    velocity: np.ndarray
    towing_speed: np.ndarray
    yaw_torque: np.ndarray
    publish_rate_hz: float
    time_step_s: float
    stopped_reason: str = ""
    monitor_t_s: np.ndarray = field(default_factory=lambda: np.zeros(0))
    monitor_level: np.ndarray = field(default_factory=lambda: np.zeros(0))
    monitor_amplitude_rad: np.ndarray = field(default_factory=lambda: np.zeros(0))
    monitor_rules: tuple[tuple[str, ...], ...] = ()
    damper_mode: tuple[str, ...] = ()
    damper_work_j: np.ndarray = field(default_factory=lambda: np.zeros(0))  # J per period, -T_k dpsi_k

    @property
    def damper_energy_j(self) -> float:
        """Return the energy [J] the damper took out over the whole play (see the class docstring)."""
        return float(np.sum(self.damper_work_j))

    @property
    def t(self) -> np.ndarray:
        """Return the stamps as seconds."""
        return self.stamps_ns * 1e-9

    def summary_inputs(self) -> dict:
        """Return the ``monitor``, ``damper`` and ``rules`` arguments of :func:`phase_summary`."""
        return {
            "monitor": (self.monitor_t_s, self.monitor_level),
            "damper": (self.t, list(self.damper_mode)),
            "rules": (self.monitor_t_s, [list(r) for r in self.monitor_rules]),
        }


def graph_parameters(node: str) -> dict:
    """Return the ``ros__parameters`` of ``node`` (``shimmy_sim``, ``shimmy_damper``) in config/graph.yaml."""
    data = yaml.safe_load((config_dir() / "graph.yaml").read_text()) or {}
    return dict((data.get(f"/**/{node}") or {}).get("ros__parameters") or {})


def _damper_laws(values: dict, lookup, previous: DamperLaws | None) -> DamperLaws:
    """Return the damper's laws of one scenario entry (over ``previous``: parameters set stay set)."""
    try:
        return damper_laws(values, lookup, previous, no_map_reason=f"no map of {lookup.model}")
    except (ValueError, TypeError, OSError, ShimmyError) as exc:
        raise ParameterError(f"damper entry {values}: {exc}") from exc


@dataclass(frozen=True)
class MonitorSetup:
    """What monitor_node would run on a scenario: estimator and rule settings, rate, map file."""

    estimator: EstimatorSettings
    rules: RuleSettings
    estimate_rate_hz: float = 20.0
    map_file: str = ""


# monitor_node parameters that wire it into a graph; offline there is nothing to wire
_MONITOR_WIRING = {"joint_name", "speed_msg_type", "model", "parameter_set", "sim_node", "startup_wait"}


def monitor_setup(scenario: Scenario, publish_rate_hz: float) -> MonitorSetup:
    """Return the monitor of ``scenario``: config/graph.yaml's monitor parameters under its ``monitor`` entry.

    The estimator's grid is the publish rate unless the scenario sets ``estimator.sample_rate_hz``.
    """
    values = {**graph_parameters("shimmy_monitor"), **scenario.monitor}
    if "estimator.sample_rate_hz" not in scenario.monitor:
        values["estimator.sample_rate_hz"] = publish_rate_hz
    groups: dict[str, dict] = {"estimator": {}, "rules": {}}
    other = {}
    for name, value in values.items():
        prefix, _, key = name.partition(".")
        if prefix in groups and key:
            groups[prefix][key] = float(value)
        elif name not in _MONITOR_WIRING:
            other[name] = value
    unknown = sorted(set(other) - {"estimate_rate", "map_file"})
    try:
        if unknown:
            raise ParameterError(f"unknown monitor parameter {', '.join(unknown)}")
        rate = float(other.get("estimate_rate", 20.0))
        if not (math.isfinite(rate) and rate > 0):
            raise ParameterError(f"estimate_rate must be > 0 Hz, not {rate}")
        return MonitorSetup(
            EstimatorSettings(**groups["estimator"]),
            RuleSettings(**groups["rules"]),
            rate,
            str(other.get("map_file", "")),
        )
    except (TypeError, ValueError, ShimmyError) as exc:
        raise ParameterError(f"monitor entry of scenario {scenario.name}: {exc}") from exc


def play_offline(
    scenario: Scenario,
    publish_rate_hz: float | None = None,
    time_step_s: float = 0.0,
    joint: str = "",
    speed_resolution_m_s: float = SPEED_RESOLUTION_M_S,
    monitor: bool = True,
    loop_delay_periods: int = 0,
) -> PlayedScenario:
    """Play ``scenario`` on the model's own stepping, no ROS: speed profile, kicks, damper and monitor.

    What the graph of ``shimmy run`` does, at the sim's publishing rate (config/graph.yaml unless
    given) and without the wall clock. At the start of each period the towing speed is set when it
    moved by ``speed_resolution_m_s`` (as the scenario driver does; each change rebuilds the model,
    which dominates the cost of a ramp), and the kicks due are applied. The damper answers each
    published state with a torque held over the next period: its laws are built from the graph's
    damper parameters under the scenario's entries as damper_node builds them
    (:func:`shimmy_ros.control.laws.damper_laws`: every mode, a table or map schedule, a gain table),
    the map that of the scenario's model at its parameters. The monitor (:func:`monitor_setup`, the
    map of ``map_file`` or the shipped one at the current speed) is fed the states and judges every
    1/``estimate_rate``; in mode ``auto`` each verdict goes to the damper as a
    :class:`~shimmy_ros.control.auto.MonitorEstimate`, without the graph's transport delay.
    ``monitor`` False skips it unless a damper entry is ``auto``. ``joint`` defaults to
    ``caster``, or the model's first joint. A state leaving the model's validity freezes, as in the
    sim (checked every :data:`VALIDITY_CHECK_PERIODS` periods). ``loop_delay_periods`` holds each
    command that many periods more before it applies: the latency of a loaded graph, to try a
    damper law's margin.
    """
    if scenario.groups:
        raise ParameterError(
            f"scenario {scenario.name} has {len(scenario.groups)} groups: play each of scenario.groups"
        )
    if not (isinstance(loop_delay_periods, int) and loop_delay_periods >= 0):
        raise ParameterError(f"loop_delay_periods must be an integer >= 0, got {loop_delay_periods!r}")
    sim = graph_parameters("shimmy_sim")
    rate = float(publish_rate_hz if publish_rate_hz is not None else sim.get("publish_rate", 500.0))
    settings = SimSettings(
        publish_rate=rate, time_step=float(time_step_s), initial_caster_angle=scenario.initial_caster_angle
    )
    overrides = dict(scenario.overrides)
    start_speed = scenario.speed_at(0.0)
    if start_speed is not None:
        overrides["towing_speed"] = start_speed
    model = create_model(scenario.model, scenario.parameter_set or None, overrides, scenario.options)
    joints = {j[0]: j for j in model.joints}
    joint = joint or ("caster" if "caster" in joints else model.joints[0][0])
    if joint not in joints:
        raise ParameterError(f"{scenario.model} has no joint '{joint}'; its joints: {', '.join(joints)}")
    _, pos_name, vel_name = joints[joint]
    pos = model.state_index(pos_name)
    vel = None if vel_name is None else model.state_index(vel_name)

    dt, steps = settings.stepping(model.default_time_step)
    initial = {"caster_angle": settings.initial_caster_angle} if "caster_angle" in model.state_names() else {}
    model.checked_initial_state(**initial)
    stepper = RealTimeStepper(model, dt, steps, initial)

    parameters = {n: float(v) for n, v in model.p.items()}
    damper_lookup = MapLookup(scenario.model, scenario.parameter_set, parameters)
    first = [s for t, s in scenario.damper if t == 0.0]
    laws = _damper_laws(
        {**graph_parameters("shimmy_damper"), **(first[-1] if first else {})}, damper_lookup, None
    )
    controller = DamperController(laws.settings, laws.schedule, laws.gain_schedule)
    switches = [(t, s) for t, s in scenario.damper if t > 0.0]
    impulses = list(scenario.impulses)
    auto = any(mode_name(s.get("mode")) == "auto" for _, s in scenario.damper)
    setup = monitor_setup(scenario, rate) if (monitor or auto) else None
    if setup is not None:
        judge = JointMonitor(setup.estimator, setup.rules)
        monitor_lookup = (
            damper_lookup
            if not setup.map_file
            else MapLookup(scenario.model, scenario.parameter_set, parameters, setup.map_file)
        )
        block = max(1, int(round(rate / setup.estimate_rate_hz)))
    lookups = {id(damper_lookup): damper_lookup} | ({id(monitor_lookup): monitor_lookup} if setup else {})
    level_of, amplitude_of = ESTIMATE_FIELDS.index("level"), ESTIMATE_FIELDS.index("amplitude_rad")

    n = int(math.floor(scenario.duration / stepper.period + 1e-9))
    stamps_ns = np.round((np.arange(n) + 1) * stepper.period * 1e9).astype(np.int64)
    out = np.full((5, n), np.nan)  # position, velocity, speed, torque, damper work
    modes: list[str] = []
    verdicts: list[tuple[float, float, float]] = []  # (t s, level, amplitude rad)
    raised: list[tuple[str, ...]] = []
    speed = float(model.p["towing_speed"])
    torque = 0.0
    in_flight = deque([0.0] * loop_delay_periods)  # commands computed, not yet applied
    for k in range(n):
        t = stepper.sim_time
        wanted = scenario.speed_at(t)
        if wanted is not None and abs(wanted - speed) >= speed_resolution_m_s:
            speed = wanted
            stepper.set_model(stepper.model.with_params(towing_speed=speed))
            for lookup in lookups.values():  # the sim's params.towing_speed on /parameter_events
                lookup.update_parameters({"towing_speed": speed})
        while impulses and impulses[0][0] <= t + 1e-12:
            stepper.kick(impulses.pop(0)[1])
        while switches and switches[0][0] <= t + 1e-12:
            laws = _damper_laws(switches.pop(0)[1], damper_lookup, laws)
            controller = controller.with_settings(laws.settings, laws.schedule, laws.gain_schedule)
        before = float(stepper.state[pos])
        stepper.advance_period(torque)
        if k % VALIDITY_CHECK_PERIODS == VALIDITY_CHECK_PERIODS - 1:
            stepper.check_validity()
        x = stepper.state
        rate_now = math.nan if vel is None else float(x[vel])
        out[:, k] = (x[pos], rate_now, speed, torque, -torque * (float(x[pos]) - before))
        now = stepper.sim_time
        if setup is not None and (k % block == block - 1 or k == n - 1):
            i = k - k % block
            judge.feed(stamps_ns[i : k + 1], out[0, i : k + 1], out[1, i : k + 1])
            answer = monitor_lookup.answer(towing_speed=speed)
            reason = monitor_lookup.reason or ("" if answer is not None else "no valid map")
            state = judge.judge(answer, reason, speed)
            row = state.row()
            verdicts.append((now, row[level_of], row[amplitude_of]))
            raised.append(tuple(sorted(r.rule for r in state.verdict.reasons)))
            region = (state.map_answer or {}).get("region") or ""
            level = int(row[level_of])
            rules = tuple(r.rule for r in state.verdict.reasons if int(r.level) == level)
            estimate = MonitorEstimate(int(state.stamp_ns), level, float(row[amplitude_of]), region, rules)
            controller.on_estimate(now, estimate)
        controller.check_monitor(now)
        command = controller.on_state(now, float(x[pos]), rate_now, speed)
        in_flight.append(0.0 if command is None else command)
        torque = in_flight.popleft()
        modes.append(controller.effective_mode)
    v = np.array(verdicts, dtype=float).reshape(-1, 3)
    return PlayedScenario(
        joint=joint,
        stamps_ns=stamps_ns,
        position=out[0],
        velocity=out[1],
        towing_speed=out[2],
        yaw_torque=out[3],
        publish_rate_hz=rate,
        time_step_s=dt,
        stopped_reason=stepper.stopped_reason,
        monitor_t_s=v[:, 0],
        monitor_level=v[:, 1],
        monitor_amplitude_rad=v[:, 2],
        monitor_rules=tuple(raised),
        damper_mode=tuple(modes),
        damper_work_j=out[4],
    )
