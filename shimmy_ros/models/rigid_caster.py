"""Rigid wheel on a caster whose king pin sits on a lateral spring and damper (shopping trolley).

Single-contact-point shimmy model of Takács' thesis, ch. 4
(takacs2005thesis in REFERENCES.md): a rigid wheel (mass m_w, spin
inertia theta_wy, yaw inertia theta_wz, radius R) on a caster (mass m_c at l_c behind the king
pin, yaw inertia theta_cz) of length l. The king pin A is towed at the constant speed v and
moves laterally by q against a spring s (eq. 64) and a damper k (eq. 124). The wheel rolls
without slipping at one contact point, i.e. the two non-holonomic constraints (46)-(47):

    q' = v tan(psi) + l psi' / cos(psi)              (73),  lateral no-slip
    phi' = (v + l psi' sin(psi)) / (R cos(psi))      (71),  longitudinal rolling

Eliminating q' and phi' (Appell-Gibbs, eqs 114-127) leaves the 3-D system (psi, psi', q)
of eq. (127), written here multiplied through by cos^2(psi) so the inertia stays finite:

    D(psi) psi'' = cos^2(psi) Q - v psi' (M0 l - M1 cos^2 psi + theta_wy l sin^2 psi / R^2) / cos psi
                   - k l^2 psi' - (M0 + theta_wy/R^2) l^2 psi'^2 tan psi - s l q cos psi - k l v sin psi
    D(psi) = J_P cos^2 psi + (M0 + theta_wy/R^2) l^2 sin^2 psi,   J_P = M2 - 2 M1 l + M0 l^2

with M0, M1, M2 of eq. (62) and J_P = m_c (l - l_c)^2 + theta_wz + theta_cz the yaw inertia
about the contact point. The thesis prints (127) divided by cos^2 psi (garbled in the text
extraction); this module re-derived it with sympy from the kinetic energy (61) and the
constraints and checked it against the legible parts of (127) and against the linear
polynomial (129). Q is the king-pin torque on the caster, two terms being additions to the thesis:

    Q = yaw_torque - yaw_damping psi' - kingpin_friction_torque tanh(psi' / friction_smoothing_rate)

The dry (Coulomb) friction is smoothed by tanh with the documented width
``friction_smoothing_rate`` [rad/s]: a smooth right-hand side keeps RK4 at its order and does
not chatter at a fixed step as long as the linearised friction rate
T_f / (J_P friction_smoothing_rate) times the step stays well inside RK4's stability
interval (checked on construction for ``default_time_step``). The price is a slow creep
(|psi'| < friction_smoothing_rate for torques below T_f) instead of a true stick.

Linearised at straight rolling (psi = psi' = q = 0) the characteristic polynomial is the
thesis' (129) with the torsional damping c = yaw_damping + T_f / friction_smoothing_rate added:

    J_P lambda^3 + ((M0 l - M1) v + k l^2 + c) lambda^2 + (s l^2 + k l v) lambda + s l v = 0.

Undamped, it is stable iff l > l_cr = (m_c l_c^2 + theta_wz + theta_cz)/(m_c l_c) (87), with a
subcritical Hopf bifurcation (108) of frequency sqrt(s l/(m_c (l - l_c))) (89).

(The review's l_cr = R sqrt(3 m_w / (2 m_c)) belongs to another mass model; for (113) it would
give 0.112 m, not the thesis' 0.04603 m, and is not used here.)

Singularity: at psi = +-90 deg the wheel stands across the towing direction and q' of (73)
diverges. On the way there the equations stiffen: the psi' rate grows like v/(l cos psi), and
like l |psi'| / cos psi in violent swings. :meth:`validity` reports a state invalid when
|psi| > 90 deg - ``singularity_margin`` (1 deg) or when :meth:`stiffness_rate` times
``default_time_step`` exceeds 2 (with the defaults this trips at 88.7 deg), so a fixed-step
run stops with a reason instead of diverging to NaN.

Outputs: the ground forces the rolling constraint needs (from the multipliers of the two
constraints, sympy-derived), the rolling margin friction_coefficient * normal_load - |F|
(negative means the real wheel would slide: this model then no longer applies), the towing
force at the king pin and the mechanical energy. Energy: dE/dt = v F_x - k q'^2 + Q psi'
(the rolling constraint does no work, the towing force does unless v = 0), so E = T + s q^2/2
is conserved only at v = 0 without damping; at v > 0 the tests check this balance.

Sign conventions: x forward (towing direction), y lateral in the direction of q, z up;
psi counter-clockwise seen from above; the wheel trails the king pin, its centre at
A - l (cos psi, sin psi). ``yaw_torque`` acts on the caster in the +psi direction. The lateral
contact force acts on the wheel along (-sin psi, cos psi), the longitudinal one along
(cos psi, sin psi).
"""

from __future__ import annotations

import math
from typing import ClassVar

import numpy as np

from shimmy_ros.integrate.compiled import anywhere, jitable
from shimmy_ros.models.base import Model, Parameter, ParameterError, Signal, sort_rightmost

_INF = math.inf


# Kernel parameter rows: the constant groups of eq. (127) precomputed in _check_consistency, then
# the raw parameters the kernel needs.
_KERNEL_ROWS = (
    "JP",
    "vM0l",
    "vM1",
    "v_spin_l",
    "kl2",
    "mroll_l2",
    "sl",
    "klv",
    "yaw_damping",
    "kingpin_friction_torque",
    "friction_smoothing_rate",
    "towing_speed",
    "caster_length",
)


@jitable
def rigid_caster_kernel(x, p, u):
    """Return d(psi, psi', q)/dt of eq. (127) times cos^2 psi (module docstring), elementwise.

    ``x[0..2]`` = psi, psi', q; ``p`` rows as ``_KERNEL_ROWS``; ``u`` the external yaw torque [N m].
    Works on numpy rows (ensembles) and, compiled by numba, on one system's floats.
    """
    psi, w, q = x[0], x[1], x[2]
    c, sn = np.cos(psi), np.sin(psi)
    c2 = c * c
    sn2 = 1.0 - c2
    torque = u - p[8] * w
    # Without king-pin friction the term is a zero: skipping it gives the same torque (up to the sign of
    # a zero torque) for a quarter less of the step's cost; the papers' trolley sets have no friction.
    if anywhere(p[9] != 0.0):
        torque = torque - p[9] * np.tanh(w / p[10])
    num = (
        c2 * torque
        - (p[1] - p[2] * c2 + p[3] * sn2) * w / c
        - p[4] * w
        - p[5] * w * w * (sn / c)
        - p[6] * q * c
        - p[7] * sn
    )
    acc = num / (p[0] * c2 + p[5] * sn2)
    qdot = (p[11] * sn + p[12] * w) / c
    return (w, acc, qdot)


class RigidCaster(Model):
    """Rigid wheel, rolling constraint, king pin on a lateral spring and damper (thesis ch. 4)."""

    name = "rigid_caster"
    hopf_criticality: ClassVar[str] = "lyapunov"
    periodic_orbit_method: ClassVar[str] = "collocation"
    roots_take_ensembles: ClassVar[bool] = True
    summary = "rigid wheel with rolling constraint, elastic king pin (shopping trolley), thesis ch. 4"
    source = "takacs2005thesis, ch. 4, eqs (46)-(47), (62), (113), (127)-(133)"
    parameters = (
        Parameter(
            "caster_length", "m", 0.05, 0.0, _INF, low_open=True, description="l, king pin to wheel centre"
        ),
        Parameter("towing_speed", "m/s", 5.0, 0.0, _INF, description="v, forward speed of the king pin"),
        Parameter(
            "lateral_stiffness", "N/m", 100.0, 0.0, _INF, low_open=True, description="s, king-pin spring"
        ),
        Parameter("lateral_damping", "N s/m", 0.0, 0.0, _INF, description="k, king-pin lateral damper"),
        Parameter("yaw_damping", "N m s/rad", 0.0, 0.0, _INF, description="torsional king-pin damper"),
        Parameter(
            "kingpin_friction_torque",
            "N m",
            0.0,
            0.0,
            _INF,
            description="Coulomb friction torque at king pin",
        ),
        Parameter(
            "friction_smoothing_rate",
            "rad/s",
            0.1,
            0.0,
            _INF,
            low_open=True,
            description="tanh width of the king-pin friction: full torque for |caster_rate| >> this",
        ),
        Parameter("wheel_mass", "kg", 0.3519, 0.0, _INF, low_open=True, description="m_w"),
        Parameter("wheel_spin_inertia", "kg m^2", 4.63e-5, 0.0, _INF, description="theta_wy, about the axle"),
        Parameter(
            "wheel_yaw_inertia", "kg m^2", 2.38e-5, 0.0, _INF, description="theta_wz, about the vertical"
        ),
        Parameter("wheel_radius", "m", 0.04, 0.0, _INF, low_open=True, description="R"),
        Parameter("caster_mass", "kg", 0.0668, 0.0, _INF, description="m_c"),
        Parameter(
            "caster_cg_distance",
            "m",
            0.012,
            -_INF,
            _INF,
            description="l_c, king pin to caster centre of mass",
        ),
        Parameter("caster_yaw_inertia", "kg m^2", 3.48e-6, 0.0, _INF, description="theta_cz, about its CG"),
        Parameter(
            "normal_load",
            "N",
            50.0,
            0.0,
            _INF,
            low_open=True,
            description="F_z on the wheel (default: a quarter of a 20 kg loaded trolley's weight)",
        ),
        Parameter("friction_coefficient", "1", 0.6, 0.0, _INF, low_open=True, description="mu, wheel-floor"),
    )
    states = (
        Signal("caster_angle", "rad", "psi, caster yaw angle"),
        Signal("caster_rate", "rad/s", "psi', caster yaw rate"),
        Signal("kingpin_displacement", "m", "q, lateral displacement of the king pin"),
    )
    outputs = (
        Signal("lateral_contact_force", "N", "ground force on the wheel across its plane that rolling needs"),
        Signal(
            "longitudinal_contact_force", "N", "ground force on the wheel along its plane (spins the wheel)"
        ),
        Signal("rolling_margin", "N", "friction_coefficient*normal_load - |contact force|; < 0: would slide"),
        Signal("kingpin_velocity", "m/s", "q', lateral king-pin velocity from the rolling constraint"),
        Signal("towing_force", "N", "forward force the towing frame applies at the king pin"),
        Signal("mechanical_energy", "J", "kinetic (ground frame) + spring energy"),
    )
    joints = (
        ("caster", "caster_angle", "caster_rate"),
        ("kingpin_lateral", "kingpin_displacement", None),
    )
    wrench_outputs = {"force.y": "lateral_contact_force", "force.x": "longitudinal_contact_force"}
    diagnostic_outputs = ("rolling_margin",)
    # 2 kHz: 2 or 4 steps per 1 kHz / 500 Hz publish. The fastest linear mode is the real root
    # ~ -v/l (-100 1/s at the defaults: h|lambda| = 0.05, shimmy mode 45 rad/s: 0.02), so small
    # motion is resolved to ~1e-8 rad over 10 s (tests: order 4.0). Violent shimmy reaches
    # 1e3-2e3 1/s (h|lambda| ~ 0.5-1, stable; 5 mrad change in 10 s when the step is halved);
    # validity() stops a run beyond h|lambda| = 2.
    default_time_step: ClassVar[float] = 5e-4
    # This close to +-90 deg the state is invalid whatever the step (stiffness_rate usually trips first).
    singularity_margin: ClassVar[float] = math.radians(1.0)
    # RK4 is stable for h*lambda >= -2.78 (real axis), |h*lambda| < 2.83 (imaginary): keep rates inside 2.
    _stiff_step_limit: ClassVar[float] = 2.0

    # ----------------------------------------------------------------- parameters
    def _check_consistency(self) -> None:
        p = self.p
        self._M0 = p["wheel_mass"] + p["caster_mass"]
        self._M1 = p["wheel_mass"] * p["caster_length"] + p["caster_mass"] * p["caster_cg_distance"]
        self._M2 = (
            p["wheel_mass"] * p["caster_length"] ** 2
            + p["caster_mass"] * p["caster_cg_distance"] ** 2
            + p["wheel_yaw_inertia"]
            + p["caster_yaw_inertia"]
        )
        jp = self.contact_point_inertia()
        l, v, k = p["caster_length"], p["towing_speed"], p["lateral_damping"]
        spin = p["wheel_spin_inertia"] / p["wheel_radius"] ** 2
        # M0 + theta_wy/R^2: the mass the rolling constraint drags sideways at the singularity.
        self._m_roll = self._M0 + spin
        self._g = {
            "JP": jp,
            "vM0l": v * self._M0 * l,
            "vM1": v * self._M1,
            "v_spin_l": v * spin * l,
            "kl2": k * l**2,
            "mroll_l2": self._m_roll * l**2,
            "sl": p["lateral_stiffness"] * l,
            "klv": k * l * v,
        }
        self._has_friction = bool(np.any(p["kingpin_friction_torque"] > 0.0))
        if np.any(jp <= 0.0):
            raise ParameterError(
                "parameters 'caster_mass', 'caster_cg_distance', 'caster_length', 'wheel_yaw_inertia', "
                "'caster_yaw_inertia' give a zero yaw inertia about the contact point "
                "m_c (l - l_c)^2 + theta_wz + theta_cz; it must be > 0 kg m^2"
            )
        rate = self.friction_rate()
        if np.any(rate * self.default_time_step > self._stiff_step_limit):
            need = p["kingpin_friction_torque"] * self.default_time_step / (self._stiff_step_limit * jp)
            raise ParameterError(
                f"parameter 'friction_smoothing_rate' = {np.min(p['friction_smoothing_rate']):g} rad/s is "
                f"too narrow for kingpin_friction_torque = {np.max(p['kingpin_friction_torque']):g} N m: the "
                f"friction would chatter at the {self.default_time_step:g} s step; use at least "
                f"{np.max(need):.3g} rad/s"
            )

    def contact_point_inertia(self) -> np.ndarray:
        """Return J_P = M2 - 2 M1 l + M0 l^2 [kg m^2], the yaw inertia about the contact point."""
        p = self.p
        # = m_c (l - l_c)^2 + theta_wz + theta_cz, written so that it does not cancel.
        return (
            p["caster_mass"] * (p["caster_length"] - p["caster_cg_distance"]) ** 2
            + p["wheel_yaw_inertia"]
            + p["caster_yaw_inertia"]
        )

    def friction_rate(self) -> np.ndarray:
        """Return T_f / (J_P friction_smoothing_rate) [1/s], the fastest rate the smoothed friction adds."""
        return self.p["kingpin_friction_torque"] / (
            self.contact_point_inertia() * self.p["friction_smoothing_rate"]
        )

    def critical_caster_length_undamped(self) -> np.ndarray:
        """Return l_cr = (m_c l_c^2 + theta_wz + theta_cz)/(m_c l_c) [m], eq. (87) (v > 0, k = 0, l_c > 0)."""
        p = self.p
        mc, lc = p["caster_mass"], p["caster_cg_distance"]
        with np.errstate(divide="ignore", invalid="ignore"):
            return (mc * lc**2 + p["wheel_yaw_inertia"] + p["caster_yaw_inertia"]) / (mc * lc)

    # ----------------------------------------------------------------- dynamics
    def _torque(self, w: np.ndarray, yaw_torque: np.ndarray | float) -> np.ndarray:
        p = self.p
        torque = yaw_torque - p["yaw_damping"] * w
        if self._has_friction:
            torque = torque - p["kingpin_friction_torque"] * np.tanh(w / p["friction_smoothing_rate"])
        return torque

    kernel = staticmethod(rigid_caster_kernel)

    def kernel_parameters(self) -> np.ndarray:
        """Return the rows of :func:`rigid_caster_kernel`'s parameter vector (order of ``_KERNEL_ROWS``)."""
        values = {**self._g, **self.p}
        return np.stack([np.broadcast_to(values[name], self.ensemble_shape) for name in _KERNEL_ROWS])

    def _acceleration(self, x: np.ndarray, yaw_torque: np.ndarray | float) -> np.ndarray:
        x = np.moveaxis(np.asarray(x, dtype=float), -1, 0)
        return rigid_caster_kernel(x, self._kernel_rows(), yaw_torque)[1]

    # ----------------------------------------------------------------- outputs
    def output_values(self, x: np.ndarray, yaw_torque: np.ndarray | float = 0.0) -> dict[str, np.ndarray]:
        """Return contact forces, rolling margin, king-pin velocity, towing force and energy for ``x``.

        The forces depend on the acceleration, hence on the external ``yaw_torque`` [N m] (0 if omitted).
        """
        x = np.asarray(x, dtype=float)
        p = self.p
        psi, w, q = x[..., 0], x[..., 1], x[..., 2]
        l, v, R = p["caster_length"], p["towing_speed"], p["wheel_radius"]
        theta = p["wheel_spin_inertia"]
        c, sn, tn = np.cos(psi), np.sin(psi), np.tan(psi)
        acc = self._acceleration(x, yaw_torque)
        qdot = v * tn + l * w / c
        spin_rate = (v + l * w * sn) / (R * c)
        spin_acc = (acc * l * sn * c + w * (w * l + v * sn)) / (R * c * c)
        # Multipliers of the constraints: E_psi = -l F_lat, E_phi = -R F_lon (sympy-checked).
        f_lat = (
            self._torque(w, yaw_torque) - self._M2 * acc + self._M1 * (l * acc + v * w / c + l * w**2 * tn)
        ) / l
        f_lon = -theta * spin_acc / R
        towing = self._M1 * (acc * sn + w**2 * c) + f_lat * sn - f_lon * c
        kinetic = (
            0.5 * self._M0 * (v**2 + qdot**2)
            + self._M1 * w * (v * sn - qdot * c)
            + 0.5 * self._M2 * w**2
            + 0.5 * theta * spin_rate**2
        )
        return {
            "lateral_contact_force": f_lat,
            "longitudinal_contact_force": f_lon,
            "rolling_margin": p["friction_coefficient"] * p["normal_load"] - np.hypot(f_lat, f_lon),
            "kingpin_velocity": qdot,
            "towing_force": towing,
            "mechanical_energy": kinetic + 0.5 * p["lateral_stiffness"] * q**2,
        }

    def stiffness_rate(self, x: np.ndarray, yaw_torque: np.ndarray | float = 0.0) -> np.ndarray:
        """Return the fastest local rate [1/s] of the equations at state ``x``.

        The spectral radius of the exact (psi, psi') block of the Jacobian; the king-pin
        spring couples q in weakly. It grows like v/(l cos psi) near the singularity and like
        l |psi'| / cos psi in violent cycles; RK4 needs it times the step below about 2.8.
        """
        x = np.asarray(x, dtype=float)
        g, p = self._g, self.p
        w, q = x[..., 1], x[..., 2]
        c, sn = np.cos(x[..., 0]), np.sin(x[..., 0])
        c2 = c * c
        dtorque = p["yaw_damping"]
        if self._has_friction:
            th = np.tanh(w / p["friction_smoothing_rate"])
            dtorque = dtorque + p["kingpin_friction_torque"] * (1.0 - th * th) / p["friction_smoothing_rate"]
        with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
            den = g["JP"] * c2 + g["mroll_l2"] * (1.0 - c2)
            lin = g["vM0l"] - g["vM1"] * c2 + g["v_spin_l"] * (1.0 - c2)
            tn = sn / c
            a = (-c2 * dtorque - lin / c - g["kl2"] - 2.0 * g["mroll_l2"] * w * tn) / den
            acc = self._acceleration(x, yaw_torque)
            b = (
                -2.0 * c * sn * self._torque(w, yaw_torque)
                - w * (2.0 * sn * (g["vM1"] + g["v_spin_l"]) + lin * tn / c)
                - g["mroll_l2"] * w * w / c2
                + g["sl"] * q * sn
                - g["klv"] * c
                - acc * 2.0 * sn * c * (g["mroll_l2"] - g["JP"])
            ) / den
            # Spectral radius of [[0, 1], [b, a]]: real pair |a|/2 + sqrt(disc), complex pair sqrt(-b).
            disc = 0.25 * a * a + b
            return np.where(disc >= 0.0, 0.5 * np.abs(a) + np.sqrt(np.abs(disc)), np.sqrt(np.abs(b)))

    def assumption_warnings(self, outputs: dict[str, np.ndarray]) -> list[str]:
        """Warn when the contact force rolling needs exceeds friction (the real wheel would slide)."""
        if np.any(outputs["rolling_margin"] < 0.0):
            return ["rolling margin < 0: the contact force exceeds mu F_z, the no-slip model no longer holds"]
        return []

    def domain_validity(self, x: np.ndarray) -> tuple[bool, str]:
        """Return (False, reason) only near the 90 deg singularity (no step-size criterion)."""
        x = np.asarray(x, dtype=float)
        if not np.all(np.isfinite(x)):
            return False, "state is not finite"
        worst = float(np.max(np.abs(x[..., 0])))
        if worst > 0.5 * math.pi - self.singularity_margin:
            return False, (
                f"caster_angle {math.degrees(worst):.2f} deg reaches the +-90 deg singularity of the rolling "
                "constraint"
            )
        return True, ""

    def validity(self, x: np.ndarray) -> tuple[bool, str]:
        """Return (False, reason) near the 90 deg singularity, for too fast motion or non-finite states.

        Invalid are |caster_angle| > 90 deg - ``singularity_margin`` and states whose
        :meth:`stiffness_rate` times ``default_time_step`` exceeds 2 (a fixed step would
        diverge there; close to 90 deg this is what trips first, at 88.7 deg for the defaults).
        """
        x = np.asarray(x, dtype=float)
        if not np.all(np.isfinite(x)):
            psi = x[..., 0]
            x = np.where(np.isfinite(psi)[..., None], x, 0.0)
            if not np.any(np.isfinite(psi) & (np.abs(psi) > 0.5 * math.pi - self.singularity_margin)):
                return False, "state is not finite (the integration diverged; reduce the time step)"
        psi = x[..., 0]
        worst = float(np.max(np.abs(psi)))
        if worst > 0.5 * math.pi - self.singularity_margin:
            where = "jumped past" if worst >= 0.5 * math.pi else "is approaching"
            return False, (
                f"caster_angle = {math.degrees(worst):.2f} deg {where} the +-90 deg singularity of the "
                "rolling constraint (q' = v tan psi + l psi'/cos psi diverges); the rigid-wheel model no "
                "longer applies"
            )
        rate = self.stiffness_rate(x)
        fastest = float(np.max(rate))
        if fastest * self.default_time_step > self._stiff_step_limit:
            i = np.unravel_index(np.argmax(rate), np.shape(rate))
            deg, omega = math.degrees(float(psi[i])), float(x[..., 1][i])
            near = (
                " near the +-90 deg singularity, where it grows like v/(l cos psi),"
                if abs(deg) > 75.0
                else ""
            )
            return False, (
                f"caster_angle = {deg:.2f} deg, caster_rate = {omega:.4g} rad/s: the equations' rate "
                f"{fastest:.4g} 1/s{near} is too fast for the fixed {self.default_time_step:g} s step (limit "
                f"{self._stiff_step_limit / self.default_time_step:.4g} 1/s); the run is no longer "
                "trustworthy"
            )
        return True, ""

    # ----------------------------------------------------------------- linear
    def characteristic_polynomial(self) -> np.ndarray:
        """Return the coefficients (highest first, shape ensemble+(4,)) of eq. (129) with yaw damping."""
        p = self.p
        l, v, k, s = p["caster_length"], p["towing_speed"], p["lateral_damping"], p["lateral_stiffness"]
        c = p["yaw_damping"] + p["kingpin_friction_torque"] / p["friction_smoothing_rate"]
        coeffs = [
            self.contact_point_inertia(),
            (self._M0 * l - self._M1) * v + k * l**2 + c,
            s * l**2 + k * l * v,
            s * l * v,
        ]
        return np.stack(np.broadcast_arrays(*coeffs), axis=-1)

    def linear_matrix(self) -> np.ndarray:
        """Return the analytic Jacobian (eq. 128 plus yaw damping) at straight rolling, ensemble+(3,3)."""
        a3, a2, a1, a0 = np.moveaxis(self.characteristic_polynomial(), -1, 0)
        p = self.p
        l, v, k, s = p["caster_length"], p["towing_speed"], p["lateral_damping"], p["lateral_stiffness"]
        zero, one = np.zeros_like(a3), np.ones_like(a3)
        rows = [
            [zero, one, zero],
            [-k * l * v / a3, -a2 / a3, -s * l / a3],
            [v * one, l * one, zero],
        ]
        return np.stack([np.stack(r, axis=-1) for r in rows], axis=-2)

    def characteristic_roots(self) -> np.ndarray:
        """Return the roots of polynomial (129) [1/s], rightmost first (shape ensemble+(3,))."""
        coeffs = self.characteristic_polynomial()
        a = coeffs / coeffs[..., :1]
        companion = np.zeros(coeffs.shape[:-1] + (3, 3))
        companion[..., 0, :] = -a[..., 1:]
        companion[..., 1, 0] = 1.0
        companion[..., 2, 1] = 1.0
        return sort_rightmost(np.linalg.eigvals(companion))
