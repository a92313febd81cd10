"""Which way a run from a given state went: settled on a cycle, decayed to straight rolling, still changing.

Used where a cycle is sought from a simulated start (``shimmy continue --from-state``): the analysis'
own settle runs refuse a run that has not settled, but a relative change measured on round-off (a run
that decayed to 1e-25 rad) reads as "still changing". Here the run is made on the model's fixed step
(the one ``shimmy simulate`` makes: an adaptive run stops resolving an amplitude below its absolute
tolerance) and its amplitude per period judged against a floor below which it is round-off.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["SettleOutcome", "oscillation_state", "settle_outcome", "settle_signal"]

# Below the floor an amplitude is round-off of straight rolling, not a cycle: the absolute part is the
# analysis' own (it refuses a cycle under 1e-9 peak-to-peak), the relative part follows the run's
# largest swing (a kick of another size or unit). A relative change is never taken of such amplitudes.
_ROUND_OFF_FLOOR = 1e-9
_ROUND_OFF_FRACTION = 1e-6
# The analysis takes a run as settled when its amplitude changes by at most this per period.
SETTLED_CHANGE = 1e-2
# A run far below its largest swing that shrinks by more than that per period over its last periods,
# at a ratio that does not rise towards 1, is on its way to straight rolling: a decay keeps its ratio
# (linear) or shrinks faster (below an unstable cycle), a run approaching a cycle shrinks by less and less.
_DECAYING_FRACTION = 1e-3
_RATIO_RISE = 0.1  # of the mean shrinkage per period


@dataclass(frozen=True)
class SettleOutcome:
    """The verdict on a run: ``kind`` is decayed, decaying, too_few, changing or settled.

    ``end`` is the amplitude (half peak-to-peak) over the last period in the state's unit, ``shrink``
    the fraction lost per period (decaying), ``change`` the relative change over the last period
    (changing; None where the period before was round-off), ``late_periods`` the zero crossings in the
    run's second half (settled needs 3).
    """

    kind: str
    end: float
    shrink: float = 0.0
    change: float | None = None
    late_periods: int = 0


def oscillation_state(model) -> str:
    """Return the state whose zero crossings the analysis cuts periods at (shooting reads caster_angle)."""
    return (
        "caster_angle" if type(model).periodic_orbit_method == "shooting" else type(model).oscillation_state
    )


def settle_signal(model, state, settle: float):
    """Return (t [s], oscillation state) of ``settle`` [s] on the model's fixed step; None if it stops."""
    run, _ = model.simulate_run(np.asarray(state, dtype=float), settle, dt=float(model.default_time_step))
    if run.stopped_reason:
        return None
    return np.asarray(run.t), np.asarray(run.x[:, model.state_index(oscillation_state(model))])


def settle_outcome(t: np.ndarray, sig: np.ndarray, settle: float) -> SettleOutcome:
    """Judge a run of ``settle`` [s] from its samples ``sig`` at times ``t`` [s] (see the module)."""
    swing = 0.5 * float(np.ptp(sig))  # the run's largest, for a kick its first
    floor = max(_ROUND_OFF_FLOOR, _ROUND_OFF_FRACTION * swing)
    ups = np.flatnonzero((sig[:-1] < 0) & (sig[1:] >= 0))
    amps = np.array([0.5 * np.ptp(sig[a : b + 1]) for a, b in zip(ups[:-1], ups[1:], strict=True)])
    # Without two full periods the last tenth of the run stands for its end.
    end = float(amps[-1]) if amps.size else 0.5 * float(np.ptp(sig[int(0.9 * sig.size) :]))
    if end < floor:
        return SettleOutcome("decayed", end)
    last = amps[-5:]
    ratios = last[1:] / last[:-1] if last.size == 5 and last.min() >= floor else np.array([])
    if ratios.size and ratios.max() < 1.0 - SETTLED_CHANGE and end < _DECAYING_FRACTION * swing:
        if ratios[-1] - ratios[0] <= _RATIO_RISE * (1.0 - float(np.mean(ratios))):
            return SettleOutcome("decaying", end, shrink=1.0 - float(ratios[-1]))
    # The analysis judges the run's second half: fewer than 3 periods there is a refusal of its own.
    late = int(np.count_nonzero(t[ups] >= 0.5 * settle))
    if amps.size < 2:
        return SettleOutcome("too_few", end, late_periods=late)
    if amps[-2] < floor:
        return SettleOutcome("changing", end, late_periods=late)
    rel = float(amps[-1] / amps[-2] - 1.0)
    kind = "settled" if abs(rel) <= SETTLED_CHANGE and late >= 3 else "changing"
    return SettleOutcome(kind, end, change=rel, late_periods=late)
