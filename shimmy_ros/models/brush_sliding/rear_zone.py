"""The rear sliding zone's exact integral (beregi2019brush, eq. (32)), written once for numpy and numba.

Small oscillations of the brush tyre slide only in a zone at the rear edge whose length grows with the
amplitude (x* + a = H / (2 a N), brush (32)). The cell ahead of that zone integrates the sticking field
extrapolated from the three nodes ahead of it (a quadratic), clipped to the limiting parabola
N (a^2 - x^2) on either side: the excess over the limit is integrated exactly over the parts of the
cell where it is positive (:func:`positive_part_integral`), which puts the stick/slip point x* at the
quadratic's root in closed form and, unlike an integral up to a selected root, is continuous in the
nodes' values. :func:`limit_weight` says how far a node is at its limit, across a narrow band, for
the stepping's switches (see :mod:`~shimmy_ros.models.brush_sliding.model`). These functions are
elementwise arithmetic: called with numpy arrays they serve a whole ensemble (the numpy path gathers
each member's nodes first), compiled by numba they serve one member inside the compiled stepper
(:mod:`~shimmy_ros.models.brush_sliding.compiled`); both paths form the same sums in the same order.
"""

from __future__ import annotations

import numpy as np

from shimmy_ros.integrate.compiled import jitable, select

__all__ = ["LIMIT_BAND", "limit_band", "limit_weight", "positive_part_integral", "rear_zone_terms"]


# Width of the band below the friction limit, relative to it, in which a node counts as partly at the
# limit (:func:`limit_weight`). The stepping's switches (a bristle's outward rate frozen, the fully upwind
# stencil ahead of it, the last sticking node j*) blend across it instead of flipping at |q| = B, so the
# discretised map is continuous in state and parameters: with a hard switch a state 1e-12 away from
# another stepped into a different branch of the map (an O(h) jump), and Newton on the period map
# stagnated wherever its fixed point sat on such a jump. With a band of 1e-3 B the map was continuous
# but the branch near the folds of beregi2019brush Figs 7 and 10 still had a staircase of micro-folds
# 1.3e-4 m/s wide (nodes reaching their limits one by one, resolved with small continuation steps),
# so the fold the continuation sampled moved by 1.1e-4 m/s with its step sequence; 1e-2 B smooths it
# into one fold whose speed is the same to 1e-9 m/s under every perturbation of
# test/test_roundoff_invariance.py, and moves the folds by 5e-5 (b_t = 0) and 1e-4 m/s (b_t = 0.61)
# against 1e-3 B, inside the 20-node grid's own error (0.7 % in amplitude).
LIMIT_BAND = 1e-2


def limit_band(bound):
    """Return (start, inverse width) of the limit band at each node, the operands of :func:`limit_weight`.

    Precomputed once per model, so a weight costs a subtraction and a product, not a division.
    """
    bound = np.asarray(bound, dtype=float)
    start = (1.0 - LIMIT_BAND) * bound
    inverse = np.where(bound > 0.0, 1.0 / np.where(bound > 0.0, LIMIT_BAND * bound, 1.0), 0.0)
    return start, inverse


@jitable
def limit_weight(q, bound, band_start, band_inverse):
    """Return how far a node is at its friction limit: 0 below (1 - LIMIT_BAND) B, 1 at B, C1 between.

    Parameters
    ----------
    q : float or numpy.ndarray
        Deformation [m] at the node.
    bound : float or numpy.ndarray
        Its friction limit B = N (a^2 - x^2) [m] (0 at the patch edges, which always count as at it).
    band_start, band_inverse : float or numpy.ndarray
        (1 - LIMIT_BAND) B [m] and 1 / (LIMIT_BAND B) [1/m] (0 at the edges), from :func:`limit_band`.

    Returns
    -------
    float or numpy.ndarray
        The weight in [0, 1]; exactly 1 iff |q| >= B, exactly 0 below the band.
    """
    size = np.abs(q)
    t = np.minimum(np.maximum((size - band_start) * band_inverse, 0.0), 1.0)
    return select(size >= bound, 1.0, t * t * (3.0 - 2.0 * t))


@jitable
def _primitive(eta, c0, c1, c2, c3):
    """Return int_0^eta (c0 + c1 e + c2 e^2 + c3 e^3) de."""
    return eta * (c0 + eta * (c1 / 2.0 + eta * (c2 / 3.0 + eta * c3 / 4.0)))


@jitable
def positive_part_integral(f0, f1, f2, g0, g1):
    """Return int_0^1 (g0 + g1 eta) max(f0 + f1 eta + f2 eta^2, 0) d eta, exactly.

    The cell is split at the quadratic's real roots inside it and the polynomial is integrated over
    the pieces where it is positive (sign at each piece's midpoint). Unlike the integral up to the
    first root, this is continuous in the coefficients: a root entering the cell, a double root, or
    the quadratic's sign at eta = 0 changing moves the result by as little as the coefficients move.

    Parameters
    ----------
    f0, f1, f2 : float or numpy.ndarray
        Coefficients of the quadratic in the cell coordinate eta.
    g0, g1 : float or numpy.ndarray
        The linear weight g0 + g1 eta.

    Returns
    -------
    float or numpy.ndarray
        The integral (per unit eta).
    """
    disc = f1 * f1 - 4.0 * f2 * f0
    real = disc >= 0.0
    sq = np.sqrt(select(real, disc, 0.0))
    qq = -0.5 * (f1 + select(f1 >= 0.0, sq, -sq))
    # The numerically stable pair of roots qq / f2 and f0 / qq; an absent root is put outside the cell.
    r1 = select(real & (f2 != 0.0), qq / select(f2 != 0.0, f2, 1.0), 2.0)
    r2 = select(real & (qq != 0.0), f0 / select(qq != 0.0, qq, 1.0), 2.0)
    u1 = np.minimum(np.maximum(np.minimum(r1, r2), 0.0), 1.0)
    u2 = np.minimum(np.maximum(np.maximum(r1, r2), 0.0), 1.0)
    c0 = g0 * f0
    c1 = g0 * f1 + g1 * f0
    c2 = g0 * f2 + g1 * f1
    c3 = g1 * f2
    one = 1.0 + 0.0 * f0
    at1, at2, at3 = (
        _primitive(u1, c0, c1, c2, c3),
        _primitive(u2, c0, c1, c2, c3),
        _primitive(one, c0, c1, c2, c3),
    )
    # The pieces [0, u1], [u1, u2], [u2, 1], each counted where the quadratic is positive at its midpoint.
    m1, m2, m3 = 0.5 * u1, 0.5 * (u1 + u2), 0.5 * (u2 + one)
    total = select(f0 + m1 * (f1 + m1 * f2) > 0.0, at1, 0.0)
    total = total + select(f0 + m2 * (f1 + m2 * f2) > 0.0, at2 - at1, 0.0)
    total = total + select(f0 + m3 * (f1 + m3 * f2) > 0.0, at3 - at2, 0.0)
    return total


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
    # The sticking quadratic minus the limiting parabola along the cell, in eta (0 at j* + 1, 1 at j*),
    # on either side: where it is positive the bristles slide on that side's limit instead.
    b1, b2 = -2.0 * nb * xc * h, -nb * h * h
    g0c, g1h = g0 + g1 * xc, g1 * h
    beyond = positive_part_integral(e0 - bc, e1 - b1, e2 - b2, g0c, g1h)
    below = positive_part_integral(-e0 - bc, -e1 - b1, -e2 - b2, g0c, g1h)
    cell = h * (g0c * (e0 + e1 / 2.0 + e2 / 3.0) + g1h * (e0 / 2.0 + e1 / 3.0 + e2 / 4.0))
    tail = 0.5 * h * (g0 + g1 * xj) * p1 + s * (g0 * t0 + g1 * t1)
    exact_sliding = s * (g0 * e0c + g1 * e1c)
    return exact_sliding + cell - h * (beyond - below) - tail
