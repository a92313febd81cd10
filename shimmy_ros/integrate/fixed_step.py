"""Fixed-step integration: one RK4 step and a headless run loop that works on ensembles.

Fixed steps keep the simulator deterministic in real time (every wall-clock period
advances the same number of steps) and let an ensemble of parameter points advance in
lock-step as one numpy array.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Protocol

import numpy as np

from shimmy_ros.integrate.compiled import rk4_combine, rk4_stage


class SteppedModel(Protocol):
    """What :func:`simulate` needs of a model (:class:`shimmy_ros.models.base.Model` has it).

    A protocol rather than an import of Model: the integrators sit below the models.
    """

    default_time_step: float

    def advance(self, x: np.ndarray, dt: float, n_steps: int, yaw_torque: float | np.ndarray = 0.0):
        """Return the state after ``n_steps`` fixed steps of ``dt`` [s]."""

    def validity(self, x: np.ndarray) -> tuple[bool, str]:
        """Return (valid, reason) for the state ``x``."""


def rk4_step(
    f: Callable[[np.ndarray], np.ndarray],
    x: np.ndarray,
    dt: float | np.ndarray,
    k1: np.ndarray | None = None,
) -> np.ndarray:
    """Advance ``x`` by one classical fourth-order Runge-Kutta step of ``dt`` for dx/dt = f(x).

    Parameters
    ----------
    f : callable
        Right-hand side, ``f(x) -> dx/dt`` of the shape of ``x``.
    x : ndarray
        State at the start of the step.
    dt : float or ndarray
        Step [s]; an array broadcasts with ``x`` (e.g. one step per ensemble member, shape (M, 1)).
    k1 : ndarray, optional
        ``f(x)`` if the caller has it already (it is then not evaluated again).

    Returns
    -------
    ndarray
        The state after the step.
    """
    if k1 is None:
        k1 = f(x)
    k2 = f(rk4_stage(x, 0.5 * dt, k1))
    k3 = f(rk4_stage(x, 0.5 * dt, k2))
    k4 = f(rk4_stage(x, dt, k3))
    return rk4_combine(x, dt, k1, k2, k3, k4)


@dataclass
class Trajectory:
    """Sampled run: times ``t`` [s] of shape (n,), full states ``x`` of shape (n, ...ensemble, state_size)."""

    t: np.ndarray
    x: np.ndarray
    stopped_reason: str = ""


def simulate(
    model: SteppedModel,
    x0: np.ndarray,
    duration: float,
    dt: float | None = None,
    record_every: int = 1,
    yaw_torque: float | np.ndarray = 0.0,
) -> Trajectory:
    """Integrate ``model`` from ``x0`` for ``duration`` seconds at fixed step ``dt``.

    Every ``record_every``-th state is kept. The run stops early (and says why) if the
    model reports the state invalid, e.g. at a 90 degree singularity.

    Parameters
    ----------
    model : Model
        The model (anything with ``default_time_step``, ``advance`` and ``validity``).
    x0 : ndarray
        Full start state, shape (...ensemble, state_size).
    duration : float
        Simulated time [s], >= 0.
    dt : float, optional
        Step [s], > 0; default ``model.default_time_step``.
    record_every : int
        Keep every this many steps' state.
    yaw_torque : float or ndarray
        Constant king-pin torque [N m].

    Returns
    -------
    Trajectory
        Times and recorded states (the start state first) and why the run stopped early, if it did.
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
