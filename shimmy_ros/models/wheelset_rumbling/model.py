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

from collections.abc import Mapping
from typing import ClassVar

import numpy as np

from shimmy_ros.models.base import Model
from shimmy_ros.models.wheelset_rumbling.contact_track import winkler_track_point
from shimmy_ros.models.wheelset_rumbling.linear import WheelsetLinearAnalysis
from shimmy_ros.models.wheelset_rumbling.tables import (
    N_HARMONICS,
    OUTPUTS,
    PARAMETERS,
    SIDES,
    STATES,
    harmonic_amplitude_name,
    harmonic_phase_name,
)


class WheelsetRumbling(WheelsetLinearAnalysis, Model):
    """Two vertical wheelset-track modes (in phase, anti-phase) forced by wheel out-of-roundness."""

    # The rim's out-of-roundness turns with the wheel angle (a state that grows without bound): the
    # motion is forced by it, so there are no autonomous periodic orbits to continue.
    autonomous: ClassVar[bool] = False
    name = "wheelset_rumbling"
    roots_take_ensembles: ClassVar[bool] = True
    summary = "railway wheelset on flexible track: 100 Hz rumbling from out-of-round wheels (ICE)"
    source = "ice_rumbling, eqs (2.27)-(2.28), Figs 6-10; reduced-order model"
    parameters = PARAMETERS
    states = STATES
    outputs = OUTPUTS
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
