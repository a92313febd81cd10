"""Special points along a shooting branch: stability counts, their confirmation, the fold's location.

Used by :func:`~shimmy_ros.analysis.shooting.continue_by_shooting` to label LP, PD and TR points.
"""

from __future__ import annotations

import numpy as np

from shimmy_ros.analysis.branch import Branch, OrbitPoint
from shimmy_ros.analysis.shooting.period_map import (
    _FD_STEP,
    _multipliers,
    _PeriodMap,
    _profile_max,
    _state_scale,
)


def _classify(multipliers: np.ndarray) -> tuple[int, int, int]:
    """Count multipliers outside the unit circle, trivial one excluded: (real > 0, real < 0, complex)."""
    mu = np.asarray(multipliers, dtype=complex).ravel()
    if mu.size:
        mu = np.delete(mu, int(np.argmin(np.abs(mu - 1.0))))
    out = mu[np.abs(mu) > 1.0]
    real = np.abs(out.imag) <= 1e-6 * np.abs(out)
    return int(np.sum(real & (out.real > 0))), int(np.sum(real & (out.real < 0))), int(np.sum(~real) // 2)


def _confirm_stability(pmap: _PeriodMap, point: OrbitPoint, k: int) -> tuple[int, int, int]:
    """Re-take the monodromy matrix with 10x smaller and larger perturbations where stability changed.

    The discretised map is piecewise smooth: now and then one perturbed member switches a bristle
    between sticking and sliding at another stage and spoils its column (an isolated point with a
    multiplier of 1.5 on a stable branch was seen). The majority of the three classifications is kept,
    with the multipliers of an evaluation that has it.
    """
    n = pmap.n
    scale = _state_scale(point.state, _profile_max(point.profile, n))
    takes = [point.multipliers]
    for factor in (0.1, 10.0):
        _, mono, d_t, _, _ = pmap.evaluate(
            point.state, point.period, point.param, factor * _FD_STEP * scale, False
        )
        takes.append(_multipliers((mono, d_t), k)[0])
    classes = [_classify(mu) for mu in takes]
    counts = [sum(c) for c in classes]
    median = sorted(counts)[1]
    pick = counts.index(median)
    point.multipliers = takes[pick]
    return classes[pick]


def _fold_between(z0, z1, tau0, tau1, k: int) -> tuple[float, float]:
    """Return (fraction along the step, scaled parameter) of the fold between two branch points.

    The parameter along the step is the cubic Hermite interpolant of the two points' parameters and
    of their tangents' parameter components (arclength derivatives of opposite sign, so its derivative,
    a quadratic, has a root in the step). Unlike a parabola through the last three points, this only
    uses the two orbits that bracket the turn and their tangents, so an unevenly spaced earlier point
    cannot throw the estimate off.
    """
    step = float(np.linalg.norm(z1 - z0))
    p0, p1 = float(z0[k]), float(z1[k])
    m0, m1 = float(tau0[k]) * step, float(tau1[k]) * step
    # p(u) = h00 p0 + h10 m0 + h01 p1 + h11 m1 on u in [0, 1]; p'(u) = a u^2 + b u + c.
    qa = 6.0 * p0 + 3.0 * m0 - 6.0 * p1 + 3.0 * m1
    qb = -6.0 * p0 - 4.0 * m0 + 6.0 * p1 - 2.0 * m1
    qc = m0
    roots = np.roots([qa, qb, qc]) if abs(qa) > 1e-300 else np.array([-qc / qb])
    roots = [r.real for r in np.atleast_1d(roots) if abs(r.imag) < 1e-12 and -1e-9 <= r.real <= 1 + 1e-9]
    u = min(roots, key=lambda r: abs(r - 0.5)) if roots else 0.5
    u = min(max(u, 0.0), 1.0)
    h00, h10 = 2 * u**3 - 3 * u**2 + 1, u**3 - 2 * u**2 + u
    h01, h11 = -2 * u**3 + 3 * u**2, u**3 - u**2
    return u, h00 * p0 + h10 * m0 + h01 * p1 + h11 * m1


def _note_fold(branch: Branch, lp: OrbitPoint, z0, z1, tau0, tau1, weights, n) -> None:
    """Note the fold located between the two orbits that bracket the turn, and its row ``lp`` of the table.

    The located turn (parameter and amplitude interpolated along the step) comes first; the row of the
    table marked for it (LP, or the label it already had) follows with its own parameter and amplitude,
    so that each fold's note can be told from the others' and found in the table, also where a long
    step puts the located turn far from the orbits either side.
    """
    u, p_scaled = _fold_between(z0, z1, tau0, tau1, n + 1)
    before, after = branch.points[-2:]
    amp = [p.amplitudes["caster_angle"] for p in (before, after)]
    a_star = amp[0] + u * (amp[1] - amp[0])
    p_star = p_scaled * weights[n + 1]
    name = branch.param_name
    branch.notes.append(
        f"fold (LP) at {name} = {p_star:.8g}, caster amplitude {a_star:.6g} rad (located between the "
        f"orbits at {name} = {before.param:.8g} and {after.param:.8g}; {lp.point_type} row at {name} = "
        f"{lp.param:.8g}, caster amplitude {lp.amplitudes['caster_angle']:.6g} rad)"
    )
