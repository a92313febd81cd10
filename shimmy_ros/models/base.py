"""Common interface of every shimmy model: parameters, states, outputs, stepping, linearisation.

A model instance holds one validated parameter point or an ensemble of them. Every
parameter is stored as a float array of the ensemble shape (``()`` for a single
system), so the right-hand side is written once with numpy broadcasting and the same
code advances one caster in real time or ten thousand parameter points for a map.

The full state vector of shape ``ensemble_shape + (state_size,)`` starts with the
public states listed in ``states`` (published, plotted, set by ``--initial``); a model
may append internal states after them (tyre deflection nodes, mode flags) by setting
``internal_state_size``.

Units are SI throughout: m, s, kg, rad, N, N m.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any, ClassVar

import numpy as np

from shimmy_ros.errors import ModelValidityError, ParameterError, did_you_mean
from shimmy_ros.integrate.fixed_step import Trajectory, rk4_step, simulate
from shimmy_ros.integrate.kernel_marches import compiled_profile_march, compiled_rk4, compiled_window_march


def _first(value: np.ndarray, bad: np.ndarray, unit: str = "") -> str:
    """Return the first element of ``value`` where ``bad`` holds as plain text (``nan``, ``0.3 m``).

    For an ensemble the element's index follows (``-1 m at ensemble index 2``).
    """
    where = np.argwhere(bad)[0] if value.ndim else ()
    text = f"{float(value[tuple(where)]):g}" + (f" {unit}" if unit else "")
    if value.ndim:
        index = ", ".join(str(int(i)) for i in where)
        text += f" at ensemble index {index if value.ndim == 1 else f'({index})'}"
    return text


def _shown(raw: object) -> str:
    """Return a value that is not a number as text, without numpy reprs (``np.str_('x')``)."""
    if isinstance(raw, str):
        return repr(str(raw))
    if isinstance(raw, np.ndarray | np.generic):
        return repr(raw.tolist())
    return repr(raw)


@dataclass(frozen=True)
class Parameter:
    """One named model parameter with its SI unit, default and allowed range.

    ``low``/``high`` bound the allowed values; ``low_open``/``high_open`` make a bound
    exclusive (a mass must be > 0, a damping may be 0).
    """

    name: str
    unit: str
    default: float
    low: float = -math.inf
    high: float = math.inf
    low_open: bool = False
    high_open: bool = False
    description: str = ""

    def range_text(self) -> str:
        """Return the allowed range in interval notation, e.g. ``(0, inf)``."""
        left = "(" if self.low_open or math.isinf(self.low) else "["
        right = ")" if self.high_open or math.isinf(self.high) else "]"
        return f"{left}{self.low:g}, {self.high:g}{right}"

    def check(self, value: np.ndarray) -> None:
        """Raise ParameterError unless every element of ``value`` is finite and in range.

        The message names the (first) offending value as a plain number (``nan``, ``-1``), and for an
        ensemble also its index, never a numpy repr such as ``array(nan)``.
        """
        bad = ~np.isfinite(value)
        if np.any(bad):
            raise ParameterError(
                f"parameter '{self.name}' must be finite, got {_first(value, bad)}; "
                f"allowed range {self.range_text()} {self.unit}"
            )
        too_low = value <= self.low if self.low_open else value < self.low
        too_high = value >= self.high if self.high_open else value > self.high
        if np.any(too_low) or np.any(too_high):
            raise ParameterError(
                f"parameter '{self.name}' = {_first(value, too_low | too_high, self.unit)} is outside "
                f"the allowed range {self.range_text()} {self.unit}"
            )

    def as_dict(self) -> dict:
        """Return a JSON-friendly description."""
        return {
            "name": self.name,
            "unit": self.unit,
            "default": self.default,
            "range": self.range_text(),
            "low": None if math.isinf(self.low) else self.low,
            "high": None if math.isinf(self.high) else self.high,
            "description": self.description,
        }


@dataclass(frozen=True)
class Signal:
    """A named state or output quantity with its SI unit."""

    name: str
    unit: str
    description: str = ""

    def as_dict(self) -> dict:
        """Return a JSON-friendly description."""
        return {"name": self.name, "unit": self.unit, "description": self.description}


class Model:
    """Base class of all models; subclasses declare specs and implement ``rhs``.

    Subclasses set the class attributes ``name``, ``summary``, ``source``,
    ``parameters``, ``states`` and ``outputs`` and implement :meth:`rhs` (smooth
    models) or override :meth:`step` (non-smooth models with events or
    set-valued laws). :meth:`characteristic_roots` defaults to the eigenvalues of
    the numerical Jacobian at straight rolling (the zero state).
    """

    name: ClassVar[str] = ""
    summary: ClassVar[str] = ""
    source: ClassVar[str] = ""
    parameters: ClassVar[tuple[Parameter, ...]] = ()
    states: ClassVar[tuple[Signal, ...]] = ()
    outputs: ClassVar[tuple[Signal, ...]] = ()
    internal_state_size: ClassVar[int] = 0
    integrator_order: ClassVar[int] = 4
    # True where characteristic_roots() takes an ensemble of parameter points at once (charts, maps).
    roots_take_ensembles: ClassVar[bool] = False
    # How shimmy_ros.analysis.criticality finds a Hopf point's criticality: "lyapunov" (smooth ODE,
    # first Lyapunov coefficient from rhs), "nonsmooth_normal_form" (brush tyre), "" (unknown).
    hopf_criticality: ClassVar[str] = ""
    # How shimmy_ros.analysis finds periodic orbits: "collocation" (smooth ODE right-hand side),
    # "shooting" (on the model's own discretised stepping: delay and non-smooth models), "" (none).
    periodic_orbit_method: ClassVar[str] = ""
    # Constructor keywords selecting a variant (e.g. a contact law): name -> allowed values, default first.
    options: ClassVar[dict[str, tuple[str, ...]]] = {}
    # Optional elementwise kernel f(x, p, u) -> tuple of dx_i/dt (shimmy_ros/integrate/compiled.py),
    # wrapped as staticmethod; with it, rhs comes for free and single systems step compiled.
    kernel: ClassVar[Any] = None
    # JointState layout: (joint name, position state, velocity state or None) per degree of freedom.
    joints: ClassVar[tuple[tuple[str, str, str | None], ...]] = (("caster", "caster_angle", "caster_rate"),)
    # Outputs published as the tyre wrench: WrenchStamped field ("force.y", "torque.z", ...) -> output name.
    wrench_outputs: ClassVar[dict[str, str]] = {}
    # Outputs reported on diagnostics as they are (margins, utilisations).
    diagnostic_outputs: ClassVar[tuple[str, ...]] = ()
    # Public state whose steady amplitude and frequency summarise a run (CLI, monitor).
    oscillation_state: ClassVar[str] = "caster_angle"
    # False for a forced model (its right-hand side depends on a travelled angle or distance): periodic
    # orbit continuation assumes an autonomous system.
    autonomous: ClassVar[bool] = True
    default_time_step: ClassVar[float] = 1e-3  # s

    def __init__(self, params: Mapping[str, object] | None = None):
        """Validate ``params`` (missing names take defaults) and broadcast them to one shape."""
        given = dict(params or {})
        known = {p.name for p in self.parameters}
        unknown = sorted(set(given) - known)
        if unknown:
            named = ", ".join(f"{name}{did_you_mean(name, known)}" for name in unknown)
            raise ParameterError(
                f"unknown parameter(s) {named} for model '{self.name}'; known: {', '.join(sorted(known))}"
            )
        arrays = {}
        for spec in self.parameters:
            raw = given.get(spec.name, spec.default)
            try:
                value = np.asarray(raw, dtype=float)
            except (TypeError, ValueError) as exc:
                raise ParameterError(
                    f"parameter '{spec.name}' must be a number in {spec.range_text()} "
                    f"{spec.unit}, got {_shown(raw)}"
                ) from exc
            spec.check(value)
            arrays[spec.name] = value
        try:
            shape = np.broadcast_shapes(*(v.shape for v in arrays.values()))
        except ValueError as exc:
            raise ParameterError(f"parameter arrays do not broadcast to one ensemble: {exc}") from exc
        self.ensemble_shape: tuple[int, ...] = shape
        self.p: dict[str, np.ndarray] = {k: np.broadcast_to(v, shape).copy() for k, v in arrays.items()}
        self._check_consistency()

    # ----------------------------------------------------------------- specs
    @classmethod
    def parameter(cls, name: str) -> Parameter:
        """Return the spec of parameter ``name``."""
        for spec in cls.parameters:
            if spec.name == name:
                return spec
        raise ParameterError(
            f"unknown parameter '{name}' for model '{cls.name}'; "
            f"known: {', '.join(sorted(p.name for p in cls.parameters))}"
        )

    @classmethod
    def defaults(cls) -> dict[str, float]:
        """Return the default value of every parameter."""
        return {p.name: p.default for p in cls.parameters}

    @classmethod
    def state_names(cls) -> list[str]:
        """Return the public state names in state-vector order."""
        return [s.name for s in cls.states]

    @classmethod
    def state_index(cls, name: str) -> int:
        """Return the index of public state ``name`` in the state vector."""
        names = cls.state_names()
        if name not in names:
            raise ParameterError(f"unknown state '{name}' for model '{cls.name}'; known: {', '.join(names)}")
        return names.index(name)

    @property
    def state_size(self) -> int:
        """Length of the full state vector (public + internal)."""
        return len(self.states) + self.internal_state_size

    @property
    def params(self) -> dict[str, float | np.ndarray]:
        """Parameters as Python floats for a single system, arrays for an ensemble."""
        if self.ensemble_shape == ():
            return {k: float(v) for k, v in self.p.items()}
        return {k: v.copy() for k, v in self.p.items()}

    def with_params(self, **changes: object) -> Model:
        """Return a new validated model with some parameters changed."""
        merged: dict[str, object] = dict(self.p)
        merged.update(changes)
        return type(self)(merged)

    def _check_consistency(self) -> None:
        """Check relations between parameters; subclasses raise ParameterError."""

    # ----------------------------------------------------------------- state
    def initial_state(self, **public: float) -> np.ndarray:
        """Return straight rolling (zero state) with some public states set, e.g. caster_angle=0.1."""
        x = np.zeros(self.ensemble_shape + (self.state_size,))
        for name, value in public.items():
            x[..., self.state_index(name)] = value
        return x

    def checked_initial_state(self, **public: float) -> np.ndarray:
        """Return :meth:`initial_state`, raising ModelValidityError where the model's equations do not hold.

        For start states a user gives (``--initial``, ``initial_caster_angle``): a run that could only
        stop at once (e.g. past the rigid caster's 90 deg singularity) is refused with the reason.
        """
        x = self.initial_state(**public)
        ok, reason = self.validity(x)
        if not ok:
            given = ", ".join(f"{k} = {float(v):g}" for k, v in public.items()) or "straight rolling"
            raise ModelValidityError(f"initial state ({given}) is outside where {self.name} holds: {reason}")
        return x

    def public_state(self, x: np.ndarray) -> np.ndarray:
        """Return the public part of a full state array."""
        return x[..., : len(self.states)]

    # ----------------------------------------------------------------- dynamics
    def kernel_parameters(self) -> np.ndarray:
        """Return the kernel's parameter rows, shape (n_kernel_parameters,) + ensemble_shape."""
        raise NotImplementedError(f"model '{self.name}' has no kernel")

    def _kernel_rows(self) -> np.ndarray:
        # Parameters never change after construction (with_params builds a new model): compute once.
        if getattr(self, "_kernel_p", None) is None:
            self._kernel_p = np.ascontiguousarray(self.kernel_parameters(), dtype=float)
        return self._kernel_p

    def rhs(self, x: np.ndarray, yaw_torque: np.ndarray | float = 0.0) -> np.ndarray:
        """Return dx/dt for state ``x`` and external king-pin torque ``yaw_torque`` [N m]."""
        if self.kernel is None:
            raise NotImplementedError(f"model '{self.name}' does not define a smooth right-hand side")
        x = np.asarray(x, dtype=float)
        return np.stack(self.kernel(np.moveaxis(x, -1, 0), self._kernel_rows(), yaw_torque), axis=-1)

    def step(self, x: np.ndarray, dt: float, yaw_torque: np.ndarray | float = 0.0) -> np.ndarray:
        """Advance the state by one fixed step ``dt`` [s] (classical RK4 by default)."""
        return rk4_step(lambda y: self.rhs(y, yaw_torque), x, dt)

    def advance(
        self, x: np.ndarray, dt: float, n_steps: int, yaw_torque: np.ndarray | float = 0.0
    ) -> np.ndarray:
        """Advance ``n_steps`` fixed steps of ``dt`` [s] with a constant ``yaw_torque``.

        A single system of a model with a kernel steps as compiled code (same RK4, same numbers
        to round-off); everything else loops over :meth:`step`.
        """
        if self.kernel is not None and self.ensemble_shape == () and np.ndim(yaw_torque) == 0:
            steps = compiled_rk4(type(self).kernel, self.state_size)
            if steps is not None:
                return steps(np.asarray(x, dtype=float), self._kernel_rows(), float(yaw_torque), dt, n_steps)
        for _ in range(n_steps):
            x = self.step(x, dt, yaw_torque)
        return x

    def member_substeps(self, dt: float) -> np.ndarray:
        """Return how many sub-steps each member's step of ``dt`` [s] takes alone, shape E.

        An ensemble of a model whose stepping splits steps (the delay models) advances in lock-step
        with its most demanding member; members that share the count step as they would alone.
        """
        return np.ones(self.ensemble_shape, dtype=np.int64)

    def compiled_march(self, profile: bool = False):
        """Return (march, parameters per member) for compiled ensemble runs, or None.

        ``march`` is :func:`~shimmy_ros.integrate.kernel_marches.compiled_window_march` of the model's
        kernel (``profile``: :func:`~shimmy_ros.integrate.kernel_marches.compiled_profile_march`, shooting's
        period map), for a flat ensemble of a model that steps by the default RK4 of its kernel; None
        for any other model (own stepping, no kernel) or without numba.
        """
        if self.kernel is None or type(self).step is not Model.step or len(self.ensemble_shape) != 1:
            return None
        build = compiled_profile_march if profile else compiled_window_march
        march = build(type(self).kernel, self.state_size)
        if march is None:
            return None
        rows = self._kernel_rows()
        # a writeable C copy: one compiled specialisation whatever the parameters' broadcasting
        members = np.array(np.broadcast_to(rows, (rows.shape[0],) + self.ensemble_shape).T, order="C")
        return march, members

    def output_values(self, x: np.ndarray, yaw_torque: np.ndarray | float = 0.0) -> dict[str, np.ndarray]:
        """Return the named outputs (forces, moments, margins) for state ``x`` under ``yaw_torque`` [N m]."""
        return {}

    def simulate_run(
        self,
        x0: np.ndarray,
        duration: float,
        dt: float | None = None,
        record_every: int = 1,
        yaw_torque: np.ndarray | float = 0.0,
    ) -> tuple[Trajectory, dict]:
        """Run headless (see :func:`~shimmy_ros.integrate.fixed_step.simulate`); return the run and extras.

        The extras dict holds model-specific summary entries (the towed wheel's rolling/slipping
        times and transitions); empty by default.
        """
        return simulate(self, x0, duration, dt=dt, record_every=record_every, yaw_torque=yaw_torque), {}

    def assumption_warnings(self, outputs: dict[str, np.ndarray]) -> list[str]:
        """Return warnings for a state where a modelling assumption fails (e.g. the wheel would slide)."""
        return []

    def validity(self, x: np.ndarray) -> tuple[bool, str]:
        """Return (valid, reason); invalid means the equations no longer describe the state."""
        if not np.all(np.isfinite(x)):
            return False, "state is not finite"
        return True, ""

    def domain_validity(self, x: np.ndarray) -> tuple[bool, str]:
        """Return (valid, reason) of the equations themselves, whatever the time step (for analysis).

        :meth:`validity` may also refuse states that a fixed-step run cannot resolve; continuation
        and shooting use this one. Default: the same as :meth:`validity`.
        """
        return self.validity(x)

    def apply_yaw_rate_kick(self, x: np.ndarray, delta_rate: float) -> np.ndarray:
        """Return the state after an impulsive change of caster_rate [rad/s] (a hammer blow)."""
        y = np.array(x, dtype=float, copy=True)
        y[..., self.state_index("caster_rate")] += delta_rate
        return y

    # ----------------------------------------------------------------- linear
    def jacobian(self, x0: np.ndarray | None = None, eps: float = 1e-7) -> np.ndarray:
        """Return the Jacobian of ``rhs`` at ``x0`` (default straight rolling) by central differences.

        Only for a single parameter point.
        """
        if self.ensemble_shape != ():
            raise ParameterError("jacobian() needs a single parameter point, not an ensemble")
        x0 = np.zeros(self.state_size) if x0 is None else np.asarray(x0, dtype=float)
        n = x0.size
        jac = np.empty((n, n))
        for j in range(n):
            h = np.zeros(n)
            h[j] = eps
            jac[:, j] = (self.rhs(x0 + h) - self.rhs(x0 - h)) / (2 * eps)
        return jac

    def characteristic_roots(self) -> np.ndarray:
        """Return the characteristic roots of straight rolling [1/s], rightmost first."""
        roots = np.linalg.eigvals(self.jacobian())
        return sort_rightmost(roots)


def sort_rightmost(roots: np.ndarray) -> np.ndarray:
    """Sort roots along the last axis by decreasing real part, then decreasing imaginary part."""
    roots = np.asarray(roots, dtype=complex)
    by_imag = np.take_along_axis(roots, np.argsort(-roots.imag, axis=-1, kind="stable"), axis=-1)
    key = -np.round(by_imag.real, 12)
    return np.take_along_axis(by_imag, np.argsort(key, axis=-1, kind="stable"), axis=-1)
