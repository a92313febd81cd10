"""Disturbed runs of a map's ensemble, each member timed by its own linear period.

A member's window (the span one amplitude is measured over) is two periods of its own rightmost
oscillatory root, rounded up on a ladder of 2^(1/4), and its run lasts ``periods`` such periods
clipped to [``min_duration``, ``max_duration``]. Members that share a timing (and, for a stepping
that splits steps, the count of sub-steps they take alone) step as one ensemble;
none waits on a slower neighbour and none is measured differently for sharing a chunk with it, so a
map point comes out the same to the last bit whichever other points were computed beside it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from shimmy_ros.models import Model

__all__ = [
    "DECAYED",
    "DIVERGENT",
    "INVALID",
    "SINGULAR_ANGLE",
    "SUSTAINED",
    "Timing",
    "march",
    "runs",
    "subset",
]

SUSTAINED, DECAYED, DIVERGENT, INVALID = 1, 0, 2, 3
SINGULAR_ANGLE = 0.98 * 0.5 * math.pi
# Rounding the window up to this ladder lets points of similar frequency share one ensemble.
_LADDER_PER_OCTAVE = 4


@dataclass(frozen=True)
class Timing:
    """Steps per window and windows per run of every member (integer arrays of one shape (n,))."""

    per_window: np.ndarray
    windows: np.ndarray

    @classmethod
    def of_periods(cls, period_s: np.ndarray, dt: float, periods: float, min_s: float, max_s: float):
        """Return the timing of members with linear periods ``period_s`` [s] (NaN: ``max_s / periods``)."""
        period_s = np.where(np.isfinite(period_s) & (period_s > 0), period_s, max_s / periods)
        window = 2.0 ** (np.ceil(_LADDER_PER_OCTAVE * np.log2(2.0 * period_s)) / _LADDER_PER_OCTAVE)
        per_window = np.maximum(2, np.round(window / dt)).astype(np.int64)
        duration = np.clip(periods * period_s, min_s, max_s)
        windows = np.maximum(3, np.ceil(duration / (per_window * dt))).astype(np.int64)
        return cls(per_window, windows)

    def take(self, idx: np.ndarray) -> Timing:
        """Return the timing of members ``idx``."""
        return Timing(self.per_window[idx], self.windows[idx])

    def repeat(self, times: int) -> Timing:
        """Return the timing with each member repeated ``times`` times (member-major, as the ensemble)."""
        return Timing(np.repeat(self.per_window, times), np.repeat(self.windows, times))

    def with_windows(self, windows: np.ndarray | int) -> Timing:
        """Return the same windows' length with ``windows`` windows per run."""
        return Timing(
            self.per_window, np.broadcast_to(np.asarray(windows, dtype=np.int64), self.per_window.shape)
        )


def subset(model: Model, idx: np.ndarray) -> Model:
    """Return the members ``idx`` of a flat ensemble."""
    return model.with_params(**{n: np.asarray(v).ravel()[idx] for n, v in model.p.items()})


def runs(
    model: Model, x: np.ndarray, timing: Timing, keep_states: bool = False, count_from: int | None = None
):
    """Run every member of ``model`` (flat ensemble) from the start states ``x``, each by its timing.

    Returns :func:`march`'s verdicts and statistics per member; ``amp`` (and ``states``) are padded with
    NaN beyond a member's own windows, ``amp_last`` is its last window's amplitude and ``windows`` its
    count of windows. ``count_from`` defaults to half of each member's windows.
    """
    n = x.shape[0]
    dt = float(model.default_time_step)
    i_angle, i_rate = model.state_index("caster_angle"), model.state_index("caster_rate")
    longest = int(timing.windows.max()) if n else 0
    out = {
        "verdict": np.zeros(n, dtype=int),
        "amp": np.full((n, longest), np.nan),
        "amp_last": np.full(n, np.nan),
        "rate_amp": np.full(n, np.nan),
        "frequency_hz": np.full(n, np.nan),
        "x": np.array(x, dtype=float, copy=True),
        "states": np.full((n, longest) + x.shape[1:], np.nan) if keep_states else None,
        "windows": timing.windows.copy(),
    }
    # A stepping that splits steps does so for its most demanding member: group by the count too.
    substeps = np.broadcast_to(model.member_substeps(dt), (n,))
    keys = np.stack([timing.per_window, timing.windows, substeps], axis=1)
    for per_window, windows, count in np.unique(keys, axis=0):
        members = np.flatnonzero(
            (timing.per_window == per_window) & (timing.windows == windows) & (substeps == count)
        )
        group = model if members.size == n else subset(model, members)
        with np.errstate(over="ignore", invalid="ignore"):  # runs that blow up are flagged divergent
            r = march(
                group, x[members], members.size, int(windows), int(per_window), dt, i_angle, i_rate,
                keep_states, count_from,
            )  # fmt: skip
        w = int(windows)
        out["verdict"][members] = r["verdict"]
        out["amp"][members, :w] = r["amp"]
        out["amp_last"][members] = r["amp"][:, -1]
        for key in ("rate_amp", "frequency_hz", "x"):
            out[key][members] = r[key]
        if keep_states:
            out["states"][members, :w] = r["states"]
    return out


def march(
    model, x, n, windows, per_window, dt, i_angle, i_rate, keep_states=False, count_from=None, compiled=True
):
    """Step the kicked ensemble window by window, keeping amplitudes, crossings and divergence.

    Returns the verdict, the caster-angle amplitude per window, the rate amplitude and frequency [Hz]
    of the last half (from window ``count_from`` on), the final state and (``keep_states``) the state
    at the end of every window.
    """
    count_from = windows // 2 if count_from is None else count_from
    fast = model.compiled_march() if compiled else None
    if fast is not None:  # the same RK4 per member in compiled code: numpy's per-call cost dominates here
        compiled_march, members = fast
        lo, hi, rlo, rhi, ups, first_up, last_up, bad_window, x, states = compiled_march(
            np.ascontiguousarray(x, dtype=float), members, dt, per_window, windows, i_angle, i_rate,
            SINGULAR_ANGLE, count_from, keep_states,
        )  # fmt: skip
        return _verdicts(0.5 * (hi - lo), 0.5 * (rhi - rlo), bad_window, ups, first_up, last_up, x, states)
    amp = np.zeros((n, windows))
    rate_amp = np.zeros(n)
    bad_window = np.full(n, -1)
    ups = np.zeros(n)
    first_up = np.full(n, -1.0)
    last_up = np.full(n, -1.0)
    states = np.zeros((n, windows) + x.shape[1:]) if keep_states else None
    for w in range(windows):
        lo = np.full(n, np.inf)
        hi = np.full(n, -np.inf)
        rlo, rhi = lo.copy(), hi.copy()
        previous = x[:, i_angle].copy()
        for s in range(per_window):
            x = model.step(x, dt)
            bad = ~np.all(np.isfinite(x), axis=-1) | (np.abs(x[:, i_angle]) > SINGULAR_ANGLE)
            if np.any(bad):
                bad_window[bad & (bad_window < 0)] = w
                x[bad] = 0.0  # frozen at straight rolling; the verdict is kept in `bad_window`
            angle = x[:, i_angle]
            np.minimum(lo, angle, out=lo)
            np.maximum(hi, angle, out=hi)
            if w == windows - 1:
                np.minimum(rlo, x[:, i_rate], out=rlo)
                np.maximum(rhi, x[:, i_rate], out=rhi)
            if w >= count_from:  # frequency from the upward zero crossings of the second half
                up = (previous < 0) & (angle >= 0)
                t = (w * per_window + s + 1) * dt
                first_up = np.where(up & (first_up < 0), t, first_up)
                last_up = np.where(up, t, last_up)
                ups += up
            previous = angle.copy()
        amp[:, w] = 0.5 * (hi - lo)
        if keep_states:
            states[:, w] = x
        if w == windows - 1:
            rate_amp = 0.5 * (rhi - rlo)
    return _verdicts(amp, rate_amp, bad_window, ups, first_up, last_up, x, states)


def _verdicts(amp, rate_amp, bad_window, ups, first_up, last_up, x, states):
    windows = amp.shape[1]
    verdict = np.where(
        bad_window >= 0,
        np.where(bad_window == 0, INVALID, DIVERGENT),
        np.where((amp[:, -1] >= 0.85 * amp[:, windows // 2]) & (amp[:, -1] > 0), SUSTAINED, DECAYED),
    )
    with np.errstate(divide="ignore", invalid="ignore"):
        freq = np.where(ups >= 2, (ups - 1) / (last_up - first_up), np.nan)
    return {
        "verdict": verdict,
        "amp": amp,
        "rate_amp": rate_amp,
        "frequency_hz": freq,
        "x": x,
        "states": states,
    }
