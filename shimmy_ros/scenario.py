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

The run splits into phases at every kick, damper switch and inner point of the speed profile.
Scaling the duration scales every time in it, so a shorter run keeps the same story.

:func:`play_offline` plays a scenario without ROS on the sim node's own stepping (the
:class:`~shimmy_ros.integrate.RealTimeStepper` and start-up settings of ``sim_node``), as fast as it
computes, and returns what ``caster/state`` would have carried.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path

import numpy as np
import yaml

from shimmy_ros.config_paths import config_dir
from shimmy_ros.control.damper import DamperController, DamperSettings
from shimmy_ros.errors import ParameterError
from shimmy_ros.integrate import RealTimeStepper, SimSettings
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
        )

    def as_dict(self) -> dict:
        """Return the scenario as plain data (what a bag stores to reproduce the run)."""
        return asdict(self)

    @classmethod
    def from_dict(cls, data: dict) -> Scenario:
        """Return the scenario of :meth:`as_dict`'s data (e.g. read back from a bag's run configuration)."""
        keys = ("speed_profile", "impulses", "damper")
        pairs = {k: tuple(tuple(e) for e in data.get(k) or ()) for k in keys}
        return cls(**(dict(data) | pairs))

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
    rules raised at any time in the phase, ``monitor_rules``.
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

    @property
    def t(self) -> np.ndarray:
        """Return the stamps as seconds."""
        return self.stamps_ns * 1e-9


def graph_parameters(node: str) -> dict:
    """Return the ``ros__parameters`` of ``node`` (``shimmy_sim``, ``shimmy_damper``) in config/graph.yaml."""
    data = yaml.safe_load((config_dir() / "graph.yaml").read_text()) or {}
    return dict((data.get(f"/**/{node}") or {}).get("ros__parameters") or {})


def _damper_settings(base: dict, entry: dict) -> DamperSettings:
    """Return the damper settings of one scenario entry over the graph's damper parameters."""
    known = set(DamperSettings.__dataclass_fields__)
    values = {k: v for k, v in {**base, **entry}.items() if k in known}
    unknown = sorted(set(entry) - known)
    if unknown or values.get("mode", "off") == "scheduled":
        raise ParameterError(
            f"offline play takes damper entries of mode off, passive or active, with "
            f"{', '.join(sorted(known))}; got {entry} (a schedule file needs the graph: shimmy run)"
        )
    settings = DamperSettings(**{k: str(v) if k == "mode" else float(v) for k, v in values.items()})
    try:
        settings.validate()
    except ValueError as exc:
        raise ParameterError(f"damper entry {entry}: {exc}") from exc
    return settings


def play_offline(
    scenario: Scenario,
    publish_rate_hz: float | None = None,
    time_step_s: float = 0.0,
    joint: str = "",
    speed_resolution_m_s: float = SPEED_RESOLUTION_M_S,
) -> PlayedScenario:
    """Play ``scenario`` on the model's own stepping, no ROS: speed profile, kicks and damper switches.

    What the graph of ``shimmy run`` does, at the sim's publishing rate (config/graph.yaml unless
    given) and without the wall clock. At the start of each period the towing speed is set when it
    moved by ``speed_resolution_m_s`` (as the scenario driver does; each change rebuilds the model,
    which dominates the cost of a ramp), and the kicks due are applied. The damper answers each
    published state with a torque held over the next period (``control.damper``, the graph's damper
    parameters under the scenario's entries). ``joint`` defaults to ``caster``, or the model's first
    joint. A state leaving the model's validity freezes, as in the sim (checked every
    :data:`VALIDITY_CHECK_PERIODS` periods).
    """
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
    damper_base = graph_parameters("shimmy_damper")
    first = [s for t, s in scenario.damper if t == 0.0]
    controller = DamperController(_damper_settings(damper_base, first[-1] if first else {}))
    switches = [(t, s) for t, s in scenario.damper if t > 0.0]
    impulses = list(scenario.impulses)

    n = int(math.floor(scenario.duration / stepper.period + 1e-9))
    out = np.full((4, n), np.nan)  # position, velocity, speed, torque
    speed = float(model.p["towing_speed"])
    torque = 0.0
    for k in range(n):
        t = stepper.sim_time
        wanted = scenario.speed_at(t)
        if wanted is not None and abs(wanted - speed) >= speed_resolution_m_s:
            speed = wanted
            stepper.set_model(stepper.model.with_params(towing_speed=speed))
        while impulses and impulses[0][0] <= t + 1e-12:
            stepper.kick(impulses.pop(0)[1])
        while switches and switches[0][0] <= t + 1e-12:
            controller = controller.with_settings(_damper_settings(damper_base, switches.pop(0)[1]), None)
        stepper.advance_period(torque)
        if k % VALIDITY_CHECK_PERIODS == VALIDITY_CHECK_PERIODS - 1:
            stepper.check_validity()
        x = stepper.state
        rate_now = math.nan if vel is None else float(x[vel])
        out[:, k] = (x[pos], rate_now, speed, torque)
        command = controller.on_state(stepper.sim_time, float(x[pos]), rate_now, speed)
        torque = 0.0 if command is None else command
    return PlayedScenario(
        joint=joint,
        stamps_ns=np.round((np.arange(n) + 1) * stepper.period * 1e9).astype(np.int64),
        position=out[0],
        velocity=out[1],
        towing_speed=out[2],
        yaw_torque=out[3],
        publish_rate_hz=rate,
        time_step_s=dt,
        stopped_reason=stepper.stopped_reason,
    )
