"""Steady oscillation measures of a sampled signal: amplitude and dominant frequency."""

from __future__ import annotations

import numpy as np


def steady_amplitude(signal: np.ndarray, tail_fraction: float = 0.25) -> float:
    """Return half the peak-to-peak value of the last ``tail_fraction`` of ``signal``.

    For a settled signal this tends to 0; for a limit cycle it is the cycle's amplitude
    about its mean.
    """
    signal = np.asarray(signal, dtype=float)
    if signal.size == 0:
        return 0.0
    tail = signal[int((1.0 - tail_fraction) * signal.size) :]
    return 0.5 * float(np.max(tail) - np.min(tail))


def dominant_frequency(
    t: np.ndarray, signal: np.ndarray, tail_fraction: float = 0.5, settled_below: float = 1e-9
) -> float:
    """Return the dominant frequency [Hz] of the last ``tail_fraction`` of ``signal`` (0 if settled).

    Uses the mean period between upward mean crossings (exact for periodic signals,
    unlike an FFT bin), falling back to the FFT peak when fewer than two crossings exist.
    """
    t = np.asarray(t, dtype=float)
    signal = np.asarray(signal, dtype=float)
    start = int((1.0 - tail_fraction) * signal.size)
    t, y = t[start:], signal[start:]
    if y.size < 4 or 0.5 * (np.max(y) - np.min(y)) <= settled_below:
        return 0.0
    y = y - np.mean(y)
    up = np.nonzero((y[:-1] < 0) & (y[1:] >= 0))[0]
    if up.size >= 3:
        # Linear interpolation of the crossing instants removes the sampling quantisation.
        tc = t[up] - y[up] * (t[up + 1] - t[up]) / (y[up + 1] - y[up])
        return float((up.size - 1) / (tc[-1] - tc[0]))
    spectrum = np.abs(np.fft.rfft(y * np.hanning(y.size)))
    freqs = np.fft.rfftfreq(y.size, d=float(np.mean(np.diff(t))))
    return float(freqs[1 + np.argmax(spectrum[1:])])
