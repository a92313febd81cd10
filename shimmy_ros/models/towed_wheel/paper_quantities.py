"""The towed wheel's paper quantities and linearisation of a parameter point (antali_towed).

A mixin of :class:`~shimmy_ros.models.towed_wheel.model.TowedWheel`: the thresholds psi_T (57),
psi_P (56) and the exact rolling limit, the limit directions of the Coulomb field (Definition 1)
from :mod:`~shimmy_ros.models.towed_wheel.formulas`, and the roots of straight rolling; needs the
model's ``p``, ``params``, ``contact_law``, ``rhs`` and ``initial_state``.
"""

from __future__ import annotations

import numpy as np

from shimmy_ros.models.base import ParameterError, sort_rightmost
from shimmy_ros.models.towed_wheel import formulas
from shimmy_ros.models.towed_wheel.kernels import (
    _AX,
    _AY,
    _B,
    _B11,
    _B12,
    _B22,
    _ELASTIC,
    _K,
    _MUN,
    _N_STATE,
    _PSI,
    _Q,
    _QD,
    _UX,
    _UY,
    _mech,
)

__all__ = ["TowedWheelPaperQuantities"]

# The parameters of the thresholds in formulas, in their argument order.
_FORMULA_ARGS = (
    "friction_coefficient",
    "normal_load",
    "caster_length",
    "towing_speed",
    "equivalent_mass_x",
    "equivalent_mass_y",
)


class TowedWheelPaperQuantities:
    """Paper quantities and linearisation of :class:`~shimmy_ros.models.towed_wheel.model.TowedWheel`."""

    # ----------------------------------------------------------------- paper quantities
    def tangency_angle(self) -> np.ndarray | float:
        """Return psi_T = mu N L/(v^2 m_y) [rad] (57): rolling stops being sustainable (linearised)."""
        return formulas.tangency_angle(*(self.p[k] for k in _FORMULA_ARGS[:4]), self.p["equivalent_mass_y"])

    def pitchfork_angle(self) -> np.ndarray | float:
        """Return psi_P = mu N L/(v^2 m_hat) [rad] (56), 1/m_hat = 1/m_x - 1/m_y; inf if m_hat <= 0."""
        return formulas.pitchfork_angle(*(self.p[k] for k in _FORMULA_ARGS))

    def rolling_limit_angle(self) -> np.ndarray | float:
        """Return the smallest psi in (0, pi/2] [rad] where rolling needs |T*| = mu N (rigid pin, M = 0).

        Exact version of psi_T (:func:`~shimmy_ros.models.towed_wheel.formulas.rolling_limit_angle`);
        inf if rolling is admissible at every angle up to pi/2.
        """
        return formulas.rolling_limit_angle(*(self.p[k] for k in _FORMULA_ARGS))

    def limit_directions(self, caster_angle: float) -> list[dict]:
        """Return the limit directions (Definition 1) of the Coulomb field at u = 0, psi = caster_angle.

        Rigid towing point, zero torque, single parameter point; the field is the model's own
        f*(phi) = a - mu N B n(phi), i.e. (35). Entries as
        :func:`~shimmy_ros.models.towed_wheel.formulas.limit_directions`: ``phi`` [rad] in (-pi, pi],
        ``R`` [m/s^2] (41), ``dV`` [m/s^2] (42), ``kind`` attracting / repelling, ``type`` dominant /
        isolated.
        """
        if self.ensemble_shape != ():
            raise ParameterError("limit_directions() needs a single parameter point, not an ensemble")
        P = self._kernel_rows().copy()
        P[[_K, _B, _ELASTIC]] = 0.0  # rigid towing point
        x = np.zeros(_N_STATE)
        x[_PSI] = caster_angle
        mc = _mech(x, P, 0.0)
        ax, ay, b11, b12, b22 = (float(mc[k]) for k in (_AX, _AY, _B11, _B12, _B22))
        return formulas.limit_directions(ax, ay, b11, b12, b22, float(P[_MUN]))

    # ----------------------------------------------------------------- linear
    def jacobian(self, x0: np.ndarray | None = None, eps: float = 1e-7) -> np.ndarray:
        """Return the numerical Jacobian of ``rhs`` at ``x0`` (default: straight rolling, mode rolling)."""
        return super().jacobian(self.initial_state() if x0 is None else x0, eps)

    def characteristic_roots(self) -> np.ndarray:
        """Return the roots of straight rolling [1/s], rightmost first.

        Creep laws, rigid king pin: (30), lambda_1 = -c_x/m_x and the roots of lambda^2 + (c_y/m_y) lambda
        + c_y v/(m_y L). Coulomb, rigid: the rolling root -v/L of (36). Elastic king pin: eigenvalues of
        the Jacobian in the independent coordinates (psi, u, q, q') (Coulomb: rolling, (psi, q, q')).
        """
        if self.ensemble_shape != ():
            raise ParameterError("characteristic_roots() needs a single parameter point, not an ensemble")
        p = self.params
        v, L = p["towing_speed"], p["caster_length"]
        rigid = p["kingpin_lateral_stiffness"] == 0
        if rigid and self.contact_law == "coulomb":
            return np.array([-v / L], dtype=complex)
        if rigid:
            creep = ("equivalent_mass_x", "equivalent_mass_y", "creep_coefficient_x", "creep_coefficient_y")
            return formulas.creep_rolling_roots(v, L, *(p[k] for k in creep))
        coords = [_PSI, _Q, _QD] if self.contact_law == "coulomb" else [_PSI, _UX, _UY, _Q, _QD]
        x0 = self.initial_state()
        n = len(coords)
        jac = np.empty((n, n))
        for j, cj in enumerate(coords):
            h = np.zeros(_N_STATE)
            h[cj] = 1e-7
            jac[:, j] = (self.rhs(x0 + h)[coords] - self.rhs(x0 - h)[coords]) / 2e-7
        return sort_rightmost(np.linalg.eigvals(jac))
