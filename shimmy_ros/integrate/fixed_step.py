"""Fixed-step integration: one RK4 step and a headless run loop that works on ensembles.

Fixed steps keep the simulator deterministic in real time (every wall-clock period
advances the same number of steps) and let an ensemble of parameter points advance in
lock-step as one numpy array.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:  # pragma: no cover
    from shimmy_ros.models.base import Model


def rk4_step(f: Callable[[np.ndarray], np.ndarray], x: np.ndarray, dt: float) -> np.ndarray:
    """Advance ``x`` by one classical fourth-order Runge-Kutta step of ``dt`` for dx/dt = f(x)."""
    k1 = f(x)
    k2 = f(x + 0.5 * dt * k1)
    k3 = f(x + 0.5 * dt * k2)
    k4 = f(x + dt * k3)
    return x + (dt / 6.0) * (k1 + 2.0 * k2 + 2.0 * k3 + k4)


@dataclass
class Trajectory:
    """Sampled run: times ``t`` [s] of shape (n,), full states ``x`` of shape (n, ...ensemble, state_size)."""

    t: np.ndarray
    x: np.ndarray
    stopped_reason: str = ""


def simulate(
    model: Model,
    x0: np.ndarray,
    duration: float,
    dt: float | None = None,
    record_every: int = 1,
    yaw_torque: float | np.ndarray = 0.0,
) -> Trajectory:
    """Integrate ``model`` from ``x0`` for ``duration`` seconds at fixed step ``dt``.

    Every ``record_every``-th state is kept. The run stops early (and says why) if the
    model reports the state invalid, e.g. at a 90 degree singularity.
    """
    dt = model.default_time_step if dt is None else float(dt)
    if not dt > 0:
        raise ValueError(f"time step dt must be > 0 s, got {dt}")
    if not duration >= 0:
        raise ValueError(f"duration must be >= 0 s, got {duration}")
    n_steps = int(round(duration / dt))
    n_rec = n_steps // record_every + 1
    x = np.array(x0, dtype=float, copy=True)
    xs = np.empty((n_rec,) + x.shape)
    xs[0] = x
    reason = ""
    k = 0
    for _ in range(n_rec - 1):
        x = model.advance(x, dt, record_every, yaw_torque)
        k += 1
        xs[k] = x
        ok, reason = model.validity(x)
        if not ok:
            break
    return Trajectory(t=np.arange(k + 1) * dt * record_every, x=xs[: k + 1], stopped_reason=reason)
