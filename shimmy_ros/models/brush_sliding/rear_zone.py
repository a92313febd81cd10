"""The rear sliding zone's exact integral (beregi2019brush, eq. (32)), written once for numpy and numba.

Small oscillations of the brush tyre slide only in a zone at the rear edge whose length grows with the
amplitude (x* + a = H / (2 a N), brush (32)). The cell ahead of that zone integrates the sticking field
extrapolated from the three nodes ahead of it (a quadratic), the zone itself the exact parabola
N (a^2 - x^2), with the stick/slip point x* in closed form (see
:mod:`~shimmy_ros.models.brush_sliding.model`). These functions are elementwise arithmetic: called
with numpy arrays they serve a whole ensemble (the numpy path gathers each member's nodes first),
compiled by numba they serve one member inside the compiled stepper
(:mod:`~shimmy_ros.models.brush_sliding.compiled`); both paths form the same sums in the same order.
"""

from __future__ import annotations

import math

import numpy as np

from shimmy_ros.integrate.compiled import jitable, select

__all__ = ["first_root", "rear_zone_terms"]


@jitable
def first_root(f0, f1, f2):
    """Return the smallest eta in [0, 1] where f0 + f1 eta + f2 eta^2 falls to 0 (0 if f0 <= 0, 1 if none).

    Parameters
    ----------
    f0, f1, f2 : float or numpy.ndarray
        Coefficients of the quadratic in the cell coordinate eta (0 at the cell's front node).

    Returns
    -------
    float or numpy.ndarray
        The first root in the cell, with the conventions above.
    """
    disc = f1 * f1 - 4.0 * f2 * f0
    real = disc >= 0.0
    sq = np.sqrt(select(real, disc, 0.0))
    qq = -0.5 * (f1 + select(f1 >= 0.0, sq, -sq))
    # The numerically stable pair of roots qq / f2 and f0 / qq; the denominators are replaced where
    # they vanish (that root is then absent) so that neither path divides by zero.
    r1 = select(f2 != 0.0, qq / select(f2 != 0.0, f2, 1.0), math.inf)
    r2 = select(qq != 0.0, f0 / select(qq != 0.0, qq, 1.0), math.inf)
    r1 = select(real & (r1 >= 0.0) & (r1 <= 1.0), r1, math.inf)
    r2 = select(real & (r2 >= 0.0) & (r2 <= 1.0), r2, math.inf)
    return select(f0 <= 0.0, 0.0, np.minimum(np.minimum(r1, r2), 1.0))


@jitable
def rear_zone_terms(p1, p2, p3, qn, xc, xj, bc, t0, t1, e0c, e1c, h, nb, g0, g1):
    """Return exact minus trapezoidal int (g0 + g1 x) q dx over the rear sliding zone's cells.

    The zone is every node behind the last sticking node j*; all node values are those of the member's
    patch grid (spacing ``h`` [m], friction limit N (a^2 - x^2) with N = ``nb``, brush (6)).

    Parameters
    ----------
    p1, p2, p3 : float or numpy.ndarray
        Deformation [m] at j*, j* - 1, j* - 2 (the quadratic of the sticking field).
    qn : float or numpy.ndarray
        Deformation [m] at j* + 1, the first node of the zone (its sign is the sliding side).
    xc, xj : float or numpy.ndarray
        Positions x [m] of nodes j* + 1 and j*.
    bc : float or numpy.ndarray
        Friction limit [m] at j* + 1.
    t0, t1 : float or numpy.ndarray
        Trapezoidal integrals of N (a^2 - x^2) and x N (a^2 - x^2) behind node j*.
    e0c, e1c : float or numpy.ndarray
        Exact integrals of N (a^2 - x^2) and x N (a^2 - x^2) from the rear edge to node j* + 1.
    h, nb : float or numpy.ndarray
        Grid spacing [m] and N [1/m].
    g0, g1 : float or numpy.ndarray
        Weight g0 + g1 x of the integral (force: 1, 0; moment about the wheel centre: 0, 1).

    Returns
    -------
    float or numpy.ndarray
        The correction to add to the trapezoidal integral [m^2 for the force weight].
    """
    e2 = 0.5 * (p1 - 2.0 * p2 + p3)
    e1 = (p2 - p1) - 3.0 * e2
    e0 = 3.0 * p1 - 3.0 * p2 + p3
    s = select(qn > 0, 1.0, select(qn < 0, -1.0, select(e0 >= 0, 1.0, -1.0)))
    # The sticking quadratic minus the limiting parabola along the cell, in eta (0 at j* + 1, 1 at j*).
    f0 = s * e0 - bc
    f1 = s * e1 - -2.0 * nb * xc * h
    f2 = s * e2 - -nb * h * h
    eta = first_root(f0, f1, f2)
    g0c, g1h = g0 + g1 * xc, g1 * h
    c0 = g0c * f0
    c1 = g0c * f1 + g1h * f0
    c2 = g0c * f2 + g1h * f1
    c3 = g1h * f2
    zone = h * eta * (c0 + eta * (c1 / 2.0 + eta * (c2 / 3.0 + eta * c3 / 4.0)))
    cell = h * (g0c * (e0 + e1 / 2.0 + e2 / 3.0) + g1h * (e0 / 2.0 + e1 / 3.0 + e2 / 4.0))
    tail = 0.5 * h * (g0 + g1 * xj) * p1 + s * (g0 * t0 + g1 * t1)
    exact_sliding = s * (g0 * e0c + g1 * e1c)
    return exact_sliding + cell - s * zone - tail
