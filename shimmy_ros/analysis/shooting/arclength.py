"""The predictor-corrector driver: pseudo-arclength continuation of shot orbits over one parameter.

Continuation (:func:`continue_by_shooting`) is pseudo-arclength in scaled unknowns, starting on the
small cycle at a Hopf point of straight rolling (the linear mode of the critical root; for the brush
tyre the parameter of the first cycle is predicted by the non-smooth normal form, the cone
r0 = -mu'/delta (V - V_cr) of beregi2019brush, eq. (102)) or from a given orbit guess. Folds
(LP) are where the parameter turns, PD/TR where multipliers leave the unit circle through -1 or as a
complex pair.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable

import numpy as np

from shimmy_ros.analysis.branch import Branch, OrbitPoint
from shimmy_ros.analysis.hopf_boundaries import normal_form_at
from shimmy_ros.analysis.hopf_points import HopfPoint, locate_hopf, nearest_hopf
from shimmy_ros.analysis.shooting.base import ConvergenceError, _check_model, _check_param
from shimmy_ros.analysis.shooting.newton import _newton
from shimmy_ros.analysis.shooting.orbit import _to_phase_zero
from shimmy_ros.analysis.shooting.period_map import (
    _amplitudes,
    _multipliers,
    _PeriodMap,
    _profile_max,
    _state_scale,
    _steps_for,
)
from shimmy_ros.analysis.shooting.special_points import _classify, _confirm_stability, _note_fold
from shimmy_ros.analysis.warning_notes import warnings_as_notes
from shimmy_ros.errors import ParameterError
from shimmy_ros.models import Model


def _mode_state(model: Model, amplitude: float, root: complex) -> np.ndarray:
    """State on the linear mode of ``root`` with caster-angle amplitude ``amplitude`` at phase 0."""
    if hasattr(model, "mode_state"):
        return np.asarray(model.mode_state(amplitude, root), dtype=float)
    jac = model.jacobian()
    vals, vecs = np.linalg.eig(jac)
    v = vecs[:, int(np.argmin(np.abs(vals - root)))]
    v = v / v[model.state_index("caster_angle")]
    return amplitude * v.real


def _cone_slope(model: Model, hopf: HopfPoint, param_name: str) -> float | None:
    """Amplitude of psi per unit (V - V_cr) from the non-smooth normal form (beregi2019brush, eq. (102))."""
    if type(model).hopf_criticality != "nonsmooth_normal_form" or param_name != "towing_speed":
        return None
    at = model.with_params(towing_speed=hopf.param)
    if at.params.get("tyre_damping", 0.0) != 0.0:
        return None
    return float(normal_form_at(at, hopf.omega)["slope"])


@warnings_as_notes("the shooting continuation")
def continue_by_shooting(
    model: Model,
    param_name: str,
    lo: float,
    hi: float,
    *,
    start=None,
    hopf_near: float | None = None,
    first_amplitude: float = 2e-3,
    amplitude_scale: float = 0.1,
    ds: float = 0.02,
    ds_min: float = 1e-4,
    ds_max: float = 0.15,
    max_points: int = 200,
    max_amplitude: float = 1.4,
    tol: float = 1e-6,
    max_iter: int = 10,
    accept: float = 1e-4,
    parameter_set: str = "",
    progress: Callable[[OrbitPoint], None] | None = None,
) -> Branch:
    """Continue periodic orbits of ``model`` over ``param_name`` in [lo, hi] by pseudo-arclength shooting.

    Parameters
    ----------
    model : Model
        One parameter point; its value of ``param_name`` is ignored.
    param_name : str
        The parameter continued (``towing_speed`` for the papers' bifurcation diagrams).
    lo, hi : float
        Range of the parameter; the branch ends (EP) when it leaves it.
    start : None, "hopf" or (state, period[, param])
        None or "hopf": from the Hopf point of straight rolling on [lo, hi] (``hopf_near`` picks one if
        there are several): the first cycle lies on the critical mode with caster amplitude
        ``first_amplitude`` [rad], its parameter predicted by the normal-form cone for the brush tyre.
        A tuple: from an orbit guess (e.g. a simulated stable cycle) at ``param`` (default: the model's
        value); the first orbit is shot at that parameter, then continued towards increasing parameter.
    amplitude_scale : float
        Caster amplitude [rad] that counts as much in the arclength as the whole range hi - lo.
    ds, ds_min, ds_max : float
        Initial, smallest and largest arclength step in those scaled units.
    max_points : int
        Orbits computed at most.
    max_amplitude : float
        Stop when the caster amplitude exceeds this [rad] (the models end at 90 degrees).
    tol, max_iter : float, int
        Newton tolerance (see :func:`periodic_orbit_by_shooting`) and iterations per corrector.
    accept : float
        Where Newton stagnates (a kink of the piecewise-smooth map), the best iterate is kept if its
        scaled residual is below ``accept``; such points are counted in the notes.
    parameter_set : str
        Name written into the branch metadata.
    progress : callable, optional
        Called with each new orbit (a progress bar; raising KeyboardInterrupt stops with what is computed).

    Returns
    -------
    Branch
        HB first when started at a Hopf point, LP where the parameter turns, PD/TR where multipliers
        leave the unit circle through -1 or as a complex pair, EP at the end; ``status`` says why the
        continuation stopped (points computed before a failure are kept).
    """
    _check_model(model)
    _check_param(model, param_name)
    if not (np.isfinite(lo) and np.isfinite(hi)) or lo >= hi:
        raise ParameterError(f"continuation range needs lo < hi, got lo = {lo!r}, hi = {hi!r}")
    spec = model.parameter(param_name)
    spec.check(np.asarray([lo, hi], dtype=float))
    branch = Branch(
        model=model.name,
        param_name=param_name,
        param_unit=spec.unit,
        state_names=model.state_names(),
        fixed={k: float(v) for k, v in model.p.items() if k != param_name},
        parameter_set=parameter_set,
        method="shooting on the model's fixed-step period map, pseudo-arclength continuation",
    )
    n = model.state_size
    k_angle = model.state_index("caster_angle")
    clock = time.perf_counter()
    hopf = None
    if start is None or (isinstance(start, str) and start == "hopf"):
        hopfs = locate_hopf(model, param_name, lo, hi)  # a fine scan: lobes at low speed are narrow
        if not hopfs:
            raise ParameterError(
                f"no Hopf point of straight rolling of {model.name} for {param_name} in [{lo:g}, {hi:g}]"
            )
        hopf = nearest_hopf(hopfs, hopf_near)
        others = [h.param for h in hopfs if h is not hopf]
        at = model.with_params(**{param_name: hopf.param})
        period = 2 * math.pi / hopf.omega
        slope = _cone_slope(model, hopf, param_name)
        guess_param = hopf.param + (first_amplitude / slope if slope else 0.0)
        guess_param = min(max(guess_param, lo), hi)
        x0 = _to_phase_zero(at, _mode_state(at, first_amplitude, hopf.root), period)
        roots = np.asarray(at.characteristic_roots())
        roots = roots[np.isfinite(roots)]
        multipliers = np.exp(roots * period)
        # The critical pair is on the unit circle by definition (not 1 +- round-off).
        critical = np.argsort(np.abs(roots.real))[:2]
        multipliers[critical] = multipliers[critical] / np.abs(multipliers[critical])
        branch.points.append(
            OrbitPoint(
                param=hopf.param,
                period=period,
                amplitudes=dict.fromkeys(model.state_names(), 0.0),
                multipliers=multipliers,
                point_type="HB",
                state=np.zeros(n),
            )
        )
        branch.notes.append(
            f"Hopf point {param_name} = {hopf.param:.10g} {spec.unit}, omega = {hopf.omega:.8g} rad/s"
            + (f"; normal-form cone slope (102) {slope:.6g} rad per {spec.unit}" if slope else "")
            + (f"; other Hopf points in range: {others}" if others else "")
        )
    elif isinstance(start, tuple) and len(start) in (2, 3):
        x0 = np.asarray(start[0], dtype=float)
        if x0.shape != (n,):
            raise ParameterError(f"start state must have shape ({n},), got {x0.shape}")
        period = float(start[1])
        guess_param = float(start[2]) if len(start) == 3 else float(model.p[param_name])
        at = model.with_params(**{param_name: guess_param})
        x0 = _to_phase_zero(at, x0, period)
        if not (lo <= guess_param <= hi):
            raise ParameterError(f"start {param_name} = {guess_param:g} lies outside [{lo:g}, {hi:g}]")
    else:
        raise ParameterError(f"start must be None, 'hopf' or (state, period[, param]), got {start!r}")

    steps = _steps_for(model, period, None)
    pmap = _PeriodMap(model, param_name, steps)
    # Arclength weights: the state in units of its own magnitude on the first cycle, normalised so that
    # a change of caster amplitude by amplitude_scale counts 1, the parameter in units of hi - lo.
    k_rate = model.state_index("caster_rate")
    mode = _state_scale(x0, None) / max(abs(x0[k_rate]) / (2 * math.pi / period), 1e-300)
    weights = np.concatenate(
        [mode * amplitude_scale * math.sqrt(n), [period * math.sqrt(n) * 10.0], [hi - lo]]
    )
    branch.notes.append(f"{steps} steps per period (dt = T/{steps}), newton tol {tol:g}")

    def amplitude_of(profile):
        return _amplitudes(model, profile)["caster_angle"]

    def solve(x, t, p, row, target, where):
        return _newton(
            pmap,
            x,
            t,
            p,
            free_param=True,
            weights=weights,
            row=row,
            target=target,
            tol=tol,
            max_iter=max_iter,
            where=where,
            accept=accept,
        )

    # First cycle: amplitude pinned (caster rate at phase 0 = its guess), parameter free, so it is found
    # wherever the discretised model's Hopf point lies (a few 1e-4 off the exact D(lambda) root).
    # From a given orbit the parameter is pinned instead.
    row0 = np.zeros(n + 2)
    row0[k_rate if hopf is not None else n + 1] = 1.0
    z_guess = np.concatenate([x0, [period, guess_param]]) / weights
    try:
        x, t, p, mono, jz, profile, it, norm = solve(x0, period, guess_param, row0, z_guess, "first cycle")
    except (ConvergenceError, ParameterError) as exc:  # ParameterError: Newton left the allowed range
        branch.status = f"failed at the first cycle: {exc}"
        branch.failed = True
        return branch
    # Re-weight on the converged first cycle (its caster-rate and deformation magnitudes over the orbit).
    mode = _state_scale(x, _profile_max(profile, n)) / max(amplitude_of(profile), 1e-300)
    weights[:n] = mode * amplitude_scale * math.sqrt(n)
    points_z = []
    timings = []

    def add(x, t, p, mono, profile, kind=""):
        point = OrbitPoint(
            param=p,
            period=t,
            amplitudes=_amplitudes(model, profile),
            multipliers=_multipliers(mono, k_angle)[0],
            point_type=kind,
            state=np.array(x),
            profile=profile,
        )
        branch.points.append(point)
        points_z.append(np.concatenate([x, [t, p]]) / weights)
        if progress is not None:
            progress(point)
        return point

    add(x, t, p, mono, profile)
    timings.append(time.perf_counter() - clock)
    # Initial tangent: null vector of the Jacobian, oriented towards growing amplitude (from a Hopf
    # point) or growing parameter (from a given cycle).
    tangent = _null_vector(jz * weights[None, :], None)
    if hopf is not None:
        orient = tangent[k_rate] * np.sign(x[k_rate])
    else:
        orient = tangent[n + 1]
    if orient < 0:
        tangent = -tangent
    step = ds
    approximate: list[float] = []
    failures = 0
    retries: list = []
    last_class = _classify(branch.points[-1].multipliers)
    status = "complete"
    try:
        while True:
            if len(branch.points) >= max_points + (1 if hopf is not None else 0):
                status = f"stopped after max_points = {max_points} orbits"
                break
            t0 = time.perf_counter()
            z_prev = points_z[-1]
            z_pred = z_prev + step * tangent
            p_pred = z_pred[n + 1] * weights[n + 1]
            end = None
            if p_pred > hi or p_pred < lo:
                end = hi if p_pred > hi else lo
                # Land on the range end: parameter pinned there instead of the arclength condition.
                frac = (end / weights[n + 1] - z_prev[n + 1]) / (z_pred[n + 1] - z_prev[n + 1])
                z_pred = z_prev + frac * step * tangent
                row = np.zeros(n + 2)
                row[n + 1] = 1.0
            else:
                row = tangent
            u_pred = z_pred * weights
            try:
                x, t, p, mono, jz, profile, it, norm = solve(
                    u_pred[:n], u_pred[n], u_pred[n + 1], row, z_pred, f"{param_name} ~ {p_pred:.6g}"
                )
            except (ConvergenceError, ParameterError) as exc:
                if not retries:
                    # Halve, then (a predictor far past a fold, or a kink of the map with no orbit
                    # close by) step over it from the last orbit with larger steps.
                    retries = [f * step for f in (0.5, 0.25, 0.125, 0.0625)] + [
                        f * step for f in (2.0, 4.0, 8.0, 16.0)
                    ]
                    retries = [r for r in retries if ds_min <= r <= ds_max] + [None]
                step = retries.pop(0)
                if step is None:
                    status = (
                        f"no orbit found near {param_name} = {p_pred:.6g} with smaller or larger steps: {exc}"
                    )
                    branch.failed = True
                    break
                failures += 1
                continue
            retries = []
            if norm > tol:
                approximate.append(norm)
            if failures > 3:
                branch.notes.append(f"stepped over a hard stretch of the branch near {param_name} = {p:.6g}")
            failures = 0
            z_new = np.concatenate([x, [t, p]]) / weights
            new_tangent = _null_vector(jz * weights[None, :], tangent)
            new_tangent_dot = float(new_tangent @ tangent)
            point = add(x, t, p, mono, profile)
            timings.append(time.perf_counter() - t0)
            # Fold: the parameter component of the tangent changes sign; mark the extreme computed point.
            if new_tangent[n + 1] * tangent[n + 1] < 0 and len(branch.points) >= 2:
                prev = branch.points[-2]
                turn_is_new = abs(z_new[n + 1] - z_prev[n + 1]) < 1e-12 or (
                    (p - prev.param) * tangent[n + 1] > 0
                )
                target = point if turn_is_new else prev
                if target.point_type == "":
                    target.point_type = "LP"
                _note_fold(branch, target, z_prev, z_new, tangent, new_tangent, weights, n)
            cls = _classify(point.multipliers)
            if sum(cls) != sum(last_class):
                cls = _confirm_stability(pmap, point, k_angle)
            if cls[1] != last_class[1] and point.point_type == "":
                point.point_type = "PD"
            elif cls[2] != last_class[2] and point.point_type == "":
                point.point_type = "TR"
            last_class = cls
            tangent = new_tangent
            if end is not None:
                status = "complete"
                break
            if point.amplitudes["caster_angle"] > max_amplitude:
                status = f"caster amplitude {point.amplitudes['caster_angle']:.3g} rad > max_amplitude"
                break
            grow = 2.0 if it <= 2 else 1.5 if it <= 4 else 1.0 if it <= 6 else 0.6
            # Curvature: the tangent turned by more than ~18 degrees (a sharp fold ahead) -> shorter steps.
            turn = float(np.clip(new_tangent_dot, -1.0, 1.0))
            if turn < 0.95:
                grow = min(grow, 0.5)
            elif turn < 0.99:
                grow = min(grow, 1.0)
            step = max(min(step * grow, ds_max), ds_min)
    except KeyboardInterrupt:  # Ctrl-C: keep what is computed; the command writes it
        status = f"interrupted at {param_name} = {branch.points[-1].param:.8g}"
    if branch.points and branch.points[-1].point_type == "":
        branch.points[-1].point_type = "EP"
    elif branch.points[-1].point_type != "EP":
        branch.notes.append(f"last point is {branch.points[-1].point_type}, also the end point")
    branch.status = status
    if approximate:
        branch.notes.append(
            f"{len(approximate)} orbit(s) kept at a scaled residual up to {max(approximate):.2g} > tol "
            "(Newton stagnated on a kink of the discretised map)"
        )
    if pmap.left_domain:
        branch.notes.append(
            f"{pmap.left_domain} trial orbit(s) overflowed (the trajectory left the model's domain) and "
            "were rejected as a corrector that does not converge is"
        )
    if timings:
        branch.notes.append(
            f"wall time per orbit: median {np.median(timings):.3g} s, max {np.max(timings):.3g} s "
            f"({pmap.evaluations} ensemble evaluations of {n + 2} members)"
        )
    return branch


def _null_vector(jz: np.ndarray, previous: np.ndarray | None) -> np.ndarray:
    """Return the unit null vector of the (n+1) x (n+2) Jacobian, oriented along ``previous``."""
    if previous is None:
        _, _, vt = np.linalg.svd(jz)
        t = vt[-1]
    else:
        big = np.vstack([jz, previous])
        rhs = np.zeros(big.shape[0])
        rhs[-1] = 1.0
        t = np.linalg.solve(big, rhs)
    t = t / np.linalg.norm(t)
    if previous is not None and t @ previous < 0:
        t = -t
    return t
