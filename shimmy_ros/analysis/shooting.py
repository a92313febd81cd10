"""Periodic orbits of the delay and non-smooth caster models by shooting, their continuation, the treadmill.

Why shooting
------------
The brush tyre with partial sliding (beregi2019brush, eqs (2)-(12), (6)) is non-smooth: bristles stick
and slide along the contact line, the sliding zones open and close during one period, and the
deformation has kinks where they end. The patch carries the delay 2a/V as a discretised transport
equation. Collocation of the periodic orbit would need a mesh that follows the moving stick/slip
points and a second discretisation of the delay; shooting needs neither: the period map is the
model's *own* discretised stepping (``model.step``), the one every simulation, chart and node uses,
so a cycle found here is exactly the cycle a simulation settles on (stable) or lingers near
(unstable). The discretised state is small (23 numbers at 20 patch intervals), so the Jacobian of
the period map comes from one ensemble run of the model (base, every state component perturbed,
the parameter perturbed: 25 members), which costs about ten single runs because the stepping is
bound by numpy calls, not by the ensemble size; its state block is the monodromy matrix. Only the
period column needs another dt and comes from two runs of the single system (its fast path).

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

Continuation (:func:`continue_by_shooting`) is pseudo-arclength in scaled unknowns, starting on the
small cycle at a Hopf point of straight rolling (the linear mode of the critical root; for the brush
tyre the parameter of the first cycle is predicted by the non-smooth normal form, the cone
r0 = -mu'/delta (V - V_cr) of beregi2019brush, eq. (102)) or from a given orbit guess. Folds
(LP) are where the parameter turns, PD/TR where multipliers leave the unit circle through -1 or as a
complex pair.

The treadmill experiment (:func:`treadmill_threshold`, beregi2019brush, section 1, Figs 1-2):
straight rolling is kicked in caster rate; below a threshold the motion decays, above it ends in
shimmy. The paper takes the threshold kick as an approximation of the unstable cycle's amplitude;
here a trajectory started near the threshold lingers near the unstable cycle (it lies on the
cycle's stable manifold, the boundary of the two basins), so its amplitude there measures that
cycle independently of shooting. (The threshold kick itself is not the cycle's caster-rate
amplitude: the kick starts from an undeformed tyre, off the cycle; 0.334 vs 0.267 rad/s at
l = 0.02 m, V = 0.12 m/s.)

Models linear in their states (``delayed_tyre`` with ``nonlinear_kinematics = 0``) have no isolated
cycles, only a neutral family exactly at the Hopf point: they are refused. With the full kinematics
(brush (2): sin psi, cos psi, q dpsi/dt) the delayed tyre has cycles, but that weak geometric
nonlinearity bends the branch very little (takacs2005thesis, ch. 3 parameters: from the Hopf point at
0.17695 m/s the speed changes by 3e-4 m/s up to 0.2 rad); the brush tyre's sliding is what sets the
amplitudes of Figs 7 and 10.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from shimmy_ros.analysis.branch import Branch, OrbitPoint, count_unstable
from shimmy_ros.analysis.hopf_boundaries import normal_form_at
from shimmy_ros.analysis.hopf_points import HopfPoint, locate_hopf, nearest_hopf
from shimmy_ros.errors import ParameterError, ShimmyError
from shimmy_ros.models import Model

__all__ = [
    "ConvergenceError",
    "PeriodicOrbit",
    "TreadmillResult",
    "UnsupportedModelError",
    "continue_by_shooting",
    "cycle_guess_from_run",
    "periodic_orbit_by_shooting",
    "treadmill_threshold",
]

# Relative size of the finite-difference perturbations of the period map: small enough that a
# perturbed run rarely switches a bristle between sticking and sliding at a different step (the map
# is only piecewise smooth), large enough that round-off (1e-16 of the state) stays far below it.
_FD_STEP = 1e-7
_FD_STEP_CHORD = 1e-4


class ConvergenceError(ShimmyError, RuntimeError):
    """Newton on the period map did not converge (the message says where and why)."""


class UnsupportedModelError(ShimmyError, ValueError):
    """The model cannot be shot: it has no stepping, or it is linear in its states (no isolated cycles)."""


@dataclass
class PeriodicOrbit:
    """A periodic orbit of a model's discretised stepping.

    ``state`` is the full state at phase 0 (caster_angle = 0, rate > 0), ``period`` [s], ``multipliers`` the
    Floquet multipliers (trivial one set to 1, see :func:`_multipliers`), ``monodromy_eigenvalues``
    the raw eigenvalues of the monodromy matrix of the ensemble run, ``amplitudes`` half the peak-to-peak
    excursion of each public state, ``profile`` the public states at the N + 1 step times of one period.
    """

    state: np.ndarray
    period: float
    multipliers: np.ndarray
    amplitudes: dict[str, float]
    profile: np.ndarray
    steps: int
    iterations: int
    residual: float
    param: float = math.nan
    monodromy_eigenvalues: np.ndarray | None = None

    @property
    def stable(self) -> bool:
        """True when no multiplier but the trivial one lies outside the unit circle."""
        return count_unstable(self.multipliers)[0] == 0


@dataclass
class TreadmillResult:
    """Outcome of the treadmill bisection: threshold kick [rad/s] and the near-threshold amplitude [rad].

    ``bracket`` is the final (decays, shimmies) kick pair, ``tol`` the bracket tolerance asked for;
    ``final_amplitudes`` the pair's largest |caster angle| [rad] over the last period of the whole run;
    ``amplitude`` is the caster-angle amplitude of the near-threshold trajectories while they linger
    near the unstable cycle, ``amplitude_spread`` how far the two bracketing trajectories differ
    there, ``linger`` the (start, end) time [s] of that lingering window.
    """

    threshold: float
    bracket: tuple[float, float]
    tol: float
    amplitude: float
    amplitude_spread: float
    linger: tuple[float, float]
    rounds: int
    final_amplitudes: tuple[float, float]
    envelope_times: np.ndarray
    envelopes: np.ndarray


# ----------------------------------------------------------------------------- helpers
def _check_model(model: Model) -> None:
    if not isinstance(model, Model):
        raise UnsupportedModelError(f"expected a shimmy model, got {type(model).__name__}")
    if model.ensemble_shape != ():
        raise ParameterError(
            f"shooting needs a single parameter point, not an ensemble of shape {model.ensemble_shape}"
        )
    x = model.initial_state()
    try:
        model.step(x, model.default_time_step)
    except NotImplementedError as exc:
        raise UnsupportedModelError(
            f"model '{model.name}' has no time stepping (step/rhs not implemented): {exc}"
        ) from exc
    if "caster_rate" not in model.state_names():
        raise UnsupportedModelError(
            f"model '{model.name}' has no 'caster_rate' state for the phase condition and the kick"
        )
    _refuse_linear(model)


def _refuse_linear(model: Model) -> None:
    """Refuse models whose stepping is linear in the state: their only cycles are not isolated."""
    rng = np.random.default_rng(12345)
    x = model.initial_state()
    x = x + 1e-2 * rng.standard_normal(x.shape) * np.where(np.arange(x.size) < 2, 1.0, 1e-2)
    dt = model.default_time_step
    one, big, zero = model.step(x, dt), model.step(10.0 * x, dt), model.step(0.0 * x, dt)
    nonlinear = np.max(np.abs((big - zero) - 10.0 * (one - zero))) > 1e-9 * np.max(np.abs(big - zero))
    if not nonlinear:
        hint = ""
        if "nonlinear_kinematics" in model.p:
            hint = " (delayed_tyre with nonlinear_kinematics = 0; set it to 1 for the full kinematics)"
        raise UnsupportedModelError(
            f"model '{model.name}' is linear in its states{hint}: its periodic orbits are not isolated "
            "(a neutral family exists only exactly at the Hopf point), so there is no cycle to shoot"
        )


def _check_param(model: Model, param_name: str) -> None:
    model.parameter(param_name)  # ParameterError naming the known parameters
    if param_name == "patch_nodes":
        raise ParameterError("'patch_nodes' is a discretisation setting, not a parameter to continue")


def _ensemble(model: Model, param_name: str | None, values: np.ndarray) -> Model:
    """Return the model as an ensemble of len(values) members (state ensembles need parameter ensembles)."""
    name = param_name or model.parameters[0].name
    if param_name is None:
        values = np.full(len(values), float(model.p[name]))
    return model.with_params(**{name: np.asarray(values, dtype=float)})


def _peak(samples: np.ndarray) -> float:
    """Largest value of a periodic sampled signal, refined by a parabola through the top three samples."""
    k = int(np.argmax(samples))
    n = samples.size
    y0, y1, y2 = samples[(k - 1) % n], samples[k], samples[(k + 1) % n]
    den = y0 - 2.0 * y1 + y2
    if den >= 0.0:
        return float(y1)
    return float(y1 - 0.125 * (y2 - y0) ** 2 / den)


def _amplitudes(model: Model, profile: np.ndarray) -> dict[str, float]:
    periodic = profile[:-1]
    return {
        name: 0.5 * (_peak(periodic[:, i]) + _peak(-periodic[:, i]))
        for i, name in enumerate(model.state_names())
    }


class _PeriodMap:
    """Period map and its Jacobian from one ensemble run (state columns, parameter column), plus T."""

    def __init__(self, model: Model, param_name: str | None, steps: int):
        self.model = model
        self.param_name = param_name
        self.steps = steps
        self.n = model.state_size
        self.k_rate = model.state_index("caster_rate")
        self.k_angle = model.state_index("caster_angle")
        self.npub = len(model.states)
        self._cache: dict = {}
        self.evaluations = 0

    def _members(self, values: tuple[float, ...]) -> Model:
        if values not in self._cache:
            if len(self._cache) > 8:
                self._cache.clear()
            self._cache[values] = _ensemble(self.model, self.param_name, np.array(values))
        return self._cache[values]

    def _single(self, param: float) -> Model:
        key = ("single", param)
        if key not in self._cache:
            self._cache[key] = (
                self.model if self.param_name is None else self.model.with_params(**{self.param_name: param})
            )
        return self._cache[key]

    def _period_derivative(self, x0: np.ndarray, period: float, param: float) -> np.ndarray:
        """dPhi/dT by a forward difference of two runs of the single system (dt and dt + dT/N).

        A different dt cannot share the ensemble run. The flow f(Phi) (the right-hand side) would be
        free but is not the derivative of the discretised map where bristles are released at a stage:
        with it Newton converged only linearly. The single system steps at least as fast per member as
        the ensemble (brush_sliding: compiled, the whole run in one call of ``advance``; delayed_tyre:
        its one-system fast path), so both runs cost a small part of the ensemble's.
        """
        one = self._single(param)
        h_t = _FD_STEP * period
        ends = []
        for length in (period, period + h_t):
            dt = length / self.steps
            ends.append(one.advance(np.array(x0, dtype=float), dt, self.steps))
        return (ends[1] - ends[0]) / h_t

    def evaluate(self, x0: np.ndarray, period: float, param: float, h: np.ndarray, with_param: bool):
        """Return (Phi(x0), dPhi/dx0, dPhi/dT, dPhi/dp or None, profile of the base run)."""
        self.evaluations += 1
        n, steps = self.n, self.steps
        hp = _FD_STEP * max(abs(param), 1e-3) if with_param else 0.0
        members = [param] * (n + 1) + ([param + hp] if with_param else [])
        ens = self._members(tuple(members))
        x = np.tile(x0, (len(members), 1))
        x[1 : n + 1] += np.diag(h)
        dt = period / steps
        fast = ens.compiled_march(profile=True)
        if fast is not None:  # the same RK4 in compiled code: numpy's per-step cost is most of a build
            march, rows = fast
            x, profile = march(np.ascontiguousarray(x), rows, dt, steps, self.npub)
        else:
            profile = np.empty((steps + 1, self.npub))
            profile[0] = x[0, : self.npub]
            for i in range(steps):
                x = ens.step(x, dt)
                profile[i + 1] = x[0, : self.npub]
        if not np.all(np.isfinite(x)):
            raise ConvergenceError(
                f"the period map is not finite at T = {period:.6g} s, {self.param_name} = {param:.6g} "
                "(the trajectory left the model's domain)"
            )
        d_period = self._period_derivative(x0, period, param)
        if not np.all(np.isfinite(d_period)):
            raise ConvergenceError(f"the period derivative is not finite at T = {period:.6g} s")
        base = x[0]
        monodromy = (x[1 : n + 1] - base).T / h[None, :]
        d_param = (x[n + 1] - base) / hp if with_param else None
        return base, monodromy, d_period, d_param, profile


def _profile_max(profile: np.ndarray, n: int) -> np.ndarray:
    out = np.zeros(n)
    out[: profile.shape[1]] = np.max(np.abs(profile), axis=0)
    return out


def _state_scale(x0: np.ndarray, profile_max: np.ndarray | None) -> np.ndarray:
    s = np.abs(x0) if profile_max is None else np.maximum(np.abs(x0), profile_max)
    return np.maximum(s, 1e-2 * np.max(s) + 1e-300)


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


def _steps_for(model: Model, period: float, steps: int | None) -> int:
    if steps is not None:
        return int(steps)
    return max(16, int(round(period / model.default_time_step)))


def _multipliers(mono_and_flow, k: int) -> tuple[np.ndarray, np.ndarray]:
    """Return (Floquet multipliers, raw eigenvalues of the monodromy matrix).

    The discretised map decides at each stage whether a bristle at its friction limit is released, so
    a shift along the orbit is not reproduced exactly and the raw multiplier along the flow drifts off 1
    (1.04-1.06 on a large sliding cycle, independent of dt). The multipliers reported are therefore
    those of the Poincare map on the section caster_angle = 0, d P = (I - f e_k^T / f_k) M with
    f = dPhi/dT the flow at the return: the section direction then carries exactly 0, replaced by the
    trivial multiplier 1; for a smooth model they equal the eigenvalues of M.
    """
    mono, flow = mono_and_flow
    raw = np.linalg.eigvals(mono)
    if abs(flow[k]) < 1e-300:
        return raw, raw
    section = mono - np.outer(flow, mono[k]) / flow[k]
    mu = np.linalg.eigvals(section).astype(complex)
    mu[int(np.argmin(np.abs(mu)))] = 1.0
    return mu, raw


def _orbit(model, pmap, x0, period, param, mono, profile, it, norm) -> PeriodicOrbit:
    mu, raw = _multipliers(mono, pmap.k_angle)
    return PeriodicOrbit(
        state=np.array(x0),
        period=float(period),
        multipliers=mu,
        monodromy_eigenvalues=raw,
        amplitudes=_amplitudes(model, profile),
        profile=profile,
        steps=pmap.steps,
        iterations=it,
        residual=norm,
        param=float(param),
    )


# ----------------------------------------------------------------------------- one orbit
def periodic_orbit_by_shooting(
    model: Model,
    state_guess: np.ndarray,
    period_guess: float,
    *,
    tol: float = 1e-9,
    max_iter: int = 25,
    steps: int | None = None,
) -> PeriodicOrbit:
    """Return the periodic orbit of ``model``'s discretised stepping near (``state_guess``, ``period_guess``).

    Parameters
    ----------
    model : Model
        One parameter point of a model with ``step`` (delayed_tyre, brush_sliding, any caster model).
    state_guess : numpy.ndarray
        Full state near the orbit, shape (state_size,) (e.g. the end of a simulation, or a linear mode).
        Any phase: it is stepped forward to the next upward zero of the caster angle first.
    period_guess : float
        Period guess [s].
    tol : float
        Convergence when the residual of the period map, divided by each state's magnitude over the
        orbit, is below ``tol`` everywhere.
    max_iter : int
        Newton iterations allowed.
    steps : int, optional
        Steps N per period (dt = T/N); default round(T / model.default_time_step).

    Returns
    -------
    PeriodicOrbit

    Raises
    ------
    ConvergenceError
        Newton did not converge, diverged, or fell onto straight rolling.
    UnsupportedModelError, ParameterError
        A model without stepping, linear in its states, or an ensemble; a bad guess.
    """
    _check_model(model)
    x0 = np.asarray(state_guess, dtype=float)
    if x0.shape != (model.state_size,):
        raise ParameterError(f"state_guess must have shape ({model.state_size},), got {x0.shape}")
    if not (np.isfinite(period_guess) and period_guess > 0):
        raise ParameterError(f"period_guess must be a positive number of seconds, got {period_guess!r}")
    if np.max(np.abs(model.public_state(x0))) == 0.0:
        raise ParameterError("state_guess is straight rolling (all public states 0): no cycle to start from")
    x0 = _to_phase_zero(model, x0, float(period_guess))
    pmap = _PeriodMap(model, None, _steps_for(model, period_guess, steps))
    x, period, _, mono, _, profile, it, norm = _newton(
        pmap,
        x0,
        float(period_guess),
        0.0,
        free_param=False,
        weights=None,
        row=None,
        target=None,
        tol=tol,
        max_iter=max_iter,
        where=f"shooting {model.name} from T = {period_guess:.4g} s",
    )
    return _orbit(model, pmap, x, period, math.nan, mono, profile, it, norm)


def _to_phase_zero(model: Model, x0: np.ndarray, period: float) -> np.ndarray:
    """Step the guess forward to the next upward zero of the caster angle (phase 0)."""
    k = model.state_index("caster_angle")
    if x0[k] == 0.0 and x0[model.state_index("caster_rate")] > 0:
        return x0
    dt = model.default_time_step
    x = x0
    for _ in range(int(2 * period / dt) + 2):
        y = model.advance(x, dt, 1)  # one system: compiled where the model has it, the same numbers
        if x[k] < 0 <= y[k]:
            return y if -x[k] > y[k] else x
        x = y
    raise ConvergenceError(
        f"the guess does not oscillate: its caster angle has no upward zero within {2 * period:.3g} s"
    )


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


# ----------------------------------------------------------------------------- continuation
def _classify(multipliers: np.ndarray) -> tuple[int, int, int]:
    """Count multipliers outside the unit circle, trivial one excluded: (real > 0, real < 0, complex)."""
    mu = np.asarray(multipliers, dtype=complex).ravel()
    if mu.size:
        mu = np.delete(mu, int(np.argmin(np.abs(mu - 1.0))))
    out = mu[np.abs(mu) > 1.0]
    real = np.abs(out.imag) <= 1e-6 * np.abs(out)
    return int(np.sum(real & (out.real > 0))), int(np.sum(real & (out.real < 0))), int(np.sum(~real) // 2)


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
                _note_fold(branch, z_prev, z_new, tangent, new_tangent, weights, n)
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
    if timings:
        branch.notes.append(
            f"wall time per orbit: median {np.median(timings):.3g} s, max {np.max(timings):.3g} s "
            f"({pmap.evaluations} ensemble evaluations of {n + 2} members)"
        )
    return branch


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


def _note_fold(branch: Branch, z0, z1, tau0, tau1, weights, n) -> None:
    """Note the fold's parameter and amplitude, located between the two points that bracket the turn."""
    u, p_scaled = _fold_between(z0, z1, tau0, tau1, n + 1)
    amp = [p.amplitudes["caster_angle"] for p in branch.points[-2:]]
    a_star = amp[0] + u * (amp[1] - amp[0])
    p_star = p_scaled * weights[n + 1]
    branch.notes.append(f"fold (LP) at {branch.param_name} = {p_star:.8g}, caster amplitude {a_star:.6g} rad")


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


# ----------------------------------------------------------------------------- treadmill
def _envelope(psi: np.ndarray, dt: float) -> tuple[np.ndarray, np.ndarray]:
    """Return times and values of the local maxima of |psi| (one per half period), refined by a parabola.

    Without the refinement the sampled peaks sit up to (omega dt)^2 / 8 low (5e-4 relative at 10 ms),
    more than the treadmill's own agreement with shooting.
    """
    a = np.abs(psi)
    inner = (a[1:-1] >= a[:-2]) & (a[1:-1] > a[2:]) & (a[1:-1] > 0)
    idx = np.nonzero(inner)[0] + 1
    y0, y1, y2 = a[idx - 1], a[idx], a[idx + 1]
    den = y0 - 2.0 * y1 + y2
    with np.errstate(divide="ignore", invalid="ignore"):
        shift = np.where(den < 0, 0.5 * (y0 - y2) / den, 0.0)
        peak = np.where(den < 0, y1 - 0.125 * (y2 - y0) ** 2 / den, y1)
    return (idx + shift) * dt, peak


def treadmill_threshold(
    model: Model,
    *,
    kick_lo: float,
    kick_hi: float,
    tol: float,
    duration: float,
    kicks_per_round: int = 8,
    dt: float | None = None,
    max_rounds: int = 40,
) -> TreadmillResult:
    """Bisect the caster-rate kick [rad/s] from straight rolling that separates decay from shimmy.

    The brush paper's treadmill experiment (beregi2019brush, section 1, Fig 2): the wheel rolls straight, a
    hammer blow changes the caster rate by the kick (``model.apply_yaw_rate_kick``), and the motion
    either dies out or ends in shimmy. Each round runs ``kicks_per_round`` kicks inside the bracket as
    one ensemble; the bracket shrinks to the neighbouring pair that separates the outcomes until it is
    narrower than ``tol``.

    A run is decided once its caster amplitude (largest |psi| over the last period) has grown past
    1.5 times, or fallen below half, its largest value in the first tenth of ``duration`` (near the
    threshold that is the unstable cycle's amplitude); a round ends when all its runs are decided, and
    a run still undecided after ``duration`` [s] is an error (lower ``tol`` resolution or a longer
    ``duration``). The two final bracket trajectories linger near the unstable cycle: ``amplitude`` is
    their caster-angle envelope where it changes slowest before they part.
    """
    _check_model(model)
    if not (np.isfinite(kick_lo) and np.isfinite(kick_hi)) or kick_lo >= kick_hi:
        raise ParameterError(f"kick bracket needs kick_lo < kick_hi, got {kick_lo!r}, {kick_hi!r}")
    if not tol > 0 or not duration > 0 or kicks_per_round < 1:
        raise ParameterError("tol and duration must be > 0 and kicks_per_round >= 1")
    dt = float(dt or model.default_time_step)
    steps = int(round(duration / dt))
    k_angle = model.state_index("caster_angle")
    early_steps = max(2, steps // 10)
    check_every = max(1, int(round(1.0 / dt)))
    # One period of the linear mode bounds the window of the current amplitude.
    omega = float(np.max(np.abs(np.asarray(model.characteristic_roots())[..., :2].imag)))
    window = max(2, int(math.ceil(2 * math.pi / max(omega, 1e-6) / dt)) + 1)

    def run(kicks: np.ndarray, big: float | None) -> tuple[np.ndarray, np.ndarray]:
        ens = _ensemble(model, None, kicks)
        x = ens.initial_state()
        x = np.stack([ens.apply_yaw_rate_kick(x[i], float(kick)) for i, kick in enumerate(kicks)])
        psi = np.full((steps + 1, kicks.size), np.nan)
        psi[0] = x[:, k_angle]
        outcome = np.zeros(kicks.size, dtype=int)
        for i in range(steps):
            x = ens.step(x, dt)
            psi[i + 1] = x[:, k_angle]
            last = i + 1
            if last > early_steps + window and (last % check_every == 0 or last == steps):
                if not np.all(np.isfinite(x)):
                    raise ConvergenceError("treadmill run left the model's domain (non-finite state)")
                early = np.max(np.abs(psi[1 : early_steps + 1]), axis=0)
                now = np.max(np.abs(psi[last - window : last + 1]), axis=0)
                grown = (now > 1.5 * early) | (now > 0.8 * big if big else False)
                outcome = np.where(grown, 1, np.where(now < 0.5 * early, -1, 0))
                if big and np.all(outcome != 0):
                    break
        if not big:  # the bracket ends: judged at the end only, the shimmy end by its final amplitude
            return psi[: last + 1], outcome, now
        if np.any(outcome == 0):
            undecided = ", ".join(f"{k:.8g}" for k in kicks[outcome == 0])
            raise ConvergenceError(
                f"treadmill: kick(s) {undecided} rad/s still undecided after {duration:g} s "
                "(lingering near the unstable cycle): give a longer duration or a larger tol"
            )
        return psi[: last + 1], outcome, now

    ends, outcome, end_amp = run(np.array([kick_lo, kick_hi]), None)
    if not (outcome[0] < 0 and outcome[1] >= 0 and end_amp[1] > 10.0 * end_amp[0]):
        raise ParameterError(
            f"kick bracket [{kick_lo:g}, {kick_hi:g}] rad/s does not separate decay from shimmy within "
            f"{duration:g} s (end amplitudes {end_amp[0]:.3g} and {end_amp[1]:.3g} rad)"
        )
    big = float(end_amp[1])
    lo, hi = float(kick_lo), float(kick_hi)
    psi_lo, psi_hi = ends[:, 0], ends[:, 1]
    rounds = 0
    while hi - lo > tol and rounds < max_rounds:
        rounds += 1
        kicks = np.linspace(lo, hi, kicks_per_round + 2)[1:-1]
        psi, outcome, _ = run(kicks, big)
        grow = np.nonzero(outcome > 0)[0]
        first = int(grow[0]) if grow.size else kicks.size
        if np.any(outcome[first:] < 0):
            raise ConvergenceError(f"treadmill: outcomes are not monotonic in the kick: {outcome.tolist()}")
        if first > 0:
            lo, psi_lo = float(kicks[first - 1]), psi[:, first - 1]
        if first < kicks.size:
            hi, psi_hi = float(kicks[first]), psi[:, first]
    if rounds:
        # A round stops each run once it is decided, so its last samples sit just past the decision
        # level, wherever the check fell; the final pair is run to the full duration, so the envelopes
        # and final amplitudes are those of the whole experiment, whatever the check instants.
        ends, _, _ = run(np.array([lo, hi]), None)
        psi_lo, psi_hi = ends[:, 0], ends[:, 1]
    times_lo, env_lo = _envelope(psi_lo, dt)
    _, env_hi = _envelope(psi_hi, dt)
    count = min(env_lo.size, env_hi.size)
    env = np.vstack([env_lo[:count], env_hi[:count]])
    mean = env.mean(axis=0)
    apart = np.abs(env[1] - env[0]) > 0.05 * mean
    part = int(np.argmax(apart)) if np.any(apart) else count
    if part < 8:
        raise ConvergenceError(
            "treadmill: the bracketing trajectories part before lingering near the unstable cycle; lower tol"
        )
    # Slowest change of the mean envelope over one period (two maxima of |psi|) before they part,
    # skipping the first period after the kick (the other modes still decaying).
    idx = np.arange(2, part - 2)
    change = np.abs(mean[idx + 2] - mean[idx - 2])
    best = int(idx[int(np.argmin(change))])
    lingering = np.abs(np.log(mean[:part] / mean[best])) < 0.01
    ts = times_lo[:count][:part][lingering]
    return TreadmillResult(
        threshold=0.5 * (lo + hi),
        bracket=(lo, hi),
        tol=float(tol),
        amplitude=float(mean[best]),
        amplitude_spread=float(0.5 * abs(env[1, best] - env[0, best]) + 0.25 * change.min()),
        linger=(float(ts.min()), float(ts.max())),
        rounds=rounds,
        final_amplitudes=(float(np.max(np.abs(psi_lo[-window:]))), float(np.max(np.abs(psi_hi[-window:])))),
        envelope_times=times_lo[:count],
        envelopes=env,
    )


def cycle_guess_from_run(model: Model, state: np.ndarray, settle_time: float) -> tuple[np.ndarray, float]:
    """Run the model's stepping from ``state`` for ``settle_time`` [s]; return (state, period) of its cycle.

    A starting guess for :func:`continue_by_shooting` (``start=(state, period)``): the state after the
    last upward zero crossing of caster_angle and the mean spacing of the last crossings. A run that
    still grows or decays by more than 1 % per period is refused.
    """
    _check_model(model)
    dt = float(model.default_time_step)
    run, _ = model.simulate_run(np.asarray(state, dtype=float), settle_time, dt=dt)
    if run.stopped_reason:
        raise ConvergenceError(f"the run to the cycle stopped: {run.stopped_reason}")
    psi = run.x[:, model.state_index("caster_angle")]
    half = psi.size // 2
    ups = half + np.flatnonzero((psi[half:-1] < 0) & (psi[half + 1 :] >= 0))
    if ups.size < 3:
        raise ConvergenceError(
            f"the run from the given state shows fewer than 3 periods in its second half ({settle_time:g} "
            "s): no cycle to start from"
        )
    times = run.t[ups] - psi[ups] * dt / (psi[ups + 1] - psi[ups])
    amp_last = np.ptp(psi[ups[-2] : ups[-1] + 1])
    amp_before = np.ptp(psi[ups[-3] : ups[-2] + 1])
    change = abs(amp_last - amp_before) / max(amp_last, 1e-300)
    if change > 1e-2 or amp_last < 1e-9:
        raise ConvergenceError(
            f"the run from the given state has not settled on a cycle after {settle_time:g} s (amplitude "
            f"still changes by {100 * change:.2g} % per period); start from a larger state or settle longer"
        )
    period = float(np.mean(np.diff(times[-min(times.size, 6) :])))
    return run.x[ups[-1] + 1], period
