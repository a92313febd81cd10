"""Branches of periodic orbits over one parameter by collocation and pseudo-arclength continuation.

Branches (one parameter): Keller's pseudo-arclength method on the collocation equations of
:mod:`~shimmy_ros.analysis.collocation` (AUTO-07p's scheme: Newton corrector on the tangent hyperplane
of a weighted norm, step size from the Newton iteration count), started at a Hopf point of straight
rolling along the critical eigenvector or from a simulated cycle. Special points, with AUTO's labels:
HB at the start, LP where the parameter component of the tangent changes sign (located by a secant on
the step length), PD / TR / BP where a nontrivial Floquet multiplier leaves the unit circle at -1, as
a complex pair, or at +1 without a fold; EP where the continuation stops (range, validity, failure).
"""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np

from shimmy_ros.analysis.branch import Branch, OrbitPoint
from shimmy_ros.analysis.collocation import CollocationMesh, OrbitSystem, fourier_start
from shimmy_ros.analysis.continuation.base import (
    ContinuationError,
    ContinuationSettings,
    _domain_problem,
    _Stepper,
    _weights,
)
from shimmy_ros.analysis.continuation.special_points import (
    _accept,
    _closed,
    _crossing_label,
    _crossing_test,
    _fold_test,
    _land_on,
    _Point,
    _refine,
    _vanishing,
)
from shimmy_ros.analysis.hopf_points import locate_hopf, nearest_hopf
from shimmy_ros.errors import ParameterError
from shimmy_ros.models import Model


def _state_scales(model: Model, settings: ContinuationSettings, eigenvector: np.ndarray | None) -> np.ndarray:
    if settings.state_scales is not None:
        return np.asarray(settings.state_scales, dtype=float)
    if eigenvector is None:
        return np.ones(model.state_size)
    ref = abs(eigenvector[model.state_index(type(model).oscillation_state)])
    scales = np.abs(eigenvector) / ref
    return np.where(scales > 1e-9, scales, 1.0)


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
