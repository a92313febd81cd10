"""Compiled RK4 of a model's elementwise kernel: one system, and ensembles with members side by side.

One system (the sim's :meth:`~shimmy_ros.models.base.Model.advance`), a map's windows of kicked runs
and shooting's period map all form the numpy path's sums in its order (the kernel: see
:mod:`shimmy_ros.integrate.compiled`). The ensemble marches step ``LANES`` members together, one RK4
stage of all of them before the next, with the kernel inlined: their independent arithmetic overlaps
in the processor, and each member still comes out the same to the last bit, alone or among any
others. Without numba every factory returns None and the numpy path runs.
"""

from __future__ import annotations

from collections.abc import Callable
from functools import cache

import numpy as np

from shimmy_ros.integrate.compiled import rk4_combine, rk4_stage, window_outputs

try:  # numba is optional, as in integrate.compiled
    import numba
except ImportError:  # pragma: no cover - exercised only where numba is absent
    numba = None

__all__ = ["LANES", "compiled_profile_march", "compiled_rk4", "compiled_window_march"]


# Members stepped side by side: their RK4 stages are independent chains of arithmetic that the processor
# overlaps, where one member alone waits on each stage's divisions and libm calls. On these machines
# the trolley's window march takes 77-79 ns a member and step with 2 to 16 lanes, 134 ns with one.
LANES = 4


def _lanes_stepper(kernel: Callable, n_states: int, **options) -> Callable:
    """Return ``step(rows, pm, m0, nb, u, dt, k, tmp)``: one RK4 step of each of ``rows[:nb]``, in place.

    Compiled code only. Member ``b`` has parameters ``pm[m0 + b]``; the stages and sums of
    :func:`rk4_stage` and :func:`rk4_combine` in their order, one stage of all members before the
    next. The kernel is a free variable of the step and both are inlined into the march: a kernel
    passed as an argument would be called, and each call's reference counting on the rows would
    serialise the members again.
    """
    f = numba.njit(kernel, inline="always", **options)

    @numba.njit(inline="always", **options)
    def step(rows, pm, m0, nb, u, dt, k, tmp):  # pragma: no cover - runs as machine code
        for b in range(nb):
            r = f(rows[b], pm[m0 + b], u)
            for i in range(n_states):
                k[b, 0, i] = r[i]
                tmp[b, i] = rk4_stage(rows[b, i], 0.5 * dt, r[i])
        for b in range(nb):
            r = f(tmp[b], pm[m0 + b], u)
            for i in range(n_states):
                k[b, 1, i] = r[i]
                tmp[b, i] = rk4_stage(rows[b, i], 0.5 * dt, r[i])
        for b in range(nb):
            r = f(tmp[b], pm[m0 + b], u)
            for i in range(n_states):
                k[b, 2, i] = r[i]
                tmp[b, i] = rk4_stage(rows[b, i], dt, r[i])
        for b in range(nb):
            r = f(tmp[b], pm[m0 + b], u)
            for i in range(n_states):
                rows[b, i] = rk4_combine(rows[b, i], dt, k[b, 0, i], k[b, 1, i], k[b, 2, i], r[i])

    return step


@cache
def compiled_rk4(kernel: Callable, n_states: int) -> Callable | None:
    """Return ``steps(x, p, u, dt, n) -> x_new``: n RK4 steps of ``kernel``, compiled; None without numba.

    Compiled once per kernel and kept for the process (about a second of numba work); not cached on
    disk, so an edit to a kernel anywhere takes effect in the next process.

    Parameters
    ----------
    kernel : callable
        Elementwise ``kernel(x, p, u) -> tuple`` of the ``n_states`` derivatives.
    n_states : int
        Length of the state vector.

    Returns
    -------
    callable or None
        ``steps(x, p, u, dt, n)`` returning a new state array after ``n`` steps of ``dt`` [s] at the
        constant input ``u``; None without numba.
    """
    if numba is None:
        return None
    # One system has no lanes to overlap: the kernel is called, not inlined, which compiles in a
    # third of the time (about 1 s against 3 s for the trolley) at half the speed (about 2000x real time).
    f = numba.njit(kernel)

    @numba.njit
    def steps(x, p, u, dt, n):  # pragma: no cover - runs as machine code
        y = x.copy()
        k = np.empty((3, n_states))
        tmp = np.empty(n_states)
        for _ in range(n):
            r = f(y, p, u)
            for i in range(n_states):
                k[0, i] = r[i]
                tmp[i] = rk4_stage(y[i], 0.5 * dt, r[i])
            r = f(tmp, p, u)
            for i in range(n_states):
                k[1, i] = r[i]
                tmp[i] = rk4_stage(y[i], 0.5 * dt, r[i])
            r = f(tmp, p, u)
            for i in range(n_states):
                k[2, i] = r[i]
                tmp[i] = rk4_stage(y[i], dt, r[i])
            r = f(tmp, p, u)
            for i in range(n_states):
                y[i] = rk4_combine(y[i], dt, k[0, i], k[1, i], k[2, i], r[i])
        return y

    return steps


@cache
def compiled_window_march(kernel: Callable, n_states: int) -> Callable | None:
    """Return a compiled march of an ensemble through windows of RK4 steps, with per-window statistics.

    ``march(x, p_members, dt, per_window, windows, i_a, i_b, bound, count_from, keep)`` steps each
    member (row of ``x``, parameters ``p_members[m]``, no input) ``windows * per_window`` times and
    returns ``(lo_a, hi_a, lo_b, hi_b, ups, first_up, last_up, bad_window, x, states)``: per window the
    minimum and maximum of state ``i_a`` (shape (n, windows)); of state ``i_b`` over the last window;
    the number of upward zero crossings of state ``i_a`` from window ``count_from`` on with the first
    and last crossing's step time [s]; the window in which the member first left ``|x[i_a]| <= bound``
    or became non-finite (-1: never; it is then frozen at the zero state, a fixed point); the final
    states, and (``keep``) the state at the end of every window. The same arithmetic as a numpy loop
    over :func:`rk4_stage`/:func:`rk4_combine`, members stepped ``LANES`` at a time side by side. None
    without numba.
    """
    if numba is None:
        return None
    lanes_step = _lanes_stepper(kernel, n_states)

    @numba.njit
    def march(x, pm, dt, per_window, windows, i_a, i_b, bound, count_from, keep):  # pragma: no cover
        n = x.shape[0]
        y = x.copy()
        lo_a, hi_a, lo_b, hi_b, ups, first_up, last_up, bad_window, states = window_outputs(
            n, windows, keep, n_states
        )
        k = np.empty((LANES, 3, n_states))
        tmp = np.empty((LANES, n_states))
        rows = np.empty((LANES, n_states))
        last_angle = np.empty(LANES)
        for m0 in range(0, n, LANES):
            nb = min(LANES, n - m0)
            for b in range(nb):
                for i in range(n_states):
                    rows[b, i] = y[m0 + b, i]
            for w in range(windows):
                for b in range(nb):
                    last_angle[b] = rows[b, i_a]
                for s in range(per_window):
                    lanes_step(rows, pm, m0, nb, 0.0, dt, k, tmp)
                    # record_step's statistics, written out: an inlined call's array arguments are
                    # reference-counted at every step, which costs more than the step itself
                    for b in range(nb):
                        m = m0 + b
                        finite = True
                        for i in range(n_states):
                            finite = finite and rows[b, i] - rows[b, i] == 0.0
                        if not finite or abs(rows[b, i_a]) > bound:
                            if bad_window[m] < 0:
                                bad_window[m] = w
                            for i in range(n_states):
                                rows[b, i] = 0.0
                        a = rows[b, i_a]
                        lo_a[m, w] = min(lo_a[m, w], a)
                        hi_a[m, w] = max(hi_a[m, w], a)
                        if w == windows - 1:
                            lo_b[m] = min(lo_b[m], rows[b, i_b])
                            hi_b[m] = max(hi_b[m], rows[b, i_b])
                        if w >= count_from and last_angle[b] < 0.0 and a >= 0.0:
                            t = (w * per_window + s + 1) * dt
                            if first_up[m] < 0.0:
                                first_up[m] = t
                            last_up[m] = t
                            ups[m] += 1.0
                        last_angle[b] = a
                if keep:
                    for b in range(nb):
                        for i in range(n_states):
                            states[m0 + b, w, i] = rows[b, i]
            for b in range(nb):
                for i in range(n_states):
                    y[m0 + b, i] = rows[b, i]
        return lo_a, hi_a, lo_b, hi_b, ups, first_up, last_up, bad_window, y, states

    return march


@cache
def compiled_profile_march(kernel: Callable, n_states: int) -> Callable | None:
    """Return a compiled march of an ensemble through ``steps`` RK4 steps, recording member 0's profile.

    ``march(x, p_members, dt, steps, n_public) -> (x, profile)`` steps every member (row of ``x``,
    parameters ``p_members[m]``, no input) ``steps`` times and returns the final states and member 0's
    first ``n_public`` states at every step, shape (steps + 1, n_public): the period map of shooting
    (a state and its finite-difference columns). The same arithmetic as the numpy loop over
    :func:`rk4_stage`/:func:`rk4_combine`, with numpy's error model (a division by zero gives inf, as
    on arrays), members stepped ``LANES`` at a time side by side. None without numba.
    """
    if numba is None:
        return None
    lanes_step = _lanes_stepper(kernel, n_states, error_model="numpy")

    @numba.njit(error_model="numpy")
    def march(x, pm, dt, steps, n_public):  # pragma: no cover - runs as machine code
        n = x.shape[0]
        y = x.copy()
        profile = np.empty((steps + 1, n_public))
        k = np.empty((LANES, 3, n_states))
        tmp = np.empty((LANES, n_states))
        rows = np.empty((LANES, n_states))
        for m0 in range(0, n, LANES):
            nb = min(LANES, n - m0)
            for b in range(nb):
                for i in range(n_states):
                    rows[b, i] = y[m0 + b, i]
            if m0 == 0:
                for i in range(n_public):
                    profile[0, i] = rows[0, i]
            for s in range(steps):
                lanes_step(rows, pm, m0, nb, 0.0, dt, k, tmp)
                if m0 == 0:
                    for i in range(n_public):
                        profile[s + 1, i] = rows[0, i]
            for b in range(nb):
                for i in range(n_states):
                    y[m0 + b, i] = rows[b, i]
        return y, profile

    return march
