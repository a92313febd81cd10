"""Coulomb events of the towed wheel inside a fixed step: numpy for ensembles, compiled for one system.

The transitions of antali_towed: roll -> slip when the required force T* leaves the friction cone
|T| <= mu N ((15)-(17)), the slip then starting along the repelling limit direction (Sect. 5.3);
slip -> roll when the slip speed |u| reaches 0 in finite time (Sect. 5.4.1), re-slipping at once
where T* is still outside the cone (region 2, area 'd' of Fig. 7). Both paths below run the same
rules on the physics of :mod:`~shimmy_ros.models.towed_wheel.kernels`, to round-off the same numbers.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from shimmy_ros.integrate.compiled import jitable, rk4_combine, rk4_stage, select
from shimmy_ros.integrate.fixed_step import rk4_step
from shimmy_ros.models.towed_wheel.kernels import (
    _B11,
    _B12,
    _B22,
    _MODE,
    _MODE_NAMES,
    _MUN,
    _UX,
    _UY,
    ROLLING,
    SLIPPING,
    _caster_rate,
    _cols,
    _coulomb_slip_force,
    _dynamics,
    _excess,
    _mech,
    _seed_slip,
    _sub,
    _sync_rate,
    towed_wheel_rolling_kernel,
    towed_wheel_slipping_kernel,
)

# Event handling constants (fractions of the step dt, or of the local time scale |u|/|u'|).
_SUBSTEP_FRACTION = 0.25  # slipping sub-step <= this * |u|/|u'| near u = 0
_STIFF_FRACTION = 1.0  # ... and <= this / (slip-direction relaxation rate mu N lambda_max(B)/|u|)
_SNAP_FRACTION = 1e-5  # bridge the last time-to-zero linearly once below this * dt
_SEED_FRACTION = 1e-5  # a new slip starts as u = R tau0 n with tau0 = this * dt
_BISECTIONS = 50  # roll -> slip crossing located to dt / 2**50
_MAX_SUBSTEPS = 2000  # safety cap per step (a chattering accumulation point would need infinitely many)
# The cap is also reached by a slip that starts at a located roll -> slip crossing: there |T*| = mu N
# exactly, so R = 0 in the seed u = R tau0 n and |u| stays near 1e-25 m/s; such a step finishes its
# remaining time with one plain RK4 sub-step; seen in elastic king-pin runs and under a yaw torque.

# Event codes of the compiled Coulomb stepper.
_ROLL_TO_SLIP, _SLIP_TO_ROLL = 0, 1
_EVENT_NAMES = (("rolling", "slipping"), ("slipping", "rolling"))


@dataclass
class StepReport:
    """What happened inside one step: rolling time per member [s] and transitions (flat index, offset)."""

    time_rolling: np.ndarray
    events: list[tuple[int, float, str, str]] = field(default_factory=list)


@jitable
def _slip_probe(x, p, u, rem, dt):
    """Return (first RK4 stage, sub-step h, snap) of a slipping member with ``rem`` [s] left in the step.

    The slip direction relaxes at the rate mu N lambda_max(B)/|u| (stiff near u = 0): h resolves it and
    the time scale |u|/|u'| of the approach to / departure from u = 0. snap: the time-to-zero
    |u|/(-d|u|/dt) is below _SNAP_FRACTION dt and within the step, h is that time (bridged linearly).
    """
    mc = _mech(x, p, u)
    tx, ty = _coulomb_slip_force(x, p, mc)
    d = _dynamics(mc, tx, ty)
    ux, uy = x[_UX], x[_UY]
    speed = np.hypot(ux, uy)
    rate = np.hypot(d[2], d[3])
    radial = (ux * d[2] + uy * d[3]) / np.maximum(speed, 1e-300)
    tau = select(radial < 0.0, speed / np.maximum(-radial, 1e-300), math.inf)
    snap = np.logical_or(tau <= np.minimum(_SNAP_FRACTION * dt, rem), speed == 0.0)
    b11, b12, b22 = mc[_B11], mc[_B12], mc[_B22]
    b_max = 0.5 * (b11 + b22) + np.hypot(0.5 * (b11 - b22), b12)
    limit = p[_MUN] * b_max / _STIFF_FRACTION + rate / _SUBSTEP_FRACTION
    h = select(snap, select(np.isfinite(tau), tau, 0.0), np.minimum(rem, speed / np.maximum(limit, 1e-300)))
    return (d[0], d[1], d[2], d[3], d[4], d[5], 0.0 * d[0]), h, snap


# ----------------------------------------------------------------------------- one system, compiled
# The event logic of _coulomb_step_members for a single system, written on floats (state as a 7-tuple)
# and compiled by numba; the physics are the elementwise kernels.


@jitable
def _axpy(x, a, k):
    """Return the 7-tuple x + a k (an RK4 stage point)."""
    return (
        rk4_stage(x[0], a, k[0]),
        rk4_stage(x[1], a, k[1]),
        rk4_stage(x[2], a, k[2]),
        rk4_stage(x[3], a, k[3]),
        rk4_stage(x[4], a, k[4]),
        rk4_stage(x[5], a, k[5]),
        rk4_stage(x[6], a, k[6]),
    )


# One RK4 driver for the three kernels. Inlined into its callers by numba: as a plain call, the extra
# level between the event logic and the kernels cost 5-6 % of the compiled stepping speed.
@jitable(inline=True)
def _rk4(kern, y, p, u, h, k1):
    """Return one RK4 step of ``kern`` by ``h`` from the 7-tuple ``y``; ``k1`` is the slope at ``y``."""
    k2 = kern(_axpy(y, 0.5 * h, k1), p, u)
    k3 = kern(_axpy(y, 0.5 * h, k2), p, u)
    k4 = kern(_axpy(y, h, k3), p, u)
    return (
        rk4_combine(y[0], h, k1[0], k2[0], k3[0], k4[0]),
        rk4_combine(y[1], h, k1[1], k2[1], k3[1], k4[1]),
        rk4_combine(y[2], h, k1[2], k2[2], k3[2], k4[2]),
        rk4_combine(y[3], h, k1[3], k2[3], k3[3], k4[3]),
        rk4_combine(y[4], h, k1[4], k2[4], k3[4], k4[4]),
        rk4_combine(y[5], h, k1[5], k2[5], k3[5], k4[5]),
        rk4_combine(y[6], h, k1[6], k2[6], k3[6], k4[6]),
    )


@jitable
def _rk4_rolling(y, p, u, h):
    return _rk4(towed_wheel_rolling_kernel, y, p, u, h, towed_wheel_rolling_kernel(y, p, u))


@jitable
def _with_rate(y, p):
    return (y[0], _caster_rate(y, p), y[2], y[3], y[4], y[5], y[6])


@jitable
def _roll_substep(y, p, u, h):
    """Roll by ``h`` or, if |T*| leaves the cone, to just past the crossing; return (state, time used)."""
    y1 = _rk4_rolling(y, p, u, h)
    if _excess(y1, p, u) > 0.0:
        lo, hi = 0.0, h
        for _ in range(_BISECTIONS):
            mid = 0.5 * (lo + hi)
            if _excess(_rk4_rolling(y, p, u, mid), p, u) > 0.0:
                hi = mid
            else:
                lo = mid
        y1 = _rk4_rolling(y, p, u, hi)
        h = hi
    return _with_rate((y1[0], y1[1], 0.0, 0.0, y1[4], y1[5], y1[6]), p), h


@jitable
def _slip_substep(y, p, u, rem, dt):
    """One slipping sub-step; return (state, time used, whether the slip reached zero)."""
    d0, h, snap = _slip_probe(y, p, u, rem, dt)
    if snap:
        y1 = _axpy(y, h, d0)
        y1 = (y1[0], y1[1], 0.0, 0.0, y1[4], y1[5], y1[6])
    else:
        y1 = _rk4(towed_wheel_slipping_kernel, y, p, u, h, d0)
    return _with_rate(y1, p), h, snap


@jitable
def _start_slip(y, p, u, dt, t_used):
    tau0 = min(_SEED_FRACTION * dt, max(dt - t_used, 0.0))
    return _seed_slip(y, p, u, tau0), t_used + tau0


@jitable
def _record(events, n_ev, step, off, kind):
    events[0, n_ev] = step
    events[1, n_ev] = off
    events[2, n_ev] = kind
    return n_ev + 1


@jitable
def _coulomb_step(y, p, u, dt, step, events, n_ev):
    """One Coulomb step of one system, as :func:`_coulomb_step_members`; return (state, t_roll, n_ev)."""
    mode = ROLLING if y[_MODE] > 0.5 else SLIPPING
    ux, uy = y[_UX], y[_UY]
    if mode == ROLLING:
        ux, uy = 0.0, 0.0
    if ux == 0.0 and uy == 0.0:
        mode = ROLLING
    y = _with_rate((y[0], y[1], ux, uy, y[4], y[5], mode), p)
    tiny = 1e-12 * dt
    t_used = 0.0
    t_roll = 0.0
    finished = False
    for _ in range(_MAX_SUBSTEPS):
        rem = dt - t_used
        if not rem > tiny:
            finished = True
            break
        if y[_MODE] == ROLLING and _excess(y, p, u) > 0.0:
            n_ev = _record(events, n_ev, step, t_used, _ROLL_TO_SLIP)
            y, t_used = _start_slip(y, p, u, dt, t_used)
        rem = dt - t_used
        if y[_MODE] == ROLLING:
            y, h = _roll_substep(y, p, u, rem)
            t_used += h
            t_roll += h
        elif rem > tiny:
            y, h, snap = _slip_substep(y, p, u, rem, dt)
            t_used += h
            if snap:
                n_ev = _record(events, n_ev, step, t_used, _SLIP_TO_ROLL)
                y = (y[0], y[1], y[2], y[3], y[4], y[5], ROLLING)
                if not _excess(y, p, u) <= 0.0:  # region 2, area 'd': slips again at once
                    n_ev = _record(events, n_ev, step, t_used, _ROLL_TO_SLIP)
                    y, t_used = _start_slip(y, p, u, dt, t_used)
    if not finished:  # pragma: no cover - safety net for an accumulation of events
        rem = dt - t_used
        if rem > tiny:
            if y[_MODE] == ROLLING:
                y = _rk4_rolling(y, p, u, rem)
                t_roll += rem
            else:
                y = _rk4(towed_wheel_slipping_kernel, y, p, u, rem, towed_wheel_slipping_kernel(y, p, u))
    return _with_rate(y, p), t_roll, n_ev


# ----------------------------------------------------------------------------- ensembles, numpy
# The same rules on (M, 7) state arrays: every member runs its own sub-steps, and a pass of the loop
# advances each active member by one sub-step in its current mode.


def _coulomb_step_members(X, P, Mk, dt) -> tuple[np.ndarray, list[tuple[int, float, str, str]]]:
    """Advance the (M, 7) Coulomb states ``X`` (in place) by one step ``dt`` [s] through numpy.

    ``P`` the kernel rows of the M members, ``Mk`` their torques (M,). Returns the rolling time per
    member [s] and the events (member index, time offset in the step [s], from mode, to mode) in time
    order. A slipping flag with exactly zero slip (a hand-made state) is first set to rolling without
    recording a transition.
    """
    M = X.shape[0]
    X[:, _MODE] = np.where(X[:, _MODE] > 0.5, ROLLING, SLIPPING)
    roll0 = X[:, _MODE] == ROLLING
    X[roll0, _UX] = 0.0
    X[roll0, _UY] = 0.0
    X[(X[:, _UX] == 0) & (X[:, _UY] == 0), _MODE] = ROLLING
    _sync_rate(X, P)
    t_used = np.zeros(M)
    t_roll = np.zeros(M)
    events: list[tuple[int, float, str, str]] = []

    def record(idx, frm, to):
        events.extend((int(i), float(t_used[i]), _MODE_NAMES[frm], _MODE_NAMES[to]) for i in idx)

    def start_slip(idx):
        """Seed a slip along the repelling limit direction at the members ``idx`` (u = 0 there)."""
        tau0 = np.minimum(_SEED_FRACTION * dt, np.maximum(dt - t_used[idx], 0.0))
        X[idx] = _cols(_seed_slip(X[idx].T, _sub(P, idx), Mk[idx], tau0))
        t_used[idx] += tau0

    for _ in range(_MAX_SUBSTEPS):
        rem = dt - t_used
        active = rem > 1e-12 * dt
        if not active.any():
            break
        # Rolling members whose required force left the cone start slipping now.
        ri = np.nonzero(active & (X[:, _MODE] == ROLLING))[0]
        if ri.size:
            out = ri[_excess(X[ri].T, _sub(P, ri), Mk[ri]) > 0]
            if out.size:
                record(out, ROLLING, SLIPPING)
                start_slip(out)
        rem = dt - t_used
        ri = np.nonzero(active & (X[:, _MODE] == ROLLING))[0]
        if ri.size:
            h = _roll_phase(X, ri, rem[ri], P, Mk)
            t_used[ri] += h
            t_roll[ri] += h
        si = np.nonzero(active & (X[:, _MODE] == SLIPPING) & (rem > 1e-12 * dt))[0]
        if si.size:
            arrived = _slip_phase(X, si, rem[si], P, Mk, t_used, dt)
            if arrived.size:
                stick = arrived[_excess(X[arrived].T, _sub(P, arrived), Mk[arrived]) <= 0]
                again = np.setdiff1d(arrived, stick)
                record(arrived, SLIPPING, ROLLING)
                X[arrived, _MODE] = ROLLING
                if again.size:
                    record(again, ROLLING, SLIPPING)
                    start_slip(again)
    else:  # pragma: no cover - safety net for an accumulation of events
        _finish_plainly(X, P, Mk, dt - t_used, t_roll, 1e-12 * dt)
    _sync_rate(X, P)
    events.sort(key=lambda e: (e[1], e[0]))
    return t_roll, events


def _rk4_mode(kern, X, P, Mk, h):
    """One RK4 step of ``kern`` (rolling or slipping kernel) with per-member steps ``h``."""
    return rk4_step(lambda y: _cols(kern(y.T, P, Mk)), X, h[:, None])


def _finish_plainly(X, P, Mk, rem, t_roll, tiny) -> None:
    """Finish the members with time left by one RK4 sub-step in their current mode."""
    left = np.nonzero(rem > tiny)[0]
    rolling = X[:, _MODE] == ROLLING
    for kern, idx in (
        (towed_wheel_rolling_kernel, left[rolling[left]]),
        (towed_wheel_slipping_kernel, left[~rolling[left]]),
    ):
        if idx.size:
            X[idx] = _rk4_mode(kern, X[idx], _sub(P, idx), Mk[idx], rem[idx])
    t_roll[left] += np.where(rolling[left], rem[left], 0.0)


def _roll_phase(X, idx, h, P, Mk) -> np.ndarray:
    """Advance rolling members by ``h`` or, if |T*| leaves the cone, to just past the crossing."""
    Ps, Ms = _sub(P, idx), Mk[idx]
    X0 = X[idx]
    kern = towed_wheel_rolling_kernel
    X1 = _rk4_mode(kern, X0, Ps, Ms, h)
    bad = np.nonzero(_excess(X1.T, Ps, Ms) > 0)[0]
    if bad.size:
        Pb, Mb, Xb = _sub(Ps, bad), Ms[bad], X0[bad]
        lo, hi = np.zeros(bad.size), h[bad].copy()
        for _ in range(_BISECTIONS):
            mid = 0.5 * (lo + hi)
            out = _excess(_rk4_mode(kern, Xb, Pb, Mb, mid).T, Pb, Mb) > 0
            lo, hi = np.where(out, lo, mid), np.where(out, mid, hi)
        X1[bad] = _rk4_mode(kern, Xb, Pb, Mb, hi)
        h = h.copy()
        h[bad] = hi
    X1[:, _UX] = 0.0
    X1[:, _UY] = 0.0
    _sync_rate(X1, Ps)
    X[idx] = X1
    return h


def _slip_phase(X, idx, rem, P, Mk, t_used, dt) -> np.ndarray:
    """One slipping sub-step per member; return the members whose slip reached zero (u set to 0).

    A member whose time-to-zero |u|/(-d|u|/dt) is below _SNAP_FRACTION * dt (and within the step)
    is moved there linearly instead of taking a sub-step (:func:`_slip_probe`).
    """
    Ps, Ms = _sub(P, idx), Mk[idx]
    X0 = X[idx]
    d0, h, snap = _slip_probe(X0.T, Ps, Ms, rem, dt)
    D0 = _cols(d0)
    hh = h[:, None]
    # The probe's slope is the first RK4 stage: not evaluated twice.
    X1 = rk4_step(lambda y: _cols(towed_wheel_slipping_kernel(y.T, Ps, Ms)), X0, hh, k1=D0)
    if snap.any():
        X1[snap] = X0[snap] + hh[snap] * D0[snap]
        X1[snap, _UX] = 0.0
        X1[snap, _UY] = 0.0
    _sync_rate(X1, Ps)
    X[idx] = X1
    t_used[idx] += h
    return idx[snap]
