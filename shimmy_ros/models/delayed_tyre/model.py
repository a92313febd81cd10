"""Towed caster with an elastic (delayed) tyre: the :class:`DelayedTyre` model.

A rigid caster turns about a vertical king pin A that is towed straight at speed V. The tyre
touches the ground along a contact line x in [-a, a] (x from the wheel centre, positive towards
the king pin, which sits at x = l). Its lateral deformation q(x, t) obeys the kinematic
constraint that contact points do not slip (beregi2019brush, eq. (2); takacs2005thesis, eq. (8)):

    dq/dt = V sin(psi) + (l - x) dpsi/dt + q' (V cos(psi) - q dpsi/dt),

or, with ``nonlinear_kinematics = 0``, its linearisation dq/dt = V psi + (l - x) dpsi/dt + V q'.
Material enters at the leading edge x = a and travels to the rear x = -a in the delay
tau = 2a/V, so q carries the history of psi over that delay (travelling-wave solution (3)).
Leading edge: q(a, t) = 0 as in both papers (``relaxation_length`` sigma = 0, brush tyre); with
sigma > 0 a stretched-string leading edge is used instead: the string ahead of the patch decays
as exp(-(x - a)/sigma), so q'(a) = -q(a)/sigma and the leading-edge deformation obeys
dq(a)/dt = V sin(psi) + (l - a) dpsi/dt - (q(a)/sigma)(V cos(psi) - q(a) dpsi/dt)
(the von Schlippe/Pacejka relaxation equation of the review). Forces stay the contact-patch
integrals: the free string outside the patch carries no force in this model.

Forces (brush paper (8)-(9)) with distributed tyre stiffness k and damping c_d (thesis eq (9)):
F = int (k q + c_d dq/dt) dx, M = int x (k q + c_d dq/dt) dx, and the yaw equation (brush (7)):

    J_A psi'' + b_t psi' = M - F l + yaw_torque.

Yaw inertia: ``yaw_inertia`` J_A > 0 is used as given (thesis: theta_A measured). With
``yaw_inertia = 0`` (the default) J_A = J_C + m (r l)^2 from ``cg_inertia`` J_C, ``mass`` m and
``cg_ratio`` r = l_C / l (brush paper: J_A = J_C + m l_C^2, Table 1 has l_C / l = 1), so J_A then
changes with the caster length, as in the paper's stability chart. The linearisation D(lambda)
and its roots: :mod:`shimmy_ros.models.delayed_tyre.characteristic`.

Simulation: method of lines. q is held on ``patch_nodes`` + 1 nodes along the patch (internal
states, node 0 at the leading edge x = a, the last at the rear x = -a) of a Chebyshev
:mod:`~shimmy_ros.models.delayed_tyre.patch` (collocated x-derivative, Clenshaw-Curtis force
integrals: spectral accuracy for the smooth deformation of this model); time stepping is
classical RK4 at the caller's fixed step, split into equal sub-steps where the collocated
transport needs it (|lambda dt| < 2.5). An ensemble advances in lock-step with the sub-step count
of its most demanding member. Defaults, 16 intervals and 2 ms, from the convergence study: the
simulated system's own rightmost eigenvalues solve D to 1e-12 at 16 nodes, and a 10 s nonlinear
trajectory (l = 0.1 m, V = 0.5 m/s, psi0 = 0.05 rad) has amplitude 0.0851673 / 0.0851677 rad and
frequency 5.18930 Hz at (16, 2 ms) / (32, 1 ms); 8 nodes at 4 ms are still within 0.2 %. One
system steps at about 80x real time.

Sign conventions: psi > 0 turns the caster counter-clockwise seen from above; q > 0 points to the
caster's left; yaw_torque > 0 acts in the psi direction. Units SI.
Sources (keys of REFERENCES.md): beregi2019brush, eqs (2)-(12), (52), Table 1; takacs2005thesis,
ch. 3, eqs (8), (9), (27)-(35).
"""

from __future__ import annotations

import math
from typing import ClassVar

import numpy as np

from shimmy_ros.integrate.compiled import linear_steps
from shimmy_ros.models.base import Model, Parameter, ParameterError, Signal
from shimmy_ros.models.delayed_tyre.linear_analysis import LinearAnalysis
from shimmy_ros.models.delayed_tyre.patch import RK4_STABLE, contact_patch
from shimmy_ros.models.delayed_tyre.stepping import rk4_linear_propagator, rk4_substeps, ssprk3_substeps

__all__ = ["DelayedTyre"]


_SINGULAR = "caster angle reached 90 degrees: the wheel would roll backwards (model singular)"
_STOPPED = "tyre material no longer moves rearwards through the patch (V cos psi <= q dpsi/dt)"


class DelayedTyre(LinearAnalysis, Model):
    """Caster with an elastic tyre whose contact-line deformation has memory (delay 2a/V)."""

    name: ClassVar[str] = "delayed_tyre"
    roots_take_ensembles: ClassVar[bool] = True
    periodic_orbit_method: ClassVar[str] = "shooting"
    summary: ClassVar[str] = (
        "caster on an elastic tyre: transport PDE of the contact-line deformation (distributed delay)"
    )
    source: ClassVar[str] = (
        "beregi2019brush, eqs (2)-(12), (52), Table 1; takacs2005thesis, ch. 3, eqs (8), (9), (35)"
    )
    parameters: ClassVar[tuple[Parameter, ...]] = (
        Parameter("caster_length", "m", 0.1, -1.0, 10.0, description="king pin to wheel centre, l"),
        Parameter("towing_speed", "m/s", 0.5, 0.0, 50.0, low_open=True, description="towing speed V"),
        Parameter(
            "contact_half_length", "m", 0.04, 0.0, 1.0, low_open=True, description="contact half-length a"
        ),
        Parameter(
            "tyre_stiffness",
            "N/m^2",
            240000.0,
            0.0,
            math.inf,
            low_open=True,
            description="lateral tyre stiffness per unit contact length, k (thesis: c)",
        ),
        Parameter(
            "tyre_damping",
            "N s/m^2",
            0.0,
            0.0,
            math.inf,
            description="lateral tyre damping per unit contact length, c_d (thesis: k, eq (9))",
        ),
        Parameter(
            "yaw_damping", "N m s/rad", 0.0, 0.0, math.inf, description="king-pin torsional damping b_t"
        ),
        Parameter(
            "yaw_inertia",
            "kg m^2",
            0.0,
            0.0,
            math.inf,
            description="J_A about the king pin; 0 = compute J_C + m (cg_ratio l)^2",
        ),
        Parameter(
            "mass", "kg", 5.236, 0.0, math.inf, description="caster + wheel mass m (used if yaw_inertia = 0)"
        ),
        Parameter(
            "cg_inertia",
            "kg m^2",
            0.164,
            0.0,
            math.inf,
            description="yaw inertia about the centre of gravity J_C (used if yaw_inertia = 0)",
        ),
        Parameter(
            "cg_ratio",
            "1",
            1.0,
            -10.0,
            10.0,
            description="l_C / l, centre of gravity distance over caster length (used if yaw_inertia = 0)",
        ),
        Parameter(
            "relaxation_length",
            "m",
            0.0,
            0.0,
            10.0,
            description="stretched-string leading edge sigma; 0 = brush leading edge q(a) = 0",
        ),
        Parameter(
            "nonlinear_kinematics",
            "1",
            1.0,
            0.0,
            1.0,
            description="1 = full kinematic constraint (brush (2)), 0 = its linearisation",
        ),
        Parameter(
            "patch_nodes",
            "1",
            16.0,
            2.0,
            1024.0,
            description="intervals of the contact-patch discretisation (one value for an ensemble)",
        ),
    )
    states: ClassVar[tuple[Signal, ...]] = (
        Signal("caster_angle", "rad", "caster yaw angle psi"),
        Signal("caster_rate", "rad/s", "caster yaw rate dpsi/dt"),
    )
    outputs: ClassVar[tuple[Signal, ...]] = (
        Signal("lateral_force", "N", "tyre lateral force F = int (k q + c_d dq/dt) dx"),
        Signal("aligning_moment", "N m", "self-aligning moment about the wheel centre M = int x (...) dx"),
        Signal("tyre_torque", "N m", "tyre torque about the king pin M - F l"),
        Signal("rear_deformation", "m", "lateral deformation at the rear edge q(-a)"),
        Signal("max_deformation", "m", "largest |q| along the patch"),
        Signal("relaxation_delay", "s", "transport delay through the patch 2a/V"),
    )
    default_time_step: ClassVar[float] = 2e-3  # s
    wrench_outputs = {"force.y": "lateral_force", "torque.z": "aligning_moment"}
    diagnostic_outputs = ("max_deformation",)
    patch_kind: ClassVar[str] = "chebyshev"
    scheme: ClassVar[str] = "rk4"  # time stepping: "rk4" (classical) or "ssprk3" (Shu-Osher, TVD)

    # ----------------------------------------------------------------- construction
    def _check_consistency(self) -> None:
        """Check integer/flag parameters and J_A > 0, then build the patch operators."""
        nodes = self.p["patch_nodes"]
        n = float(nodes.flat[0]) if nodes.size else 16.0
        if np.any(nodes != n) or n != round(n):
            raise ParameterError(
                f"parameter 'patch_nodes' must be one integer for the whole ensemble, got {np.unique(nodes)}"
            )
        nk = self.p["nonlinear_kinematics"]
        if np.any((nk != 0.0) & (nk != 1.0)):
            raise ParameterError(
                "parameter 'nonlinear_kinematics' must be 0 or 1 (allowed range [0, 1], flags)"
            )
        ja = self.yaw_inertia_value()
        if np.any(ja <= 0):
            raise ParameterError(
                "parameter 'yaw_inertia' is 0 and cg_inertia + mass (cg_ratio caster_length)^2 is not > 0: "
                "give yaw_inertia > 0 kg m^2 or a positive mass/cg_inertia"
            )
        self.patch = contact_patch(self.patch_kind, int(n))
        self.internal_state_size = self.patch.n + 1
        self._build_operators()

    def _sigma(self) -> np.ndarray:
        """Relaxation length sigma [m] (models without the parameter have a brush edge, sigma = 0)."""
        if "relaxation_length" in self.p:
            return self.p["relaxation_length"]
        return np.zeros(self.ensemble_shape)

    def yaw_inertia_value(self) -> np.ndarray:
        """Return J_A [kg m^2]: ``yaw_inertia`` if > 0, else J_C + m (cg_ratio l)^2."""
        p = self.p
        derived = p["cg_inertia"] + p["mass"] * (p["cg_ratio"] * p["caster_length"]) ** 2
        return np.where(p["yaw_inertia"] > 0, p["yaw_inertia"], derived)

    def _force_weights(self) -> tuple[np.ndarray, np.ndarray]:
        """Quadrature weights (w, w xi) of int q dxi and int xi q dxi on the patch nodes."""
        w = self.patch.weights
        return w, w * self.patch.xi

    def _extra_columns(self) -> list[np.ndarray]:
        """Further linear functionals of q computed in the same matrix product (subclass hook)."""
        return []

    def _extra_derivatives(self) -> list[np.ndarray]:
        """Further d/dxi matrices evaluated in the same matrix product, after the extra columns."""
        return []

    def _build_operators(self) -> None:
        p = self.p
        patch = self.patch
        single = self.ensemble_shape == ()
        self._single = single

        def sc(arr):  # a per-system scalar: Python float for one system (fast), array for ensembles
            return float(arr) if single else np.asarray(arr, dtype=float)

        def ex(arr):  # the same, broadcastable against per-node arrays
            return float(arr) if single else np.asarray(arr, dtype=float)[..., None]

        self._sc, self._ex = sc, ex
        w0, w1 = self._force_weights()
        n1 = patch.n + 1
        self._n1 = n1
        # One matrix product gives dq/dxi at every node, both force moments and any extra functionals.
        sigma = self._sigma()
        self._fast = single and not bool(np.any(sigma > 0)) and bool(p["nonlinear_kinematics"] == 1)
        dscale = 1.0 / float(p["contact_half_length"]) if self._fast else 1.0
        cols = [patch.diff.T * dscale, w1[:, None], w0[:, None]]
        cols += [c[:, None] for c in self._extra_columns()]
        cols += [c.T * dscale for c in self._extra_derivatives()]
        self._mat = np.ascontiguousarray(np.hstack(cols))
        self._wmat = np.ascontiguousarray(np.column_stack([w1, w0]))
        a = p["contact_half_length"]
        l = p["caster_length"]
        ja = self.yaw_inertia_value()
        self._ja = ja
        self._inv_ja = sc(1.0 / ja)
        self._a, self._l = sc(a), sc(l)
        self._inv_a = ex(1.0 / a)
        self._v = sc(p["towing_speed"])
        self._v_ex = ex(p["towing_speed"])
        lever = l[..., None] - a[..., None] * patch.xi  # l - x at the nodes
        self._lever = lever if not single else np.ascontiguousarray(lever)
        self._lever0 = sc(l - a)
        self._ka = sc(p["tyre_stiffness"] * a)
        self._cda = sc(p["tyre_damping"] * a)
        self._bt = sc(p["yaw_damping"])
        self._has_damping = bool(np.any(p["tyre_damping"] > 0))
        lead_on = sigma > 0
        self._has_lead = bool(np.any(lead_on))
        self._lead_mixed = self._has_lead and not bool(np.all(lead_on))
        self._lead_on = lead_on if not single else bool(lead_on)
        self._inv_sigma = sc(np.where(lead_on, 1.0 / np.where(lead_on, sigma, 1.0), 0.0))
        rho_rate = p["towing_speed"] * patch.rho / a
        self._lead_relax = sc(rho_rate)
        nk = p["nonlinear_kinematics"]
        self._nk_mode = "nonlinear" if np.all(nk == 1) else ("linear" if np.all(nk == 0) else "mixed")
        self._nk, self._nk_ex = sc(nk), ex(nk)
        # RK4 stability of the collocated transport (and of the leading-edge relaxation).
        g0 = 2 * a**3 / 3 + 2 * a * l**2
        rate = (
            rho_rate
            + p["towing_speed"] * np.where(lead_on, 1.0 / np.where(lead_on, sigma, 1.0), 0.0)
            + np.sqrt(p["tyre_stiffness"] * g0 / ja)
            + (p["yaw_damping"] + p["tyre_damping"] * g0) / ja
        )
        self._member_dt_stable = RK4_STABLE / np.broadcast_to(rate, self.ensemble_shape)
        self._dt_stable = float(np.min(self._member_dt_stable))  # the ensemble steps with its smallest

    # ----------------------------------------------------------------- dynamics
    def _rates(self, psi, om, q, yaw):
        """Return (dpsi/dt, domega/dt, dq/dt) for split states (floats for one system, arrays else)."""
        y = q @ self._mat
        qdot = self._q_rates(psi, om, q, y)
        torque = self._tyre_torque(q, y, qdot)
        dom = (torque - self._bt * om + yaw) * self._inv_ja
        return om, dom, qdot

    def _q_rates(self, psi, om, q, y, dq=None):
        """Return dq/dt at the nodes when every contact point sticks (the transport PDE).

        ``dq`` is the x-derivative from the matrix product (default: its first columns); for one
        system with full kinematics it is already divided by a.
        """
        n1 = self._n1
        single = self._single
        if dq is None:
            dq = y[..., :n1]
        if self._fast:
            # One system, full kinematics, brush edge: the same formula with fewer array operations
            # (1/a is folded into the derivative columns of the matrix product).
            qdot = dq * (self._v * math.cos(psi) - om * q)
            qdot += self._lever * om
            qdot += self._v * math.sin(psi)
            qdot[0] = -self._lead_relax * q[0]
            return qdot
        om1 = om if single else om[..., None]
        if self._nk_mode == "nonlinear":
            vs = self._v * np.sin(psi)
            u = self._v * np.cos(psi)
            u = (u if single else u[..., None]) - q * om1
        elif self._nk_mode == "linear":
            vs = self._v * psi
            u = self._v_ex
        else:
            nk = self._nk
            vs = self._v * (nk * np.sin(psi) + (1 - nk) * psi)
            u = self._v * (nk * np.cos(psi) + (1 - nk))
            u = (u if single else u[..., None]) - (self._nk_ex * q) * om1
        qx = dq * self._inv_a
        qdot = (vs if single else vs[..., None]) + self._lever * om1 + qx * u
        if self._has_lead:
            # Stretched-string leading edge: q'(a) = -q(a)/sigma replaces the collocated derivative.
            u0 = u if self._nk_mode == "linear" else u[..., 0]
            u0 = u0 if np.ndim(u0) == np.ndim(q[..., 0]) else u0[..., 0]
            lead = vs + self._lever0 * om - self._inv_sigma * q[..., 0] * u0
            if self._lead_mixed:
                lead = np.where(self._lead_on, lead, -self._lead_relax * q[..., 0])
            qdot[..., 0] = lead
        else:
            # Brush edge q(a) = 0: a state started at 0 stays there; anything else relaxes to 0
            # at the transport rate (keeps the Jacobian free of a spurious zero eigenvalue).
            qdot[..., 0] = -self._lead_relax * q[..., 0]
        return qdot

    def _tyre_torque(self, q, y, qdot):
        """Return the tyre torque about the king pin int (x - l)(k q + c_d dq/dt) dx."""
        n1 = self._n1
        a, l = self._a, self._l
        if self._single:
            torque = self._ka * (a * float(y[n1]) - l * float(y[n1 + 1]))
        else:
            torque = self._ka * (a * y[..., n1] - l * y[..., n1 + 1])
        if self._has_damping:
            sd = qdot @ self._wmat
            torque = torque + self._cda * (a * sd[..., 0] - l * sd[..., 1])
        return torque

    def _split(self, x: np.ndarray):
        x = np.asarray(x, dtype=float)
        if self._single and x.ndim == 1:
            return float(x[0]), float(x[1]), x[2:]
        if self._single:
            raise ParameterError(
                f"state of shape {x.shape} given to a single-system '{self.name}' model "
                f"(expects ({self.state_size},))"
            )
        return x[..., 0], x[..., 1], x[..., 2:]

    def _join(self, psi, om, q) -> np.ndarray:
        out = np.empty(np.shape(q)[:-1] + (self.state_size,))
        out[..., 0] = psi
        out[..., 1] = om
        out[..., 2:] = q
        return out

    def _yaw(self, yaw_torque):
        if self._single:
            return float(yaw_torque)
        return np.asarray(yaw_torque, dtype=float)

    def rhs(self, x: np.ndarray, yaw_torque: np.ndarray | float = 0.0) -> np.ndarray:
        """Return dx/dt: [psi', psi'', dq/dt at the nodes] for the full state ``x``."""
        psi, om, q = self._split(x)
        return self._join(*self._rates(psi, om, q, self._yaw(yaw_torque)))

    def substeps(self, dt: float) -> int:
        """Return how many equal RK4 sub-steps one step of ``dt`` [s] is split into for stability."""
        return max(1, math.ceil(dt / self._dt_stable - 1e-9))

    def member_substeps(self, dt: float) -> np.ndarray:
        """Return each member's :meth:`substeps` alone (the ensemble steps with the largest), shape E."""
        return np.maximum(1, np.ceil(dt / self._member_dt_stable - 1e-9)).astype(np.int64)

    def _project(self, q):
        """Map the deformation back onto its admissible set after a step (identity here)."""
        return q

    def step(self, x: np.ndarray, dt: float, yaw_torque: np.ndarray | float = 0.0) -> np.ndarray:
        """Advance by ``dt`` [s] (``scheme``: RK4 or SSP-RK3) in equal sub-steps as the transport needs.

        An ensemble advances in lock-step with the sub-step count of its most demanding member.
        """
        if self.scheme == "ssprk3":
            return self._step_ssprk3(x, dt, yaw_torque)
        psi, om, q = self._split(x)
        stepped = rk4_substeps(
            self._rates, self._project, psi, om, q, self._yaw(yaw_torque), dt, self.substeps(dt)
        )
        return self._join(*stepped)

    def _uses_linear_propagator(self) -> bool:
        # Only the plain linear model: brush_sliding projects onto its friction limits after each step.
        return (
            self.ensemble_shape == ()
            and self._nk_mode == "linear"
            and self.scheme == "rk4"
            and type(self)._project is DelayedTyre._project
        )

    def linear_propagator(self, dt: float) -> tuple[np.ndarray, np.ndarray]:
        """Return (P, G) with step(x, dt, u) = P x + G u exactly, for the linear model (one system).

        RK4 on x' = M x + b u is x <- R(hM) x + h S(hM) b u with R(z) = sum_{k<=4} z^k/k! and
        S(z) = sum_{k<=3} z^k/(k+1)!; the sub-steps of :meth:`step` compose to one matrix, so a
        step costs one matrix-vector product instead of four evaluations of the patch transport.
        """
        cache = self.__dict__.setdefault("_propagators", {})
        if dt not in cache:
            size = self.state_size
            zero = self.rhs(np.zeros(size))
            M = np.column_stack([self.rhs(np.eye(size)[j]) - zero for j in range(size)])
            b = self.rhs(np.zeros(size), 1.0) - zero
            cache[dt] = rk4_linear_propagator(M, b, dt, self.substeps(dt))
        return cache[dt]

    def advance(
        self, x: np.ndarray, dt: float, n_steps: int, yaw_torque: np.ndarray | float = 0.0
    ) -> np.ndarray:
        """Advance ``n_steps`` steps; the linear model (one system) uses its exact one-step matrix."""
        if self._uses_linear_propagator() and np.ndim(yaw_torque) == 0:
            P, G = self.linear_propagator(dt)
            return linear_steps(P, G, x, float(yaw_torque), n_steps)
        return super().advance(x, dt, n_steps, yaw_torque)

    def _step_ssprk3(self, x: np.ndarray, dt: float, yaw_torque) -> np.ndarray:
        """Three-stage strong-stability-preserving RK3 (Shu-Osher), projecting after every stage."""
        psi, om, q = self._split(x)
        stepped = ssprk3_substeps(
            self._rates, self._project, psi, om, q, self._yaw(yaw_torque), dt, self.substeps(dt)
        )
        return self._join(*stepped)

    def _project_state(self, state: np.ndarray) -> np.ndarray:
        return state

    # ----------------------------------------------------------------- outputs
    def output_values(self, x: np.ndarray, yaw_torque: np.ndarray | float = 0.0) -> dict[str, np.ndarray]:
        """Return tyre force, aligning moment, king-pin torque and deformation measures."""
        x = np.asarray(x, dtype=float)
        q = x[..., 2:]
        qdot = self.rhs(x)[..., 2:]
        a = self.p["contact_half_length"]
        w0, w1 = self._force_weights()
        line = self.p["tyre_stiffness"][..., None] * q + self.p["tyre_damping"][..., None] * qdot
        force = np.sum(line * w0, axis=-1) * a
        moment = np.sum(line * w1, axis=-1) * a**2
        return {
            "lateral_force": force,
            "aligning_moment": moment,
            "tyre_torque": moment - force * self.p["caster_length"],
            "rear_deformation": q[..., -1],
            "max_deformation": np.max(np.abs(q), axis=-1),
            "relaxation_delay": 2 * self.p["contact_half_length"] / self.p["towing_speed"],
        }

    def validity(self, x: np.ndarray) -> tuple[bool, str]:
        """Invalid once |psi| >= 90 deg or the patch material stops moving rearwards."""
        x = np.asarray(x, dtype=float)
        if not math.isfinite(x.sum()):  # NaN and inf propagate through the sum
            return False, "state is not finite"
        psi, om, q = x[..., 0], x[..., 1], x[..., 2:]
        if self._single:
            psi, om = float(psi), float(om)
            if abs(psi) >= 0.5 * math.pi:
                return False, _SINGULAR
            qom = float(q.max() if om >= 0 else q.min()) * om  # largest q dpsi/dt over the patch
            if self._nk_mode != "linear" and self._v * math.cos(psi) - self._nk * qom <= 0:
                return False, _STOPPED
            return True, ""
        if np.max(np.abs(psi)) >= 0.5 * math.pi:
            return False, _SINGULAR
        if self._nk_mode != "linear":
            # Slowest rearward speed of the material in the patch, V cos psi - q dpsi/dt.
            qom = np.max(q * (om if self._single else om[..., None]), axis=-1)
            if np.any(self.p["towing_speed"] * np.cos(psi) - self.p["nonlinear_kinematics"] * qom <= 0):
                return False, _STOPPED
        return True, ""
