"""The estimator's refit: the modes' amplitudes by least squares, their SNR and growth-rate scatter.

Method 3 of :mod:`shimmy_ros.estimation.estimator`, its second half: the amplitudes refitted on the
modes and transients alone, divided by the chain's response; a mode whose growth rate is not
significant refitted as steady, its frequency refined to the least-squares (maximum-likelihood)
value.
"""

from __future__ import annotations

import cmath
import math
from functools import lru_cache

import numpy as np
from scipy import special

from shimmy_ros.estimation.estimator.filters import _block_mean
from shimmy_ros.estimation.pencil import least_squares_amplitudes

_PENCIL_EFFICIENCY = 2.0  # growth-rate scatter over the Cramer-Rao bound, measured at 2-25 Hz: 1.9-2.2


@lru_cache(maxsize=256)
def _significant(dof: int) -> float:
    """Return the two-sided 99.9 % quantile of Student's t with ``dof`` degrees of freedom (3.3 for many)."""
    return float(special.stdtrit(dof, 0.9995))


class _Refit:
    """The least-squares refit of a window's modes (state: the estimator's; gains: :class:`._FilterChain`)."""

    def _refit(self, y: np.ndarray, modes: list[complex], transients: np.ndarray, d1: int):
        """Return SNR, growth-rate standard deviation [1/s] and amplitude now of the poles ``modes``.

        Amplitudes are refitted by least squares on the chosen modes and the transients alone,
        which attains the Cramer-Rao bound (the pencil's own are 1.3 times noisier, as poles that
        fit noise near a mode take from it), and what that leaves is the noise. Per-mode values
        are plain Python: for one or two modes, numpy's per-call cost would dominate.
        """
        k = y.size
        fs_fit = self._fs_c / d1
        m = len(modes)
        poles = np.concatenate((modes, np.conj(modes), transients))
        c, residual = least_squares_amplitudes(y, poles)
        # The input's noise density from the residual, block-averaged down to a rate at which the
        # noise the anti-alias filter left is white: oversampled coloured noise looks smaller per
        # sample than its density at the mode says (the SNR came out 3 dB too high at 25 Hz).
        d_w = max(1, int(fs_fit / (2.5 * self._f_alias)))
        k_w = k // d_w
        r_w = _block_mean(residual[k - k_w * d_w :], d_w) if d_w > 1 else residual
        dof = max(k_w - 2 * poles.size, 1)
        density = max(float(r_w @ r_w) / dof / self._noise_bandwidth(d1 * d_w), 1e-300)
        # The amplitude now is the mode's at the window's end, refitted as a steady mode unless its
        # growth rate is significant (a likelihood-ratio choice between the two models): at 3
        # periods of 25 Hz and 20 dB the rate's own noise, carried over half a window, made the
        # amplitude 1.5 times noisier than the Cramer-Rao bound. The noise comes from few degrees
        # of freedom in a short window, hence Student's t rather than the normal quantile.
        limit = _significant(dof)
        snr, std, s_now, gains = [], [], [], []
        for j, zj in enumerate(modes):
            sj = cmath.log(zj) * fs_fit
            gain = self._gain(sj, d1)
            r2 = abs(zj) ** 2
            sums = (1.0 - r2**k) / (1.0 - r2) if abs(r2 - 1.0) > 1e-9 else float(k)
            # matched-filter SNR: twice the mode's input-referred energy [unit^2 s] over the density
            snr_j = 4.0 * abs(complex(c[j])) ** 2 * sums / (gain**2 * fs_fit * density)
            std_j = _PENCIL_EFFICIENCY * math.sqrt(6.0 / max(snr_j, 1e-300)) * fs_fit / k
            snr.append(snr_j)
            std.append(std_j)
            steady = abs(sj.real) <= limit * std_j
            s_now.append(1j * sj.imag if steady else sj)
            gains.append(self._gain(1j * sj.imag, d1) if steady else gain)
        now = [cmath.exp(sj / fs_fit) for sj in s_now]
        poles[: 2 * m] = np.concatenate((now, np.conj(now)))
        if s_now[0].real == 0.0:
            # A steady first mode: its frequency by maximum likelihood (least squares), one
            # parabolic step from the pencil's, which has 1.5 times the bound's scatter; the
            # amplitudes are those at the pencil's frequency (a second-order difference).
            w, c = refine_steady(y, s_now[0].imag / fs_fit, poles, m)
            s_now[0] = 1j * w * fs_fit
            gains[0] = self._gain(s_now[0], d1)
        elif s_now != [cmath.log(zj) * fs_fit for zj in modes]:
            c, _ = least_squares_amplitudes(y, poles)
        amplitude = [2.0 * abs(complex(c[j])) * abs(now[j]) ** (k - 1) / gains[j] for j in range(m)]
        frequency = [sj.imag / (2 * math.pi) for sj in s_now]
        return snr, std, amplitude, frequency


def refine_steady(y: np.ndarray, w: float, poles: np.ndarray, m: int) -> tuple[float, np.ndarray]:
    """Return the frequency [rad/sample] near ``w`` of the steady first mode that best fits ``y``.

    ``poles`` holds ``m`` modes, their conjugates and the transients; the first mode's pair is
    varied. The residual of the least-squares fit is quadratic in its frequency near the
    minimum: three residuals a tenth of a bin apart place the minimum by a parabola. Returns
    the amplitudes at ``w`` too.
    """
    step = 0.1 / y.size
    trial = poles.copy()
    r = []
    for wj in (w - step, w + step, w):
        z = cmath.exp(1j * wj)
        trial[0], trial[m] = z, z.conjugate()
        c, residual = least_squares_amplitudes(y, trial)
        r.append(float(residual @ residual))
    below, above, centre = r
    curvature = below - 2.0 * centre + above
    if curvature <= 0.0:
        return w, c
    shift = 0.5 * step * (below - above) / curvature
    return (w + shift if abs(shift) <= 2.0 * step else w), c
