"""The phase summary of a run: per phase the caster angle, the monitor's levels and the damper's modes.

A run splits into phases at the scenario's events
(:meth:`~shimmy_ros.scenario.scenario_file.Scenario.phase_bounds`); the main job's summary and its
report give each phase its peak and final amplitude, the time at each monitor level and in each
damper mode, the rules raised and, after a kick, the response's timing.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from shimmy_ros.scenario.kick_timing import kick_timing
from shimmy_ros.scenario.scenario_file import Scenario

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
    response's timing (:func:`shimmy_ros.scenario.kick_timing.kick_timing`).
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
