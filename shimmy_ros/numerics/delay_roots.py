"""Rightmost characteristic roots of delay equations: Chebyshev collocation, convergence check, Newton.

Plain numerics (numpy only, no model in it). A linear delay equation has infinitely many
characteristic roots; its rightmost ones are found in three steps:

1. The infinitesimal generator is discretised by Chebyshev collocation on N nodes (for the tyre
   models: the linearised transport PDE along the contact patch, which is the same distributed
   delay written in the space variable x = a - V tau). The eigenvalues of the resulting matrix
   approximate the roots; the approximation is spectrally accurate for roots whose eigenfunction
   is resolved by the nodes and meaningless for the rest (spurious eigenvalues).
2. Convergence check: the resolution is doubled, and only eigenvalues that reappear at 2N (to a
   relative tolerance) are accepted as roots. The run ends when the ``count`` rightmost accepted
   roots of two successive resolutions coincide and no unaccepted eigenvalue lies to the right of
   the last of them.
3. Each accepted root is refined by Newton's method on the exact characteristic function D(lambda)
   and kept only if |D| fell to round-off.

Everything is vectorised over an ensemble of parameter points (leading array axes). The
resolution loop runs over a handful of powers of two, never over ensemble members.
Used by :mod:`shimmy_ros.models.delayed_tyre`, whose D(lambda) is J_A times beregi2019brush,
eq. (52) (takacs2005thesis, ch. 3, eq. (35) with tyre damping).
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

__all__ = [
    "chebyshev_points",
    "chebyshev_differentiation_matrix",
    "clenshaw_curtis_weights",
    "newton_refine",
    "rightmost_roots",
    "sort_rightmost_last_axis",
]


def chebyshev_points(n: int) -> np.ndarray:
    """Return the n + 1 Chebyshev-Gauss-Lobatto points cos(j pi / n), j = 0..n (from +1 down to -1).

    Parameters
    ----------
    n : int
        Number of intervals (n >= 1).

    Returns
    -------
    numpy.ndarray
        Shape (n + 1,), decreasing from +1 to -1.
    """
    return np.cos(np.pi * np.arange(n + 1) / n)


def chebyshev_differentiation_matrix(n: int) -> np.ndarray:
    """Return the first-derivative collocation matrix on :func:`chebyshev_points` in [-1, 1].

    Parameters
    ----------
    n : int
        Number of intervals (n >= 1).

    Returns
    -------
    numpy.ndarray
        Shape (n + 1, n + 1): ``d @ f`` is df/dx at the points for the polynomial interpolant of ``f``.
    """
    x = chebyshev_points(n)
    c = np.ones(n + 1)
    c[0] = c[-1] = 2.0
    c *= (-1.0) ** np.arange(n + 1)
    dx = x[:, None] - x[None, :]
    d = np.outer(c, 1.0 / c) / (dx + np.eye(n + 1))
    # Negative-sum trick for the diagonal: exact derivative of constants, better round-off.
    d -= np.diag(d.sum(axis=1))
    return d


def clenshaw_curtis_weights(n: int) -> np.ndarray:
    """Return the Clenshaw-Curtis quadrature weights on :func:`chebyshev_points` for [-1, 1].

    Parameters
    ----------
    n : int
        Number of intervals (n >= 2).

    Returns
    -------
    numpy.ndarray
        Shape (n + 1,): ``w @ f`` is the integral over [-1, 1] of the interpolant of ``f``.
    """
    theta = np.pi * np.arange(n + 1) / n
    w = np.zeros(n + 1)
    v = np.ones(n - 1)
    inner = theta[1:-1]
    if n % 2 == 0:
        w[0] = w[n] = 1.0 / (n * n - 1)
        for k in range(1, n // 2):
            v -= 2.0 * np.cos(2 * k * inner) / (4 * k * k - 1)
        v -= np.cos(n * inner) / (n * n - 1)
    else:
        w[0] = w[n] = 1.0 / (n * n)
        for k in range(1, (n - 1) // 2 + 1):
            v -= 2.0 * np.cos(2 * k * inner) / (4 * k * k - 1)
    w[1:-1] = 2.0 * v / n
    return w


def sort_rightmost_last_axis(roots: np.ndarray) -> np.ndarray:
    """Sort along the last axis by decreasing real part, then decreasing imaginary part (NaN last).

    Parameters
    ----------
    roots : array_like
        Complex roots, any shape; sorted along the last axis. Real parts equal to 10 decimals
        count as equal, so conjugate pairs come out positive imaginary part first.

    Returns
    -------
    numpy.ndarray
        Complex array of the same shape.
    """
    roots = np.asarray(roots, dtype=complex)
    re = np.where(np.isfinite(roots.real), -np.round(roots.real, 10), np.inf)
    im = np.where(np.isfinite(roots.imag), -roots.imag, np.inf)
    order = np.lexsort((im, re), axis=-1)
    return np.take_along_axis(roots, order, axis=-1)


def newton_refine(
    char_fn: Callable[[np.ndarray], np.ndarray],
    lam: np.ndarray,
    iterations: int = 12,
    step_limit: float = 0.05,
) -> tuple[np.ndarray, np.ndarray]:
    """Refine approximate roots ``lam`` of the analytic function ``char_fn`` by Newton's method.

    The derivative is a central difference with a step relative to |lambda| (D is analytic, so
    this is accurate to about 1e-10 relative). A root is reported converged when the last
    correction is below 1e-10 relative and the total move below ``step_limit`` relative (a
    root that wanders off belongs to another eigenvalue, or the start was spurious).

    Parameters
    ----------
    char_fn : callable
        D(lambda), evaluated elementwise on a complex array of ``lam``'s shape.
    lam : array_like
        Starting points, complex; NaN entries are passed through as NaN.
    iterations : int
        Newton steps taken (a fixed number, so the whole array iterates together).
    step_limit : float
        Largest total move, relative to max(1, |lambda|), of a root still reported converged.

    Returns
    -------
    roots : numpy.ndarray
        Refined roots, complex, ``lam``'s shape (NaN where ``lam`` was not finite).
    converged : numpy.ndarray
        Boolean mask of ``lam``'s shape.
    """
    lam0 = np.asarray(lam, dtype=complex)
    finite = np.isfinite(lam0)
    # Placeholder away from lambda = 0, where D may have a removable singularity.
    lam0 = np.where(finite, lam0, 1.0 + 1.0j)
    lam = lam0.copy()
    scale = np.maximum(1.0, np.abs(lam0))
    corr = np.full(lam.shape, np.inf)
    with np.errstate(all="ignore"):
        for _ in range(iterations):
            h = 1e-6 * scale
            d = char_fn(lam)
            dd = (char_fn(lam + h) - char_fn(lam - h)) / (2.0 * h)
            step = np.where(dd != 0, d / dd, 0.0)
            step = np.where(np.isfinite(step), step, 0.0)
            lam = lam - step
            corr = np.abs(step) / scale
    moved = np.abs(lam - lam0) / scale
    ok = finite & (corr < 1e-10) & (moved < step_limit) & np.isfinite(lam)
    return np.where(finite, lam, np.nan), ok


def rightmost_roots(
    matrix_fn: Callable[[int], np.ndarray],
    char_fn: Callable[[np.ndarray], np.ndarray],
    delay: float | np.ndarray,
    count: int = 8,
    n_start: int | np.ndarray = 16,
    n_max: int = 512,
    match_tol: float = 1e-6,
) -> tuple[np.ndarray, np.ndarray]:
    """Return the ``count`` rightmost converged roots and the resolution used for each ensemble point.

    Resolutions are powers of two times 4 and each level is computed only for the points still
    pending. A point is converged when no eigenvalue that failed the match lies right of the last
    root returned and either ``count`` roots were accepted or the accepted set did not change with
    the doubling (fewer roots than ``count`` exist, e.g. when the delay term vanishes).

    Parameters
    ----------
    matrix_fn : callable
        ``matrix_fn(n)`` returns the collocation matrices at resolution ``n`` for all ensemble
        points, shape ``E + (m, m)`` (or ``(m, m)`` for a single system).
    char_fn : callable
        ``char_fn(lam)`` evaluates D(lambda) for ``lam`` of shape ``E + (k,)``.
    delay : float or numpy.ndarray
        Length [s] of the delay interval that the collocation spans, shape ``E``.
    count : int
        Number of rightmost roots wanted.
    n_start : int or numpy.ndarray
        Resolution each point starts with, shape ``E`` (e.g. from the number of waves of the
        eigenfunctions along the patch).
    n_max : int
        Highest resolution tried.
    match_tol : float
        Relative distance within which an eigenvalue must reappear at the doubled resolution.

    Returns
    -------
    roots : numpy.ndarray
        Shape ``E + (count,)``, rightmost first; missing roots are NaN. Points not converged at
        ``n_max`` return what was accepted there.
    resolution : numpy.ndarray
        Integer, shape ``E``: the resolution that converged, ``-n_max`` where none did.
    """
    probe = matrix_fn(4)
    if probe.ndim == 2:  # a single system: give it a length-1 ensemble axis
        roots, used = rightmost_roots(
            lambda n: matrix_fn(n)[None],
            lambda lam: np.asarray(char_fn(lam[0]))[None],
            np.asarray(delay, dtype=float).reshape(1),
            count,
            np.asarray(n_start).reshape(1),
            n_max,
            match_tol,
        )
        return roots[0], used[0]
    shape = probe.shape[:-2]
    delay = np.broadcast_to(np.asarray(delay, dtype=float), shape)
    n_start = np.broadcast_to(np.asarray(n_start, dtype=int), shape)
    levels_max = max(1, int(np.floor(np.log2(n_max / 4.0))))
    first = np.clip(np.ceil(np.log2(np.maximum(n_start, 4) / 4.0)).astype(int), 0, levels_max - 1)
    out = np.full(shape + (count,), np.nan + 1j * np.nan)
    used = np.zeros(shape, dtype=int)
    pending = np.ones(shape, dtype=bool)
    ev_prev = None  # eigenvalues of the previous level, full ensemble shape
    roots_prev = None  # accepted roots of the previous level
    for lev in range(int(first.min()), levels_max + 1):
        n = 4 * 2**lev
        active = pending & (first <= lev)
        if not np.any(active):
            continue
        ev_act = sort_rightmost_last_axis(np.linalg.eigvals(matrix_fn(n)[active]))
        ev = np.full(shape + (ev_act.shape[-1],), np.nan + 1j * np.nan)
        ev[active] = ev_act
        compare = active & (first < lev)
        if ev_prev is not None and np.any(compare):
            roots, clean = _accept(ev, ev_prev, count, match_tol, char_fn, compare, delay, n)
            n_good = np.sum(np.isfinite(roots), axis=-1)
            same = np.zeros(shape, dtype=bool)
            if roots_prev is not None:
                both = np.isfinite(roots) | np.isfinite(roots_prev)
                diff = np.abs(np.nan_to_num(roots - roots_prev, nan=np.inf)) / np.maximum(1.0, np.abs(roots))
                same = np.all(~both | (diff < 1e-8), axis=-1) & (n_good > 0)
            done = compare & clean & ((n_good >= count) | same)
            if lev == levels_max:
                out[compare & ~done] = roots[compare & ~done]
                used[compare & ~done] = -n
            out[done] = roots[done]
            used[done] = n
            pending &= ~done
            if lev == levels_max:
                pending &= ~compare
            roots_prev = roots
        ev_prev = ev
        if not np.any(pending):
            break
    return out, used


def _accept(
    ev: np.ndarray,
    ev_prev: np.ndarray,
    count: int,
    tol: float,
    char_fn: Callable[[np.ndarray], np.ndarray],
    mask: np.ndarray,
    delay: np.ndarray,
    n: int,
) -> tuple[np.ndarray, np.ndarray]:
    """Match eigenvalues of two resolutions, Newton-refine the matched ones, report cleanliness.

    Returns the accepted roots (NaN where none, full ensemble shape + (count,)) and a mask that is
    true where no unaccepted eigenvalue lies right of the last accepted root.
    """
    k = min(ev.shape[-1], 3 * count + 4)
    cand = ev[..., :k]
    dist = np.abs(cand[..., :, None] - ev_prev[..., None, :])
    dist = np.where(np.isfinite(dist), dist, np.inf)
    nearest = np.min(dist, axis=-1) / np.maximum(1.0, np.abs(cand))
    matched = (nearest < tol) & mask[..., None]
    refined, ok = newton_refine(char_fn, np.where(matched, cand, np.nan))
    good = matched & ok
    roots = sort_rightmost_last_axis(np.where(good, refined, np.nan + 1j * np.nan))[..., :count]
    n_good = np.sum(np.isfinite(roots), axis=-1)
    last = np.take_along_axis(roots.real, np.maximum(n_good - 1, 0)[..., None], axis=-1)[..., 0]
    last = np.where(n_good > 0, last, np.inf)
    # Only eigenvalues inside the resolved region may block convergence: a collocation with n
    # intervals resolves eigenfunctions with |lambda| tau < n / 2 (tau = delay, i.e. patch transit);
    # spurious transport eigenvalues lie far outside it.
    resolved = np.abs(cand) * delay[..., None] < 0.5 * n
    bad_right = np.any(~good & resolved & np.isfinite(cand) & (cand.real > last[..., None] + 1e-9), axis=-1)
    return roots, ~bad_right
