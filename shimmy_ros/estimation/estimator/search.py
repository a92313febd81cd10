"""The estimator's search for modes: peaks of Hann-windowed spectra of the buffer's last segments.

Method 4 of :mod:`shimmy_ros.estimation.estimator`: run when no mode is tracked, and every
``_SEARCH_EVERY`` refits while some are; the fit window then follows the modes found.
"""

from __future__ import annotations

import math
from functools import lru_cache

import numpy as np

from shimmy_ros.estimation.estimator.filters import _block_mean
from shimmy_ros.estimation.estimator.settings import EstimatorSettings

_MIN_SEARCH_POINTS = 32
_SEARCH_POINTS = 128  # a long search segment is block-averaged to about this many points
_SEARCH_RANGE = 1e-3  # a peak 30 dB below the segment's largest is left alone
_SEARCH_Q = 30.0  # peak over median power: white noise exceeds it in about 1e-9 of the bins
_SEARCH_EVERY = 8  # refits between two searches for new modes while modes are tracked


def _median(x: np.ndarray) -> float:
    """Return the median (upper median for an even count) of ``x``, without ``np.median``'s overhead."""
    k = x.size // 2
    return float(np.partition(x, k)[k])


@lru_cache(maxsize=32)
def _hann(n: int) -> np.ndarray:
    return np.hanning(n)


def spectral_peaks(
    wide: np.ndarray, settings: EstimatorSettings, fs_c: float, n_search: int, search_decimation: int
) -> tuple[list[float], float]:
    """Return the frequencies [Hz] of significant spectral peaks in ``wide``, and of the most prominent one.

    Segments of the buffer a factor 4 apart in length each look for peaks that have between 2
    and 8 periods in them: a mode counts where it dominates its last few periods, so a swept
    frequency's past does not come back as a mode, and a newly grown one is seen at once. Long
    segments are block-averaged first, to no less than twice the anti-alias edge: more would
    fold what lies above the band onto the segment's few periods (a 9 Hz tone showed up as a
    0.4 Hz peak).

    ``wide`` is the band-passed buffer at the decimated rate ``fs_c``, of which the last
    ``n_search`` samples are searched, block-averaged by at most ``search_decimation``.
    """
    s = settings
    n = min(wide.size, n_search)
    peaks: list[tuple[float, float]] = []
    best_q, best_f = 0.0, math.nan
    while n >= _MIN_SEARCH_POINTS:
        d = max(1, min(search_decimation, n // _SEARCH_POINTS))
        m = n // d
        seg = wide[wide.size - m * d :]
        if d > 1:
            seg = _block_mean(seg, d)
        nfft = max(1 << (m - 1).bit_length(), 256)  # zero-padded: enough bins in a short segment
        power = np.abs(np.fft.rfft(seg * _hann(m), nfft)) ** 2
        df = fs_c / d / nfft
        shorter = n // 4 >= _MIN_SEARCH_POINTS
        f_min = max(2.0 * fs_c / n, s.band_low_hz)
        f_max = min(8.0 * fs_c / n if shorter else s.band_high_hz, s.band_high_hz)
        lo = max(int(math.ceil(s.band_low_hz / df)), 1)
        hi = min(int(s.band_high_hz / df), power.size - 2)
        j = np.arange(max(int(math.ceil(f_min / df)), 1), min(int(f_max / df), power.size - 2) + 1)
        if hi - lo >= 4 and j.size:
            noise = max(_median(power[lo : hi + 1]), 1e-300)
            p = power[j]
            local = j[(p >= power[j - 1]) & (p > power[j + 1])]
            if local.size:
                top = float(power[local].max())
                # A window's sidelobes are peaks too: only peaks within 30 dB of the segment's
                # largest count, and of those only ones well clear of a stronger one.
                strong = local[(power[local] >= max(_SEARCH_Q * noise, _SEARCH_RANGE * top))]
                taken: list[int] = []
                for jj in strong[np.argsort(-power[strong])].tolist():
                    if all(abs(jj - t) >= 4 for t in taken):
                        taken.append(jj)
                if not taken:
                    taken = [int(local[np.argmax(power[local])])]
                for jj in taken:
                    q = float(power[jj]) / noise
                    a, b, c = (math.log(float(v) + 1e-300) for v in power[jj - 1 : jj + 2])
                    curvature = a - 2 * b + c
                    f = (jj + (0.5 * (a - c) / curvature if curvature < 0 else 0.0)) * df
                    if q >= _SEARCH_Q:
                        peaks.append((q, f))
                    if q > best_q:
                        best_q, best_f = q, f
        n //= 4
    kept: list[float] = []
    for _, f in sorted(peaks, reverse=True):
        if all(abs(f / g - 1) > 0.1 for g in kept):
            kept.append(f)
    return kept, best_f
