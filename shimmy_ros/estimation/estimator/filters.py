"""The estimator's filter chain: second-order sections with state, and the chain's response.

Method 2 of :mod:`shimmy_ros.estimation.estimator`: the anti-alias low-pass at the input rate, the
block-mean decimation, then the high-pass and, for the RMS, the band's low-pass at the decimated
rate. The chain's responses at complex frequencies divide the fitted amplitudes (exact for growing
and decaying modes too) and turn the fit's residual into the input's noise density.
"""

from __future__ import annotations

import cmath

import numpy as np
from scipy import signal

from shimmy_ros.estimation.estimator.settings import EstimatorSettings

_SAMPLES_PER_BAND_PERIOD = 16  # decimated rate per period of band_high


def _block_mean(x: np.ndarray, d: int) -> np.ndarray:
    """Return the means of consecutive blocks of ``d`` samples (``x.size`` a multiple of ``d``)."""
    return np.add.reduce(x.reshape(-1, d), axis=1) * (1.0 / d)


class _Sections:
    """Second-order sections with their state, filtering block by block.

    ``lfilter`` per section, not ``sosfilt``: the same direct form II transposed and state, at a
    tenth of the call overhead, which dominates for the few samples of one refit.
    """

    def __init__(self, sos: np.ndarray):
        self.sos = sos
        self._b = [row[:3].copy() for row in sos]
        self._a = [row[3:].copy() for row in sos]
        # plain floats for response(): numpy scalars make complex arithmetic ten times slower
        self._coefficients = [tuple(float(v) for v in row) for row in sos]
        self._zi_unit = signal.sosfilt_zi(sos)
        self.zi = self._zi_unit.copy()

    def settle(self, x: float) -> None:
        """Set the state to the steady state of a constant input ``x``."""
        self.zi = self._zi_unit * x

    def filter(self, x: np.ndarray) -> np.ndarray:
        for j, (b, a) in enumerate(zip(self._b, self._a, strict=True)):
            x, self.zi[j] = signal.lfilter(b, a, x, zi=self.zi[j])
        return x

    def response(self, z: complex) -> complex:
        """Return the transfer function at the complex point ``z``."""
        zi = 1.0 / z
        h = 1.0 + 0j
        for b0, b1, b2, a0, a1, a2 in self._coefficients:
            h *= (b0 + zi * (b1 + zi * b2)) / (a0 + zi * (a1 + zi * a2))
        return h


def _mean_at(z: complex, n: int) -> complex:
    """Return the response of the mean of the last ``n`` samples at the complex point ``z``."""
    if n == 1:
        return 1.0 + 0j
    zi = 1.0 / z
    return (1.0 - zi**n) / (n * (1.0 - zi))


def _sos_response(sos: np.ndarray, z: np.ndarray) -> np.ndarray:
    """Return the transfer function of second-order sections at the (complex) points ``z``."""
    zi = 1.0 / z[..., np.newaxis]
    num = sos[:, 0] + zi * (sos[:, 1] + zi * sos[:, 2])
    den = sos[:, 3] + zi * (sos[:, 4] + zi * sos[:, 5])
    return np.prod(num / den, axis=-1)


def _mean_response(z: np.ndarray, n: int) -> np.ndarray:
    """Return the response of the mean of the last ``n`` samples at ``z``."""
    if n == 1:
        return np.ones_like(z)
    zi = 1.0 / z
    return (1.0 - zi**n) / (n * (1.0 - zi))


class _FilterChain:
    """The estimator's filters (:meth:`_design_filters`) and the chain's response to the fit's samples."""

    def _design_filters(self, s: EstimatorSettings) -> None:
        """Design the filters and the decimation for the settings ``s``."""
        self._fs = float(s.sample_rate_hz)
        self._decimation = max(1, int(self._fs // (_SAMPLES_PER_BAND_PERIOD * s.band_high_hz)))
        self._fs_c = self._fs / self._decimation
        # The anti-alias low-pass sits an octave above the band so that its start-up transient dies
        # within a period of the band's top; the band's own low-pass edge is applied for the RMS only.
        self._f_alias = f_alias = min(2.0 * s.band_high_hz, 0.45 * self._fs)
        self._alias = _Sections(signal.butter(4, f_alias, btype="low", fs=self._fs, output="sos"))
        self._high = _Sections(signal.butter(2, s.band_low_hz, btype="high", fs=self._fs_c, output="sos"))
        self._band = _Sections(signal.butter(4, s.band_high_hz, btype="low", fs=self._fs_c, output="sos"))
        # The high-pass filter's start-up transient lasts about 1 / band_low_hz: its known poles
        # [1/s] join the fit's transients while it lasts.
        self._high_poles = np.log(signal.sos2zpk(self._high.sos)[1]) * self._fs_c
        self._high_settle_s = 7.0 / float(np.min(np.abs(self._high_poles.real)))
        self._bandwidths: dict[int, float] = {}

    def _chain(self, s: np.ndarray, d1: int) -> np.ndarray:
        """Return the response of the filter chain (to the fit's samples) at complex frequencies s [1/s]."""
        z = np.exp(s / self._fs)
        zc = np.exp(s / self._fs_c)
        return (
            _sos_response(self._alias.sos, z)
            * _mean_response(z, self._decimation)
            * _sos_response(self._high.sos, zc)
            * _mean_response(zc, d1)
        )

    def _response(self, sk: complex, d1: int) -> complex:
        """Return :meth:`_chain` at one point in plain Python (for a few points numpy costs more)."""
        z = cmath.exp(sk / self._fs)
        zc = cmath.exp(sk / self._fs_c)
        return (
            self._alias.response(z)
            * _mean_at(z, self._decimation)
            * self._high.response(zc)
            * _mean_at(zc, d1)
        )

    def _gain(self, sk: complex, d1: int) -> float:
        """Return the chain's gain at the complex frequency ``sk`` [1/s]."""
        return abs(self._response(sk, d1))

    def _noise_bandwidth(self, d1: int) -> float:
        """Return the integral [Hz] of the chain's squared gain (decimating by ``d1``) to half the input rate.

        It converts the variance per sample of the chain's output into the input's one-sided noise
        density, white input noise assumed, whatever the filters and the decimation did to it.
        """
        if d1 not in self._bandwidths:
            f = np.linspace(0.0, 0.5 * self._fs, 2049)[1:]
            gain2 = np.abs(self._chain(2j * np.pi * f, d1)) ** 2
            self._bandwidths[d1] = float(np.sum(gain2) * (f[1] - f[0]))
        return self._bandwidths[d1]
