"""brush_sliding stepped as machine code: SSP-RK3 over every member of an ensemble (or one system).

The same method-of-lines system and time stepping as the numpy path of
:class:`~shimmy_ros.models.brush_sliding.model.BrushSliding` (beregi2019brush, eqs (2), (6)-(9), (32)):
the transport PDE of sticking bristles on the upwind grid (the fully upwind stencil ahead of a node at
the friction limit), rates frozen where a bristle at the limit would move outwards (both switches, and
the rear zone's last sticking node, blended over the band of
:func:`~shimmy_ros.models.brush_sliding.rear_zone.limit_weight`), the trapezoidal tyre torque plus
the exact rear sliding zone (:mod:`~shimmy_ros.models.brush_sliding.rear_zone`), and
three-stage SSP-RK3 with projection onto the friction limits after every stage (the stage arithmetic
of :mod:`~shimmy_ros.models.delayed_tyre.stepping`). Written per member on floats with loops over the
patch nodes; the members are looped inside the compiled code, so one call advances a whole ensemble by
any number of steps. An ensemble keeps the lock-step sub-step count of the numpy path (that of its most
demanding member), so each member's numbers are those of the numpy path to round-off (the matrix
products of numpy sum in another order).

Operands (:func:`operands` builds them from a model): per-member rows ``P`` (m, 13) of the scalars
below, per-member node arrays ``N`` (m, 7, nodes), the two d/dxi stencils as (start, weights)
per node, and the trapezoid weights of the moment and the force.
"""

from __future__ import annotations

import math
from functools import cache

import numpy as np

from shimmy_ros.integrate import compiled as integrate_compiled
from shimmy_ros.integrate.compiled import jitable
from shimmy_ros.models.brush_sliding.rear_zone import limit_weight, rear_zone_terms
from shimmy_ros.models.delayed_tyre import stepping
from shimmy_ros.models.delayed_tyre.stepping import ssprk3_final, ssprk3_first, ssprk3_second

__all__ = ["advance_members", "compiled_march", "operands"]

# Columns of the per-member scalar rows P.
_V, _INV_A, _A, _L, _KA, _CDA, _BT, _INV_JA, _K, _NB, _H, _RELAX, _NK = range(13)
_N_SCALARS = 13
# Rows of the per-member node arrays N: l - x, friction limit, x, trapezoidal integrals of the limit
# (and x times it) behind each node, exact integrals of both from the rear edge to each node.
_LEVER, _BOUND, _XN, _T0, _T1, _P0, _P1, _BAND0, _BAND_INV = range(9)
_N_NODE_ROWS = 9
# Nodes read by one row of the patch derivative (third-order upwind-biased: two upstream, one downstream);
# the kernel's sum is written out for this many, which lets the compiler unroll it.
_STENCIL_WIDTH = 4


def _stencils(*matrices: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Return (start, weights) of every row of banded d/dxi matrices, shapes (k, n1) and (k, n1, 4).

    Row j of matrix s is d/dxi at node j = sum_i weights[s, j, i] q[start[s, j] + i]: the upwind grids
    read at most four neighbouring nodes (:func:`~shimmy_ros.models.delayed_tyre.patch.contact_patch`).
    A narrower row is padded with zero weights (starting earlier at the rear edge); adding a zero
    product is exact, so the sum is that of the row's own nodes.
    """
    k, n1 = len(matrices), matrices[0].shape[0]
    start = np.zeros((k, n1), dtype=np.int64)
    weights = np.zeros((k, n1, _STENCIL_WIDTH))
    for s, d in enumerate(matrices):
        for j in range(n1):
            cols = np.flatnonzero(d[j])
            if cols.size:
                lo = min(int(cols[0]), n1 - _STENCIL_WIDTH)
                start[s, j] = lo
                weights[s, j] = d[j, lo : lo + _STENCIL_WIDTH]
    return start, weights


def operands(model) -> tuple[np.ndarray, ...]:
    """Return the compiled stepper's operands (P, N, start, weights, wq) of a BrushSliding model.

    Taken from the attributes the numpy path computes with, so both paths use the same numbers.
    """
    shape = model.ensemble_shape
    m = int(np.prod(shape, dtype=int))
    n1 = model._n1
    p = model.p

    def member(value):
        return np.broadcast_to(np.asarray(value, dtype=float), shape).reshape(m)

    a = p["contact_half_length"]
    P = np.empty((m, _N_SCALARS))
    P[:, _V] = member(p["towing_speed"])
    P[:, _INV_A] = member(1.0 / a)
    P[:, _A] = member(a)
    P[:, _L] = member(p["caster_length"])
    P[:, _KA] = member(model._ka)
    P[:, _CDA] = member(model._cda)
    P[:, _BT] = member(model._bt)
    P[:, _INV_JA] = member(model._inv_ja)
    P[:, _K] = member(model._k)
    P[:, _NB] = member(model._nb_s)
    P[:, _H] = member(model._h_phys)
    P[:, _RELAX] = member(model._lead_relax)
    P[:, _NK] = member(p["nonlinear_kinematics"])
    flat = model._flat
    N = np.empty((m, _N_NODE_ROWS, n1))
    N[:, _LEVER] = np.broadcast_to(model._lever, shape + (n1,)).reshape(m, n1)
    rows = ((_BOUND, "b"), (_XN, "xn"), (_T0, "t0"), (_T1, "t1"), (_P0, "p0"), (_P1, "p1"))
    for row, name in rows + ((_BAND0, "band0"), (_BAND_INV, "band_inv")):
        N[:, row] = flat[name]
    start, weights = _stencils(model.patch.diff, *model._extra_derivatives())
    w0, w1 = model._force_weights()
    wq = np.ascontiguousarray(np.stack([w1, w0]))
    return P, N, start, weights, wq


@jitable
def _rates(psi, om, q, yaw, P, N, start, weights, wq, at, qdot):
    """Write dq/dt at the nodes of one member into ``qdot`` and return (dpsi/dt, domega/dt).

    The numpy path's ``_rates`` (DelayedTyre: the stick rates of brush (2) and the yaw equation (7);
    BrushSliding: the friction limit (6), the stencil switch, the rear zone (32)) on floats.
    """
    n1 = q.shape[0]
    n = n1 - 1
    v = P[_V]
    if P[_NK] != 0.0:
        vs = v * math.sin(psi)
        uc = v * math.cos(psi)
    else:  # linearised kinematics: transport at V, no q dpsi/dt term
        vs = v * psi
        uc = v
    moment = 0.0
    force = 0.0
    for j in range(n1):
        at[j] = limit_weight(q[j], N[_BOUND, j], N[_BAND0, j], N[_BAND_INV, j])
        moment += wq[0, j] * q[j]
        force += wq[1, j] * q[j]
    inv_a = P[_INV_A]
    # Stick rates (brush (2)), frozen where a bristle at the limit would move outwards (6); the rear
    # node's rate is 0 (q(-a) = 0 there, the zero-pressure edge).
    qd = -P[_RELAX] * q[0]
    qdot[0] = qd * (1.0 - at[0]) if q[0] * qd > 0.0 else qd
    for j in range(1, n):
        # A node whose downstream neighbour is at the limit reads no value across the kink: the fully
        # upwind stencil, blended in over the limit band (rear_zone.limit_weight).
        ahead = at[j + 1]
        dq = 0.0
        for s in range(2):
            share = ahead if s == 1 else 1.0 - ahead
            if share == 0.0:  # outside the band only one stencil counts
                continue
            lo = start[s, j]
            ds = (
                (weights[s, j, 0] * q[lo] + weights[s, j, 1] * q[lo + 1]) + weights[s, j, 2] * q[lo + 2]
            ) + weights[s, j, 3] * q[lo + 3]
            dq += ds * share
        u = uc - q[j] * om if P[_NK] != 0.0 else uc
        qd = vs + N[_LEVER, j] * om + (dq * inv_a) * u
        qdot[j] = qd * (1.0 - at[j]) if q[j] * qd > 0.0 else qd
    qdot[n] = 0.0
    a, l = P[_A], P[_L]
    torque = P[_KA] * (a * moment - l * force)
    if P[_CDA] != 0.0:
        sd0 = 0.0
        sd1 = 0.0
        for j in range(n1):
            sd0 += qdot[j] * wq[0, j]
            sd1 += qdot[j] * wq[1, j]
        torque = torque + P[_CDA] * (a * sd0 - l * sd1)
    # Rear zone: every node behind the last sticking node j* (j* >= 2; none sticking: as if j* = 2).
    # Each candidate j is weighted by how far it sticks while every node behind it is at the limit
    # (the limit weights' product), so the zone moves continuously as nodes reach or leave their limit.
    corr = 0.0
    behind = 1.0
    for jj in range(n - 1, 1, -1):
        share = behind * (1.0 - at[jj]) if jj > 2 else behind
        behind *= at[jj]
        if share > 0.0:
            corr += share * rear_zone_terms(
                q[jj],
                q[jj - 1],
                q[jj - 2],
                q[jj + 1],
                N[_XN, jj + 1],
                N[_XN, jj],
                N[_BOUND, jj + 1],
                N[_T0, jj],
                N[_T1, jj],
                N[_P0, jj + 1],
                N[_P1, jj + 1],
                P[_H],
                P[_NB],
                -l,
                1.0,
            )
        if behind == 0.0:
            break
    torque = torque + P[_K] * corr
    return om, (torque - P[_BT] * om + yaw) * P[_INV_JA]


@jitable
def _project(value, bound):
    """Return ``value`` clipped onto [-bound, bound] (np.minimum/maximum: NaN stays NaN, as in numpy)."""
    return np.maximum(np.minimum(value, bound), -bound)


@jitable
def _advance_member(psi, om, q, q1, q2, k, at, Pi, Ni, u, start, weights, wq, h, n_sub_steps):
    """Return (psi, omega) after ``n_sub_steps`` SSP-RK3 sub-steps of ``h`` [s]; ``q`` is advanced in place.

    ``q1``, ``q2``, ``k``, ``at`` are scratch rows of the patch's length.
    """
    bound = Ni[_BOUND]
    n1 = q.size
    for _ in range(n_sub_steps):
        d1p, d1o = _rates(psi, om, q, u, Pi, Ni, start, weights, wq, at, k)
        p1, o1 = ssprk3_first(psi, h, d1p), ssprk3_first(om, h, d1o)
        for j in range(n1):
            q1[j] = _project(ssprk3_first(q[j], h, k[j]), bound[j])
        d2p, d2o = _rates(p1, o1, q1, u, Pi, Ni, start, weights, wq, at, k)
        p2, o2 = ssprk3_second(psi, p1, h, d2p), ssprk3_second(om, o1, h, d2o)
        for j in range(n1):
            q2[j] = _project(ssprk3_second(q[j], q1[j], h, k[j]), bound[j])
        d3p, d3o = _rates(p2, o2, q2, u, Pi, Ni, start, weights, wq, at, k)
        psi, om = ssprk3_final(psi, p2, h, d3p), ssprk3_final(om, o2, h, d3o)
        for j in range(n1):
            q[j] = _project(ssprk3_final(q[j], q2[j], h, k[j]), bound[j])
    return psi, om


@jitable
def _load_member(x, i, q, bound):
    """Return (psi, omega) of member ``i`` of ``x`` and its deformation in ``q``, projected.

    A state off the admissible set (a shooting iterate, a perturbed edge node) is projected onto it
    first, so the map does not depend on values the model can never hold.
    """
    for j in range(q.size):
        q[j] = _project(x[i, 2 + j], bound[j])
    return x[i, 0], x[i, 1]


@jitable
def _advance_members(x, P, N, start, weights, wq, yaw, dt, nsub, n_steps):
    """Return the states (m, size) after ``n_steps`` steps of ``dt`` [s], each ``nsub`` SSP-RK3 sub-steps."""
    m, size = x.shape
    n1 = size - 2
    out = np.empty((m, size))
    q, q1, q2, k, at = np.empty(n1), np.empty(n1), np.empty(n1), np.empty(n1), np.empty(n1)
    for i in range(m):
        psi, om = _load_member(x, i, q, N[i][_BOUND])
        psi, om = _advance_member(
            psi, om, q, q1, q2, k, at, P[i], N[i], yaw[i], start, weights, wq, dt / nsub, n_steps * nsub
        )
        out[i, 0] = psi
        out[i, 1] = om
        for j in range(n1):
            out[i, 2 + j] = q[j]
    return out


@jitable
def _window_march(
    x, P, N, start, weights, wq, dt, nsub, per_window, windows, i_a, i_b, bound, count_from, keep
):
    """March every member (no input) through windows of steps, with the statistics of a kernel model's march.

    Returns what :func:`~shimmy_ros.integrate.kernel_marches.compiled_window_march`'s march does, from the
    member stepping of :func:`_advance_members` (one step at a time, as the numpy loop over ``step``).
    """
    m, size = x.shape
    n1 = size - 2
    y = x.copy()
    out = integrate_compiled.window_outputs(m, windows, keep, size)
    states = out[8]
    q, q1, q2, k, at = np.empty(n1), np.empty(n1), np.empty(n1), np.empty(n1), np.empty(n1)
    row = np.empty(size)
    h = dt / nsub
    for i in range(m):
        psi, om = _load_member(x, i, q, N[i][_BOUND])
        row[0], row[1] = psi, om
        for j in range(n1):
            row[2 + j] = q[j]
        for w in range(windows):
            previous = row[i_a]
            for s in range(per_window):
                psi, om = _advance_member(
                    psi, om, q, q1, q2, k, at, P[i], N[i], 0.0, start, weights, wq, h, nsub
                )
                row[0], row[1] = psi, om
                for j in range(n1):
                    row[2 + j] = q[j]
                previous = integrate_compiled.record_step(
                    out, row, i, w, s, previous, per_window, windows, dt, i_a, i_b, bound, count_from
                )
                psi, om = row[0], row[1]  # zero where the step left validity (frozen at straight rolling)
                for j in range(n1):
                    q[j] = row[2 + j]
            if keep:
                for j in range(size):
                    states[i, w, j] = row[j]
        for j in range(size):
            y[i, j] = row[j]
    return out[0], out[1], out[2], out[3], out[4], out[5], out[6], out[7], y, states


@jitable
def _profile_march(x, P, N, start, weights, wq, dt, nsub, steps, n_public):
    """Return (states, member 0's first ``n_public`` states at every step): shooting's period map.

    The member stepping of :func:`_advance_members`, one step at a time (as the numpy loop over ``step``).
    """
    m, size = x.shape
    n1 = size - 2
    y = np.empty((m, size))
    profile = np.empty((steps + 1, n_public))
    q, q1, q2, k, at = np.empty(n1), np.empty(n1), np.empty(n1), np.empty(n1), np.empty(n1)
    row = np.empty(size)
    for i in range(m):
        psi, om = x[i, 0], x[i, 1]
        for j in range(n1):
            q[j] = x[i, 2 + j]
        for s in range(steps + 1):
            row[0], row[1] = psi, om
            for j in range(n1):
                row[2 + j] = q[j]
            if i == 0:
                for j in range(n_public):
                    profile[s, j] = row[j]
            if s == steps:
                break
            psi, om = _load_member(row.reshape(1, size), 0, q, N[i][_BOUND])
            psi, om = _advance_member(
                psi, om, q, q1, q2, k, at, P[i], N[i], 0.0, start, weights, wq, dt / nsub, nsub
            )
        for j in range(size):
            y[i, j] = row[j]
    return y, profile


# Numba's disk cache (cache=True) checks only the file of the cached function itself, but the stepper
# inlines the rear zone, the SSP-RK3 stages and select() from other files: an edit there would still
# load the old machine code. As for the towed wheel, the cached function is a closure over a hash of
# the source of every module it can inline from (this package, delayed_tyre/stepping.py and
# integrate/compiled.py); numba's cache key includes a closure's cell contents, so an edit to any of
# those compiles afresh, once, and an unchanged tree loads the cached code (well under a second).


def _source_key() -> str | None:
    """Return the disk-cache key: the source of this package and of what the compiled code inlines."""
    return integrate_compiled.package_source_key(__package__, stepping, integrate_compiled)


def _keyed(source_key: str):
    """Return _advance_members wrapped in a closure over ``source_key`` (the cache key, see above)."""

    def run(x, P, N, start, weights, wq, yaw, dt, nsub, n_steps):  # pragma: no cover - compiled
        source_key  # noqa: B018 - referenced, so it is a closure cell and thus part of numba's cache key
        return _advance_members(x, P, N, start, weights, wq, yaw, dt, nsub, n_steps)

    return run


def _keyed_march(source_key: str):
    """Return _window_march wrapped in a closure over ``source_key`` (the cache key, see above)."""

    def march(x, P, N, start, weights, wq, dt, nsub, per_window, windows, i_a, i_b, bound, count_from, keep):  # noqa: E501  # pragma: no cover - compiled
        source_key  # noqa: B018 - a closure cell, part of numba's cache key
        return _window_march(
            x, P, N, start, weights, wq, dt, nsub, per_window, windows, i_a, i_b, bound, count_from, keep
        )

    return march


def _keyed_profile(source_key: str):
    """Return _profile_march wrapped in a closure over ``source_key`` (the cache key, see above)."""

    def march(x, P, N, start, weights, wq, dt, nsub, steps, n_public):  # pragma: no cover - compiled
        source_key  # noqa: B018 - a closure cell, part of numba's cache key
        return _profile_march(x, P, N, start, weights, wq, dt, nsub, steps, n_public)

    return march


@cache
def _compiled_advance():
    """Return :func:`_advance_members` compiled (from numba's disk cache if fresh); None without numba."""
    return integrate_compiled.njit_with_source_cache(
        _advance_members, _keyed, _source_key(), error_model="numpy"
    )


@cache
def _compiled_march(profile: bool):
    """Return :func:`_profile_march` or :func:`_window_march` compiled (disk cache if fresh), or None."""
    plain, keyed = (_profile_march, _keyed_profile) if profile else (_window_march, _keyed_march)
    return integrate_compiled.njit_with_source_cache(plain, keyed, _source_key(), error_model="numpy")


def compiled_march(model, ops: tuple[np.ndarray, ...], profile: bool):
    """Return (march, ops) for a flat BrushSliding ensemble with operands ``ops``; None without numba.

    ``profile`` false: ``march(x, ops, dt, per_window, windows, i_a, i_b, bound, count_from, keep)``,
    a map build's window march with the signature and results of
    :func:`~shimmy_ros.integrate.kernel_marches.compiled_window_march`'s; true: ``march(x, ops, dt, steps,
    n_public)``, shooting's period map as
    :func:`~shimmy_ros.integrate.kernel_marches.compiled_profile_march`'s. Both with the model's sub-step
    count for ``dt``.
    """
    run = _compiled_march(profile)
    if run is None:
        return None

    def window(x, ops, dt, per_window, windows, i_a, i_b, bound, count_from, keep):
        P, N, start, weights, wq = ops
        return run(
            x, P, N, start, weights, wq, float(dt), int(model.substeps(dt)), int(per_window), int(windows),
            int(i_a), int(i_b), float(bound), int(count_from), bool(keep),
        )  # fmt: skip

    def period(x, ops, dt, steps, n_public):
        P, N, start, weights, wq = ops
        return run(x, P, N, start, weights, wq, float(dt), int(model.substeps(dt)), int(steps), int(n_public))

    return (period if profile else window), ops


def advance_members(
    ops: tuple[np.ndarray, ...], x: np.ndarray, yaw: np.ndarray, dt: float, nsub: int, n_steps: int
):
    """Return the flat states (m, size) after ``n_steps`` compiled steps; None without numba.

    ``ops`` from :func:`operands`, ``x`` (m, size) C-contiguous floats, ``yaw`` (m,) torques [N m],
    ``nsub`` SSP-RK3 sub-steps per step of ``dt`` [s].
    """
    run = _compiled_advance()
    if run is None:
        return None
    P, N, start, weights, wq = ops
    return run(x, P, N, start, weights, wq, yaw, float(dt), int(nsub), int(n_steps))
