"""Contact-patch grids of the delayed tyre models: nodes, d/dx and quadrature along the patch.

The tyre deformation q(x, t) is transported from the leading edge x = a to the rear x = -a
(beregi2019brush, eq. (2); takacs2005thesis, ch. 3, eq. (8)); the models hold it on the nodes of
a :class:`ContactPatch` on the reference patch xi = x/a in [-1, 1]. Two kinds of grid:

* ``chebyshev``: Chebyshev-Gauss-Lobatto points, collocation derivative and Clenshaw-Curtis weights
  (:mod:`shimmy_ros.numerics.delay_roots`), spectrally accurate for the smooth deformation of
  :class:`~shimmy_ros.models.delayed_tyre.DelayedTyre`;
* ``upwind`` / ``upwind2``: a uniform grid with one-sided finite differences and trapezoidal
  weights, for the kinked deformation of :class:`~shimmy_ros.models.brush_sliding.BrushSliding`.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cache

import numpy as np

from shimmy_ros.models.base import ParameterError
from shimmy_ros.numerics.delay_roots import (
    chebyshev_differentiation_matrix,
    chebyshev_points,
    clenshaw_curtis_weights,
)

__all__ = ["RK4_STABLE", "ContactPatch", "contact_patch"]

RK4_STABLE = 2.5  # |lambda dt| kept below this (RK4 reaches 2.78 on the real, 2.83 on the imaginary axis)


@dataclass(frozen=True)
class ContactPatch:
    """Nodes, x-derivative and quadrature on the reference patch xi = x/a in [-1, 1].

    Node 0 is the leading edge xi = +1, node n the rear edge xi = -1. ``diff`` is d/dxi,
    ``weights`` integrate over xi. ``rho`` is the spectral radius of the transport operator
    d/dxi restricted to the nodes behind the leading edge (the RK4 step limit is
    RK4_STABLE a / (V rho)).
    """

    kind: str
    n: int
    xi: np.ndarray
    diff: np.ndarray
    weights: np.ndarray
    rho: float


@cache
def contact_patch(kind: str, n: int) -> ContactPatch:
    """Return the patch grid of ``kind`` with ``n`` intervals (cached; its arrays are read-only).

    Parameters
    ----------
    kind : str
        ``"chebyshev"`` (collocation, n >= 2), ``"upwind"`` (third-order upwind-biased differences,
        second-order fully upwind at the last two nodes, n >= 4) or ``"upwind2"`` (second-order
        fully upwind everywhere, n >= 4).
    n : int
        Number of intervals; the grid has n + 1 nodes.

    Returns
    -------
    ContactPatch
        The grid, shared between all callers with the same arguments.

    Raises
    ------
    ParameterError
        For an unknown ``kind`` or too few intervals.
    """
    n = int(n)
    if kind == "chebyshev":
        if n < 2:
            raise ParameterError(f"a Chebyshev patch needs at least 2 intervals, got {n}")
        xi = chebyshev_points(n)
        diff = chebyshev_differentiation_matrix(n)
        weights = clenshaw_curtis_weights(n)
    elif kind in ("upwind", "upwind2"):
        if n < 4:
            raise ParameterError(f"an upwind patch needs at least 4 intervals, got {n}")
        xi = 1.0 - 2.0 * np.arange(n + 1) / n
        diff = _upwind_matrix(xi, biased=kind == "upwind")
        weights = np.full(n + 1, 2.0 / n)
        weights[0] = weights[-1] = 1.0 / n
    else:
        raise ParameterError(f"unknown contact patch kind '{kind}' (chebyshev, upwind, upwind2)")
    rho = float(np.max(np.abs(np.linalg.eigvals(diff[1:, 1:]))))
    if kind != "chebyshev":
        # The eigenvalues of the (non-normal) one-sided stencils understate the step limit: the
        # second-order fully upwind symbol reaches |lambda| h / V = 4 (CFL 0.7 for RK4). Keep the
        # Courant number V dt / h below 1 (RK4_STABLE / rho in units of a / V).
        rho = max(rho, RK4_STABLE * n / 2.0)
    for arr in (xi, diff, weights):
        arr.setflags(write=False)
    return ContactPatch(kind, n, xi, diff, weights, rho)


def _fd_weights(z: float, nodes: np.ndarray) -> np.ndarray:
    """First-derivative finite-difference weights at ``z`` on ``nodes`` (Lagrange interpolant)."""
    m = len(nodes)
    w = np.zeros(m)
    for i in range(m):
        others = [nodes[j] for j in range(m) if j != i]
        denom = np.prod([nodes[i] - o for o in others])
        # d/dz of prod_{j != i} (z - x_j)
        total = 0.0
        for k in range(m - 1):
            total += np.prod([z - o for j, o in enumerate(others) if j != k])
        w[i] = total / denom
    return w


def _upwind_matrix(xi: np.ndarray, biased: bool = True) -> np.ndarray:
    """Upwind d/dxi for transport from the leading edge (node 0) to the rear (node n).

    ``biased``: third order with two upstream and one downstream node inside, second-order fully
    upwind at the last two nodes. Otherwise second-order fully upwind everywhere (no node ever
    reads values downstream of it, where the brush model may clip the deformation). Node 1 uses
    the central second-order stencil in both.
    """
    n = len(xi) - 1
    d = np.zeros((n + 1, n + 1))
    for j in range(1, n + 1):
        if j == 1:
            idx = [0, 1, 2]
        elif biased and j <= n - 2:
            idx = [j - 2, j - 1, j, j + 1]
        else:
            idx = [j - 2, j - 1, j]
        d[j, idx] = _fd_weights(xi[j], xi[idx])
    return d
