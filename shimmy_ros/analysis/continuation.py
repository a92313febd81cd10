"""Pseudo-arclength continuation of periodic orbits, their folds and the Hopf points of straight rolling.

Branches (one parameter): Keller's pseudo-arclength method on the collocation equations of
:mod:`~shimmy_ros.analysis.collocation` (AUTO-07p's scheme: Newton corrector on the tangent hyperplane
of a weighted norm, step size from the Newton iteration count), started at a Hopf point of straight
rolling along the critical eigenvector or from a simulated cycle. Special points, with AUTO's labels:
HB at the start, LP where the parameter component of the tangent changes sign (located by a secant on
the step length), PD / TR / BP where a nontrivial Floquet multiplier leaves the unit circle at -1, as
a complex pair, or at +1 without a fold; EP where the continuation stops (range, validity, failure).

Folds of cycles (two parameters): the minimally augmented system (Govaerts, Numerical Methods for
Bifurcations of Dynamical Equilibria, SIAM 2000, ch. 4): the orbit equations plus g = 0, where g is
the last component of the bordered solve [[A, b], [c^T, 0]] (v, g) = (0, 1) and A the Jacobian of the
orbit equations in (orbit, period); A is singular exactly at a fold. dg/dz = -w^T A_z v with w from
the transposed solve. A fold curve's extrema in the second parameter are where two folds meet: the
birth of an isola or the split of a branch (takacs2005thesis, ch. 4, Figs 40-47, 54-55).

Hopf points (two parameters): D(i omega; p1, p2) = 0 (two real equations in omega, p1, p2), continued
by the same pseudo-arclength step, D from :func:`~shimmy_ros.analysis.charts.characteristic_value`.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
import scipy.sparse as sp
from scipy.sparse.linalg import splu

from shimmy_ros.analysis.branch import Branch, OrbitPoint, count_unstable
from shimmy_ros.analysis.charts import characteristic_value
from shimmy_ros.analysis.collocation import CollocationMesh, OrbitSystem, fourier_start
from shimmy_ros.analysis.hopf_points import HopfPoint, locate_hopf, nearest_hopf
from shimmy_ros.errors import ParameterError, ShimmyError
from shimmy_ros.models import Model

__all__ = [
    "ContinuationError",
    "ContinuationSettings",
    "FoldCurve",
    "HopfCurve",
    "continue_folds",
    "continue_hopf",
    "continue_orbits",
    "orbit_from_simulation",
]


class ContinuationError(ShimmyError, RuntimeError):
    """Continuation could not start or converge; the message says where and why."""


@dataclass
class ContinuationSettings:
    """Step control and discretisation (defaults suit the caster models; all steps in the weighted norm).

    The norm weighs each state by the inverse of ``state_scales`` (default: the moduli of the critical
    eigenvector relative to its caster-angle entry, so 1 is one radian of caster angle) and the
    parameter by the inverse of its range.
    """

    ntst: int = 60
    ncol: int = 4
    ds: float = 0.01
    ds_min: float = 1e-6
    ds_max: float = 0.5
    max_points: int = 400
    newton_tol: float = 1e-9
    newton_max_iter: int = 8
    state_scales: np.ndarray | None = None
    max_period_factor: float = 50.0
    adapt_every: int = 3  # re-distribute the mesh every this many points (0: never)


def _state_scales(model: Model, settings: ContinuationSettings, eigenvector: np.ndarray | None) -> np.ndarray:
    if settings.state_scales is not None:
        return np.asarray(settings.state_scales, dtype=float)
    if eigenvector is None:
        return np.ones(model.state_size)
    ref = abs(eigenvector[model.state_index(type(model).oscillation_state)])
    scales = np.abs(eigenvector) / ref
    return np.where(scales > 1e-9, scales, 1.0)


class _Stepper:
    """Newton corrector and tangent for a system whose last equations are given by ``extra``."""

    def __init__(self, system: OrbitSystem, weights: np.ndarray, extra: Callable | None = None):
        self.system = system
        self.weights = weights
        self.extra = extra  # z, phase -> (values, rows (k x len z)) of additional equations

    def equations(self, z, phase, arc_row, arc_value):
        r = self.system.residual(z, phase)
        jac = self.system.jacobian(z, phase)
        blocks_r, blocks_j = [r], [jac]
        if self.extra is not None:
            values, rows = self.extra(z, phase)
            blocks_r.append(values)
            blocks_j.append(sp.csr_matrix(rows))
        blocks_r.append([np.dot(arc_row, z) - arc_value])
        blocks_j.append(sp.csr_matrix(arc_row[None, :]))
        return np.concatenate(blocks_r), sp.vstack(blocks_j).tocsc()

    def correct(self, z_pred, phase, arc_row, tol, max_iter):
        z = z_pred.copy()
        arc_value = float(np.dot(arc_row, z_pred))
        for it in range(1, max_iter + 1):
            try:
                res, jac = self.equations(z, phase, arc_row, arc_value)
            except ParameterError as exc:  # the corrector left the parameter's allowed range
                raise ContinuationError(str(exc)) from exc
            try:
                dz = splu(jac).solve(-res)
            except RuntimeError as exc:  # exactly singular
                raise ContinuationError(f"singular Jacobian ({exc})") from exc
            if not np.all(np.isfinite(dz)):
                raise ContinuationError("Newton step is not finite")
            z = z + dz
            size = math.sqrt(np.sum(self.weights * dz * dz))
            if size < tol * (1.0 + math.sqrt(np.sum(self.weights * z * z))):
                return z, it
        raise ContinuationError(f"Newton did not converge in {max_iter} iterations (last step {size:.2e})")

    def tangent(self, z, phase, previous):
        arc_row = self.weights * previous
        _, jac = self.equations(z, phase, arc_row, 0.0)
        rhs = np.zeros(jac.shape[0])
        rhs[-1] = 1.0
        t = splu(jac).solve(rhs)
        t = t / math.sqrt(np.sum(self.weights * t * t))
        return t if np.dot(self.weights * t, previous) >= 0 else -t


def _weights(system: OrbitSystem, scales: np.ndarray, param_ranges: list[float]) -> np.ndarray:
    nodes = system.mesh.node_weights[:, None] / scales[None, :] ** 2
    return np.concatenate([nodes.ravel(), [0.0], [1.0 / r**2 for r in param_ranges]])


def _orbit_scales(model: Model, system: OrbitSystem, z: np.ndarray, floor: np.ndarray) -> np.ndarray:
    """State scales of the norm from the orbit's own amplitudes (relative to the oscillation state's).

    Large cycles change some states far more than the small one at the Hopf point did (the trolley's
    king-pin swing grows to metres): scaling by the current orbit keeps the steps even.
    """
    u = system.split(z)[0]
    amp = 0.5 * (u.max(axis=0) - u.min(axis=0))
    ref = amp[model.state_index(type(model).oscillation_state)]
    if ref <= 0:
        return floor
    return np.maximum(floor, amp / ref)


def _domain_problem(model: Model, profile: np.ndarray) -> str:
    ok, reason = model.domain_validity(profile)
    return "" if ok else reason


@dataclass
class _Point:
    z: np.ndarray
    tangent: np.ndarray
    multipliers: np.ndarray
    label: str = ""
    orbit: OrbitPoint | None = None


def _orbit_point(system: OrbitSystem, model_names: list[str], pt: _Point, public: int) -> OrbitPoint:
    """Return the file row of a point, on the mesh the system holds now (the point's own)."""
    u, period, params = system.split(pt.z)
    amp = system.amplitudes(pt.z, model_names)
    pt.orbit = OrbitPoint(
        param=float(params[0]),
        period=period,
        amplitudes=amp,
        multipliers=pt.multipliers,
        point_type=pt.label,
        state=u[0].copy(),
        profile=system.profile(pt.z)[:, :public],
        solution={"z": pt.z.copy(), "edges": system.mesh.edges.copy(), "ncol": system.mesh.ncol},
    )
    return pt.orbit


def _crossing_label(before: np.ndarray, after: np.ndarray) -> str:
    """Return PD, TR or BP when a nontrivial multiplier crossed the unit circle between two points."""
    n_before, _ = count_unstable(before)
    n_after, _ = count_unstable(after)
    if n_before == n_after:
        return ""
    rest = np.delete(after, int(np.argmin(np.abs(after - 1.0))))
    crossing = rest[int(np.argmin(np.abs(np.abs(rest) - 1.0)))]
    if abs(crossing.imag) > 1e-6 * abs(crossing):
        return "TR"
    return "PD" if crossing.real < 0 else "BP"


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


def continue_orbits(
    model: Model,
    name: str,
    lo: float,
    hi: float,
    *,
    start: str | tuple[np.ndarray, float] = "hopf",
    hopf_near: float | None = None,
    direction: int = 1,
    settings: ContinuationSettings | None = None,
    parameter_set: str = "",
    progress: Callable[[OrbitPoint], None] | None = None,
) -> Branch:
    """Continue periodic orbits of ``model`` over parameter ``name`` in [lo, hi].

    Parameters
    ----------
    model : Model
        A smooth ODE model (a right-hand side ``rhs``) at the other parameters' values.
    name, lo, hi
        The continued parameter and its range (its unit is the parameter's).
    hopf_near : float, optional
        With several Hopf points in the range, start at the one nearest this value (default: the first).
    start : "hopf" or (samples, period)
        From the first Hopf point of straight rolling in the range, or from an orbit at the model's
        value of ``name``: its states at uniform times over one period, first and last sample at
        tau = 0 and 1 (e.g. :func:`orbit_from_simulation`).
    direction : +1 or -1
        For a start from an orbit: continue towards increasing or decreasing parameter first.
    settings : ContinuationSettings
        Mesh and step control.
    progress : callable, optional
        Called with each new point.

    Returns
    -------
    Branch
        Every converged orbit; ``status`` is "complete" or why it stopped early.
    """
    settings = settings or ContinuationSettings()
    _check_smooth(model, name, lo, hi)
    mesh = CollocationMesh(settings.ntst, settings.ncol)
    system = OrbitSystem(model, (name,), mesh)
    n = model.state_size
    public = len(type(model).states)
    names = model.state_names()[:public]
    param_unit = model.parameter(name).unit
    fixed = {k: float(v) for k, v in model.params.items() if k != name and np.ndim(v) == 0}
    branch = Branch(
        model.name,
        name,
        param_unit,
        names,
        fixed=fixed,
        parameter_set=parameter_set,
        method=(f"orthogonal collocation (ntst={settings.ntst}, ncol={settings.ncol}), pseudo-arclength"),
    )
    points: list[_Point] = []

    if isinstance(start, str):
        hopfs = locate_hopf(model, name, lo, hi)
        if not hopfs:
            raise ContinuationError(
                f"no Hopf point of straight rolling for {name} in [{lo:g}, {hi:g}] {param_unit}; start "
                "from a simulated cycle instead (--from-state)"
            )
        hopf = nearest_hopf(hopfs, hopf_near)
        if len(hopfs) > 1:
            others = ", ".join(f"{h.param:.8g}" for h in hopfs if h is not hopf)
            branch.notes.append(f"other Hopf points of straight rolling in the range: {others} {param_unit}")
        scales = _state_scales(model, settings, hopf.eigenvector)
        weights = _weights(system, scales, [hi - lo])
        shape = fourier_start(hopf.eigenvector, mesh)
        z0 = system.join(np.zeros((mesh.n_nodes, n)), 2 * math.pi / hopf.omega, [hopf.param])
        t0 = np.concatenate([shape.ravel(), [0.0, 0.0]])
        t0 = t0 / math.sqrt(np.sum(weights * t0 * t0))
        mu0 = system.multipliers(z0)
        points.append(_Point(z0, t0, mu0, "HB"))
        branch.notes.append(
            f"Hopf point at {name} = {hopf.param:.10g} {param_unit}, omega = {hopf.omega:.8g} rad/s"
        )
    else:
        samples, period = start
        samples = np.asarray(samples, dtype=float)
        if samples.ndim != 2 or samples.shape[1] != n or samples.shape[0] < 8:
            raise ParameterError(
                f"a start orbit needs samples of shape (times >= 8, {n}), got {samples.shape}"
            )
        times = np.linspace(0.0, 1.0, samples.shape[0])
        nodes = np.stack([np.interp(mesh.tau, times, samples[:, k]) for k in range(n)], axis=1)
        value = float(model.params[name])
        z0 = system.join(nodes, period, [value])
        scales = _state_scales(model, settings, None)
        if settings.state_scales is None:
            amp = 0.5 * (nodes.max(axis=0) - nodes.min(axis=0))
            ref = amp[model.state_index(type(model).oscillation_state)]
            scales = np.where(amp > 1e-9 * max(ref, 1e-300), amp / ref, 1.0)
        weights = _weights(system, scales, [hi - lo])
        stepper = _Stepper(system, weights)
        phase = system.phase_weights(nodes)
        fix = np.zeros(z0.size)
        fix[-1] = 1.0
        z0, _ = stepper.correct(z0, phase, fix, settings.newton_tol, 30)
        guess = np.zeros(z0.size)
        guess[-1] = direction * (hi - lo)
        t0 = stepper.tangent(
            z0, system.phase_weights(system.split(z0)[0]), guess / math.sqrt(np.sum(weights * guess**2))
        )
        first = _Point(z0, t0, system.multipliers(z0), "")
        for _ in range(2):  # the uniform mesh rarely suits a large cycle: adapt before the first step
            weights = _adapt(system, stepper, first, scales, [hi - lo], settings, hold_param=True)
        points.append(first)

    stepper = _Stepper(system, weights)
    base_scales = scales
    ds = settings.ds
    period0 = system.split(points[0].z)[1]
    _accept(points[0], system, names, public, progress)
    accepted = 0
    try:
        while len(points) < settings.max_points:
            prev = points[-1]
            if (
                settings.adapt_every
                and accepted
                and accepted % settings.adapt_every == 0
                and prev.label != "HB"
            ):
                if settings.state_scales is None:
                    scales = _orbit_scales(model, system, prev.z, base_scales)
                weights = _adapt(system, stepper, prev, scales, [hi - lo], settings)
            u_prev = system.split(prev.z)[0]
            ref = u_prev if prev.label != "HB" else fourier_start(hopf.eigenvector, system.mesh)
            phase = system.phase_weights(ref)
            try:
                z, iters = stepper.correct(
                    prev.z + ds * prev.tangent,
                    phase,
                    weights * prev.tangent,
                    settings.newton_tol,
                    settings.newton_max_iter,
                )
            except ContinuationError as exc:
                ds *= 0.5
                if abs(ds) < settings.ds_min:
                    branch.failed = True
                    branch.status = (
                        f"stopped: no convergence at {name} = {system.split(prev.z)[2][0]:.8g} ({exc})"
                    )
                    break
                continue
            u, period, params = system.split(z)
            problem = _domain_problem(model, system.profile(z))
            if problem:
                branch.status = (
                    f"stopped at the model's validity limit near {name} = {params[0]:.8g}: {problem}"
                )
                break
            if period > settings.max_period_factor * period0:
                branch.status = f"stopped: period {period:.4g} s grows without bound (homoclinic orbit?)"
                break
            tangent = stepper.tangent(z, system.phase_weights(u), prev.tangent)
            mu = system.multipliers(z)
            new = _Point(z, tangent, mu)
            folded = np.sign(tangent[-1]) * np.sign(prev.tangent[-1]) < 0 and prev.label != "HB"
            before = prev.multipliers
            if folded:
                fold = _refine(stepper, system, prev, ds, settings, _fold_test)
                if fold is not None:
                    fold.label = "LP"
                    points.append(fold)
                    _accept(fold, system, names, public, progress)
                    before = fold.multipliers
                    if _vanishing(fold, points, names):
                        # A "fold" at zero amplitude is a Hopf point: the branch is back at straight rolling.
                        fold.label = fold.orbit.point_type = "HB"
                        branch.status = "complete (back at a Hopf point)"
                        break
            # Just after a Hopf point the cycle's multipliers leave the circle by construction: no label.
            label = "" if folded or prev.label == "HB" else _crossing_label(before, mu)
            if label:
                crossing = _refine(stepper, system, prev, ds, settings, _crossing_test(system, before, mu))
                if crossing is not None and lo <= system.split(crossing.z)[2][0] <= hi:
                    crossing.label = label
                    points.append(crossing)
                    _accept(crossing, system, names, public, progress)
                else:  # not located: the first point past the crossing carries the label
                    new.label = label
            if not lo <= params[0] <= hi:
                end = _land_on(stepper, system, prev, lo if params[0] < lo else hi, settings)
                if end is not None:
                    points.append(end)
                    _accept(end, system, names, public, progress)
                branch.status = "complete"
                break
            points.append(new)
            accepted += 1
            _accept(new, system, names, public, progress)
            if _closed(points, names, hi - lo):
                branch.status = "complete (closed loop: an isola)"
                break
            ds = float(
                np.clip(
                    ds * (1.5 if iters <= 3 else 0.5 if iters >= 6 else 1.0), settings.ds_min, settings.ds_max
                )
            )
        else:
            branch.status = f"stopped after max_points = {settings.max_points}"
    except KeyboardInterrupt:  # Ctrl-C: keep what is computed; the command writes it
        branch.status = f"interrupted at {name} = {system.split(points[-1].z)[2][0]:.8g}"
    if points:
        last = points[-1].orbit
        last.point_type = last.point_type or "EP"
    branch.points = [p.orbit for p in points]
    trivial = [
        abs(p.multipliers[np.argmin(np.abs(p.multipliers - 1.0))] - 1.0) for p in points if p.label != "HB"
    ]
    if trivial:
        branch.notes.append(
            f"largest error of the trivial Floquet multiplier: {max(trivial):.1e} (discretisation accuracy)"
        )
    return branch


def _vanishing(point: _Point, points: list[_Point], names: list[str]) -> bool:
    """Return True when ``point``'s cycle is tiny compared with the largest on the branch so far."""
    largest = max(max(p.orbit.amplitudes[n] for n in names) for p in points)
    return max(point.orbit.amplitudes[n] for n in names) < 1e-3 * largest


def _land_on(stepper: _Stepper, system: OrbitSystem, prev: _Point, bound: float, settings) -> _Point | None:
    """Return the orbit at the range's end: from ``prev``, corrected with the parameter held at ``bound``."""
    guess = prev.z.copy()
    guess[-1] = bound
    fix = np.zeros(guess.size)
    fix[-1] = 1.0
    try:
        z, _ = stepper.correct(
            guess,
            system.phase_weights(system.split(prev.z)[0]),
            fix,
            settings.newton_tol,
            settings.newton_max_iter,
        )
    except ContinuationError:
        return None
    tangent = stepper.tangent(z, system.phase_weights(system.split(z)[0]), prev.tangent)
    return _Point(z, tangent, system.multipliers(z))


def _accept(point: _Point, system: OrbitSystem, names, public, progress) -> None:
    orbit = _orbit_point(system, names, point, public)
    if progress is not None:
        progress(orbit)


def _adapt(
    system: OrbitSystem, stepper: _Stepper, prev: _Point, scales, ranges, settings, hold_param: bool = False
) -> np.ndarray:
    """Move to a mesh adapted to ``prev``'s orbit; re-converge ``prev`` and its tangent there.

    The corrector works on the tangent hyperplane (the orbit may slide along the branch) or, with
    ``hold_param``, at the same parameter value (a start orbit asked for at that value).
    """
    old = system.mesh
    new_mesh = old.adapted(system.split(prev.z)[0], scales)
    system.set_mesh(new_mesh)
    weights = _weights(system, scales, ranges)
    stepper.weights = weights
    z = system.remesh(prev.z, old)
    tangent = system.remesh(prev.tangent, old)
    phase = system.phase_weights(system.split(z)[0])
    row = weights * tangent
    if hold_param:
        row = np.zeros(z.size)
        row[-1] = 1.0
    try:
        z, _ = stepper.correct(z, phase, row, settings.newton_tol, settings.newton_max_iter)
    except ContinuationError:
        system.set_mesh(old)  # keep the old mesh: the new one did not hold the orbit
        weights = _weights(system, scales, ranges)
        stepper.weights = weights
        return weights
    prev.z = z
    prev.tangent = stepper.tangent(z, system.phase_weights(system.split(z)[0]), tangent)
    prev.multipliers = system.multipliers(z)
    return weights


def _closed(points: list[_Point], names: list[str], param_range: float) -> bool:
    """Return True when a branch with two folds has come back to its first orbit (an isola).

    Compared in (parameter / range, amplitudes / first amplitudes): the orbits themselves differ by a
    phase shift. Back means closer to the first point than the last step was long.
    """
    if sum(p.label == "LP" for p in points) < 2 or points[0].label == "HB":
        return False

    def key(point: _Point) -> np.ndarray:
        amp = np.array([point.orbit.amplitudes[n] for n in names])
        return np.concatenate([[point.orbit.param / param_range], amp])

    scale = np.abs(key(points[0])) + 1e-12
    scale[0] = 1.0
    first, last, before = key(points[0]) / scale, key(points[-1]) / scale, key(points[-2]) / scale
    return bool(np.linalg.norm(last - first) < 1.5 * np.linalg.norm(last - before))


def _refine(stepper: _Stepper, system: OrbitSystem, prev: _Point, ds: float, settings, test) -> _Point | None:
    """Locate a zero of ``test(z, tangent)`` between ``prev`` and a step ``ds`` beyond it (secant on ds).

    Folds use the tangent's parameter component, multiplier crossings |mu| - 1 of the crossing one.
    """
    a, fa = 0.0, test(prev.z, prev.tangent)
    b = ds
    phase = system.phase_weights(system.split(prev.z)[0])
    zb = None
    fb = None
    for _ in range(12):
        if fb is None:
            trial = b
        else:
            trial = b - fb * (b - a) / (fb - fa)
            if not (min(a, b) < trial < max(a, b)):
                trial = 0.5 * (a + b)
        try:
            z, _ = stepper.correct(
                prev.z + trial * prev.tangent,
                phase,
                stepper.weights * prev.tangent,
                settings.newton_tol,
                settings.newton_max_iter,
            )
        except ContinuationError:
            return None
        t = stepper.tangent(z, system.phase_weights(system.split(z)[0]), prev.tangent)
        ft = test(z, t)
        zb = (z, t)
        if fb is None:
            b, fb = trial, ft
            continue
        if np.sign(ft) == np.sign(fa):
            a, fa = trial, ft
        else:
            b, fb = trial, ft
        if abs(ft) < 1e-8 or abs(b - a) < 1e-10 * abs(ds):
            break
    z, t = zb
    return _Point(z, t, system.multipliers(z))


def _fold_test(_z: np.ndarray, tangent: np.ndarray) -> float:
    return float(tangent[-1])


def _crossing_test(system: OrbitSystem, before: np.ndarray, after: np.ndarray):
    """Return |mu| - 1 of the multiplier that left or entered the unit circle between two points."""
    k = min(count_unstable(before)[0], count_unstable(after)[0])

    def test(z: np.ndarray, _tangent: np.ndarray) -> float:
        mu = system.multipliers(z)
        rest = np.delete(mu, int(np.argmin(np.abs(mu - 1.0))))
        return float(np.sort(np.abs(rest))[::-1][k] - 1.0)

    return test


def _check_smooth(model: Model, name: str, lo: float, hi: float) -> None:
    if not type(model).autonomous:
        raise ParameterError(
            f"model {model.name} is forced (not autonomous): its cycles are not continued here"
        )
    method = type(model).periodic_orbit_method
    if method == "shooting":
        raise ParameterError(
            f"model {model.name} is a delay or non-smooth model: continue it by shooting "
            "(shimmy_ros.analysis.shooting), not collocation"
        )
    if method != "collocation" or type(model).kernel is None:
        raise ParameterError(f"model {model.name} has no periodic-orbit analysis (no smooth right-hand side)")
    param = model.parameter(name)  # raises for an unknown name
    if not (math.isfinite(lo) and math.isfinite(hi)) or lo >= hi:
        raise ParameterError(f"range of {name} must be finite with LO < HI, got {lo:g}:{hi:g}")
    param.check(np.array([lo, hi]))


# ------------------------------------------------------------------------- folds in two parameters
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


# ------------------------------------------------------------------------- Hopf points in two parameters
@dataclass
class HopfCurve:
    """Hopf points of straight rolling over two parameters, with the frequency along the curve."""

    p1_name: str
    p2_name: str
    p1: np.ndarray
    p2: np.ndarray
    omega: np.ndarray
    status: str = "complete"


def continue_hopf(
    model: Model,
    hopf: HopfPoint,
    p1: str,
    p2: str,
    bounds: dict[str, tuple[float, float]],
    *,
    ds: float = 0.01,
    max_points: int = 500,
    direction: int = 1,
) -> HopfCurve:
    """Continue D(i omega; p1, p2) = 0 from a Hopf point found over ``p1`` (``model`` holds p2).

    ``direction`` +1 starts towards increasing ``p2``.
    """
    r1 = bounds[p1][1] - bounds[p1][0]
    r2 = bounds[p2][1] - bounds[p2][0]
    scale = np.array([max(hopf.omega, 1.0), r1, r2])

    def d_value(y):
        at = model.with_params(**{p1: y[1], p2: y[2]})
        value = complex(np.asarray(characteristic_value(at, np.array(1j * y[0]))).ravel()[0])
        return np.array([value.real, value.imag])

    def jac(y):
        cols = []
        for k in range(3):
            h = 1e-7 * scale[k]
            e = np.zeros(3)
            e[k] = h
            cols.append((d_value(y + e) - d_value(y - e)) / (2 * h))
        return np.stack(cols, axis=1)

    def newton(y, t):
        yp = y.copy()
        for _ in range(12):
            f = np.concatenate([d_value(y), [np.dot(t / scale, y - yp)]])
            full = np.vstack([jac(y), t / scale])
            dy = np.linalg.solve(full, -f)
            y = y + dy
            if np.max(np.abs(dy) / scale) < 1e-12:
                return y
        raise ContinuationError("Hopf curve: Newton did not converge")

    def tangent(y, prev):
        j = jac(y) * scale[None, :]
        _, _, vt = np.linalg.svd(j)
        t = vt[-1] * scale
        t = t / np.linalg.norm(t / scale)
        return t if np.dot(t / scale, prev / scale) >= 0 else -t

    y = np.array([hopf.omega, hopf.param, float(model.params[p2])])
    t = tangent(y, np.array([0.0, 0.0, direction * r2]))
    rows = [y]
    status = f"stopped after {max_points} points"
    step = ds
    while len(rows) < max_points:
        try:
            yn = newton(y + step * t, t)
        except (ContinuationError, np.linalg.LinAlgError, ShimmyError):
            step *= 0.5
            if step < 1e-8:
                status = f"stopped: no convergence at {p1} = {y[1]:.8g}, {p2} = {y[2]:.8g}"
                break
            continue
        if not (bounds[p1][0] <= yn[1] <= bounds[p1][1] and bounds[p2][0] <= yn[2] <= bounds[p2][1]):
            if step > 1e-6:
                step *= 0.5  # close in on the bound
                continue
            status = "complete (reached the bounds)"
            break
        t = tangent(yn, t)
        y = yn
        rows.append(y)
        step = min(step * 1.3, 0.1)
    arr = np.array(rows)
    return HopfCurve(p1, p2, arr[:, 1], arr[:, 2], arr[:, 0], status)
