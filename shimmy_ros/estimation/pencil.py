"""Matrix pencil fit of a sum of damped complex exponentials to a short uniformly sampled record.

Hua & Sarkar (IEEE T-ASSP 38(5), 1990): the rows of the Hankel matrix of ``y`` span the vectors
``[1, z, ..., z^L]`` of the poles ``z``; the leading right singular vectors keep that span with
most of the noise removed, and the shift between their first and last ``L`` rows has the poles as
eigenvalues. A pencil parameter near a third of the record is close to the Cramer-Rao bound for
white noise and much less noise-sensitive than SVD-Prony. The amplitudes follow by linear least
squares on the Vandermonde matrix of the poles.
"""

from __future__ import annotations

import numpy as np
from numpy.lib.stride_tricks import sliding_window_view

__all__ = ["MatrixPencil", "least_squares_amplitudes"]


class MatrixPencil:
    """The singular vectors of one record's Hankel matrix, from which poles of any order follow.

    ``pencil`` (default ``len(y) // 3``) is the pencil parameter L. Decomposing once and solving
    for several orders lets a caller lower the order when spare poles split a mode.
    """

    def __init__(self, y: np.ndarray, pencil: int | None = None):
        """Decompose the Hankel matrix of the real record ``y``."""
        self.y = np.asarray(y, dtype=float)
        k = self.y.size
        L = pencil if pencil is not None else k // 3
        if not 2 <= L < k - 1:
            raise ValueError(f"matrix pencil needs 2 <= L < len(y) - 1, got L {L} for {k} samples")
        self.pencil = L
        hankel = sliding_window_view(self.y, L + 1)
        # The right singular vectors are those of the small (L+1)x(L+1) Gram matrix: far cheaper than
        # the SVD of the tall Hankel matrix, and squaring the condition number costs nothing at the
        # few leading vectors kept.
        _, vectors = np.linalg.eigh(hankel.T @ hankel)
        self._vectors = vectors[:, ::-1]

    def poles(self, order: int) -> np.ndarray:
        """Return the ``order`` poles of the leading ``order``-dimensional signal subspace."""
        if not 1 <= order <= self.pencil:
            raise ValueError(f"matrix pencil order must be in [1, {self.pencil}], got {order}")
        signal = self._vectors[:, :order]
        first, last = signal[:-1], signal[1:]
        try:
            # The leading vectors are orthonormal, so first.T @ first is well conditioned and two
            # small solves cost a fraction of lstsq's SVD.
            return np.linalg.eigvals(np.linalg.solve(first.T @ first, first.T @ last))
        except np.linalg.LinAlgError:
            return np.linalg.eigvals(np.linalg.lstsq(first, last, rcond=None)[0])


def least_squares_amplitudes(y: np.ndarray, poles: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Return the amplitudes ``c`` of ``y[k] ~ Re(sum_m c[m] poles[m] ** k)`` and the residual.

    ``poles`` should hold conjugate pairs (or real poles), so the fit is real.
    """
    vandermonde = np.vander(poles, y.size, increasing=True).T
    adjoint = vandermonde.conj().T
    try:
        # normal equations: a handful of distinct poles, and a tenth of lstsq's cost
        amplitudes = np.linalg.solve(adjoint @ vandermonde, adjoint @ y)
    except np.linalg.LinAlgError:
        amplitudes = np.linalg.lstsq(vandermonde, y.astype(complex), rcond=None)[0]
    return amplitudes, y - (vandermonde @ amplitudes).real
