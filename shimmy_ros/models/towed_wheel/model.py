"""The towed wheel model class (antali_towed, system (25)): contact law, stepping, states.

:class:`TowedWheel` puts the elementwise physics of :mod:`~shimmy_ros.models.towed_wheel.kernels` on
the :class:`~shimmy_ros.models.base.Model` interface: numpy for ensembles (Coulomb events from
:mod:`~shimmy_ros.models.towed_wheel.events`), compiled for one system
(:mod:`~shimmy_ros.models.towed_wheel.compiled`), to round-off the same numbers. Its parameters,
states and outputs are declared in :mod:`~shimmy_ros.models.towed_wheel.tables`, the outputs
computed in :mod:`~shimmy_ros.models.towed_wheel.outputs`, the paper's thresholds and the roots of
straight rolling in :mod:`~shimmy_ros.models.towed_wheel.paper_quantities`.
"""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np

from shimmy_ros.integrate import compiled
from shimmy_ros.integrate.fixed_step import rk4_step
from shimmy_ros.models.base import Model, ParameterError
from shimmy_ros.models.towed_wheel.compiled import _EVENT_BUFFER, _NO_RECORDS, _run_compiled
from shimmy_ros.models.towed_wheel.events import StepReport, _coulomb_step_members
from shimmy_ros.models.towed_wheel.kernels import (
    _ELASTIC,
    _KERNEL_ROWS,
    _L,
    _M,
    _MODE,
    _N_STATE,
    _PSI,
    _QD,
    _RATE,
    _S,
    _UX,
    _UY,
    _V,
    ROLLING,
    SLIPPING,
    _cols,
    _creep_project,
    _sub,
    _sync_rate,
    towed_wheel_creep_kernel,
    towed_wheel_rolling_kernel,
    towed_wheel_slipping_kernel,
)
from shimmy_ros.models.towed_wheel.outputs import TowedWheelOutputs
from shimmy_ros.models.towed_wheel.paper_quantities import TowedWheelPaperQuantities
from shimmy_ros.models.towed_wheel.run import run_with_modes
from shimmy_ros.models.towed_wheel.tables import CONTACT_LAWS, OUTPUTS, PARAMETERS, STATES


class TowedWheel(TowedWheelOutputs, TowedWheelPaperQuantities, Model):
    """Towed wheel on a rigid (or laterally elastic) king pin with Coulomb, linear or nonlinear creep.

    antali_towed: a wheel on a caster of length L trails a king pin A towed straight at the constant
    speed v. The state is the caster angle psi and the slip velocities (u_x, u_y) of the contact
    point, system (25):

        u_x' = (v sin psi + u_y) v sin psi / L + T_x / m_x
        u_y' = (v sin psi + u_y) v cos psi / L + T_y / m_y - M / (m_y L)
        psi' = -(v sin psi + u_y) / L

    with m_x = J_Cy/R^2, m_y = J_Az/L^2 (13) and the friction force T from ``contact_law``:
    ``"coulomb"`` (default) the set-valued law (15)-(17) (rolling: u = 0 under the constraint force
    T* while |T*| <= mu N; (16) is misprinted as T_x^2 + T_y^2 <= mu N, the cone is |T| <= mu N),
    ``"linear_creep"`` (18), ``"nonlinear_creep"`` (21). The law is a keyword, not a parameter
    (parameters are floats, and an ensemble shares one law): ``TowedWheel(params, contact_law=...)``
    or :meth:`with_contact_law`. Coulomb transitions are located inside each fixed step
    (:mod:`~shimmy_ros.models.towed_wheel.events`); the mode (1 rolling, 0 slipping) is the internal
    state entry, so copies, resets and ensembles carry it.

    The king-pin torque ``yaw_torque`` M [N m] (positive in the psi direction) enters the yaw
    equation (7), J_Az psi'' = -L T_y + M (the M_z/L term of (10) with an external moment); while
    rolling it changes T*_y by +M/L. psi' = (-v sin psi + q' cos psi - u_y)/L is a function of the
    state: every step rewrites the stored ``caster_rate`` with it; change psi' with
    :meth:`apply_yaw_rate_kick` or ``initial_state(caster_rate=...)``.

    King-pin compliance (the paper's outlook, Sect. 7): ``kingpin_lateral_stiffness`` k > 0 lets the
    king pin move laterally by q (positive left) against a spring k and damper b; caster and wheel
    (mass m, first moment S about A, yaw inertia J_Az = m_y L^2) obey the Lagrange equations (derived
    here, not in the paper)

        m q'' - S cos psi psi'' + S sin psi psi'^2 = T_x sin psi + T_y cos psi - k q - b q'
        -S cos psi q'' + J_Az psi'' = -L T_y + M
        u_x = v cos psi + q' sin psi - R theta',   u_y = -v sin psi + q' cos psi - L psi'

    k = 0 (default) is the paper's rigid towing point (q, q' ignored). The defaults m = 2.327 kg,
    S = 0.6654 kg m are one decomposition consistent with m_x, m_y of Figs 9-11 via (58) (assumed):
    disc wheel m_w = 1 kg, j_wy = 1/2, j_wz = 1/4, R = 0.1 m; caster a uniform rod of 1.327 kg from
    A to C (j_cz = 1/3, centre at L/2). The rolling linearisation reproduces the elastic-king-pin
    caster polynomial of takacs2005thesis, ch. 4,
    (J - 2 S L + m L^2) lambda^3 + ((m L - S) v + b L^2) lambda^2 + (k L^2 + b L v) lambda + k L v = 0:
    without damping rolling is unstable when S L < J_Az, and slipping limits the growing oscillation.

    Signs: psi > 0 turns the caster axis i (from the contact point C to A) counter-clockwise seen
    from above, so the wheel trails to the right of the towing line; j = k x i points left; T and u
    are components in (i, j).
    """

    name = "towed_wheel"
    summary = "towed wheel with dry friction: slipping-rolling transitions (Coulomb set-valued or creep law)"
    source = "antali_towed, system (25) with (15)-(17), (18), (21)"
    parameters = PARAMETERS
    states = STATES
    outputs = OUTPUTS
    internal_state_size = 1
    integrator_order = 4
    # RK4 between events. 1 ms resolves the fastest smooth rate of Figs 9-11, c_x/m_x = 200 1/s
    # (lambda dt = 0.2, well inside RK4's stability limit 2.78), and v/L = 25 1/s; Coulomb events are
    # located inside the step whatever dt is.
    default_time_step = 1e-3  # s
    joints = (
        ("caster", "caster_angle", "caster_rate"),
        ("kingpin_lateral", "kingpin_displacement", "kingpin_velocity"),
    )
    wrench_outputs = {"force.x": "friction_force_x", "force.y": "friction_force_y"}
    diagnostic_outputs = ("friction_utilisation", "rolling")
    options = {"contact_law": CONTACT_LAWS}  # noqa: RUF012 - class-level variant table

    def __init__(self, params: Mapping[str, object] | None = None, contact_law: str = "coulomb"):
        """Validate ``params`` and select ``contact_law`` (one of :data:`CONTACT_LAWS`)."""
        if contact_law not in CONTACT_LAWS:
            raise ParameterError(
                f"parameter 'contact_law' = {contact_law!r} is not allowed; "
                f"choose one of {', '.join(CONTACT_LAWS)}"
            )
        self.contact_law = contact_law
        super().__init__(params)

    def _check_consistency(self) -> None:
        """Reject damping without a spring and a mass matrix that is not positive definite."""
        k, b = self.p["kingpin_lateral_stiffness"], self.p["kingpin_lateral_damping"]
        if np.any((k == 0) & (b > 0)):
            raise ParameterError(
                "parameter 'kingpin_lateral_damping' must be 0 when kingpin_lateral_stiffness = 0 "
                "(rigid towing point); allowed range [0, inf) N s/m only with a king-pin spring"
            )
        J = self.p["equivalent_mass_y"] * self.p["caster_length"] ** 2
        bad = (k > 0) & (self.p["caster_first_moment"] ** 2 >= self.p["lateral_mass"] * J)
        if np.any(bad):
            raise ParameterError(
                "parameter 'caster_first_moment' must satisfy S^2 < lateral_mass * equivalent_mass_y * "
                "caster_length^2 (positive-definite mass matrix) when kingpin_lateral_stiffness > 0"
            )

    def with_params(self, **changes: object) -> TowedWheel:
        """Return a new validated model with some parameters changed (same contact law)."""
        merged: dict[str, object] = dict(self.p)
        merged.update(changes)
        return type(self)(merged, contact_law=self.contact_law)

    def simulate_run(self, x0, duration, dt=None, record_every=1, yaw_torque=0.0):
        """Run with :func:`run_with_modes`; extras: contact law, rolling/slipping times, transitions."""
        traj, t_roll, t_slip, transitions = run_with_modes(self, x0, duration, dt, record_every, yaw_torque)
        extras = {
            "contact_law": self.contact_law,
            "time_rolling": t_roll,
            "time_slipping": t_slip,
            "transitions": transitions,
        }
        return traj, extras

    def with_contact_law(self, contact_law: str) -> TowedWheel:
        """Return the same parameter point(s) with another contact law."""
        return type(self)(dict(self.p), contact_law=contact_law)

    # ----------------------------------------------------------------- kernel
    kernel = staticmethod(towed_wheel_creep_kernel)

    def kernel_parameters(self) -> np.ndarray:
        """Return the rows of the elementwise physics' parameter vector (order of ``_KERNEL_ROWS``)."""
        p = self.p
        values = {
            **p,
            "mu_n": p["friction_coefficient"] * p["normal_load"],
            "yaw_inertia": p["equivalent_mass_y"] * p["caster_length"] ** 2,
            "elastic": (p["kingpin_lateral_stiffness"] > 0).astype(float),
            "nonlinear": float(self.contact_law == "nonlinear_creep"),
        }
        return np.stack([np.broadcast_to(values[name], self.ensemble_shape) for name in _KERNEL_ROWS])

    # ----------------------------------------------------------------- helpers on flat arrays
    def _flat(self, x: np.ndarray, yaw_torque: np.ndarray | float = 0.0):
        """Broadcast state, kernel rows and torque to one leading shape: X (M, 7), P, Mk (M,).

        P is the tuple of kernel parameter rows of the M members; a row that is the same for every member
        is a float (cheaper numpy calls; the anywhere() tests on the 0/1 flags then cost nothing).
        """
        x = np.asarray(x, dtype=float)
        if x.shape[-1:] != (_N_STATE,):
            raise ValueError(f"state must end in {_N_STATE} entries, got shape {x.shape}")
        lead = np.broadcast_shapes(x.shape[:-1], self.ensemble_shape, np.shape(yaw_torque))
        X = np.broadcast_to(x, lead + (_N_STATE,)).reshape(-1, _N_STATE).copy()
        cache_ = self.__dict__.setdefault("_flat_cache", {})
        if lead not in cache_:  # parameters never change after construction
            rows = self._kernel_rows()
            n = rows.shape[0]
            rows = rows.reshape((n,) + (1,) * (len(lead) - rows.ndim + 1) + rows.shape[1:])
            full = np.broadcast_to(rows, (n,) + lead).reshape(n, -1)
            cache_[lead] = tuple(float(r[0]) if r.size and np.all(r == r[0]) else r.copy() for r in full)
        P = cache_[lead]
        Mk = np.broadcast_to(np.asarray(yaw_torque, dtype=float), lead).reshape(-1).copy()
        return X, P, Mk, lead

    # ----------------------------------------------------------------- public dynamics
    def rhs(self, x: np.ndarray, yaw_torque: np.ndarray | float = 0.0) -> np.ndarray:
        """Return dx/dt; Coulomb members use the mode entry (rolling: u' = 0 with T = T*).

        The caster_rate entry is psi'' (true derivative of psi'); the mode entry has derivative 0.
        """
        X, P, Mk, lead = self._flat(x, yaw_torque)
        if self.contact_law != "coulomb":
            return _cols(towed_wheel_creep_kernel(X.T, P, Mk)).reshape(lead + (_N_STATE,))
        rolling = X[:, _MODE] > 0.5
        D = np.empty_like(X)
        for kern, idx in (
            (towed_wheel_rolling_kernel, np.nonzero(rolling)[0]),
            (towed_wheel_slipping_kernel, np.nonzero(~rolling)[0]),
        ):
            if idx.size:
                D[idx] = _cols(kern(X[idx].T, _sub(P, idx), Mk[idx]))
        return D.reshape(lead + (_N_STATE,))

    def step(self, x: np.ndarray, dt: float, yaw_torque: np.ndarray | float = 0.0) -> np.ndarray:
        """Advance one fixed step ``dt`` [s] through numpy (any ensemble); Coulomb events inside the step.

        This is the reference path; :meth:`advance` steps a single system compiled, to round-off the same.
        """
        return self.step_with_events(x, dt, yaw_torque)[0]

    def advance(
        self, x: np.ndarray, dt: float, n_steps: int, yaw_torque: np.ndarray | float = 0.0
    ) -> np.ndarray:
        """Advance ``n_steps`` fixed steps of ``dt`` [s] with a constant ``yaw_torque`` [N m].

        A single system steps as compiled code when numba is there (creep laws: RK4 on the creep kernel;
        Coulomb: the event stepper on the rolling/slipping kernels), to round-off the numbers of the
        numpy :meth:`step`, which loops otherwise (ensembles, no numba).
        """
        if self._compiled_single(x, yaw_torque):
            x = np.asarray(x, dtype=float)  # read only: the compiled run returns a new array
            return self._run_compiled(x, float(dt), int(n_steps), float(yaw_torque))[0]
        for _ in range(n_steps):
            x = self.step(x, dt, yaw_torque)
        return x

    def _compiled_single(self, x: np.ndarray, yaw_torque: np.ndarray | float) -> bool:
        """Return True if ``x`` is one system that the compiled path can step (numba installed)."""
        if not compiled.HAVE_NUMBA or self.ensemble_shape != ():
            return False
        if not isinstance(yaw_torque, float | int) and np.ndim(yaw_torque) != 0:
            return False
        return (x.shape if isinstance(x, np.ndarray) else np.shape(x)) == (_N_STATE,)

    def _run_compiled(self, x, dt, n, u, step0=0, record_every=0, t_roll=0.0, xs=_NO_RECORDS):
        """Run n compiled steps of one system (:func:`~.compiled._run_compiled`) with this model's buffer."""
        buf = self.__dict__.get("_event_buffer")
        if buf is None:
            buf = self._event_buffer = np.zeros((3, _EVENT_BUFFER))
        coulomb = self.contact_law == "coulomb"
        return _run_compiled(self._kernel_rows(), coulomb, buf, x, dt, n, u, step0, record_every, t_roll, xs)

    def step_with_events(
        self, x: np.ndarray, dt: float, yaw_torque: np.ndarray | float = 0.0
    ) -> tuple[np.ndarray, StepReport]:
        """Advance one step (numpy, any ensemble) and report the rolling time per member and the transitions.

        Creep laws have no modes: RK4 on the smooth rhs, no rolling time, no events. Coulomb: the event
        rules of :mod:`~shimmy_ros.models.towed_wheel.events`; a slipping flag with exactly zero slip (a
        hand-made state) is first set to rolling without recording a transition.

        Parameters
        ----------
        x : ndarray, shape (..., 7)
            Full state(s), broadcast with the parameter ensemble.
        dt : float
            Step [s].
        yaw_torque : float or ndarray
            King-pin torque [N m], constant over the step.

        Returns
        -------
        ndarray
            The state(s) after the step.
        StepReport
            Rolling time [s] per member and the events (flat member index, time offset in the step [s],
            from mode, to mode) in time order.
        """
        X, P, Mk, lead = self._flat(x, yaw_torque)
        if self.contact_law != "coulomb":
            X = rk4_step(lambda y: _cols(towed_wheel_creep_kernel(y.T, P, Mk)), X, dt)
            _creep_project(X.T, P)
            return X.reshape(lead + (_N_STATE,)), StepReport(np.zeros(lead))
        t_roll, events = _coulomb_step_members(X, P, Mk, dt)
        return X.reshape(lead + (_N_STATE,)), StepReport(t_roll.reshape(lead), events)

    # ----------------------------------------------------------------- state
    def initial_state(self, **public: float) -> np.ndarray:
        """Return a state with some public states set; Coulomb members with zero slip start rolling.

        Values may be arrays (an ensemble of initial conditions, broadcast with the parameter ensemble).

        ``caster_rate`` without ``slip_velocity_y`` sets u_y = -L psi' - v sin psi + q' cos psi; giving both
        must be consistent. The stored caster_rate always equals psi' of the state.
        """
        values = {self.state_index(k): np.asarray(v, dtype=float) for k, v in public.items()}
        lead = np.broadcast_shapes(self.ensemble_shape, *(v.shape for v in values.values()))
        x = np.zeros(lead + (self.state_size,))
        for i, value in values.items():
            x[..., i] = value
        X, P, _, lead = self._flat(x)
        if "caster_rate" in public:
            r = X[:, _RATE].copy()
            qd = P[_ELASTIC] * X[:, _QD]
            uy = -P[_L] * r - P[_V] * np.sin(X[:, _PSI]) + qd * np.cos(X[:, _PSI])
            if "slip_velocity_y" in public and not np.allclose(uy, X[:, _UY], rtol=1e-12, atol=1e-12):
                raise ParameterError(
                    "states 'caster_rate' and 'slip_velocity_y' are inconsistent: psi' = "
                    "(-v sin psi + q' cos psi - u_y)/L; give only one of them"
                )
            X[:, _UY] = uy
        _sync_rate(X, P)
        if self.contact_law == "coulomb":
            X[:, _MODE] = np.where((X[:, _UX] == 0) & (X[:, _UY] == 0), ROLLING, SLIPPING)
        return X.reshape(lead + (_N_STATE,))

    def apply_yaw_rate_kick(self, x: np.ndarray, delta_rate: float | np.ndarray) -> np.ndarray:
        """Return the state after an impulsive king-pin torque that changes psi' by ``delta_rate`` [rad/s].

        Friction (Coulomb or creep) is bounded, so it gives no impulse: the slip jumps by
        du_y = -L delta (rigid king pin; elastic: q' also jumps by S cos psi delta/m and
        du = (sin psi, cos psi) dq' - (0, L delta)), and a rolling Coulomb wheel starts slipping.
        """
        X, P, _, lead = self._flat(x)
        d = np.broadcast_to(np.asarray(delta_rate, dtype=float), lead).reshape(-1)
        s, c = np.sin(X[:, _PSI]), np.cos(X[:, _PSI])
        dqd = P[_ELASTIC] * P[_S] * c * d / P[_M]
        X[:, _QD] += dqd
        X[:, _UX] += s * dqd
        X[:, _UY] += c * dqd - P[_L] * d
        if self.contact_law == "coulomb":
            moved = (X[:, _UX] != 0) | (X[:, _UY] != 0)
            X[:, _MODE] = np.where(moved, SLIPPING, X[:, _MODE])
        _sync_rate(X, P)
        return X.reshape(lead + (_N_STATE,))

    def mode(self, x: np.ndarray) -> np.ndarray:
        """Return 1.0 where the member rolls, 0.0 where it slips (creep laws: 0)."""
        return np.asarray(x, dtype=float)[..., _MODE].copy()
