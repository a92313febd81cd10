"""The wheelset rumbling model's linear analysis: state matrices, roots, steady forced response.

A mixin of :class:`~shimmy_ros.models.wheelset_rumbling.model.WheelsetRumbling`: the in-phase and
anti-phase state matrices, their roots (the paper's lambda_4, lambda_5 among them) and the steady
response to one rim or sleeper harmonic (the equations are in the model's module docstring);
needs the model's ``p``, ``ensemble_shape`` and the track and mass values its constructor derives.
"""

from __future__ import annotations

import numpy as np

from shimmy_ros.models.base import ParameterError
from shimmy_ros.models.wheelset_rumbling.tables import SIDES

__all__ = ["WheelsetLinearAnalysis"]


class WheelsetLinearAnalysis:
    """Linear analysis of :class:`~shimmy_ros.models.wheelset_rumbling.model.WheelsetRumbling`."""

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
