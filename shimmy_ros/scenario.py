"""Main-job scenarios: a model, a towing-speed profile, impulses and damper switches over time.

A scenario file (config/scenarios/*.yaml) holds::

    name, description
    duration: 20.0                     # s of simulated time
    model, parameter_set, options, overrides (model parameters, SI)
    initial_caster_angle: 0.0          # rad
    speed_profile: [[t, v], ...]       # s, m/s; linear in between, held beyond the ends
    impulses: [[t, delta_rate], ...]   # s, rad/s caster-rate kicks
    damper: [[t, {mode: ..., ...}], ...]   # damper_node parameters switched at t

Scaling the duration scales every time in it, so a shorter run keeps the same story.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path

import numpy as np
import yaml

from shimmy_ros.config_paths import config_dir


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
        events = sorted({0.0, self.duration, *(t for t, _ in self.impulses), *(t for t, _ in self.damper)})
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
    )


LEVEL_NAMES = ("OK", "WARN", "ERROR")  # the monitor's levels (diagnostic_msgs/DiagnosticStatus numbers)


def phase_summary(
    scenario: Scenario,
    t: np.ndarray,
    angle: np.ndarray,
    monitor: tuple[np.ndarray, np.ndarray] | None = None,
) -> list[dict]:
    """Summarise the caster angle [rad] per phase: peak, and amplitude over the phase's last second.

    ``monitor`` (simulated times [s], levels 0-2) adds per phase the time [s] at each monitor level,
    the highest level and the level at the phase's end (:func:`phase_levels`).
    """
    bounds = scenario.phase_bounds()
    levels = phase_levels(bounds, *monitor) if monitor is not None else None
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
        phases.append(phase)
    return phases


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
    t, level = t[ok], level[ok].astype(int)
    out = []
    for start, end in zip(bounds[:-1], bounds[1:], strict=True):
        # the verdict holding at each moment of [start, end): the last one at or before it
        edges = np.concatenate(([start], t[(t > start) & (t < end)], [end]))
        held = np.searchsorted(t, edges[:-1], side="right") - 1
        spent = dict.fromkeys(LEVEL_NAMES, 0.0)
        seen = []
        for j, width in zip(held, np.diff(edges), strict=True):
            if j >= 0:
                name = LEVEL_NAMES[min(max(level[j], 0), 2)]
                spent[name] += float(width)
                seen.append(level[j])
        out.append(
            {
                "monitor_time_at_level_s": {k: round(v, 6) for k, v in spent.items()},
                "monitor_highest_level": LEVEL_NAMES[max(seen)] if seen else None,
                "monitor_level_at_end": LEVEL_NAMES[level[held[-1]]] if seen else None,
            }
        )
    return out
