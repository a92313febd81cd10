"""The scenario file format: the :class:`Scenario` dataclass, loading and checking a file.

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
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path

import numpy as np
import yaml

from shimmy_ros.config_paths import config_dir
from shimmy_ros.scenario.groups import _check_group_entry, _unique_namespaces, group_namespace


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
