"""Folds of cycles continued in two parameters (the minimally augmented system).

Folds of cycles (two parameters): the minimally augmented system (Govaerts, Numerical Methods for
Bifurcations of Dynamical Equilibria, SIAM 2000, ch. 4): the orbit equations plus g = 0, where g is
the last component of the bordered solve [[A, b], [c^T, 0]] (v, g) = (0, 1) and A the Jacobian of the
orbit equations in (orbit, period); A is singular exactly at a fold. dg/dz = -w^T A_z v with w from
the transposed solve. A fold curve's extrema in the second parameter are where two folds meet: the
birth of an isola or the split of a branch (takacs2005thesis, ch. 4, Figs 40-47, 54-55).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
import scipy.sparse as sp
from scipy.sparse.linalg import splu

from shimmy_ros.analysis.branch import OrbitPoint
from shimmy_ros.analysis.collocation import CollocationMesh, OrbitSystem
from shimmy_ros.analysis.continuation.base import (
    ContinuationError,
    ContinuationSettings,
    _domain_problem,
    _Stepper,
    _weights,
)
from shimmy_ros.errors import ParameterError
from shimmy_ros.models import Model


@dataclass
class FoldCurve:
    """Folds of cycles over two parameters; ``extrema`` index where ``p2`` turns (two folds meet)."""

    model: str
    p1_name: str
    p2_name: str
    p1: np.ndarray
    p2: np.ndarray
    period: np.ndarray
    amplitude: np.ndarray  # of the oscillation state
    extrema: list[int] = field(default_factory=list)
    status: str = "complete"


def _bordered_solve(a: sp.csc_matrix, b: np.ndarray, c: np.ndarray):
    size = a.shape[0]
    big = sp.bmat([[a, sp.csr_matrix(b[:, None])], [sp.csr_matrix(c[None, :]), None]]).tocsc()
    lu = splu(big)
    rhs = np.zeros(size + 1)
    rhs[-1] = 1.0
    right = lu.solve(rhs)
    left = lu.solve(rhs, trans="T")
    return right[:size], right[size], left[:size]


def continue_folds(
    model: Model,
    fold: OrbitPoint,
    p1: str,
    p2: str,
    bounds: dict[str, tuple[float, float]],
    *,
    direction: int = 1,
    settings: ContinuationSettings | None = None,
    max_points: int = 200,
    progress: Callable[[int], None] | None = None,
) -> FoldCurve:
    """Continue a fold of cycles (an ``LP`` point of a branch over ``p1``) in the parameters (p1, p2).

    ``model`` holds the value of ``p2`` at which ``fold`` was found; ``bounds`` limits both parameters;
    ``direction`` +1 starts towards increasing ``p2``.
    """
    settings = settings or ContinuationSettings()
    if fold.solution is None:
        raise ContinuationError("the fold point carries no collocation solution to start from")
    for name in (p1, p2):
        model.parameter(name)
        if name not in bounds:
            raise ParameterError(f"bounds for {name} missing")
    solution = fold.solution
    mesh = CollocationMesh(len(solution["edges"]) - 1, solution["ncol"], solution["edges"])
    system = OrbitSystem(model, (p1, p2), mesh)
    z = np.concatenate([solution["z"], [float(model.params[p2])]])
    amp = fold.amplitudes
    names = model.state_names()[: len(type(model).states)]
    scales = np.ones(model.state_size)
    ref = amp[type(model).oscillation_state]
    for i, nm in enumerate(names):
        if amp.get(nm, 0) > 0:
            scales[i] = amp[nm] / ref
    r1 = bounds[p1][1] - bounds[p1][0]
    r2 = bounds[p2][1] - bounds[p2][0]
    weights = _weights(system, scales, [r1, r2])
    size = system.nu + 1
    state = {"b": None, "c": None}

    def start_vectors(zz, phase):
        a = system.a_matrix(zz, phase)
        rng = np.random.default_rng(0)
        b, c = rng.standard_normal(size), rng.standard_normal(size)
        for _ in range(3):
            v, _, w = _bordered_solve(a, b, c)
            c, b = v / np.linalg.norm(v), w / np.linalg.norm(w)
        state["b"], state["c"] = b, c

    def extra(zz, phase):
        a = system.a_matrix(zz, phase)
        v, g, w = _bordered_solve(a, state["b"], state["c"])
        grad = -system.fold_gradient(zz, v, w, phase)
        return np.array([g]), grad[None, :]

    stepper = _Stepper(system, weights, extra)
    phase = system.phase_weights(system.split(z)[0])
    start_vectors(z, phase)
    fix = np.zeros(z.size)
    fix[-1] = 1.0  # hold p2 while converging onto the fold
    z, _ = stepper.correct(z, phase, fix, settings.newton_tol, 20)
    guess = np.zeros(z.size)
    guess[-1] = direction * r2
    tangent = stepper.tangent(z, phase, guess / math.sqrt(np.sum(weights * guess**2)))
    rows = [(z, tangent)]
    osc_name = [type(model).oscillation_state]
    amps = [system.amplitudes(z, osc_name)[osc_name[0]]]  # on the mesh each point was computed on
    extrema: list[int] = []
    ds = settings.ds
    status = f"stopped after {max_points} points"
    while len(rows) < max_points:
        zp, tp = rows[-1]
        if settings.adapt_every and len(rows) % settings.adapt_every == 0:
            old = system.mesh
            system.set_mesh(old.adapted(system.split(zp)[0], scales))
            weights = _weights(system, scales, [r1, r2])
            stepper.weights = weights
            zq, tq = system.remesh(zp, old), system.remesh(tp, old)
            state["b"] = np.concatenate([system.remesh(state["b"][:-1], old)[: system.nu], state["b"][-1:]])
            state["c"] = np.concatenate([system.remesh(state["c"][:-1], old)[: system.nu], state["c"][-1:]])
            try:
                zq, _ = stepper.correct(
                    zq,
                    system.phase_weights(system.split(zq)[0]),
                    weights * tq,
                    settings.newton_tol,
                    settings.newton_max_iter,
                )
                rows[-1] = (zq, stepper.tangent(zq, system.phase_weights(system.split(zq)[0]), tq))
                zp, tp = rows[-1]
            except ContinuationError:
                status = _fold_end(system, rows, p1, p2, "the adapted mesh did not hold the fold")
                break
        phase = system.phase_weights(system.split(zp)[0])
        try:
            zn, iters = stepper.correct(
                zp + ds * tp, phase, weights * tp, settings.newton_tol, settings.newton_max_iter
            )
        except ContinuationError as exc:
            ds *= 0.5
            if ds < settings.ds_min:
                status = _fold_end(system, rows, p1, p2, str(exc))
                break
            continue
        v, _, w = _bordered_solve(system.a_matrix(zn, phase), state["b"], state["c"])
        state["c"], state["b"] = v / np.linalg.norm(v), w / np.linalg.norm(w)
        tn = stepper.tangent(zn, system.phase_weights(system.split(zn)[0]), tp)
        if not (bounds[p1][0] <= zn[-2] <= bounds[p1][1] and bounds[p2][0] <= zn[-1] <= bounds[p2][1]):
            status = "complete (left the bounds)"
            break
        problem = _domain_problem(model, system.profile(zn))
        if problem:
            status = f"stopped at the model's validity limit: {problem}"
            break
        if np.sign(tn[-1]) != np.sign(tp[-1]):
            # p2 turns between the last two points: locate it now, on the mesh both were computed on
            turn = _refine_turn(stepper, system, (zp, tp), weights, settings)
            if turn is not None:
                extrema.append(len(rows))
                rows.append(turn)
                amps.append(system.amplitudes(turn[0], osc_name)[osc_name[0]])
        rows.append((zn, tn))
        amps.append(system.amplitudes(zn, osc_name)[osc_name[0]])
        if progress is not None:
            progress(len(rows))
        ds = float(
            np.clip(
                ds * (1.5 if iters <= 3 else 0.5 if iters >= 6 else 1.0), settings.ds_min, settings.ds_max
            )
        )
    return FoldCurve(
        model.name,
        p1,
        p2,
        np.array([r[0][-2] for r in rows]),
        np.array([r[0][-1] for r in rows]),
        np.array([system.split(r[0])[1] for r in rows]),
        np.array(amps),
        extrema,
        status,
    )


def _fold_end(system: OrbitSystem, rows, p1: str, p2: str, why: str) -> str:
    """Say why a fold curve ended; a vanishing cycle means it reached a generalised Hopf point."""
    amps = [np.ptp(system.split(z)[0], axis=0).max() for z, _ in rows[:1]] + [
        np.ptp(system.split(rows[-1][0])[0], axis=0).max()
    ]
    z = rows[-1][0]
    where = f"{p1} = {z[-2]:.8g}, {p2} = {z[-1]:.8g}"
    if amps[-1] < 0.2 * amps[0]:
        return (
            f"ended: the cycle shrinks towards zero near {where} (a generalised Hopf point, where the fold "
            "meets the Hopf curve)"
        )
    return f"stopped at {where}: {why}"


def _refine_turn(stepper, system, start, weights, settings):
    """Locate where the second parameter turns, by a secant on the step length from ``start``."""
    z0, t0 = start
    phase = system.phase_weights(system.split(z0)[0])
    a, fa = 0.0, t0[-1]
    b, fb = None, None
    trial = settings.ds
    best = None
    for _ in range(20):
        try:
            z, _ = stepper.correct(
                z0 + trial * t0, phase, weights * t0, settings.newton_tol, settings.newton_max_iter
            )
        except ContinuationError:
            return best
        t = stepper.tangent(z, system.phase_weights(system.split(z)[0]), t0)
        best = (z, t)
        if b is None and np.sign(t[-1]) == np.sign(fa):
            a, fa, trial = trial, t[-1], 2 * trial
            continue
        if b is None or np.sign(t[-1]) != np.sign(fa):
            b, fb = trial, t[-1]
        else:
            a, fa = trial, t[-1]
        if abs(t[-1]) < 1e-9 or abs(b - a) < 1e-12:
            break
        trial = b - fb * (b - a) / (fb - fa)
        if not (min(a, b) < trial < max(a, b)):
            trial = 0.5 * (a + b)
    return best
