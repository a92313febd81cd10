"""The estimator's modes: the fit window, the matrix pencil's poles sorted into modes, their validity.

Method 3 of :mod:`shimmy_ros.estimation.estimator` and its validity rules: the window of a few
periods of the slowest mode, block-mean decimated; the in-band oscillating poles, the spare poles
that split a mode dropped a dimension pair at a time; the transients kept in the refit
(:mod:`.refit`); which modes are valid.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from shimmy_ros.estimation.estimator.settings import EstimatorSettings
from shimmy_ros.estimation.pencil import MatrixPencil, least_squares_amplitudes

_ORDER = 6  # poles: two modes plus two spare for filter transients and noise
_MIN_POINTS = 32  # fewer window points make the pencil's noise subspace too thin
_MAX_POINTS = 120  # caps one fit's cost when the two modes are far apart...
_HARD_MAX_POINTS = 200  # ...unless that would alias the faster one
_MAX_PENCIL = 24  # larger Gram matrices cost a cube, and from about 28 OpenBLAS threads them
_MIN_WINDOW_PERIODS = 1.5  # a mode with fewer periods in the window is not resolved
_MIN_SEPARATION_CYCLES = 1.0  # two modes need a frequency difference of this many cycles per window


@dataclass(frozen=True)
class _Mode:
    frequency_hz: float
    amplitude: float
    growth_rate_1_s: float
    growth_rate_std_1_s: float
    damping_ratio: float
    snr: float
    valid: bool


def _distinct(a: _Mode, b: _Mode) -> bool:
    """Tell whether two modes are two motions: apart in frequency and neither a harmonic of the other."""
    ratio = max(a.frequency_hz, b.frequency_hz) / min(a.frequency_hz, b.frequency_hz)
    return ratio > 1.1 and all(abs(ratio - h) > 0.03 * h for h in (2, 3, 4, 5))


def fit_window(freqs: list[float], n_avail: int, fs_c: float, settings: EstimatorSettings) -> tuple[int, int]:
    """Return the decimation and the number of points of the window for modes at ``freqs``."""
    s = settings
    f_lo, f_hi = min(freqs), max(freqs)
    d1 = max(1, int(fs_c // (s.points_per_period * f_hi)))
    n_win = max(int(round(s.window_periods / f_lo * fs_c)), _MIN_POINTS * d1)
    n_win = min(n_win, n_avail)
    if n_win // d1 > _MAX_POINTS:
        # too many points: fewer per period of the fastest mode, down to a safe margin to aliasing
        d1 = min(int(math.ceil(n_win / _MAX_POINTS)), max(1, int(fs_c // (3.0 * f_hi))))
        n_win = min(n_win, _HARD_MAX_POINTS * d1)
    if n_win // d1 < _MIN_POINTS:
        d1 = max(1, n_win // _MIN_POINTS)
    return d1, n_win // d1


class _ModeSelection:
    """The modes of one window from the pencil's poles (state: the estimator's; refit: :class:`._Refit`)."""

    def _modes(self, pencil: MatrixPencil, d1: int, t_seen: float) -> list[_Mode]:
        """Return the oscillatory modes of the window (up to two), largest amplitude first."""
        st = self.settings
        y = pencil.y
        k = y.size
        fs_fit = self._fs_c / d1
        window_s = k * d1 / self._fs_c
        order = min(_ORDER, pencil.pencil)
        if not np.any(y):
            return []
        while True:
            z = pencil.poles(order)
            # a pole at 0 (a subspace with nothing in it) is no mode, nor one growing e^50 within the
            # window (it fits an edge, and its powers overflow the least-squares fits)
            z = z[np.isfinite(z) & (np.abs(z) > 1e-6)]
            z = z[np.log(np.abs(z)) * k < 50.0]
            if z.size == 0:
                return []
            # complex: all-real eigenvalues come back as floats, and a negative one (the Nyquist
            # frequency) has no real log
            s = np.log(z.astype(complex)) * fs_fit
            f = np.abs(s.imag) / (2 * math.pi)
            zeta = -s.real / np.maximum(np.abs(s), 1e-300)
            mag = np.abs(z)
            amplitudes, _ = least_squares_amplitudes(y, z)
            # ranking only: the chain's gain is near 1 in the band
            rough = 2.0 * np.abs(amplitudes) * mag ** (0.5 * (k - 1))
            # both poles of an in-band pair count as oscillating, the upper one carries the mode
            real = np.abs(z.imag) <= 1e-9 * mag
            in_band = (f >= 0.95 * st.band_low_hz) & (f <= 1.05 * st.band_high_hz)
            # growing faster than max_damping_ratio is no oscillation either: a kick's onset, and
            # such poles overflow the refit's energy sums (|z| ** k)
            oscillating = ~real & (np.abs(zeta) <= st.max_damping_ratio) & in_band
            ranked = [int(i) for i in np.argsort(-rough) if oscillating[i] and z[i].imag > 0]
            if not ranked:
                return []
            # Spare poles closer to the mode than the window resolves split it (noise, or a
            # frequency drifting within the window): they take from its amplitude and bend its
            # frequency and growth rate, so the subspace drops a dimension pair until none does.
            f0 = f[ranked[0]]
            near = (np.abs(f - f0) * window_s < _MIN_SEPARATION_CYCLES) & ~real & (z.imag > 0)
            if np.count_nonzero(near) <= 1 or order <= 2:
                break
            order -= 2
        chosen = (
            ranked[:1] + [i for i in ranked[1:] if abs(f[i] - f0) * window_s >= _MIN_SEPARATION_CYCLES][:1]
        )
        # Transients (real, slow or heavily damped poles: the filters' start-up, a drift) stay in
        # the refit; poles above the band stay out, with the noise they fit (see _refit).
        transients = np.flatnonzero(
            ~oscillating & (real | (np.abs(zeta) > st.max_damping_ratio) | (f < st.band_low_hz))
        )
        known = z[transients]
        if t_seen < self._high_settle_s:
            own = np.exp(self._high_poles * d1 / self._fs_c)
            known = np.concatenate((own, [p for p in known if np.min(np.abs(p - own)) > 0.05 * abs(p)]))
        zl = z.tolist()
        snr, std, amplitude, frequency = self._refit(y, [zl[i] for i in chosen], known, d1)
        # An in-band pole too damped or growing too fast to oscillate, larger at the window's end
        # than every mode, is the motion: a kick's onset, or what a damper leaves of a stopped cycle
        # (0.01 rad left at 1 Hz read as a valid 4e-4 rad mode at 3.5 Hz, the faster one's ripple).
        heavy = ~real & ~oscillating & in_band & (z.imag > 0)
        ends = 2.0 * np.abs(amplitudes[heavy]) * mag[heavy] ** (k - 1)
        moving = bool(ends.size) and float(ends.max()) >= max(amplitude)
        modes = []
        for j in sorted(range(len(chosen)), key=lambda j: -amplitude[j]):
            i = chosen[j]
            valid = bool(
                not moving
                and amplitude[j] >= st.noise_floor
                and snr[j] >= self._snr_min
                and t_seen * f[i] >= st.min_periods
                and window_s * f[i] >= _MIN_WINDOW_PERIODS
            )
            modes.append(
                _Mode(
                    float(frequency[j]),
                    float(amplitude[j]),
                    float(s[i].real),
                    float(std[j]),
                    float(zeta[i]),
                    float(snr[j]),
                    valid,
                )
            )
        return modes
