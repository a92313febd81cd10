"""Compiled fixed-step RK4 for one system, from the same elementwise kernel the numpy path uses.

A model's kernel is a plain function ``kernel(x, p, u) -> tuple`` of elementwise arithmetic on
``x[i]`` (states) and ``p[j]`` (kernel parameters). Called with numpy rows it advances whole
ensembles; compiled here by numba it steps a single system in ~0.1 us per RK4 step instead of
~100 us of numpy call overhead, which is what makes real-time stepping at kHz rates cheap.
Without numba installed everything still works through the numpy path, only slower.
"""

from __future__ import annotations

from collections.abc import Callable
from functools import cache

import numpy as np

try:  # numba is optional: a ROS system without it still runs every model, through numpy.
    import numba
except ImportError:  # pragma: no cover - exercised only where numba is absent
    numba = None

HAVE_NUMBA = numba is not None


def jitable(fn: Callable) -> Callable:
    """Mark a plain function as callable from compiled kernels (it still runs as Python on arrays)."""
    if numba is None:
        return fn
    return numba.extending.register_jitable(fn)


def select(cond, a, b):
    """Return ``a`` where ``cond`` holds, else ``b``, elementwise: np.where on arrays, a branch when compiled.

    Both ``a`` and ``b`` are evaluated; unlike arithmetic blending an inf or NaN in the unselected
    branch does not leak into the result.
    """
    return np.where(cond, a, b)


def anywhere(cond) -> bool:
    """Return True if ``cond`` holds for any element (compiled: the scalar itself).

    Lets a kernel skip terms that are absent for a whole ensemble (e.g. no member has a spring).
    """
    if isinstance(cond, np.ndarray):
        return bool(cond.any())
    return bool(cond)


if numba is not None:

    @numba.extending.overload(select)
    def _select_scalar(cond, a, b):  # pragma: no cover - typing hook, runs at compile time
        if isinstance(cond, numba.types.Array):
            return None

        def impl(cond, a, b):
            return a if cond else b

        return impl

    @numba.extending.overload(anywhere)
    def _anywhere_scalar(cond):  # pragma: no cover - typing hook, runs at compile time
        if isinstance(cond, numba.types.Array):
            return None

        def impl(cond):
            return bool(cond)

        return impl


@cache
def compiled_rk4(kernel: Callable, n_states: int) -> Callable | None:
    """Return ``steps(x, p, u, dt, n) -> x_new``: n RK4 steps of ``kernel``, compiled; None without numba.

    Compiled once per kernel and cached for the process (about a second of numba work).
    """
    if numba is None:
        return None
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
                tmp[i] = y[i] + 0.5 * dt * r[i]
            r = f(tmp, p, u)
            for i in range(n_states):
                k[1, i] = r[i]
                tmp[i] = y[i] + 0.5 * dt * r[i]
            r = f(tmp, p, u)
            for i in range(n_states):
                k[2, i] = r[i]
                tmp[i] = y[i] + dt * r[i]
            r = f(tmp, p, u)
            for i in range(n_states):
                y[i] += (dt / 6.0) * (k[0, i] + 2.0 * k[1, i] + 2.0 * k[2, i] + r[i])
        return y

    return steps


def _linear_steps_py(P, G, x, u, n):
    y = x.copy()
    for _ in range(n):
        y = P @ y + G * u
    return y


@cache
def _linear_steps_compiled():
    if numba is None:
        return _linear_steps_py

    @numba.njit
    def steps(P, G, x, u, n):  # pragma: no cover - runs as machine code
        m = x.size
        y = x.copy()
        tmp = np.empty(m)
        for _ in range(n):
            for i in range(m):
                acc = G[i] * u
                for j in range(m):
                    acc += P[i, j] * y[j]
                tmp[i] = acc
            y[:] = tmp
        return y

    return steps


def linear_steps(P: np.ndarray, G: np.ndarray, x: np.ndarray, u: float, n: int) -> np.ndarray:
    """Return x after ``n`` steps of x <- P x + G u (a linear model's exact step), compiled if possible."""
    P = np.ascontiguousarray(P, dtype=float)
    G = np.ascontiguousarray(G, dtype=float)
    return _linear_steps_compiled()(P, G, np.asarray(x, dtype=float), float(u), int(n))
