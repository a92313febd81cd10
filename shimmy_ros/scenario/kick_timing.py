"""How fast the loop answered a kick: time to the peak, to ERROR, to active damping, to a settled angle.

Measured on a played scenario's samples (simulated time), per phase that starts at a kick, so the main
job's summary says what happened rather than what the scenario meant to happen.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

__all__ = ["SETTLED_BELOW_RAD", "kick_timing"]

SETTLED_BELOW_RAD = 0.02  # [rad] |caster angle| below which a kick's response counts as suppressed
ERROR_LEVEL = 2


def _first(times: np.ndarray, hit: np.ndarray, start: float, end: float) -> float | None:
    """Return the first time in [start, end) where ``hit`` holds, less ``start`` (None: never)."""
    inside = np.flatnonzero(hit & (times >= start) & (times < end))
    return round(float(times[inside[0]] - start), 4) if inside.size else None


def kick_timing(
    kick_rad_s: float,
    start: float,
    end: float,
    t: np.ndarray,
    angle: np.ndarray,
    monitor: tuple[np.ndarray, np.ndarray] | None = None,
    damper: tuple[np.ndarray, Sequence[str]] | None = None,
) -> dict:
    """Return the timing [s after the kick at ``start``] of the response within [start, end).

    ``t`` [s] and ``angle`` [rad] are the caster's samples, ``monitor`` (times [s], levels 0-2) and
    ``damper`` (times [s], mode names) as :func:`shimmy_ros.scenario.phase_summary` takes them. Keys:
    ``kick_rad_s``, ``kick_to_peak_s``, ``kick_to_error_s`` and ``kick_to_damper_active_s`` (None:
    not within the phase), ``kick_to_settled_s`` (from the kick until |angle| stays below
    :data:`SETTLED_BELOW_RAD` to the phase's end; 0 if it never reached it, None if it is above it at
    the end) and ``settled_below_rad``.
    """
    inside = (t >= start) & (t < end)
    out: dict = {"kick_rad_s": float(kick_rad_s), "settled_below_rad": SETTLED_BELOW_RAD}
    if not inside.any():
        return out
    ts, xs = t[inside], np.abs(angle[inside])
    out["kick_to_peak_s"] = round(float(ts[np.argmax(xs)] - start), 4)
    if monitor is not None:
        times, levels = (np.asarray(v) for v in monitor)
        out["kick_to_error_s"] = _first(times.astype(float), levels == ERROR_LEVEL, start, end)
    if damper is not None:
        times, modes = np.asarray(damper[0], dtype=float), np.asarray(damper[1])
        out["kick_to_damper_active_s"] = _first(times, modes == "active", start, end)
    above = np.flatnonzero(xs >= SETTLED_BELOW_RAD)
    if not above.size:
        out["kick_to_settled_s"] = 0.0
    elif above[-1] == xs.size - 1:
        out["kick_to_settled_s"] = None
    else:
        out["kick_to_settled_s"] = round(float(ts[above[-1] + 1] - start), 4)
    return out
