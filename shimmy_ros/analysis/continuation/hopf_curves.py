"""Hopf points of straight rolling continued in two parameters.

Hopf points (two parameters): D(i omega; p1, p2) = 0 (two real equations in omega, p1, p2), continued
by the same pseudo-arclength step, D from :func:`~shimmy_ros.analysis.charts.characteristic_value`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from shimmy_ros.analysis.charts import characteristic_value
from shimmy_ros.analysis.continuation.base import ContinuationError
from shimmy_ros.analysis.hopf_points import HopfPoint
from shimmy_ros.errors import ShimmyError
from shimmy_ros.models import Model


@dataclass
class HopfCurve:
    """Hopf points of straight rolling over two parameters, with the frequency along the curve."""

    p1_name: str
    p2_name: str
    p1: np.ndarray
    p2: np.ndarray
    omega: np.ndarray
    status: str = "complete"


def continue_hopf(
    model: Model,
    hopf: HopfPoint,
    p1: str,
    p2: str,
    bounds: dict[str, tuple[float, float]],
    *,
    ds: float = 0.01,
    max_points: int = 500,
    direction: int = 1,
) -> HopfCurve:
    """Continue D(i omega; p1, p2) = 0 from a Hopf point found over ``p1`` (``model`` holds p2).

    ``direction`` +1 starts towards increasing ``p2``.
    """
    r1 = bounds[p1][1] - bounds[p1][0]
    r2 = bounds[p2][1] - bounds[p2][0]
    scale = np.array([max(hopf.omega, 1.0), r1, r2])

    def d_value(y):
        at = model.with_params(**{p1: y[1], p2: y[2]})
        value = complex(np.asarray(characteristic_value(at, np.array(1j * y[0]))).ravel()[0])
        return np.array([value.real, value.imag])

    def jac(y):
        cols = []
        for k in range(3):
            h = 1e-7 * scale[k]
            e = np.zeros(3)
            e[k] = h
            cols.append((d_value(y + e) - d_value(y - e)) / (2 * h))
        return np.stack(cols, axis=1)

    def newton(y, t):
        yp = y.copy()
        for _ in range(12):
            f = np.concatenate([d_value(y), [np.dot(t / scale, y - yp)]])
            full = np.vstack([jac(y), t / scale])
            dy = np.linalg.solve(full, -f)
            y = y + dy
            if np.max(np.abs(dy) / scale) < 1e-12:
                return y
        raise ContinuationError("Hopf curve: Newton did not converge")

    def tangent(y, prev):
        j = jac(y) * scale[None, :]
        _, _, vt = np.linalg.svd(j)
        t = vt[-1] * scale
        t = t / np.linalg.norm(t / scale)
        return t if np.dot(t / scale, prev / scale) >= 0 else -t

    y = np.array([hopf.omega, hopf.param, float(model.params[p2])])
    t = tangent(y, np.array([0.0, 0.0, direction * r2]))
    rows = [y]
    status = f"stopped after {max_points} points"
    step = ds
    while len(rows) < max_points:
        try:
            yn = newton(y + step * t, t)
        except (ContinuationError, np.linalg.LinAlgError, ShimmyError):
            step *= 0.5
            if step < 1e-8:
                status = f"stopped: no convergence at {p1} = {y[1]:.8g}, {p2} = {y[2]:.8g}"
                break
            continue
        if not (bounds[p1][0] <= yn[1] <= bounds[p1][1] and bounds[p2][0] <= yn[2] <= bounds[p2][1]):
            if step > 1e-6:
                step *= 0.5  # close in on the bound
                continue
            status = "complete (reached the bounds)"
            break
        t = tangent(yn, t)
        y = yn
        rows.append(y)
        step = min(step * 1.3, 0.1)
    arr = np.array(rows)
    return HopfCurve(p1, p2, arr[:, 1], arr[:, 2], arr[:, 0], status)
