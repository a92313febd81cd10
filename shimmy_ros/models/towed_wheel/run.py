"""Headless run of the towed wheel that accounts for the Coulomb modes (antali_towed, Sect. 5).

Like :func:`shimmy_ros.integrate.fixed_step.simulate`, and it also sums the time spent rolling and
slipping and lists the slip/roll transitions with their times.
"""

from __future__ import annotations

import numpy as np

from shimmy_ros.integrate.fixed_step import Trajectory
from shimmy_ros.models.base import Model


def run_with_modes(
    model: Model,
    x0: np.ndarray,
    duration: float,
    dt: float | None = None,
    record_every: int = 1,
    yaw_torque: float | np.ndarray = 0.0,
    compiled_path: bool | None = None,
):
    """Integrate like :func:`shimmy_ros.integrate.fixed_step.simulate` and account for the Coulomb modes.

    A single system runs compiled (numba) unless ``compiled_path`` is False (the numpy
    :meth:`TowedWheel.step_with_events` loop, also used for ensembles); True demands the compiled path.

    Parameters
    ----------
    model : TowedWheel
        The model (any contact law; ensembles too).
    x0 : ndarray, shape (..., 7)
        Full start state.
    duration : float
        Simulated time [s], >= 0.
    dt : float, optional
        Step [s], > 0; default ``model.default_time_step``.
    record_every : int
        Keep every this many steps' state.
    yaw_torque : float or ndarray
        Constant king-pin torque [N m].
    compiled_path : bool, optional
        None: compiled where possible; False: numpy; True: compiled or ValueError.

    Returns
    -------
    Trajectory
        Times and recorded states; stops early (and says why) at an invalid state.
    float or ndarray
        Time spent rolling [s] (floats for one system, arrays of the ensemble shape otherwise; creep
        laws: 0).
    float or ndarray
        Time spent slipping [s].
    list of dict
        The transitions in time order, ``{"t": s, "from": "rolling"|"slipping", "to": ...,
        "member": index tuple (() for one system)}``.
    """
    dt = model.default_time_step if dt is None else float(dt)
    if not dt > 0:
        raise ValueError(f"time step dt must be > 0 s, got {dt}")
    if not duration >= 0:
        raise ValueError(f"duration must be >= 0 s, got {duration}")
    fast = compiled_path is not False and model._compiled_single(x0, yaw_torque)
    if compiled_path and not fast:
        raise ValueError("the compiled path needs numba and a single system with a scalar yaw_torque")
    n_steps = int(round(duration / dt))
    n_rec = n_steps // record_every + 1
    x = np.array(x0, dtype=float, copy=True)
    xs = np.empty((n_rec,) + x.shape)
    xs[0] = x
    lead = x.shape[:-1]
    t_roll = np.zeros(np.broadcast_shapes(lead, model.ensemble_shape))
    transitions: list[dict] = []
    reason = ""
    k = 0
    done = 0
    if fast:
        # With the plain finite check of Model.validity the compiled run checks each record itself and
        # runs to the end in one call; a model with its own validity() gets it called at every record.
        plain = type(model).validity is Model.validity
        u = float(yaw_torque)
        t_roll = float(t_roll)
        while done < n_steps:
            n = n_steps - done if plain else min(record_every - done % record_every, n_steps - done)
            x, t_roll, events, d, n_new, finite = model._run_compiled(
                x, dt, n, u, done, record_every, t_roll, xs[k + 1 :]
            )
            for j, off, frm, to in events:
                transitions.append({"t": (done + j) * dt + off, "from": frm, "to": to, "member": ()})
            done += d
            k += n_new
            if n_new and not (plain and finite):
                ok, reason = model.validity(xs[k])
                if not ok:
                    break
    else:
        for i in range(1, n_steps + 1):
            t_start = (i - 1) * dt
            x, rep = model.step_with_events(x, dt, yaw_torque)
            t_roll = t_roll + rep.time_rolling
            done = i
            for flat, off, frm, to in rep.events:
                member = tuple(int(j) for j in np.unravel_index(flat, t_roll.shape)) if t_roll.shape else ()
                transitions.append({"t": t_start + off, "from": frm, "to": to, "member": member})
            if i % record_every == 0:
                k += 1
                xs[k] = x
                ok, reason = model.validity(x)
                if not ok:
                    break
    total = done * dt
    t_roll = np.minimum(t_roll, total)  # round-off of the summed sub-step lengths
    t_slip = np.maximum(total - t_roll, 0.0)
    if t_roll.shape == ():
        t_roll, t_slip = float(t_roll), float(t_slip)
    traj = Trajectory(t=np.arange(k + 1) * dt * record_every, x=xs[: k + 1], stopped_reason=reason)
    return traj, t_roll, t_slip, transitions
