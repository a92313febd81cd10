"""The delayed tyre's linear analysis: D(lambda), the collocation matrix, its roots and modes.

A mixin of :class:`~shimmy_ros.models.delayed_tyre.model.DelayedTyre` (and so of the brush tyre):
the equations are in :mod:`~shimmy_ros.models.delayed_tyre.characteristic` (beregi2019brush eq. (52),
takacs2005thesis ch. 3 eq. (35)); this module applies them to a model's parameters and ensembles.
"""

from __future__ import annotations

import numpy as np

from shimmy_ros.models.delayed_tyre.characteristic import characteristic_function, collocation_matrix
from shimmy_ros.numerics.delay_roots import rightmost_roots

__all__ = ["LinearAnalysis"]


class LinearAnalysis:
    """Linear analysis of straight rolling; needs the model's ``p``, ``_ja``, ``_sigma``, ``patch``."""

    def mode_state(
        self, amplitude: float | np.ndarray, root: complex | np.ndarray | None = None
    ) -> np.ndarray:
        """Return a state on the linear mode of ``root`` (default: the rightmost) with caster amplitude [rad].

        psi = A cos(0), dpsi/dt = Re(A lambda), q(x) = A Re(Q(x)) with the eigenfunction
        Q(x) = l - x + C exp(-lambda (a - x)/V) of the linearised patch PDE
        (:mod:`~shimmy_ros.models.delayed_tyre.characteristic`), so a simulation started here
        excites that mode only (up to the discretisation error).
        """
        if root is None:
            roots = self.characteristic_roots(2)
            root = np.where(roots[..., 0].imag >= 0, roots[..., 0], roots[..., 1])
        lam = np.asarray(root, dtype=complex)
        p = self.p
        e = (...,) + (None,)
        a, l, v = p["contact_half_length"], p["caster_length"], p["towing_speed"]
        sigma = self._sigma()
        c = v * (sigma - l + a) / (sigma * lam + v)
        x_nodes = a[e] * self.patch.xi
        shape_q = l[e] - x_nodes + c[e] * np.exp(-lam[e] * (a[e] - x_nodes) / v[e])
        amp = np.asarray(amplitude, dtype=float)
        state = np.zeros(np.broadcast_shapes(self.ensemble_shape, amp.shape) + (self.state_size,))
        state[..., 0] = amp
        state[..., 1] = amp * lam.real
        state[..., 2:] = amp[e] * shape_q.real
        if sigma.ndim == 0 and float(sigma) == 0.0 or np.all(sigma == 0):
            state[..., 2] = 0.0
        return self._project_state(state)

    def characteristic_function(self, lam: np.ndarray) -> np.ndarray:
        """Return D(lambda) for this model's parameters; ``lam`` has shape ensemble + (k,) or ()."""
        lam = np.asarray(lam, dtype=complex)
        extra = lam.ndim - len(self.ensemble_shape)
        idx = (...,) + (None,) * max(extra, 0)
        p = self.p
        return characteristic_function(
            lam,
            caster_length=p["caster_length"][idx],
            contact_half_length=p["contact_half_length"][idx],
            tyre_stiffness=p["tyre_stiffness"][idx],
            yaw_inertia=self._ja[idx],
            towing_speed=p["towing_speed"][idx],
            yaw_damping=p["yaw_damping"][idx],
            tyre_damping=p["tyre_damping"][idx],
            relaxation_length=self._sigma()[idx],
        )

    def collocation_matrix(self, n: int) -> np.ndarray:
        """Return the linearised system matrix with an n-interval Chebyshev patch, shape E + (n+3, n+3).

        States [psi, omega, q_0..q_n]. For a brush leading edge (sigma = 0) q_0 is pinned to 0 by a
        far-left decoupled eigenvalue so that it cannot enter the rightmost roots (see
        :func:`~shimmy_ros.models.delayed_tyre.characteristic.collocation_matrix`).
        """
        p = self.p
        return collocation_matrix(
            n,
            caster_length=p["caster_length"],
            contact_half_length=p["contact_half_length"],
            tyre_stiffness=p["tyre_stiffness"],
            yaw_inertia=self._ja,
            towing_speed=p["towing_speed"],
            yaw_damping=p["yaw_damping"],
            tyre_damping=p["tyre_damping"],
            relaxation_length=self._sigma(),
        )

    def characteristic_roots(self, count: int = 8) -> np.ndarray:
        """Return the ``count`` rightmost roots of D(lambda) [1/s], rightmost first, shape E + (count,).

        Chebyshev collocation of the linearised patch PDE, resolution doubled until the roots
        agree, each refined by Newton on the exact D(lambda) (see :mod:`shimmy_ros.numerics.delay_roots`).
        NaN marks roots that do not exist (e.g. l = a, where D has only two roots).
        """
        roots, used = self.characteristic_roots_with_resolution(count)
        return roots

    def characteristic_roots_with_resolution(self, count: int = 8) -> tuple[np.ndarray, np.ndarray]:
        """Return (roots, resolution used); a negative resolution marks points that did not converge."""
        p = self.p
        a = p["contact_half_length"]
        g0 = 2 * a**3 / 3 + 2 * a * p["caster_length"] ** 2
        omega_n = np.sqrt(p["tyre_stiffness"] * g0 / self._ja)
        phase = 2 * a * omega_n / p["towing_speed"]  # radians of the natural-frequency wave on the patch
        n_start = np.maximum(12, 0.6 * phase).astype(int)
        delay = 2 * a / p["towing_speed"]
        return rightmost_roots(
            self.collocation_matrix, self.characteristic_function, delay, count, n_start, n_max=1024
        )
