"""One towed wheel compiled: the run loop that advances a single system as machine code (antali_towed).

Creep laws ((18), (21)) step by RK4 on the creep kernel, the Coulomb law ((15)-(17)) by the event
stepper of :mod:`~shimmy_ros.models.towed_wheel.events`; both inside one compiled loop that also
records states for :func:`~shimmy_ros.models.towed_wheel.run.run_with_modes`.
"""

from __future__ import annotations

from functools import cache

import numpy as np

from shimmy_ros.integrate import compiled as integrate_compiled
from shimmy_ros.integrate.compiled import jitable
from shimmy_ros.models.towed_wheel.events import _EVENT_NAMES, _MAX_SUBSTEPS, _coulomb_step, _rk4, _with_rate
from shimmy_ros.models.towed_wheel.kernels import _N_STATE, SLIPPING, towed_wheel_creep_kernel

_EVENT_BUFFER = 3 * _MAX_SUBSTEPS + 1024  # a step records at most 3 events per sub-step
_NO_RECORDS = np.empty((0, _N_STATE))


@jitable
def _creep_step(y, p, u, dt):
    """One creep-law step of one system: RK4 on the creep kernel, then mode 0 and psi' rewritten."""
    y1 = _rk4(towed_wheel_creep_kernel, y, p, u, dt, towed_wheel_creep_kernel(y, p, u))
    return _with_rate((y1[0], y1[1], y1[2], y1[3], y1[4], y1[5], SLIPPING), p)


@jitable
def _single_run(x, p, u, dt, n, step0, record_every, t_roll, events, xs, coulomb):
    """Run up to n steps of one system; return (state, t_roll, n_events, done, records, finite).

    ``coulomb`` selects the event stepper, else the creep step. Steps are numbered from ``step0`` (steps
    already done); after every global step that is a multiple of ``record_every`` (0: never) the state
    goes to the next row of ``xs``, and the run stops after a record with a non-finite entry (finite
    False; the check of Model.validity). Events go to the columns of ``events`` (3, size) as (step index
    in this call, offset in the step [s], code) and t_roll accumulates the rolling time; the run stops
    early (done < n) when the event buffer could overflow in the next step.
    """
    y = (x[0], x[1], x[2], x[3], x[4], x[5], x[6])
    n_ev = 0
    done = 0
    n_rec = 0
    finite = True
    room = events.shape[1] - 3 * _MAX_SUBSTEPS
    for i in range(n):
        if n_ev > room:
            break
        if coulomb:
            y, t_r, n_ev = _coulomb_step(y, p, u, dt, i, events, n_ev)
            t_roll = t_roll + t_r
        else:
            y = _creep_step(y, p, u, dt)
        done = i + 1
        if record_every > 0 and (step0 + done) % record_every == 0 and n_rec < xs.shape[0]:
            for j in range(7):
                xs[n_rec, j] = y[j]
                finite = finite and np.isfinite(y[j])
            n_rec += 1
            if not finite:
                break
    out = np.empty(7)
    for j in range(7):
        out[j] = y[j]
    return out, t_roll, n_ev, done, n_rec, finite


# Numba's disk cache (cache=True) checks only the file of the cached function itself, but _single_run
# inlines the physics, the event stepper and the RK4 helpers from other files: an edit there would still
# load the old machine code. Not caching would make every process (each CLI run, each node start)
# compile for several seconds, and one file holding all of it is what this package was split from. So
# the cached function is a closure over a hash of the source of every module it can inline from (this
# package and shimmy_ros/integrate/compiled.py); numba's cache key includes a closure's cell contents,
# so an edit to any of those files compiles afresh, once, and an unchanged tree loads the cached code.


def _source_key() -> str | None:
    """Return the disk-cache key: the source of this package and of what the compiled code inlines."""
    return integrate_compiled.package_source_key(__package__, integrate_compiled)


def _keyed(source_key: str):
    """Return _single_run wrapped in a closure over ``source_key`` (the cache key, see above)."""

    def run(x, p, u, dt, n, step0, record_every, t_roll, events, xs, coulomb):  # pragma: no cover - compiled
        source_key  # noqa: B018 - referenced, so it is a closure cell and thus part of numba's cache key
        return _single_run(x, p, u, dt, n, step0, record_every, t_roll, events, xs, coulomb)

    return run


@cache
def _compiled_single_run():
    """Return :func:`_single_run` compiled by numba (from the disk cache if fresh), None without numba."""
    return integrate_compiled.njit_with_source_cache(_single_run, _keyed, _source_key())


def _run_compiled(p, coulomb, buf, x, dt, n, u, step0=0, record_every=0, t_roll=0.0, xs=_NO_RECORDS):
    """Run n compiled steps of one system (see :func:`_single_run`), resumed while the event buffer fills.

    ``p`` the kernel rows, ``coulomb`` the contact law's flag, ``buf`` the (3, size) event buffer.
    Returns (x, t_roll, events, done, records, finite); events are (0-based step index in this run,
    offset in that step [s], from mode, to mode).
    """
    run = _compiled_single_run()
    t_roll = float(t_roll)
    events = []
    done = n_rec = 0
    while True:
        x, t_roll, n_ev, d, r, finite = run(
            x, p, u, dt, n - done, step0 + done, record_every, t_roll, buf, xs[n_rec:], coulomb
        )
        events.extend(
            (done + int(buf[0, e]), float(buf[1, e]), *_EVENT_NAMES[int(buf[2, e])]) for e in range(n_ev)
        )
        done += d
        n_rec += r
        if done >= n or not finite:
            return x, t_roll, events, done, n_rec, finite
