"""One periodic orbit by shooting, and the guesses it starts from (phase zero, a settled run).

:func:`periodic_orbit_by_shooting` is single shooting at fixed parameters; :func:`cycle_guess_from_run`
gives a starting orbit for :func:`~shimmy_ros.analysis.shooting.continue_by_shooting`.
"""

from __future__ import annotations

import math

import numpy as np

from shimmy_ros.analysis.shooting.base import ConvergenceError, PeriodicOrbit, _check_model
from shimmy_ros.analysis.shooting.newton import _newton
from shimmy_ros.analysis.shooting.period_map import _amplitudes, _multipliers, _PeriodMap, _steps_for
from shimmy_ros.errors import ParameterError
from shimmy_ros.models import Model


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
