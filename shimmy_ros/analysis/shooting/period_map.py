"""The period map of a model's discretised stepping, its Jacobian, and what a period's profile says.

The discretised state is small (23 numbers at 20 patch intervals), so the Jacobian of the period map
comes from one ensemble run of the model (base, every state component perturbed, the parameter
perturbed: 25 members), which costs about ten single runs because the stepping is bound by numpy
calls, not by the ensemble size; its state block is the monodromy matrix. Only the period column needs
another dt and comes from two runs of the single system (its fast path).
"""

from __future__ import annotations

import numpy as np

from shimmy_ros.analysis.shooting.base import ConvergenceError, _ensemble
from shimmy_ros.models import Model

# Relative size of the finite-difference perturbations of the period map: small enough that a
# perturbed run rarely switches a bristle between sticking and sliding at a different step (the map
# is only piecewise smooth), large enough that round-off (1e-16 of the state) stays far below it.
_FD_STEP = 1e-7
_FD_STEP_CHORD = 1e-4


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
        self.left_domain = 0  # evaluations whose trajectory overflowed (rejected trial orbits)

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
        # A trial orbit of a predictor far off the branch can run away and overflow: that is an
        # expected event, rejected below (the driver retries with another step) and counted.
        with np.errstate(over="ignore", invalid="ignore"):
            if fast is not None:  # the same RK4 in compiled code: numpy's per-step cost is most of a build
                march, rows = fast
                x, profile = march(np.ascontiguousarray(x), rows, dt, steps, self.npub)
            else:
                profile = np.empty((steps + 1, self.npub))
                profile[0] = x[0, : self.npub]
                for i in range(steps):
                    x = ens.step(x, dt)
                    profile[i + 1] = x[0, : self.npub]
            finite = bool(np.all(np.isfinite(x)))
            d_period = self._period_derivative(x0, period, param) if finite else None
        if not finite:
            self.left_domain += 1
            raise ConvergenceError(
                f"the period map is not finite at T = {period:.6g} s, {self.param_name} = {param:.6g} "
                "(the trajectory left the model's domain)"
            )
        if not np.all(np.isfinite(d_period)):
            self.left_domain += 1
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
