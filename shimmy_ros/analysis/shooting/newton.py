"""Newton on the period map with the phase condition: one orbit, or one corrector step of a branch.

Unknowns of one orbit: the state x0 at phase 0, the period T and (in continuation) the parameter.
The period map takes N fixed steps of dt = T/N, N chosen from ``model.default_time_step`` once per
orbit or branch, so dt follows T smoothly. Phase condition: caster_angle(0) = 0 with caster_rate(0)
> 0 (mid-swing). Not the extremum caster_rate = 0: there the rate reverses and the sliding bristles
stick again, so the discretised map is least smooth exactly at the section (Newton stalled there on
the large cycle).
Unstable cycles converge as well as stable ones: Newton does not care about the multipliers.
Floquet multipliers are those of the Poincare map on that section (:func:`_multipliers`), because the
raw monodromy eigenvalue along the flow is not 1 on a sliding cycle of the discretised model.

The discretised brush model is piecewise smooth but continuous in its state and parameters: its
friction-limit switches (a bristle's outward rate frozen, the fully upwind stencil ahead of it, the
rear zone's last sticking node) blend across a band of 1 % of the limit, and the rear zone's excess
over the limit is integrated continuously in its coefficients
(:mod:`~shimmy_ros.models.brush_sliding.rear_zone`). With hard switches the map jumped by O(h) between
states 1e-12 apart, so Newton stagnated wherever a fixed point sat on a jump and whether a branch
passed its fold depended on the 12th digit of a parameter (l = 0.02 m, b_t = 0.61 N m s near the
fold at 0.1636 m/s); test/test_roundoff_invariance.py keeps that. Should Newton still stall on a
kink, continuation tries a chord Jacobian, smaller and larger steps, and keeps the best iterate below
``accept`` (noted in the branch); single shooting raises :class:`ConvergenceError`.
"""

from __future__ import annotations

import math

import numpy as np

from shimmy_ros.analysis.shooting.base import ConvergenceError
from shimmy_ros.analysis.shooting.period_map import (
    _FD_STEP,
    _FD_STEP_CHORD,
    _PeriodMap,
    _profile_max,
    _state_scale,
)


def _newton(
    pmap: _PeriodMap,
    x0: np.ndarray,
    period: float,
    param: float,
    *,
    free_param: bool,
    weights: np.ndarray | None,
    row: np.ndarray | None,
    target: np.ndarray | None,
    tol: float,
    max_iter: int,
    where: str,
    accept: float | None = None,
):
    """Newton on [Phi(x0; T, p) - x0, x0[rate], row . (z - target)] (z = u / weights when p is free).

    Returns (x0, T, p, (monodromy, dPhi/dT), jacobian in u (parameter column 0 if p fixed), profile,
    iterations, residual).
    """
    n = pmap.n
    k = pmap.k_angle
    amp0 = None
    scale = _state_scale(x0, None)
    u = np.concatenate([x0, [period, param]])
    last = math.inf
    history: list[float] = []
    fd_step = _FD_STEP
    best = None
    for it in range(max_iter + 1):
        h = fd_step * scale
        phi, mono, d_t, d_p, profile = pmap.evaluate(u[:n], u[n], u[n + 1], h, free_param)
        amp = float(np.max(np.abs(profile[:, k])))
        amp0 = amp if amp0 is None else amp0
        if amp < 1e-3 * amp0:
            raise ConvergenceError(
                f"{where}: Newton ran into straight rolling (caster amplitude fell from {amp0:.3g} rad to "
                f"{amp:.3g} rad): no cycle near the guess"
            )
        scale = _state_scale(u[:n], _profile_max(profile, n))
        res = np.concatenate([phi - u[:n], [u[k]]])
        jac = np.zeros((n + 1, n + 2))
        jac[:n, :n] = mono - np.eye(n)
        jac[:n, n] = d_t
        jac[n, k] = 1.0
        if free_param:
            jac[:n, n + 1] = d_p
            jz = jac * weights[None, :]
            z = u / weights
            res = np.concatenate([res, [row @ (z - target)]])
            big = np.vstack([jz, row])
        else:
            big = jac[:, : n + 1]
        scaled = np.concatenate([res[:n] / scale, [res[n] / scale[k]], res[n + 1 :]])
        norm = float(np.max(np.abs(scaled)))
        if not np.isfinite(norm):
            raise ConvergenceError(f"{where}: residual is not finite")
        history.append(norm)
        result = (u[:n].copy(), float(u[n]), float(u[n + 1]), (mono, d_t), jac, profile, it, norm)
        if norm < tol:
            return result
        if best is None or norm < best[-1]:
            best = result
        if it == max_iter:
            break
        if len(history) >= 4 and norm > 0.5 * history[-4]:
            # Piecewise-smooth map: Newton can cycle between the pieces around the root. Once, the
            # Jacobian is retaken as a chord over 1000x larger perturbations, which spans the pieces
            # (seen right after the damped fold); if that stalls too, a smaller continuation step (or a
            # better guess) is cheaper than more iterations.
            if fd_step == _FD_STEP:
                fd_step = _FD_STEP_CHORD
                history = [norm]
                continue
            if accept is not None and best[-1] < accept:
                # No exact fixed point within tol: a kink of the map (see continue_by_shooting).
                return best
            raise ConvergenceError(
                f"{where}: Newton stagnated at scaled residual {norm:.3g} (tol {tol:g}) after {it} iterations"
            )
        try:
            du = np.linalg.solve(big, -res)
        except np.linalg.LinAlgError as exc:
            raise ConvergenceError(f"{where}: singular Newton matrix ({exc})") from exc
        if free_param:
            du = du * weights
        else:
            du = np.concatenate([du, [0.0]])
        # The map is only piecewise smooth: a full step that makes things much worse is halved, and a
        # poor period guess must not throw the period far (or negative) in one step.
        if norm > 2.0 * last and it > 1:
            du *= 0.5
        if abs(du[n]) > 0.25 * u[n]:
            du *= 0.25 * u[n] / abs(du[n])
        last = norm
        u = u + du
        if u[n] <= 0:
            raise ConvergenceError(f"{where}: the period became negative ({u[n]:.3g} s)")
    if accept is not None and best is not None and best[-1] < accept:
        return best
    raise ConvergenceError(
        f"{where}: no convergence in {max_iter} Newton iterations (scaled residual {norm:.3g} > tol {tol:g}; "
        f"T = {u[n]:.6g} s, caster_rate(0) = {u[pmap.k_rate]:.4g} rad/s)"
    )
