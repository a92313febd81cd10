"""What every shooting computation shares: its errors, the orbit it returns, the checks on the model.

Models linear in their states (``delayed_tyre`` with ``nonlinear_kinematics = 0``) have no isolated
cycles, only a neutral family exactly at the Hopf point: they are refused. With the full kinematics
(brush (2): sin psi, cos psi, q dpsi/dt) the delayed tyre has cycles, but that weak geometric
nonlinearity bends the branch very little (takacs2005thesis, ch. 3 parameters: from the Hopf point at
0.17695 m/s the speed changes by 3e-4 m/s up to 0.2 rad); the brush tyre's sliding is what sets the
amplitudes of Figs 7 and 10.

"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from shimmy_ros.analysis.branch import count_unstable
from shimmy_ros.errors import ParameterError, ShimmyError
from shimmy_ros.models import Model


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
