"""Hopf points of straight rolling over one parameter: where the rightmost root pair crosses the axis.

A scan of the rightmost root (ensemble roots where the model allows) brackets the sign changes of its
real part; Brent's method refines each oscillatory one. Every model with a linearisation works: ODE
models through their Jacobian, the delay models through their spectral roots.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.optimize import brentq

from shimmy_ros.analysis.charts import rightmost_at
from shimmy_ros.errors import ParameterError
from shimmy_ros.models import Model

__all__ = ["HopfPoint", "locate_hopf", "nearest_hopf"]


@dataclass
class HopfPoint:
    """A Hopf point: parameter value, frequency omega [rad/s], the critical root and its crossing direction.

    ``eigenvector`` is the critical eigenvector of an ODE model's Jacobian (largest entry 1), None for
    models continued by shooting; ``direction`` the sign of d Re(lambda)/dp.
    """

    param: float
    omega: float
    root: complex
    direction: float
    eigenvector: np.ndarray | None = None


def _real_part(model: Model, name: str, values: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    out = rightmost_at(model, **{name: np.asarray(values, dtype=float)})
    return np.asarray(out["max_real"]), np.asarray(out["omega"])


def locate_hopf(model: Model, name: str, lo: float, hi: float, samples: int = 201) -> list[HopfPoint]:
    """Return the Hopf points of straight rolling for ``name`` in [lo, hi], in increasing parameter.

    The scan is geometric when the range spans more than a decade above 0 (caster lengths from mm to
    m); crossings narrower than the scan's spacing are missed, so give a range that resolves them.
    """
    if not lo < hi:
        raise ParameterError(f"range of {name} must have LO < HI, got {lo:g}:{hi:g}")
    wide = lo > 0 and hi / lo > 10
    grid = np.geomspace(lo, hi, samples) if wide else np.linspace(lo, hi, samples)
    re, om = _real_part(model, name, grid)

    def real_at(value: float) -> float:
        return float(_real_part(model, name, np.array([value]))[0][0])

    found = []
    for i in np.flatnonzero(np.sign(re[:-1]) * np.sign(re[1:]) < 0):
        if min(om[i], om[i + 1]) <= 0:
            continue  # a real root crossing: not a Hopf point
        value = float(brentq(real_at, grid[i], grid[i + 1], xtol=1e-14, rtol=1e-13))
        at = model.with_params(**{name: value})
        roots = np.asarray(at.characteristic_roots())
        roots = roots[np.isfinite(roots) & (roots.imag > 0)]
        root = complex(roots[np.argmin(np.abs(roots.real))])
        vec = None
        if type(model).periodic_orbit_method == "collocation":
            vals, vecs = np.linalg.eig(at.jacobian())
            k = int(np.argmin(np.abs(vals - root)))
            vec = vecs[:, k] / vecs[np.argmax(np.abs(vecs[:, k])), k]
        found.append(HopfPoint(value, float(root.imag), root, float(np.sign(re[i + 1] - re[i])), vec))
    return found


def nearest_hopf(hopfs: list[HopfPoint], near: float | None) -> HopfPoint:
    """Return the Hopf point nearest ``near`` (the first when ``near`` is None)."""
    if not hopfs:
        raise ParameterError("no Hopf point to choose from")
    return hopfs[0] if near is None else min(hopfs, key=lambda h: abs(h.param - near))
