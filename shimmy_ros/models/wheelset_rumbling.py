"""Rumbling of a railway wheelset: two vertical wheelset-track modes forced by out-of-round wheels.

Reduced-order linear model of the paper ice_rumbling (REFERENCES.md: "Rumbling in high speed
passenger trains", ICE of DB). The paper couples a flexible wheelset (Timoshenko axle, Kirchhoff
discs, rims) to two Timoshenko rails on a Winkler foundation (k_rw, b_rw) through linearised Hertz
springs (eq (2.28)) and Kalker creep (2.26). Rumbling comes from two *mainly vertical* modes, wheels
and rails moving in phase (lambda_4 = -44.7 + 630.5j 1/s, Fig 7) and in anti-phase (lambda_5 =
-62.8 + 719.0j 1/s, Fig 8), excited by the harmonics of the rim height (2.27) at n * Omega. This
module keeps only these two mode families.

Structure (symmetric left/right; every displacement is a dynamic increment about static equilibrium,
positive DOWNWARD; forces positive in compression). For side i = left, right:

* wheelset, rigid-body masses at the wheel planes: bounce zbar = (z_L + z_R)/2 with mass
  m_1 = M/2 and roll ztil = (z_L - z_R)/2 = b_0 theta with mass m_2 = J_x/(2 b_0^2);
* primary suspension k_p, c_p per wheel at +-b_p to a bogie frame that only translates (the paper's
  "wheel frame"): side force F_b,i = k_p p_i + c_p p_i', p_i = zbar +- (b_p/b_0) ztil (the paper's F_b);
* flexible wheelset: in the in-phase pattern the contact points sit on a Kelvin-Voigt element
  (k_w, c_w = eta k_w, eta the paper's relaxation time) below the wheelset mass, deflection delta
  (state ``wheelset_deflection``, massless node); the anti-phase (roll) pattern is taken rigid;
* contact: F_c,i = k_H (z_i - delta - r_i + e_i), k_H the linearised Hertz stiffness (2.28) and
  e_i the rim-height deviation h(phi) - h_0 (2.27) plus the optional sleeper-passing input;
* rail: m_t r_i'' = F_c,i - k_t r_i - c_t r_i', the point dynamic stiffness of an infinite
  Euler-Bernoulli rail (EI, rho A) on a Winkler foundation (k_rw, b_rw) expanded to first order in
  (i omega b_rw - rho A omega^2)/k_rw: K(omega) = 8 EI beta^3 (1 + ...)^(3/4) gives
  k_t = 2 k_rw/beta, c_t = 1.5 b_rw/beta, m_t = 1.5 rho A/beta, beta = (k_rw/(4 EI))^(1/4).

Equations: m_1 zbar'' = -(k_p zbar + c_p zbar') - Fbar_c, m_2 ztil'' = -rho_p^2 (k_p ztil + c_p ztil')
- Ftil_c (rho_p = b_p/b_0), eta k_w delta' = Fbar_c - k_w delta, plus the two rail equations, with
Fbar_c, Ftil_c half the sum and difference of the contact forces. The wheel angle phi (phi' = v/R)
and track position s (s' = v) are states, so x' = f(x) is autonomous. Rim height (2.27) as a
cosine series: e_i = sum_n A_n,i cos(n phi + psi_n,i), n = 1..N_HARMONICS (parameters
``wheel_harmonic_<n>_amplitude_<side>`` [m] and ``wheel_harmonic_<n>_phase_<side>`` [rad]); the
paper's example h = 20 um cos(n phi) is amplitude 20e-6, phase 0. Sleeper passing (the paper's
120.4 Hz peak, which it neglects): e_i += a_s cos(2 pi s / L_s) on both wheels, an equivalent
displacement input, default off.

Characteristic roots (per pattern; analytic state matrices, see :meth:`system_matrices`): the
in-phase block has the polynomial D_b D_w D_t + k_H (D_w D_t + D_b D_t + D_b D_w) of degree 5 and
the anti-phase block D_a D_t + k_H (D_t + D_a) of degree 4, with D_b = m_1 s^2 + c_p s + k_p,
D_w = k_w (1 + eta s), D_t = m_t s^2 + c_t s + k_t, D_a = m_2 s^2 + rho_p^2 (c_p s + k_p). Besides
lambda_4, lambda_5 they hold the wheel-on-rail (P1-type) pairs at 0.7-1.1 kHz and one fast real
root of the massless wheelset node (about -8000 1/s); the neutral phi and s states (two zero roots)
are excluded. RK4 (order 4) is stable on the stiff set for dt below about 3.4e-4 s; the default
5e-5 s keeps |lambda| dt <= 0.45 and resolves 130 Hz with 150 steps per period. Steady forced
response (:meth:`forced_response`): Fbar_c = ebar/(1/k_H + 1/D_b + 1/D_w + 1/D_t),
Ftil_c = etil/(1/k_H + 1/D_a + 1/D_t) at s = j n v/R.

Calibration: the paper gives no masses, Hertz or track values. M, J_x, b_0, b_p, k_p, c_p, rail
section and k_H (Hertz theory, :func:`hertz_contact_stiffness`) are fixed physical estimates; the
four values k_rw, b_rw, k_w, eta are solved (:func:`calibrate_to_paper`) so that the two lowest
roots equal lambda_4 and lambda_5 exactly (config/models/ice_stiff_track.yaml states the derivation).
The soft track scales k_rw and b_rw by the same factor 0.2 (Fig 9 varies both together).
What depends on the assumed values: lambda_4, lambda_5 hold by construction; the soft-track roots
(merging near 70 Hz needs J_x/(2 b_0^2) close to M/2 and the in-phase-only flexibility), absolute
forces (F_b ~ c_p omega z near 100 Hz) and the Fig 10 height ranking (needs c_p > ~2 kN s/m and
b_rw scaled with k_rw) depend on them; the spectral lines n v/(2 pi R), v/L_s are pure kinematics.
The rail expansion needs (omega b_rw, rho A omega^2) small against k_rw: near the modes they are
(0.33, 0.04) k_rw on the stiff and (0.21, 0.07) k_rw on the soft set, a ~1 % truncation error.

yaw_torque is accepted for the common interface and ignored (no caster, no king pin).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import ClassVar

import numpy as np

from shimmy_ros.models.base import Model, Parameter, ParameterError, Signal

N_HARMONICS = 10
SIDES = ("left", "right")

# Paper's eigenvalues of the two mainly vertical modes on the stiff track (Figs 7, 8) [1/s].
PAPER_LAMBDA_IN_PHASE = complex(-44.7, 630.5)
PAPER_LAMBDA_ANTI_PHASE = complex(-62.8, 719.0)


def harmonic_amplitude_name(order: int, side: str) -> str:
    """Return the parameter name of the rim-height amplitude of harmonic ``order`` on ``side``."""
    return f"wheel_harmonic_{order}_amplitude_{side}"


def harmonic_phase_name(order: int, side: str) -> str:
    """Return the parameter name of the rim-height phase of harmonic ``order`` on ``side``."""
    return f"wheel_harmonic_{order}_phase_{side}"


def _harmonic_parameters() -> tuple[Parameter, ...]:
    specs = []
    for side in SIDES:
        for n in range(1, N_HARMONICS + 1):
            specs.append(
                Parameter(
                    harmonic_amplitude_name(n, side),
                    "m",
                    0.0,
                    0.0,
                    1e-3,
                    description=f"amplitude A of the rim-height term A cos({n} phi + psi), {side} wheel",
                )
            )
            specs.append(
                Parameter(
                    harmonic_phase_name(n, side),
                    "rad",
                    0.0,
                    -2.0 * math.pi,
                    2.0 * math.pi,
                    description=f"phase psi of the rim-height term of order {n}, {side} wheel",
                )
            )
    return tuple(specs)


def hertz_contact_stiffness(
    load: float,
    wheel_radius: float,
    rail_head_radius: float,
    youngs_modulus: float = 210e9,
    poisson_ratio: float = 0.3,
) -> dict[str, float]:
    """Return the linearised Hertz normal stiffness of a cone-on-cylinder wheel-rail contact.

    The wheel is a cone of rolling radius ``wheel_radius`` (transverse radius infinite), the rail head
    a cylinder of transverse radius ``rail_head_radius`` (straight along the track), as the paper
    assumes. Relative curvatures A = 1/(2 R_w), B = 1/(2 R_r); the ellipse eccentricity e follows from
    B/A = (E(e)/(1-e^2) - K(e))/(K(e) - E(e)) (or its inverse); then (Johnson, Contact Mechanics
    sec. 4.2) a^3 = 3 P (K - E)/(2 pi E* e^2 A_min), approach delta = 3 P K/(2 pi a E*),
    1/E* = 2 (1 - nu^2)/E, and k_H = dP/d delta = 1.5 P/delta since delta ~ P^(2/3).
    Returns k_H [N/m], delta [m], the semi-axes a (along the smaller curvature) and b [m].
    """
    from scipy.optimize import brentq
    from scipy.special import ellipe, ellipk

    e_star = youngs_modulus / (2.0 * (1.0 - poisson_ratio**2))
    curv = sorted((0.5 / wheel_radius, 0.5 / rail_head_radius))
    ratio = curv[1] / curv[0]
    if ratio - 1.0 < 1e-9:
        m = 0.0
        k_e = k_k = 0.5 * math.pi
        a = (3.0 * load / (8.0 * e_star * curv[0])) ** (1.0 / 3.0)
    else:

        def mismatch(m: float) -> float:
            return (ellipe(m) / (1.0 - m) - ellipk(m)) / (ellipk(m) - ellipe(m)) - ratio

        m = brentq(mismatch, 1e-12, 1.0 - 1e-12, xtol=1e-15)
        k_k, k_e = ellipk(m), ellipe(m)
        a = (3.0 * load * (k_k - k_e) / (2.0 * math.pi * e_star * m * curv[0])) ** (1.0 / 3.0)
    delta = 3.0 * load * k_k / (2.0 * math.pi * a * e_star)
    return {"stiffness": 1.5 * load / delta, "approach": delta, "a": a, "b": a * math.sqrt(1.0 - m)}


def winkler_track_point(
    foundation_stiffness: np.ndarray,
    foundation_damping: np.ndarray,
    bending_stiffness: np.ndarray,
    mass_per_length: np.ndarray,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Return (k_t [N/m], c_t [N s/m], m_t [kg]) of a rail on a Winkler foundation seen at a point load.

    Low-frequency expansion of the point dynamic stiffness 8 EI beta(omega)^3 of an infinite beam,
    beta(omega)^4 = (k_rw + i omega b_rw - rho A omega^2)/(4 EI): k_t = 2 k_rw/beta,
    c_t = 1.5 b_rw/beta, m_t = 1.5 rho A/beta with beta = (k_rw/(4 EI))^(1/4).
    """
    beta = (np.asarray(foundation_stiffness) / (4.0 * np.asarray(bending_stiffness))) ** 0.25
    return (
        2.0 * foundation_stiffness / beta,
        1.5 * foundation_damping / beta,
        1.5 * mass_per_length / beta,
    )


class WheelsetRumbling(Model):
    """Two vertical wheelset-track modes (in phase, anti-phase) forced by wheel out-of-roundness."""

    # The rim's out-of-roundness turns with the wheel angle (a state that grows without bound): the
    # motion is forced by it, so there are no autonomous periodic orbits to continue.
    autonomous: ClassVar[bool] = False
    name = "wheelset_rumbling"
    roots_take_ensembles: ClassVar[bool] = True
    summary = "railway wheelset on flexible track: 100 Hz rumbling from out-of-round wheels (ICE)"
    source = "ice_rumbling, eqs (2.27)-(2.28), Figs 6-10; reduced-order model"
    parameters = (
        Parameter("towing_speed", "m/s", 72.22, 0.0, 150.0, description="vehicle speed v"),
        Parameter("wheel_radius", "m", 0.46, 0.1, 1.0, description="rolling radius R of the wheels"),
        Parameter("wheelset_mass", "kg", 1800.0, 0.0, 1e4, True, description="unsprung wheelset mass M"),
        Parameter(
            "wheelset_roll_inertia", "kg m^2", 950.0, 0.0, 1e4, True, description="J_x about the track axis"
        ),
        Parameter(
            "contact_half_distance", "m", 0.75, 0.0, 2.0, True, description="b_0, half contact spacing"
        ),
        Parameter("primary_half_distance", "m", 1.0, 0.0, 3.0, True, description="b_p, half primary spacing"),
        Parameter("primary_stiffness", "N/m", 1e6, 0.0, 1e9, description="k_p per wheel"),
        Parameter("primary_damping", "N s/m", 5e3, 0.0, 1e7, description="c_p per wheel"),
        Parameter("hertz_contact_stiffness", "N/m", 1.2151e9, 0.0, 1e11, True, description="linearised k_H"),
        Parameter("static_wheel_load", "N", 60e3, 0.0, 1e6, True, description="static contact force P"),
        Parameter(
            "wheelset_stiffness", "N/m", 1.963832e9, 0.0, 1e12, True, description="in-phase flexibility k_w"
        ),
        Parameter(
            "wheelset_relaxation_time", "s", 1.623946e-4, 0.0, 1e-2, True, description="eta, c_w = eta k_w"
        ),
        Parameter(
            "track_foundation_stiffness",
            "N/m^2",
            8.214327e8,
            0.0,
            1e11,
            True,
            description="Winkler k_rw per rail",
        ),
        Parameter(
            "track_foundation_damping", "N s/m^2", 3.761261e5, 0.0, 1e8, description="Winkler b_rw per rail"
        ),
        Parameter("rail_bending_stiffness", "N m^2", 6.3804e6, 0.0, 1e9, True, description="EI of one rail"),
        Parameter("rail_mass_per_length", "kg/m", 60.21, 0.0, 1e3, True, description="rho A of one rail"),
        Parameter("sleeper_spacing", "m", 0.6, 0.0, 5.0, True, description="L_s"),
        Parameter(
            "sleeper_excitation_amplitude",
            "m",
            0.0,
            0.0,
            1e-3,
            description="a_s of the sleeper-passing input",
        ),
        *_harmonic_parameters(),
    )
    states = (
        Signal("wheel_displacement_left", "m", "wheelset at the left wheel plane, downward"),
        Signal("wheel_displacement_right", "m", "wheelset at the right wheel plane, downward"),
        Signal("wheel_velocity_left", "m/s", "rate of wheel_displacement_left"),
        Signal("wheel_velocity_right", "m/s", "rate of wheel_displacement_right"),
        Signal("rail_displacement_left", "m", "left rail under the contact, downward"),
        Signal("rail_displacement_right", "m", "right rail under the contact, downward"),
        Signal("rail_velocity_left", "m/s", "rate of rail_displacement_left"),
        Signal("rail_velocity_right", "m/s", "rate of rail_displacement_right"),
        Signal(
            "wheelset_deflection", "m", "in-phase elastic deflection delta between wheelset mass and contacts"
        ),
        Signal("wheel_rotation_angle", "rad", "phi, material angle of the rim at the contact; phi' = v/R"),
        Signal("track_position", "m", "s, distance travelled; s' = v"),
    )
    outputs = (
        Signal("wheel_displacement_left", "m", "wheelset at the left wheel plane, downward"),
        Signal("wheel_displacement_right", "m", "wheelset at the right wheel plane, downward"),
        Signal("bogie_force_left", "N", "dynamic primary-suspension force F_b on the bogie, left, downward"),
        Signal("bogie_force_right", "N", "dynamic primary-suspension force F_b on the bogie, right"),
        Signal("bogie_force_total", "N", "sum of both sides' dynamic bogie forces"),
        Signal("contact_force_left", "N", "total wheel-rail normal force P + k_H (...), left"),
        Signal("contact_force_right", "N", "total wheel-rail normal force, right"),
        Signal("rim_height_left", "m", "rim-height input e_L at the contact (harmonics + sleepers)"),
        Signal("rim_height_right", "m", "rim-height input e_R at the contact"),
    )
    default_time_step: ClassVar[float] = 5e-5  # s; |lambda| dt <= 0.45 for the fastest roots (~8000 1/s)
    oscillation_state: ClassVar[str] = "wheel_displacement_left"
    joints = (
        ("wheel_left", "wheel_displacement_left", "wheel_velocity_left"),
        ("wheel_right", "wheel_displacement_right", "wheel_velocity_right"),
        ("rail_left", "rail_displacement_left", "rail_velocity_left"),
        ("rail_right", "rail_displacement_right", "rail_velocity_right"),
    )
    wrench_outputs = {"force.z": "bogie_force_total"}

    IDX: ClassVar[dict[str, int]] = {s.name: i for i, s in enumerate(states)}

    def __init__(self, params: Mapping[str, object] | None = None):
        """Validate the parameters and precompute the track and harmonic arrays."""
        super().__init__(params)
        p = self.p
        self._kt, self._ct, self._mt = winkler_track_point(
            p["track_foundation_stiffness"],
            p["track_foundation_damping"],
            p["rail_bending_stiffness"],
            p["rail_mass_per_length"],
        )
        self._m1 = 0.5 * p["wheelset_mass"]
        self._m2 = p["wheelset_roll_inertia"] / (2.0 * p["contact_half_distance"] ** 2)
        self._rho = p["primary_half_distance"] / p["contact_half_distance"]
        self._orders = np.arange(1, N_HARMONICS + 1, dtype=float)
        # ensemble + (2 sides, N orders)
        self._amp = np.stack(
            [
                np.stack([p[harmonic_amplitude_name(n, s)] for n in range(1, N_HARMONICS + 1)], -1)
                for s in SIDES
            ],
            -2,
        )
        self._phase = np.stack(
            [np.stack([p[harmonic_phase_name(n, s)] for n in range(1, N_HARMONICS + 1)], -1) for s in SIDES],
            -2,
        )
        # Only orders with a non-zero amplitude somewhere in the ensemble are evaluated (speed).
        active = np.any(self._amp != 0.0, axis=tuple(range(self._amp.ndim - 1)))
        self._orders, self._amp, self._phase = (
            self._orders[active],
            self._amp[..., active],
            self._phase[..., active],
        )
        self._sleepers_on = bool(np.any(p["sleeper_excitation_amplitude"] != 0.0))
        # x' = G (x_0..x_8, e_L, e_R, 1): the linear part, the two inputs and the constant rates phi', s'.
        a_phys, b_phys = self._physical_matrices()
        self._g = np.zeros(self.ensemble_shape + (self.state_size, 12))
        self._g[..., :9, :9], self._g[..., :9, 9:11] = a_phys, b_phys
        self._g[..., 9, 11] = p["towing_speed"] / p["wheel_radius"]
        self._g[..., 10, 11] = p["towing_speed"]
        self._one = np.ones(self.ensemble_shape + (1,))

    # ----------------------------------------------------------------- excitation
    def rim_heights(self, phi: np.ndarray, position: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Return the inputs (e_L, e_R) [m] at wheel angle ``phi`` [rad] and track position [m]."""
        phi = np.asarray(phi, dtype=float)
        if self._orders.size:
            arg = phi[..., None, None] * self._orders + self._phase
            heights = (self._amp * np.cos(arg)).sum(-1)
            left, right = heights[..., 0], heights[..., 1]
        else:
            left = right = np.zeros(np.broadcast_shapes(phi.shape, self.ensemble_shape))
        if self._sleepers_on:
            sleeper = self.p["sleeper_excitation_amplitude"] * np.cos(
                (2.0 * np.pi) * np.asarray(position) / self.p["sleeper_spacing"]
            )
            left, right = left + sleeper, right + sleeper
        return left, right

    def excitation_frequencies(self) -> dict[str, np.ndarray]:
        """Return the wheel rotation frequency v/(2 pi R) and sleeper passing frequency v/L_s [Hz]."""
        v = self.p["towing_speed"]
        return {
            "wheel_rotation": v / (2.0 * np.pi * self.p["wheel_radius"]),
            "sleeper_passing": v / self.p["sleeper_spacing"],
        }

    # ----------------------------------------------------------------- dynamics
    def _forces(self, x: np.ndarray) -> dict[str, np.ndarray]:
        p = self.p
        zl, zr, vl, vr, rl, rr, _wl, _wr, delta, phi, pos = np.moveaxis(x, -1, 0)
        el, er = self.rim_heights(phi, pos)
        k_h = p["hertz_contact_stiffness"]
        fcl = k_h * (zl - delta - rl + el)
        fcr = k_h * (zr - delta - rr + er)
        zbar, ztil = 0.5 * (zl + zr), 0.5 * (zl - zr)
        vbar, vtil = 0.5 * (vl + vr), 0.5 * (vl - vr)
        kp, cp, rho = p["primary_stiffness"], p["primary_damping"], self._rho
        fbl = kp * (zbar + rho * ztil) + cp * (vbar + rho * vtil)
        fbr = kp * (zbar - rho * ztil) + cp * (vbar - rho * vtil)
        return {"fcl": fcl, "fcr": fcr, "fbl": fbl, "fbr": fbr, "el": el, "er": er}

    def rhs(self, x: np.ndarray, yaw_torque: np.ndarray | float = 0.0) -> np.ndarray:
        """Return dx/dt; ``yaw_torque`` is ignored (no king pin in a wheelset)."""
        el, er = self.rim_heights(x[..., 9], x[..., 10])
        shape = x.shape[:-1]
        one = self._one if shape == self.ensemble_shape else np.ones(shape + (1,))
        u = np.concatenate(
            (x[..., :9], np.broadcast_to(el, shape)[..., None], np.broadcast_to(er, shape)[..., None], one),
            axis=-1,
        )
        return (self._g @ u[..., None])[..., 0]

    def output_values(self, x: np.ndarray, yaw_torque: np.ndarray | float = 0.0) -> dict[str, np.ndarray]:
        """Return wheel displacements, bogie forces F_b (dynamic) and total contact forces."""
        f = self._forces(x)
        load = self.p["static_wheel_load"]
        return {
            "wheel_displacement_left": x[..., 0].copy(),
            "wheel_displacement_right": x[..., 1].copy(),
            "bogie_force_left": f["fbl"],
            "bogie_force_right": f["fbr"],
            "bogie_force_total": f["fbl"] + f["fbr"],
            "contact_force_left": load + f["fcl"],
            "contact_force_right": load + f["fcr"],
            "rim_height_left": f["el"],
            "rim_height_right": f["er"],
        }

    def validity(self, x: np.ndarray) -> tuple[bool, str]:
        """Invalid once a wheel lifts off (total contact force <= 0): the linear contact law fails."""
        ok, reason = super().validity(x)
        if not ok:
            return ok, reason
        out = self.output_values(x)
        for side in SIDES:
            if np.any(out[f"contact_force_{side}"] <= 0.0):
                return False, f"{side} wheel lost contact (normal force <= 0): linear Hertz law invalid"
        return True, ""

    def apply_yaw_rate_kick(self, x: np.ndarray, delta_rate: float) -> np.ndarray:
        """Return the state after a hammer blow: ``delta_rate`` [m/s] added to the left wheel's velocity."""
        y = np.array(x, dtype=float, copy=True)
        y[..., self.IDX["wheel_velocity_left"]] += delta_rate
        return y

    # ----------------------------------------------------------------- linear
    def system_matrices(self) -> tuple[np.ndarray, np.ndarray]:
        """Return the in-phase (5x5) and anti-phase (4x4) state matrices, ensemble + (n, n).

        In-phase states (zbar, rbar, zbar', rbar', delta); anti-phase states (ztil, rtil, ztil', rtil').
        Together they are the vibrating part of rhs (phi and s only drive the inputs).
        """
        p = self.p
        k_h, kp, cp = p["hertz_contact_stiffness"], p["primary_stiffness"], p["primary_damping"]
        k_w, c_w = p["wheelset_stiffness"], p["wheelset_relaxation_time"] * p["wheelset_stiffness"]
        kt, ct, mt, m1, m2, r2 = self._kt, self._ct, self._mt, self._m1, self._m2, self._rho**2
        shape = self.ensemble_shape
        a = np.zeros(shape + (5, 5))
        a[..., 0, 2] = a[..., 1, 3] = 1.0
        a[..., 2, 0], a[..., 2, 1], a[..., 2, 2], a[..., 2, 4] = (
            -(kp + k_h) / m1,
            k_h / m1,
            -cp / m1,
            k_h / m1,
        )
        a[..., 3, 0], a[..., 3, 1], a[..., 3, 3], a[..., 3, 4] = (
            k_h / mt,
            -(k_h + kt) / mt,
            -ct / mt,
            -k_h / mt,
        )
        a[..., 4, 0], a[..., 4, 1], a[..., 4, 4] = k_h / c_w, -k_h / c_w, -(k_h + k_w) / c_w
        b = np.zeros(shape + (4, 4))
        b[..., 0, 2] = b[..., 1, 3] = 1.0
        b[..., 2, 0], b[..., 2, 1], b[..., 2, 2] = -(r2 * kp + k_h) / m2, k_h / m2, -r2 * cp / m2
        b[..., 3, 0], b[..., 3, 1], b[..., 3, 3] = k_h / mt, -(k_h + kt) / mt, -ct / mt
        return a, b

    def _physical_matrices(self) -> tuple[np.ndarray, np.ndarray]:
        """Return A (ensemble + (9, 9)) and B (ensemble + (9, 2)): x' = A x + B (e_L, e_R) for states 0..8."""
        a, b = self.system_matrices()
        shape = self.ensemble_shape
        modal = np.zeros(shape + (9, 9))
        modal[..., :5, :5], modal[..., 5:, 5:] = a, b
        k_h = self.p["hertz_contact_stiffness"]
        c_w = self.p["wheelset_relaxation_time"] * self.p["wheelset_stiffness"]
        b_modal = np.zeros(shape + (9, 2))  # columns: ebar, etil
        b_modal[..., 2, 0], b_modal[..., 3, 0], b_modal[..., 4, 0] = (
            -k_h / self._m1,
            k_h / self._mt,
            k_h / c_w,
        )
        b_modal[..., 7, 1], b_modal[..., 8, 1] = -k_h / self._m2, k_h / self._mt
        # physical (zL zR vL vR rL rR wL wR delta) = T @ modal (zbar rbar vbar wbar delta ztil rtil vtil wtil)
        t = np.zeros((9, 9))
        for phys_l, phys_r, bar, til in ((0, 1, 0, 5), (2, 3, 2, 7), (4, 5, 1, 6), (6, 7, 3, 8)):
            t[phys_l, bar] = t[phys_r, bar] = t[phys_l, til] = 1.0
            t[phys_r, til] = -1.0
        t[8, 4] = 1.0
        split = np.array([[0.5, 0.5], [0.5, -0.5]])  # (ebar, etil) from (e_L, e_R)
        return t @ modal @ np.linalg.inv(t), t @ b_modal @ split

    def characteristic_roots(self) -> np.ndarray:
        """Return the 9 roots of the vibrating part [1/s], rightmost first (ensemble + (9,)).

        The neutral wheel-angle and track-position states (two zero roots) are left out.
        """
        a, b = self.system_matrices()
        roots = np.concatenate([np.linalg.eigvals(a), np.linalg.eigvals(b)], axis=-1)
        order = np.lexsort((-roots.imag, -np.round(roots.real, 9)), axis=-1)
        return np.take_along_axis(roots, order, axis=-1)

    def vertical_mode_roots(self) -> tuple[np.ndarray, np.ndarray]:
        """Return (lambda_in_phase, lambda_anti_phase): the lowest oscillatory root of each pattern [1/s].

        These correspond to the paper's lambda_4 (Fig 7) and lambda_5 (Fig 8).
        """
        picked = []
        for m in self.system_matrices():
            ev = np.linalg.eigvals(m)
            key = np.where(ev.imag > 1e-9, ev.imag, np.inf)
            picked.append(np.take_along_axis(ev, np.argmin(key, axis=-1)[..., None], axis=-1)[..., 0])
        return picked[0], picked[1]

    def forced_response(
        self,
        order: np.ndarray | float,
        speed: np.ndarray | float | None = None,
        amplitude: float = 20e-6,
        excitation: str = "left",
    ) -> dict[str, np.ndarray]:
        """Return steady complex amplitudes X (x(t) = Re X e^{j omega t}) for a harmonic input.

        The input is e = amplitude cos(order phi) on the ``left`` or ``right`` wheel, or on both rails
        (``sleeper``: omega = 2 pi order v/L_s, order 1 = sleeper passing), with omega = order v/R for
        a wheel. ``order`` and ``speed`` [m/s] (default towing_speed) may be
        arrays; they broadcast with each other and with the ensemble shape, and a continuous order gives
        the paper's Fig 10 resonance curves. Keys: the bogie, contact and wheel outputs (dynamic parts)
        and ``frequency`` [Hz].
        """
        p = self.p
        v = p["towing_speed"] if speed is None else np.asarray(speed, dtype=float)
        order = np.asarray(order, dtype=float)
        if excitation in SIDES:
            omega = order * v / p["wheel_radius"]
            sign = 1.0 if excitation == "left" else -1.0
            ebar, etil = 0.5 * amplitude, 0.5 * sign * amplitude
        elif excitation == "sleeper":
            omega = 2.0 * np.pi * order * v / p["sleeper_spacing"]
            ebar, etil = amplitude, 0.0
        else:
            raise ParameterError(f"excitation must be 'left', 'right' or 'sleeper', got {excitation!r}")
        s = 1j * omega
        k_h, kp, cp = p["hertz_contact_stiffness"], p["primary_stiffness"], p["primary_damping"]
        k_w = p["wheelset_stiffness"]
        d_p = kp + cp * s
        d_b = self._m1 * s**2 + d_p
        d_a = self._m2 * s**2 + self._rho**2 * d_p
        d_w = k_w * (1.0 + p["wheelset_relaxation_time"] * s)
        d_t = self._mt * s**2 + self._ct * s + self._kt
        fc_bar = ebar / (1.0 / k_h + 1.0 / d_b + 1.0 / d_w + 1.0 / d_t)
        fc_til = etil / (1.0 / k_h + 1.0 / d_a + 1.0 / d_t)
        zbar, ztil = -fc_bar / d_b, -fc_til / d_a
        fbl = d_p * (zbar + self._rho * ztil)
        fbr = d_p * (zbar - self._rho * ztil)
        return {
            "frequency": omega / (2.0 * np.pi),
            "bogie_force_left": fbl,
            "bogie_force_right": fbr,
            "bogie_force_total": fbl + fbr,
            "contact_force_left": fc_bar + fc_til,
            "contact_force_right": fc_bar - fc_til,
            "wheel_displacement_left": zbar + ztil,
            "wheel_displacement_right": zbar - ztil,
        }


CALIBRATED = (
    "track_foundation_stiffness",
    "track_foundation_damping",
    "wheelset_stiffness",
    "wheelset_relaxation_time",
)


def calibrate_to_paper(
    fixed: Mapping[str, float] | None = None,
    target_in_phase: complex = PAPER_LAMBDA_IN_PHASE,
    target_anti_phase: complex = PAPER_LAMBDA_ANTI_PHASE,
) -> dict[str, float]:
    """Solve k_rw, b_rw, k_w and eta so that the two vertical roots equal the targets [1/s].

    ``fixed`` overrides the physical parameters (defaults otherwise); values it gives for the four
    calibrated names are the starting guess. Returns the four calibrated values; raises ParameterError
    if the targets are not reached.
    """
    from scipy.optimize import least_squares

    base = WheelsetRumbling.defaults()
    base.update(fixed or {})
    scale = np.array([abs(target_in_phase.real), abs(target_in_phase.imag)] * 2)

    def unpack(y: np.ndarray) -> dict[str, float]:
        return {name: float(value) for name, value in zip(CALIBRATED, np.exp(y), strict=True)}

    def residual(y: np.ndarray) -> np.ndarray:
        model = WheelsetRumbling({**base, **unpack(y)})
        lin, lan = model.vertical_mode_roots()
        d = np.array([lin.real, lin.imag, lan.real, lan.imag]) - np.array(
            [target_in_phase.real, target_in_phase.imag, target_anti_phase.real, target_anti_phase.imag]
        )
        return d / scale

    start = np.log([base[name] for name in CALIBRATED])
    sol = least_squares(residual, start, xtol=1e-14, ftol=1e-14, gtol=1e-14)
    if np.max(np.abs(sol.fun)) > 1e-8:
        raise ParameterError(
            f"calibration did not reach the target roots (residual {np.max(np.abs(sol.fun)):.2e})"
        )
    return unpack(sol.x)
