"""Main-job scenarios: a model, a towing-speed profile, impulses and damper switches over time.

A scenario file (config/scenarios/*.yaml) holds::

    name, description
    duration: 20.0                     # s of simulated time
    model, parameter_set, options, overrides (model parameters, SI)
    initial_caster_angle: 0.0          # rad
    speed_profile: [[t, v], ...]       # s, m/s; linear in between, held beyond the ends
    impulses: [[t, delta_rate], ...]   # s, rad/s caster-rate kicks
    damper: [[t, {mode: ..., ...}], ...]   # damper_node parameters switched at t
    monitor: {rules.speed_margin_m_s: 0.01, ...}   # monitor_node parameters for the run (optional)
    groups: [{namespace: front_left, impulses: ..., params: {...}}, ...]   # several casters (optional)

A scenario with ``groups`` runs one caster per group, each in its namespace, on one graph: a group
takes the scenario's entries above and overrides any of ``model``, ``parameter_set``, ``options``,
``params`` (merged over ``overrides``), ``initial_caster_angle``, ``speed_profile``, ``impulses``,
``damper`` and ``monitor`` (merged); each group is a Scenario of its own (``Scenario.groups``).

The run splits into phases at every kick, damper switch and inner point of the speed profile.
Scaling the duration scales every time in it, so a shorter run keeps the same story.

:func:`play_offline` plays a scenario without ROS on the sim node's own stepping (the
:class:`~shimmy_ros.integrate.RealTimeStepper` and start-up settings of ``sim_node``), as fast as it
computes, with the damper (every mode, its laws built as damper_node builds them) and the monitor in
the loop, and returns what ``caster/state`` would have carried, the monitor's verdicts, the damper's
modes and the energy it dissipated.
"""

from __future__ import annotations

import math
import re
from collections import deque
from collections.abc import Sequence
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path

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
from shimmy_ros.kick_timing import kick_timing
from shimmy_ros.maps.lookup import MapLookup
from shimmy_ros.models import create_model

# The sim checks the model's validity once per catch-up call (1 to 50 periods; the check can cost as much
# as the step); offline it is checked every this many periods.
VALIDITY_CHECK_PERIODS = 10
# The scenario driver sends a new towing speed when it moved by this much; each one rebuilds the model.
SPEED_RESOLUTION_M_S = 1e-3


@dataclass(frozen=True)
class Scenario:
    """A validated scenario; times in seconds of simulated time."""

    name: str
    duration: float
    model: str
    parameter_set: str = ""
    options: dict = field(default_factory=dict)
    overrides: dict = field(default_factory=dict)
    initial_caster_angle: float = 0.0
    speed_profile: tuple[tuple[float, float], ...] = ()
    impulses: tuple[tuple[float, float], ...] = ()
    damper: tuple[tuple[float, dict], ...] = ()
    description: str = ""
    path: str = ""  # the file it was loaded from
    monitor: dict = field(default_factory=dict)  # monitor_node parameters (name -> value)
    namespace: str = ""  # of a group: "/front_left"
    groups: tuple[Scenario, ...] = ()  # several casters on one graph, each with its namespace

    def scaled(self, duration: float) -> Scenario:
        """Return the scenario stretched to ``duration`` [s] (every event time scaled with it)."""
        if not (duration > 0 and math.isfinite(duration)):
            raise ValueError(f"duration must be a finite number > 0 s, got {duration}")
        k = duration / self.duration
        return replace(
            self,
            duration=duration,
            speed_profile=tuple((t * k, v) for t, v in self.speed_profile),
            impulses=tuple((t * k, d) for t, d in self.impulses),
            damper=tuple((t * k, s) for t, s in self.damper),
            groups=tuple(g.scaled(duration) for g in self.groups),
        )

    def as_dict(self) -> dict:
        """Return the scenario as plain data (what a bag stores to reproduce the run)."""
        return asdict(self)

    @classmethod
    def from_dict(cls, data: dict) -> Scenario:
        """Return the scenario of :meth:`as_dict`'s data (e.g. read back from a bag's run configuration)."""
        keys = ("speed_profile", "impulses", "damper")
        pairs = {k: tuple(tuple(e) for e in data.get(k) or ()) for k in keys}
        groups = tuple(cls.from_dict(g) for g in data.get("groups") or ())
        return cls(**(dict(data) | pairs | {"groups": groups}))

    def speed_at(self, t: float) -> float | None:
        """Return the towing speed [m/s] at ``t`` [s], or None without a profile."""
        if not self.speed_profile:
            return None
        times, speeds = zip(*self.speed_profile, strict=True)
        return float(np.interp(t, times, speeds))

    def phase_bounds(self) -> list[float]:
        """Return the times that split the run into phases (start, each event, end)."""
        inner_speeds = [t for t, _ in self.speed_profile[1:-1]]
        events = sorted(
            {0.0, self.duration, *(t for t, _ in self.impulses), *(t for t, _ in self.damper), *inner_speeds}
        )
        return [t for t in events if 0.0 <= t <= self.duration]


def _pairs(data, name: str) -> list:
    out = []
    for entry in data.get(name) or []:
        if not (isinstance(entry, list | tuple) and len(entry) == 2):
            raise ValueError(f"scenario '{name}' entries must be [time, value], got {entry!r}")
        t = float(entry[0])
        if not (t >= 0 and math.isfinite(t)):
            raise ValueError(f"scenario '{name}' time must be >= 0 s, got {entry[0]!r}")
        out.append((t, entry[1]))
    return sorted(out, key=lambda e: e[0])


def load_scenario(path: str | Path) -> Scenario:
    """Load and check a scenario file; a bare name is looked up in config/scenarios/."""
    path = Path(path)
    if not path.suffix:
        path = config_dir() / "scenarios" / f"{path}.yaml"
    data = yaml.safe_load(path.read_text())
    entries = data.get("groups") or []
    if not isinstance(entries, list):
        raise ValueError(f"scenario {path}: 'groups' must be a list of groups")
    if not entries:
        return _scenario(data, path)
    groups = []
    for entry in entries:
        _check_group_entry(entry, SCENARIO_GROUP_KEYS, f"scenario {path}: ")
        merged = {k: v for k, v in data.items() if k != "groups"} | dict(entry)
        merged["overrides"] = dict(data.get("overrides") or {}) | dict(entry.get("params") or {})
        merged["monitor"] = dict(data.get("monitor") or {}) | dict(entry.get("monitor") or {})
        if isinstance(merged.get("damper"), dict):  # a group's damper settings from the start
            merged["damper"] = [[0.0, merged["damper"]]]
        group = _scenario(merged, path)
        groups.append(replace(group, namespace=group_namespace(entry["namespace"])))
    _unique_namespaces(g.namespace for g in groups)
    top = _scenario(data | {"model": data.get("model", groups[0].model)}, path)
    return replace(top, groups=tuple(groups), model=groups[0].model)


# what a scenario's group may set (over the scenario's own entries)
SCENARIO_GROUP_KEYS = {
    "namespace",
    "model",
    "parameter_set",
    "options",
    "params",
    "initial_caster_angle",
    "speed_profile",
    "impulses",
    "damper",
    "monitor",
}


def _scenario(data: dict, path: Path) -> Scenario:
    for key in ("name", "duration", "model"):
        if key not in data:
            raise ValueError(f"scenario {path} lacks the key '{key}'")
    duration = float(data["duration"])
    if not (duration > 0 and math.isfinite(duration)):
        raise ValueError(f"scenario duration must be > 0 s, got {data['duration']!r}")
    speeds = [(t, float(v)) for t, v in _pairs(data, "speed_profile")]
    impulses = [(t, float(v)) for t, v in _pairs(data, "impulses")]
    damper = [(t, dict(v)) for t, v in _pairs(data, "damper")]
    return Scenario(
        name=str(data["name"]),
        duration=duration,
        model=str(data["model"]),
        parameter_set=str(data.get("parameter_set") or ""),
        options={k: str(v) for k, v in (data.get("options") or {}).items()},
        overrides={k: float(v) for k, v in (data.get("overrides") or {}).items()},
        initial_caster_angle=float(data.get("initial_caster_angle", 0.0)),
        speed_profile=tuple(speeds),
        impulses=tuple(impulses),
        damper=tuple(damper),
        description=str(data.get("description", "")).strip(),
        path=str(path),
        monitor=dict(data.get("monitor") or {}),
    )


# ----------------------------------------------------------------- wheel groups of one graph
# sim_node settings every sim of one graph shares: one timeline, one clock source (the first group's)
SHARED_SIM_SETTINGS = ("real_time_factor", "publish_clock")
GROUP_KEYS = {"namespace", "model", "parameter_set", "options", "params", "sim", "damper", "monitor"}


@dataclass(frozen=True)
class WheelGroup:
    """One caster of a graph: its sim, monitor and damper in ``namespace`` ("" the root, else "/name").

    ``model`` and ``parameter_set`` "" keep config/graph.yaml's; ``params`` are the sim's ``params.*``
    [SI], ``options`` its model variants, ``sim`` its other sim_node parameters (not
    :data:`SHARED_SIM_SETTINGS`), ``damper`` and ``monitor`` damper_node and monitor_node parameters.
    """

    namespace: str = ""
    model: str = ""
    parameter_set: str = ""
    params: dict = field(default_factory=dict)
    options: dict = field(default_factory=dict)
    sim: dict = field(default_factory=dict)
    damper: dict = field(default_factory=dict)
    monitor: dict = field(default_factory=dict)

    def as_dict(self) -> dict:
        """Return the group as plain data (a run configuration entry)."""
        return asdict(self)


_NAME_TOKEN = re.compile(r"^[A-Za-z_][A-Za-z0-9_]*$")


def group_namespace(text) -> str:
    """Return the absolute namespace ``/a/b`` of ``text`` ("" for the root); raise ParameterError if bad."""
    tokens = [t for t in str(text).strip().split("/") if t]
    bad = [t for t in tokens if not _NAME_TOKEN.match(t)]
    if bad:
        raise ParameterError(
            f"namespace {text!r}: {bad[0]!r} is no ROS name (a letter or _, then letters, digits or _)"
        )
    return "/" + "/".join(tokens) if tokens else ""


def _unique_namespaces(namespaces) -> None:
    seen: set[str] = set()
    for ns in namespaces:
        if ns in seen:
            raise ParameterError(f"two groups have the namespace {ns or '/'!r}: their topics would mix")
        seen.add(ns)


def _check_group_entry(entry, allowed: set[str], where: str = "") -> None:
    """Refuse a group entry that is no mapping, has no namespace or has keys outside ``allowed``."""
    if not isinstance(entry, dict) or "namespace" not in entry:
        raise ParameterError(f"{where}every group needs a namespace, got {entry!r}")
    unknown = sorted(set(entry) - allowed)
    if unknown:
        raise ParameterError(
            f"{where}group {entry['namespace']!r} has unknown keys {', '.join(unknown)}; "
            f"a group takes {', '.join(sorted(allowed))}"
        )


def wheel_groups(entries) -> tuple[WheelGroup, ...]:
    """Return the checked groups of a ``groups:`` list (dicts with the keys of :class:`WheelGroup`)."""
    if not isinstance(entries, list) or not entries:
        raise ParameterError(f"'groups' must be a non-empty list of groups, got {entries!r}")
    groups = []
    for entry in entries:
        _check_group_entry(entry, GROUP_KEYS)
        maps = {k: entry.get(k) or {} for k in ("params", "options", "sim", "damper", "monitor")}
        for key, value in maps.items():
            if not isinstance(value, dict):
                raise ParameterError(f"group {entry['namespace']!r}: '{key}' must be a mapping")
        shared = sorted(set(maps["sim"]) & set(SHARED_SIM_SETTINGS))
        if shared:
            raise ParameterError(
                f"group {entry['namespace']!r} sets {', '.join(shared)}: every sim of a graph shares them "
                "(one timeline, the first group's /clock); set them for all with -p"
            )
        if any(k.startswith("params.") or k in ("model", "parameter_set") for k in maps["sim"]):
            raise ParameterError(f"group {entry['namespace']!r}: model, parameter_set, params are group keys")
        groups.append(
            WheelGroup(
                namespace=group_namespace(entry["namespace"]),
                model=str(entry.get("model") or ""),
                parameter_set=str(entry.get("parameter_set") or ""),
                params={k: float(v) for k, v in maps["params"].items()},
                options={k: str(v) for k, v in maps["options"].items()},
                sim=dict(maps["sim"]),
                damper=dict(maps["damper"]),
                monitor=dict(maps["monitor"]),
            )
        )
    _unique_namespaces(g.namespace for g in groups)
    return tuple(groups)


def load_groups(path: str | Path) -> tuple[WheelGroup, ...]:
    """Load the ``groups:`` list of a YAML file; a bare name is looked up in config/groups/."""
    path = Path(path)
    if not path.suffix:
        path = config_dir() / "groups" / f"{path}.yaml"
    try:
        data = yaml.safe_load(path.read_text()) or {}
    except OSError as exc:
        raise ParameterError(f"groups file {path}: {exc}") from exc
    if not isinstance(data, dict) or "groups" not in data:
        raise ParameterError(f"groups file {path} has no 'groups' list")
    try:
        return wheel_groups(data["groups"])
    except ParameterError as exc:
        raise ParameterError(f"groups file {path}: {exc}") from exc


LEVEL_NAMES = ("OK", "WARN", "ERROR")  # the monitor's levels (diagnostic_msgs/DiagnosticStatus numbers)


def phase_summary(
    scenario: Scenario,
    t: np.ndarray,
    angle: np.ndarray,
    monitor: tuple[np.ndarray, np.ndarray] | None = None,
    damper: tuple[np.ndarray, Sequence[str]] | None = None,
    rules: tuple[np.ndarray, Sequence[Sequence[str]]] | None = None,
) -> list[dict]:
    """Summarise the caster angle [rad] per phase: peak, and amplitude over the phase's last second.

    ``monitor`` (simulated times [s], levels 0-2) adds per phase the time [s] at each monitor level,
    the highest level and the level at the phase's end (:func:`phase_levels`); ``damper`` (simulated
    times [s], mode names) the time [s] in each damper mode and the mode at the phase's end
    (:func:`phase_modes`); ``rules`` (simulated times [s], the monitor's raised rule names at each) the
    rules raised at any time in the phase, ``monitor_rules``. A phase that starts at a kick has its
    response's timing (:func:`shimmy_ros.kick_timing.kick_timing`).
    """
    bounds = scenario.phase_bounds()
    levels = phase_levels(bounds, *monitor) if monitor is not None else None
    modes = phase_modes(bounds, *damper) if damper is not None else None
    raised = None
    if rules is not None:
        sets = ["+".join(sorted(names)) for names in rules[1]]
        raised = [
            sorted({n for combo in seen for n in combo.split("+") if n})
            for _, seen, _ in _held(bounds, np.asarray(rules[0], dtype=float), sets)
        ]
    phases = []
    for i, (start, end) in enumerate(zip(bounds[:-1], bounds[1:], strict=True)):
        inside = (t >= start) & (t < end)
        if not np.any(inside):
            continue
        tail = inside & (t >= max(start, end - 1.0))
        if not np.any(tail):
            tail = inside
        phase = {
            "start_s": round(start, 6),
            "end_s": round(end, 6),
            "peak_abs_caster_angle_rad": float(np.max(np.abs(angle[inside]))),
            "final_amplitude_rad": float(0.5 * (np.max(angle[tail]) - np.min(angle[tail]))),
        }
        if levels is not None:
            phase.update(levels[i])
        if modes is not None:
            phase.update(modes[i])
        if raised is not None:
            phase["monitor_rules"] = raised[i]
        kicks = [size for at, size in scenario.impulses if at == start]
        if kicks:
            phase.update(kick_timing(sum(kicks), start, end, t, angle, monitor, damper))
        phases.append(phase)
    return phases


def _held(bounds: list[float], t: np.ndarray, labels: Sequence) -> list[tuple[dict, list, object]]:
    """Per phase: time [s] per label, the labels seen in time order, the label at the end (or None).

    ``labels[k]`` holds from ``t[k]`` until the next sample; time before the first sample has none.
    """
    out = []
    for start, end in zip(bounds[:-1], bounds[1:], strict=True):
        # the sample holding at each moment of [start, end): the last one at or before it
        edges = np.concatenate(([start], t[(t > start) & (t < end)], [end]))
        held = np.searchsorted(t, edges[:-1], side="right") - 1
        spent: dict = {}
        seen = []
        for j, width in zip(held, np.diff(edges), strict=True):
            if j >= 0:
                spent[labels[j]] = spent.get(labels[j], 0.0) + float(width)
                seen.append(labels[j])
        out.append((spent, seen, labels[held[-1]] if seen else None))
    return out


def phase_levels(bounds: list[float], t: np.ndarray, level: np.ndarray) -> list[dict]:
    """Return per phase (between consecutive ``bounds`` [s]) the monitor's levels over time.

    ``t`` [s] and ``level`` (0 OK, 1 WARN, 2 ERROR) are the monitor's verdicts in time order, each
    holding until the next; time before the first verdict counts as no level. Per phase:
    ``monitor_time_at_level_s`` {OK, WARN, ERROR}, ``monitor_highest_level`` and
    ``monitor_level_at_end`` (names; None without a verdict in or before the phase).
    """
    t = np.asarray(t, dtype=float)
    level = np.asarray(level, dtype=float)
    ok = np.isfinite(t) & np.isfinite(level)
    names = [LEVEL_NAMES[min(max(v, 0), 2)] for v in level[ok].astype(int)]
    out = []
    for spent, seen, at_end in _held(bounds, t[ok], names):
        out.append(
            {
                "monitor_time_at_level_s": {k: round(spent.get(k, 0.0), 6) for k in LEVEL_NAMES},
                "monitor_highest_level": max(seen, key=LEVEL_NAMES.index) if seen else None,
                "monitor_level_at_end": at_end,
            }
        )
    return out


def phase_modes(bounds: list[float], t: np.ndarray, mode: Sequence[str]) -> list[dict]:
    """Return per phase (between consecutive ``bounds`` [s]) the damper's modes over time.

    ``t`` [s] and ``mode`` (names: off, passive, floor, scheduled, active ...) are samples of the
    damper's effective mode in time order, each holding until the next; time before the first counts
    as no mode. Per phase: ``damper_time_in_mode_s`` {mode: s} (the modes it was in, in order of
    appearance) and ``damper_mode_at_end`` (None without a sample in or before the phase).
    """
    t = np.asarray(t, dtype=float)
    ok = np.isfinite(t)
    modes = [str(m) for m, keep in zip(mode, ok, strict=True) if keep]
    return [
        {
            "damper_time_in_mode_s": {k: round(v, 6) for k, v in spent.items()},
            "damper_mode_at_end": at_end,
        }
        for spent, _, at_end in _held(bounds, t[ok], modes)
    ]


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
