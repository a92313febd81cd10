"""Towed caster on a pneumatic tyre: Pacejka creep-force model with a relaxation length.

Model of section 3 of the review wheelshimmy_review (REFERENCES.md; creep force
models): the king pin is rigid and towed at the constant speed v, the caster of length l yaws
by psi, and the tyre's lateral deflection q0 at the leading edge L of the contact patch (half
length a) relaxes over the relaxation length sigma (von Schlippe / Pacejka straight-tangent
approximation). The review's equations of motion, with a torsional damper b and the external
king-pin torque added:

    J_A psi'' = -l F_y(q0) - M_z(q0) - b psi' + yaw_torque
    q0'       = v sin(psi) + (l - a) psi' - (v / sigma) q0 cos(psi)

J_A = J_C + m l^2 is the yaw inertia about the king pin (centre of mass at the wheel centre, as
in beregi2019brush, Table 1). The steady-state tyre
characteristics are functions of the deformation slip alpha = q0 / sigma (the slope of the
straight tangent at L, tan of the deformation angle):

    F_y = D sin(C arctan(B alpha - E (B alpha - arctan(B alpha)))),  D = mu F_z,  B = C_alpha/(C D)
    M_z = t(alpha) F_y,   t(alpha) = t0 cos(C_t arctan(B_t alpha))

a Magic-Formula lateral force (slope C_alpha at alpha = 0, |F_y| <= mu F_z by construction) and a
Magic-Formula-like pneumatic trail (t0 at small slip, falling to ~0 at full sliding). M_z > 0
acts like a force behind the contact centre: the total restoring moment is -(l + t) F_y.

Linearised at straight rolling (K = (l + t0) C_alpha / sigma):

    J_A lambda^3 + (J_A v/sigma + b) lambda^2 + (b v/sigma + K (l - a)) lambda + K v = 0

so without damping the Hurwitz condition is l - a > sigma: l_cr = a + sigma for every speed, the
review's result; the Hopf frequency there is sqrt(K sigma / J_A).

Nonlinear behaviour with the default set: the Hopf bifurcation at l_cr is subcritical (at
l_cr + 0.1 mm and 1 m/s a 0.2 rad swing grows while 0.01 rad decays), but the bistable band is
thin: a few mm above l_cr swings up to 1.2 rad decay, slowly, as the saturated force acts like dry
friction. Below l_cr the shimmy grows towards the 90 deg limit with F_y saturated at mu F_z.

Default parameters (the review has no table): derived from the brush-tyre paper's Table 1, see
``config/models/brush2020_creep_tyre.yaml``; C_alpha = 2 k a^2 (brush with uniform stiffness
k), sigma = a (brush with rigid carcass: the first-order lag with the brush's initial force
build-up rate), t0 = a/3 (brush trail at small slip), and C, E, B_t, C_t least-squares fits to
Fiala's brush characteristics for the parabolic pressure of that paper's eq. (6).

Validity: at |psi| -> 90 deg the wheel no longer rolls forward (v cos psi -> 0) and beyond it
the relaxation equation turns unstable; :meth:`validity` reports |psi| > 90 deg -
``singularity_margin`` and states the fixed default step cannot follow.

Sign conventions: psi counter-clockwise seen from above, the wheel trails the king pin; q0 and
F_y point along the wheel axle direction (-sin psi, cos psi); ``yaw_torque`` [N m] acts on the
caster in the +psi direction.
"""

from __future__ import annotations

import math
from typing import ClassVar

import numpy as np

from shimmy_ros.integrate.compiled import jitable
from shimmy_ros.models.base import Model, Parameter, ParameterError, Signal, sort_rightmost

_INF = math.inf


# Kernel parameter rows: yaw inertia, Magic-Formula peak and stiffness factors, then raw parameters.
_KERNEL_ROWS = (
    "J",
    "D",
    "B",
    "mf_shape_factor",
    "mf_curvature_factor",
    "relaxation_length",
    "pneumatic_trail",
    "trail_shape_factor",
    "trail_decay_factor",
    "caster_length",
    "towing_speed",
    "contact_half_length",
    "yaw_damping",
)


@jitable(inline=True)
def magic_formula(alpha, D, B, C, E, t0, Ct, Bt):
    """Return (F_y, M_z) of slip ``alpha`` = q0/sigma: Magic Formula force, decaying trail (docstring)."""
    bx = B * alpha
    fy = D * np.sin(C * np.arctan(bx - E * (bx - np.arctan(bx))))
    trail = t0 * np.cos(Ct * np.arctan(Bt * alpha))
    return fy, trail * fy


@jitable
def creep_tyre_kernel(x, p, u):
    """Return d(psi, psi', q0)/dt of the review's section 3 equations plus the king-pin torque, elementwise.

    ``x[0..2]`` = psi, psi', q0; ``p`` rows as ``_KERNEL_ROWS``; ``u`` the external yaw torque [N m].
    """
    psi, w, q0 = x[0], x[1], x[2]
    fy, mz = magic_formula(q0 / p[5], p[1], p[2], p[3], p[4], p[6], p[7], p[8])
    acc = (u - p[9] * fy - mz - p[12] * w) / p[0]
    q0dot = p[10] * np.sin(psi) + (p[9] - p[11]) * w - (p[10] / p[5]) * q0 * np.cos(psi)
    return (w, acc, q0dot)


class CreepTyre(Model):
    """Caster with a relaxing tyre and Magic-Formula force and moment (review section 3)."""

    name = "creep_tyre"
    hopf_criticality: ClassVar[str] = "lyapunov"
    periodic_orbit_method: ClassVar[str] = "collocation"
    roots_take_ensembles: ClassVar[bool] = True
    summary = "caster on a tyre with relaxation length and saturating creep force (review sec. 3)"
    source = "wheelshimmy_review, section 3 (creep force models), Fig. 3"
    parameters = (
        Parameter(
            "caster_length", "m", 0.1, 0.0, _INF, low_open=True, description="l, king pin to wheel centre"
        ),
        Parameter("towing_speed", "m/s", 1.0, 0.0, _INF, description="v, forward speed of the king pin"),
        Parameter("contact_half_length", "m", 0.04, 0.0, _INF, low_open=True, description="a"),
        Parameter("relaxation_length", "m", 0.04, 0.0, _INF, low_open=True, description="sigma"),
        Parameter("mass", "kg", 5.236, 0.0, _INF, description="m, at the wheel centre (l_C = l)"),
        Parameter("cg_inertia", "kg m^2", 0.164, 0.0, _INF, description="J_C, about the centre of mass"),
        Parameter("yaw_damping", "N m s/rad", 0.0, 0.0, _INF, description="b, torsional king-pin damper"),
        Parameter(
            "cornering_stiffness",
            "N/rad",
            768.0,
            0.0,
            _INF,
            low_open=True,
            description="C_alpha = dF_y/dalpha",
        ),
        Parameter("normal_load", "N", 51.3651, 0.0, _INF, low_open=True, description="F_z"),
        Parameter(
            "friction_coefficient", "1", 0.6, 0.0, _INF, low_open=True, description="mu, peak F_y = mu F_z"
        ),
        Parameter(
            "mf_shape_factor", "1", 1.193, 0.0, 2.0, low_open=True, high_open=True, description="C of F_y"
        ),
        Parameter("mf_curvature_factor", "1", 0.0478, -_INF, 1.0, description="E of F_y"),
        Parameter("pneumatic_trail", "m", 0.04 / 3.0, 0.0, _INF, description="t0, trail at zero slip"),
        Parameter("trail_decay_factor", "1/rad", 62.18, 0.0, _INF, description="B_t of t(alpha)"),
        Parameter("trail_shape_factor", "1", 1.053, 0.0, 2.0, high_open=True, description="C_t of t(alpha)"),
    )
    states = (
        Signal("caster_angle", "rad", "psi, caster yaw angle"),
        Signal("caster_rate", "rad/s", "psi', caster yaw rate"),
        Signal("leading_edge_deflection", "m", "q0, lateral tyre deflection at the contact's leading edge"),
    )
    outputs = (
        Signal("lateral_force", "N", "F_y, ground force on the tyre along its axle"),
        Signal("aligning_moment", "N m", "M_z = t F_y about the contact centre"),
        Signal("deformation_slip", "rad", "alpha = q0 / sigma, the tyre's deformation angle"),
        Signal("force_utilisation", "1", "|F_y| / (mu F_z); 1 = the contact slides entirely"),
    )
    # 1 kHz: one step per 1 kHz publish. The fastest rate is the relaxation v/sigma (25 1/s at the
    # defaults, 250 1/s at 10 m/s), the shimmy mode ~ 20-60 rad/s: h*|lambda| <= 0.25 to 10 m/s.
    default_time_step: ClassVar[float] = 1e-3
    singularity_margin: ClassVar[float] = math.radians(1.0)
    _stiff_step_limit: ClassVar[float] = 2.0

    wrench_outputs = {"force.y": "lateral_force", "torque.z": "aligning_moment"}
    diagnostic_outputs = ("force_utilisation",)

    def _check_consistency(self) -> None:
        p = self.p
        self._J = p["cg_inertia"] + p["mass"] * p["caster_length"] ** 2
        if np.any(self._J <= 0.0):
            raise ParameterError(
                "parameters 'cg_inertia' and 'mass' give a zero yaw inertia about the king pin "
                "J_A = J_C + m l^2; it must be > 0 kg m^2"
            )
        peak = p["friction_coefficient"] * p["normal_load"]
        self._D = peak
        self._B = p["cornering_stiffness"] / (p["mf_shape_factor"] * peak)
        self._rate = self.stiffness_rate()

    def kingpin_inertia(self) -> np.ndarray:
        """Return J_A = J_C + m l^2 [kg m^2], the yaw inertia about the king pin."""
        return self._J

    # ----------------------------------------------------------------- tyre
    def tyre_forces(self, q0: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Return (F_y [N], M_z [N m]) for leading-edge deflection ``q0`` [m]."""
        k = self._kernel_rows()
        return magic_formula(q0 / k[5], k[1], k[2], k[3], k[4], k[6], k[7], k[8])

    # ----------------------------------------------------------------- dynamics
    kernel = staticmethod(creep_tyre_kernel)

    def kernel_parameters(self) -> np.ndarray:
        """Return the rows of :func:`creep_tyre_kernel`'s parameter vector (order of ``_KERNEL_ROWS``)."""
        p = self.p
        values = {**p, "J": self._J, "D": self._D, "B": self._B}
        return np.stack([np.broadcast_to(values[name], self.ensemble_shape) for name in _KERNEL_ROWS])

    def output_values(self, x: np.ndarray, yaw_torque: np.ndarray | float = 0.0) -> dict[str, np.ndarray]:
        """Return the tyre force, aligning moment, deformation slip and force utilisation for ``x``."""
        x = np.asarray(x, dtype=float)
        q0 = x[..., 2]
        fy, mz = self.tyre_forces(q0)
        return {
            "lateral_force": fy,
            "aligning_moment": mz,
            "deformation_slip": q0 / self.p["relaxation_length"],
            "force_utilisation": np.abs(fy) / self._D,
        }

    def stiffness_rate(self) -> np.ndarray:
        """Return the spectral radius [1/s] of the linearised equations, an upper estimate of their rates."""
        return np.max(np.abs(np.linalg.eigvals(self.linear_matrix())), axis=-1)

    def validity(self, x: np.ndarray) -> tuple[bool, str]:
        """Return (False, reason) near |caster_angle| = 90 deg, for a too-fast system or non-finite states."""
        x = np.asarray(x, dtype=float)
        psi = x[..., 0]
        finite = np.isfinite(psi)
        abs_psi = np.abs(np.where(finite, psi, 0.0))
        if np.any(abs_psi > 0.5 * math.pi - self.singularity_margin):
            worst = float(np.max(abs_psi))
            return False, (
                f"caster_angle = {math.degrees(worst):.2f} deg is at the +-90 deg limit of the creep-force "
                "model: the wheel no longer rolls forward (v cos psi -> 0) and the tyre relaxation equation "
                "breaks down"
            )
        rate = self._rate
        if np.any(rate * self.default_time_step > self._stiff_step_limit):
            return False, (
                f"the linearised rate {float(np.max(rate)):.4g} 1/s (relaxation v/sigma and tyre stiffness) "
                f"is too fast for the fixed {self.default_time_step:g} s step; the run is not trustworthy"
            )
        if not np.all(np.isfinite(x)):
            return False, "state is not finite (the integration diverged; reduce the time step)"
        return True, ""

    # ----------------------------------------------------------------- linear
    def linear_matrix(self) -> np.ndarray:
        """Return the analytic Jacobian of :meth:`rhs` at straight rolling, shape ensemble+(3,3)."""
        p = self.p
        l, v, sigma = p["caster_length"], p["towing_speed"], p["relaxation_length"]
        k_tyre = (l + p["pneumatic_trail"]) * p["cornering_stiffness"] / sigma
        zero, one = np.zeros_like(self._J), np.ones_like(self._J)
        rows = [
            [zero, one, zero],
            [zero, -p["yaw_damping"] / self._J, -k_tyre / self._J],
            [v * one, (l - p["contact_half_length"]) * one, -(v / sigma) * one],
        ]
        return np.stack([np.stack(r, axis=-1) for r in rows], axis=-2)

    def characteristic_polynomial(self) -> np.ndarray:
        """Return the coefficients (highest first, ensemble+(4,)) of the linear characteristic polynomial."""
        p = self.p
        l, v, sigma, b = p["caster_length"], p["towing_speed"], p["relaxation_length"], p["yaw_damping"]
        k_tyre = (l + p["pneumatic_trail"]) * p["cornering_stiffness"] / sigma
        coeffs = [
            self._J,
            self._J * v / sigma + b,
            b * v / sigma + k_tyre * (l - p["contact_half_length"]),
            k_tyre * v,
        ]
        return np.stack(np.broadcast_arrays(*coeffs), axis=-1)

    def characteristic_roots(self) -> np.ndarray:
        """Return the eigenvalues of :meth:`linear_matrix` [1/s], rightmost first (ensemble+(3,))."""
        return sort_rightmost(np.linalg.eigvals(self.linear_matrix()))

    def critical_caster_length_undamped(self) -> np.ndarray:
        """Return l_cr = a + sigma [m], the review's critical caster length for zero damping."""
        return self.p["contact_half_length"] + self.p["relaxation_length"]
