"""The towed wheel's outputs (antali_towed): contact forces, friction use, mode, powers, energy.

A mixin of :class:`~shimmy_ros.models.towed_wheel.model.TowedWheel`: the outputs of a state from
the physics of :mod:`~shimmy_ros.models.towed_wheel.kernels`; needs the model's ``contact_law``
and ``_flat``.
"""

from __future__ import annotations

import numpy as np

from shimmy_ros.models.towed_wheel.kernels import (
    _COS,
    _ELASTIC,
    _J,
    _K,
    _KP_FORCE,
    _KP_Q,
    _KP_QD,
    _M,
    _MODE,
    _MUN,
    _MX,
    _S,
    _SIN,
    _UX,
    _UY,
    _V,
    _YAW_RATE,
    _coulomb_slip_force,
    _creep_force,
    _mech,
    _required_force,
)

__all__ = ["TowedWheelOutputs"]


class TowedWheelOutputs:
    """The outputs of :class:`~shimmy_ros.models.towed_wheel.model.TowedWheel` (see its ``outputs``)."""

    def output_values(self, x: np.ndarray, yaw_torque: np.ndarray | float = 0.0) -> dict[str, np.ndarray]:
        """Return contact forces, utilisation, mode, slip speed, powers, energy and king-pin force.

        ``yaw_torque`` [N m] enters the constraint force of rolling Coulomb members.
        """
        X, P, Mk, lead = self._flat(x, yaw_torque)
        rows = X.T
        mc = _mech(rows, P, Mk)
        if self.contact_law == "coulomb":
            rolling = X[:, _MODE] > 0.5
            tsx, tsy = _required_force(mc)
            slx, sly = _coulomb_slip_force(rows, P, mc)
            tx, ty = np.where(rolling, tsx, slx), np.where(rolling, tsy, sly)
        else:
            rolling = np.zeros(X.shape[0], bool)
            tx, ty = _creep_force(rows, P)
        ux, uy = np.where(rolling, 0.0, X[:, _UX]), np.where(rolling, 0.0, X[:, _UY])
        v = P[_V]
        s, c, p, q, qd = mc[_SIN], mc[_COS], mc[_YAW_RATE], mc[_KP_Q], mc[_KP_QD]
        elastic = P[_ELASTIC] > 0.5
        spin = v * c + qd * s - ux  # R theta'
        energy = (
            0.5 * P[_MX] * spin**2
            + 0.5 * P[_J] * p**2
            + np.where(elastic, 0.5 * P[_M] * qd**2 - P[_S] * c * qd * p + 0.5 * P[_K] * q**2, 0.0)
        )
        out = {
            "friction_force_x": tx,
            "friction_force_y": ty,
            "friction_utilisation": np.hypot(tx, ty) / P[_MUN],
            "rolling": rolling.astype(float),
            "slip_speed": np.hypot(ux, uy),
            "friction_power": tx * ux + ty * uy,
            "road_power": -v * (tx * c - ty * s),
            "energy": energy,
            "kingpin_force": np.where(elastic, mc[_KP_FORCE], 0.0),
        }
        return {k: np.broadcast_to(val, (X.shape[0],)).reshape(lead).copy() for k, val in out.items()}
