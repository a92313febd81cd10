"""What the continuations of cycles share: the error, the settings, the corrector and the weighted norm.

:class:`_Stepper` is the Newton corrector on the tangent hyperplane and the tangent of the
collocation equations (plus extra equations, e.g. the fold condition); :func:`_weights` the norm.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp
from scipy.sparse.linalg import splu

from shimmy_ros.analysis.collocation import OrbitSystem
from shimmy_ros.errors import ParameterError, ShimmyError
from shimmy_ros.models import Model


class ContinuationError(ShimmyError, RuntimeError):
    """Continuation could not start or converge; the message says where and why."""


@dataclass
class ContinuationSettings:
    """Step control and discretisation (defaults suit the caster models; all steps in the weighted norm).

    The norm weighs each state by the inverse of ``state_scales`` (default: the moduli of the critical
    eigenvector relative to its caster-angle entry, so 1 is one radian of caster angle) and the
    parameter by the inverse of its range.
    """

    ntst: int = 60
    ncol: int = 4
    ds: float = 0.01
    ds_min: float = 1e-6
    ds_max: float = 0.5
    max_points: int = 400
    newton_tol: float = 1e-9
    newton_max_iter: int = 8
    state_scales: np.ndarray | None = None
    max_period_factor: float = 50.0
    adapt_every: int = 3  # re-distribute the mesh every this many points (0: never)


class _Stepper:
    """Newton corrector and tangent for a system whose last equations are given by ``extra``."""

    def __init__(self, system: OrbitSystem, weights: np.ndarray, extra: Callable | None = None):
        self.system = system
        self.weights = weights
        self.extra = extra  # z, phase -> (values, rows (k x len z)) of additional equations

    def equations(self, z, phase, arc_row, arc_value):
        r = self.system.residual(z, phase)
        jac = self.system.jacobian(z, phase)
        blocks_r, blocks_j = [r], [jac]
        if self.extra is not None:
            values, rows = self.extra(z, phase)
            blocks_r.append(values)
            blocks_j.append(sp.csr_matrix(rows))
        blocks_r.append([np.dot(arc_row, z) - arc_value])
        blocks_j.append(sp.csr_matrix(arc_row[None, :]))
        return np.concatenate(blocks_r), sp.vstack(blocks_j).tocsc()

    def correct(self, z_pred, phase, arc_row, tol, max_iter):
        z = z_pred.copy()
        arc_value = float(np.dot(arc_row, z_pred))
        for it in range(1, max_iter + 1):
            try:
                res, jac = self.equations(z, phase, arc_row, arc_value)
            except ParameterError as exc:  # the corrector left the parameter's allowed range
                raise ContinuationError(str(exc)) from exc
            try:
                dz = splu(jac).solve(-res)
            except RuntimeError as exc:  # exactly singular
                raise ContinuationError(f"singular Jacobian ({exc})") from exc
            if not np.all(np.isfinite(dz)):
                raise ContinuationError("Newton step is not finite")
            z = z + dz
            size = math.sqrt(np.sum(self.weights * dz * dz))
            if size < tol * (1.0 + math.sqrt(np.sum(self.weights * z * z))):
                return z, it
        raise ContinuationError(f"Newton did not converge in {max_iter} iterations (last step {size:.2e})")

    def tangent(self, z, phase, previous):
        arc_row = self.weights * previous
        _, jac = self.equations(z, phase, arc_row, 0.0)
        rhs = np.zeros(jac.shape[0])
        rhs[-1] = 1.0
        t = splu(jac).solve(rhs)
        t = t / math.sqrt(np.sum(self.weights * t * t))
        return t if np.dot(self.weights * t, previous) >= 0 else -t


def _weights(system: OrbitSystem, scales: np.ndarray, param_ranges: list[float]) -> np.ndarray:
    nodes = system.mesh.node_weights[:, None] / scales[None, :] ** 2
    return np.concatenate([nodes.ravel(), [0.0], [1.0 / r**2 for r in param_ranges]])


def _domain_problem(model: Model, profile: np.ndarray) -> str:
    ok, reason = model.domain_validity(profile)
    return "" if ok else reason
