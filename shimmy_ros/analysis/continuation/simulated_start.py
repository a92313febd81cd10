"""A start for continuation from a simulation: one period of the cycle a run settles on.

Started from a state, the run goes to the stable cycle near it; the cut period is a guess that
:func:`~shimmy_ros.analysis.continuation.continue_orbits` corrects onto the collocation orbit.
"""

from __future__ import annotations

import numpy as np

from shimmy_ros.analysis.collocation import CollocationMesh
from shimmy_ros.analysis.continuation.base import ContinuationError
from shimmy_ros.models import Model


def orbit_from_simulation(
    model: Model, state: np.ndarray, settle_time: float, mesh: CollocationMesh, max_periods: int = 2000
) -> tuple[np.ndarray, float]:
    """Run from ``state`` for ``settle_time`` [s] (scipy DOP853), then cut one period; return (samples, T).

    The period is the mean spacing of the last upward zero crossings of the oscillation state; the
    orbit is sampled at the mesh's node times over one period. A run whose amplitude still changes
    by more than 1 % per period is refused. The result is a starting guess: continuation corrects it
    onto the exact orbit (a cycle with a multiplier near 1 settles slowly).
    """
    from scipy.integrate import solve_ivp

    def f(_t, x):
        return model.rhs(x)

    probe = solve_ivp(
        f,
        (0.0, settle_time),
        np.asarray(state, dtype=float),
        method="DOP853",
        rtol=1e-10,
        atol=1e-12,
        dense_output=True,
    )
    if not probe.success:
        raise ContinuationError(f"simulation to the cycle failed: {probe.message}")
    i = model.state_index(type(model).oscillation_state)
    t = np.linspace(0.5 * settle_time, settle_time, 4000 * max(1, int(settle_time)))
    sig = probe.sol(t)[i]
    ups = np.flatnonzero((sig[:-1] < 0) & (sig[1:] >= 0))
    if ups.size < 3:
        raise ContinuationError(
            "the simulation does not settle on an oscillation (fewer than 3 periods seen)"
        )
    times = t[ups] - sig[ups] * (t[ups + 1] - t[ups]) / (sig[ups + 1] - sig[ups])
    period = float(np.mean(np.diff(times[-min(ups.size, 6) :])))
    last = (t >= times[-2]) & (t < times[-1])
    before = (t >= times[-3]) & (t < times[-2])
    amp_last, amp_before = np.ptp(sig[last]), np.ptp(sig[before])
    change = abs(amp_last - amp_before) / max(amp_last, 1e-300)
    if change > 1e-2 or amp_last < 1e-9:
        raise ContinuationError(
            f"the run from the given state has not settled on a cycle after {settle_time:g} s (amplitude "
            f"still changes by {100 * change:.2g} % per period); start from a larger state or settle longer "
            "(--settle)"
        )
    start = probe.sol(times[-2])
    one = solve_ivp(f, (0.0, period), start, method="DOP853", rtol=1e-11, atol=1e-13, dense_output=True)
    return one.sol(mesh.tau * period).T, period
