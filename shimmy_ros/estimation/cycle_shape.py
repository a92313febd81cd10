"""A cycle's half peak-to-peak from a band-limited reconstruction: the amplitude the maps state, de-noised.

The maps and the papers' bifurcation diagrams measure a cycle by half its peak-to-peak caster angle.
Taken from raw samples, noise peaks add to it (a 0.05 rad sinusoid at 20 dB SNR reads about 12 % too
large). Here one period of samples (any spacing) is fitted by least squares with a constant, the
fundamental at the estimated frequency and its harmonics; harmonics whose amplitude does not stand out
of the fit's residual noise are left out, and the half peak-to-peak of what remains is the amplitude.
A large trolley cycle near 90 degrees is nearly a square wave (takacs2005thesis ch. 4): its sharp
turns need tens of harmonics, so up to :data:`MAX_HARMONICS` are fitted where the sampling allows.
"""

from __future__ import annotations

import math

import numpy as np

__all__ = ["MAX_HARMONICS", "SIGNIFICANCE", "band_limited_half_range"]

MAX_HARMONICS = 80
# A harmonic is kept when its amplitude exceeds this many standard deviations of a coefficient under
# the residual noise: a noise-only harmonic passes with probability exp(-SIGNIFICANCE**2 / 2) = 4e-6
# (at 4, 3e-4: one 20 dB sinusoid in 200 then read more than 3 % high from a kept noise harmonic).
SIGNIFICANCE = 5.0


def band_limited_half_range(
    t_s: np.ndarray, x: np.ndarray, frequency_hz: float, max_harmonics: int = MAX_HARMONICS
) -> float:
    """Return half the peak-to-peak of the band-limited fit to samples ``x`` at times ``t_s`` [s].

    ``frequency_hz`` is the cycle's fundamental frequency [Hz]; the samples (non-finite ones ignored)
    should cover the period that ends at the last one. They are interpolated onto as many evenly
    spaced points of exactly that period, whose FFT gives the harmonics (least squares for a whole
    period, well under a millisecond for 700 samples). Up to ``max_harmonics`` are fitted, and no more
    than a third of the samples (the rest measure the noise). NaN when fewer than 8 finite samples or
    no positive frequency are given.
    """
    t = np.asarray(t_s, dtype=float)
    x = np.asarray(x, dtype=float)
    ok = np.isfinite(t) & np.isfinite(x)
    t, x = t[ok], x[ok]
    n = t.size
    if n < 8 or not (math.isfinite(frequency_hz) and frequency_hz > 0):
        return math.nan
    order_t = np.argsort(t, kind="stable")
    t, x = t[order_t], x[order_t]
    period = 1.0 / frequency_hz
    points = n
    grid = t[-1] - period + period * (np.arange(1, points + 1) / points)
    even = np.interp(grid, t, x)
    spectrum = np.fft.rfft(even - float(np.mean(even)))
    order = max(1, min(max_harmonics, (points - 1) // 3, spectrum.size - 2))
    spectrum[order + 1 :] = 0.0
    spectrum[0] = 0.0
    coef = np.abs(spectrum[1 : order + 1]) * (2.0 / points)  # amplitude of each harmonic [rad]
    # The noise per sample from what the fitted harmonics leave at the samples themselves (the
    # interpolation smooths it), and so a coefficient's spread.
    fitted = np.interp(t, grid, np.fft.irfft(spectrum, points), period=period)
    residual = x - float(np.mean(even)) - fitted
    coef_sd = math.sqrt(2.0 * float(residual @ residual) / max(1, n - 2 * order - 1) / n)
    keep = coef > SIGNIFICANCE * coef_sd
    keep[0] = True  # the fundamental is the cycle
    spectrum[1 : order + 1][~keep] = 0.0
    return 0.5 * float(np.ptp(np.fft.irfft(spectrum, points)))
