"""The arithmetic the numpy and the compiled stepping share, and the helpers of compiled code.

A model's kernel is a plain function ``kernel(x, p, u) -> tuple`` of elementwise arithmetic on
``x[i]`` (states) and ``p[j]`` (kernel parameters): called with numpy rows it advances whole
ensembles, compiled by numba (:mod:`shimmy_ros.integrate.kernel_marches`) it steps one system or an
ensemble without numpy's per-call overhead. The RK4 arithmetic itself (:func:`rk4_stage`,
:func:`rk4_combine`), the per-window statistics of a map's runs (:func:`record_step`, called by the
brush tyre's march; the kernel marches write the same lines into their loop) and the linear models'
exact step are here. Without numba everything runs through numpy, only slower.
"""

from __future__ import annotations

from collections.abc import Callable
from functools import cache, partial

import numpy as np

try:  # numba is optional: a ROS system without it still runs every model, through numpy.
    import numba
except ImportError:  # pragma: no cover - exercised only where numba is absent
    numba = None

HAVE_NUMBA = numba is not None


def jitable(fn: Callable | None = None, *, inline: bool = False) -> Callable:
    """Mark a plain function as callable from compiled kernels; it still runs as Python on arrays.

    Use as ``@jitable`` or ``@jitable(inline=True)``.

    Parameters
    ----------
    fn : callable
        Elementwise arithmetic (``select`` and ``anywhere`` instead of branches on arrays).
    inline : bool
        Let numba inline the function into each compiled caller before typing, so that what it
        calls (e.g. a kernel passed as an argument) is compiled as if written in the caller.

    Returns
    -------
    callable
        ``fn`` itself, registered with numba when numba is installed.
    """
    if fn is None:
        return partial(jitable, inline=inline)
    if numba is None:
        return fn
    if inline:
        return numba.extending.register_jitable(inline="always")(fn)
    return numba.extending.register_jitable(fn)


# The classical RK4 arithmetic, written once: the numpy rk4_step, compiled_rk4 and the towed wheel's
# steppers all call these two, so every path forms the same sums in the same order and the numpy and
# compiled paths give bit-identical numbers. Elementwise: floats when compiled, arrays in numpy.


@jitable
def rk4_stage(x, h, k):
    """Return ``x + h k``, the point at which an RK4 stage evaluates the right-hand side.

    Parameters
    ----------
    x : float or ndarray
        State (entry) at the start of the step.
    h : float or ndarray
        ``dt/2`` for the second and third stage, ``dt`` for the fourth (broadcasts with ``x``).
    k : float or ndarray
        Slope of the previous stage.

    Returns
    -------
    float or ndarray
        The stage point.
    """
    return x + h * k


@jitable
def rk4_combine(x, dt, k1, k2, k3, k4):
    """Return the classical RK4 update ``x + dt/6 (k1 + 2 k2 + 2 k3 + k4)``.

    Parameters
    ----------
    x : float or ndarray
        State (entry) at the start of the step.
    dt : float or ndarray
        Step [s] (broadcasts with ``x``).
    k1, k2, k3, k4 : float or ndarray
        Slopes of the four stages.

    Returns
    -------
    float or ndarray
        The state after the step.
    """
    return x + (dt / 6.0) * (k1 + 2.0 * k2 + 2.0 * k3 + k4)


def select(cond, a, b):
    """Return ``a`` where ``cond`` holds, else ``b``, elementwise: np.where on arrays, a branch on scalars.

    Both ``a`` and ``b`` are evaluated; unlike arithmetic blending an inf or NaN in the unselected
    branch does not leak into the result. A scalar condition (compiled code, or one system on floats
    in numpy) branches, as ``a if cond else b``.

    Parameters
    ----------
    cond : bool or ndarray of bool
        Where to take ``a``.
    a, b : float or ndarray
        The two branches (broadcast with an array ``cond``).

    Returns
    -------
    float or ndarray
        ``a`` where ``cond``, ``b`` elsewhere.
    """
    if isinstance(cond, bool | np.bool_):
        # np.where would turn float branches into 0-d arrays, whose arithmetic costs a microsecond an
        # operation: the one-system numpy path of brush_sliding's rear zone is float arithmetic.
        return a if cond else b
    return np.where(cond, a, b)


def anywhere(cond) -> bool:
    """Return True if ``cond`` holds for any element (compiled: the scalar itself).

    Lets a kernel skip terms that are absent for a whole ensemble (e.g. no member has a spring).

    Parameters
    ----------
    cond : bool or ndarray of bool
        Condition per member.

    Returns
    -------
    bool
        Whether any member meets ``cond``.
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


def package_source_key(package_name: str, *extra_modules) -> str | None:
    """Return the SHA-256 of the source of a package's modules and ``extra_modules``; None if unreadable.

    The disk-cache key of a compiled function that inlines them: numba's own cache checks only the
    file of the function it compiles, so an edit to an inlined module would otherwise go unseen.
    """
    import hashlib
    import importlib
    import inspect
    import pkgutil

    package = importlib.import_module(package_name)
    names = sorted(info.name for info in pkgutil.iter_modules(package.__path__, package_name + "."))
    digest = hashlib.sha256()
    try:
        for module in (package, *map(importlib.import_module, names), *extra_modules):
            digest.update(module.__name__.encode() + b"\0" + inspect.getsource(module).encode())
    except (OSError, TypeError):  # no source shipped: compile without the disk cache
        return None
    return digest.hexdigest()


def njit_with_source_cache(plain: Callable, keyed: Callable[[str], Callable], key: str | None, **options):
    """Compile ``keyed(key)`` with numba's disk cache, else ``plain`` without it; None without numba.

    ``keyed(key)`` returns ``plain`` wrapped in a closure that references ``key``, so the key is a
    closure cell and part of numba's cache index (see :func:`package_source_key`).
    """
    if numba is None:
        return None
    if key is not None:
        try:
            return numba.njit(keyed(key), cache=True, **options)
        except RuntimeError:  # pragma: no cover - no writable cache location
            pass
    return numba.njit(plain, **options)


@jitable
def window_outputs(n, windows, keep, n_states):
    """Return the per-window statistics a window march fills, for ``n`` members (see :func:`record_step`).

    ``(lo_a, hi_a, lo_b, hi_b, ups, first_up, last_up, bad_window, states)``.
    """
    return (
        np.full((n, windows), np.inf),
        np.full((n, windows), -np.inf),
        np.full(n, np.inf),
        np.full(n, -np.inf),
        np.zeros(n),
        np.full(n, -1.0),
        np.full(n, -1.0),
        np.full(n, -1, dtype=np.int64),
        np.zeros((n, windows if keep else 0, n_states)),
    )


@jitable
def record_step(out, row, m, w, s, previous, per_window, windows, dt, i_a, i_b, bound, count_from):
    """Fold member ``m``'s state ``row`` after step ``s`` of window ``w`` into ``out``; return its angle.

    A state that is not finite or past ``|row[i_a]| <= bound`` marks the window (``bad_window``) and
    is frozen at the zero state (straight rolling, a fixed point). ``previous`` is state ``i_a``
    before the step: an upward zero crossing from window ``count_from`` on is counted with its time.
    """
    lo_a, hi_a, lo_b, hi_b, ups, first_up, last_up, bad_window, states = out
    finite = True
    for i in range(row.size):
        finite = finite and np.isfinite(row[i])
    if not finite or abs(row[i_a]) > bound:
        if bad_window[m] < 0:
            bad_window[m] = w
        for i in range(row.size):
            row[i] = 0.0
    a = row[i_a]
    lo_a[m, w] = min(lo_a[m, w], a)
    hi_a[m, w] = max(hi_a[m, w], a)
    if w == windows - 1:
        lo_b[m] = min(lo_b[m], row[i_b])
        hi_b[m] = max(hi_b[m], row[i_b])
    if w >= count_from and previous < 0.0 and a >= 0.0:
        t = (w * per_window + s + 1) * dt
        if first_up[m] < 0.0:
            first_up[m] = t
        last_up[m] = t
        ups[m] += 1.0
    return a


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
    """Return x after ``n`` steps of x <- P x + G u (a linear model's exact step), compiled if possible.

    Parameters
    ----------
    P : ndarray, shape (m, m)
        Step matrix.
    G : ndarray, shape (m,)
        Input column.
    x : ndarray, shape (m,)
        Start state.
    u : float
        Constant input.
    n : int
        Number of steps.

    Returns
    -------
    ndarray, shape (m,)
        The state after ``n`` steps.
    """
    P = np.ascontiguousarray(P, dtype=float)
    G = np.ascontiguousarray(G, dtype=float)
    return _linear_steps_compiled()(P, G, np.asarray(x, dtype=float), float(u), int(n))
