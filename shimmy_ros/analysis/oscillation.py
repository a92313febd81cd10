"""Steady oscillation measures of a sampled signal: amplitude and dominant frequency."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

# Below this a run's steady motion has no frequency: what is left is the tail of a decay or roundoff.
# Relative [1] to the signal's largest magnitude over the run: a millionth of it is far below the cycles
# the maps tell apart (micro-shimmy is below 5e-3 rad, 3e-3 of the trolley's 1.5 rad cycle) and ten
# orders above the integrator's roundoff (1e-16 relative).
NOISE_FLOOR_RELATIVE = 1e-6
# Absolute, in the signal's SI unit (rad for a caster angle, m for a displacement): for a run that starts
# at rest, where the relative floor is 0; dominant_frequency's ``settled_below``.
NOISE_FLOOR_ABSOLUTE = 1e-9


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
    NaN when that peak is the lowest bin: the window holds no cycle (a monotonic decay or drift),
    and the bin's frequency would only be the inverse of the window's length.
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
    peak = 1 + int(np.argmax(spectrum[1:]))
    return float("nan") if peak == 1 else float(freqs[peak])


@dataclass(frozen=True)
class SteadyOscillation:
    """The steady motion of a run: amplitude [signal unit], frequency [Hz] and why it has none.

    ``frequency_hz`` is NaN where ``no_frequency`` says why: ``"below_noise_floor"`` (``amplitude``
    under ``noise_floor`` [signal unit], :func:`noise_floor`) or ``"no_cycle"`` (the tail holds no
    cycle: a decay or drift without oscillation); None where it was measured.
    """

    amplitude: float
    frequency_hz: float
    noise_floor: float
    no_frequency: str | None


def noise_floor(signal: np.ndarray) -> float:
    """Return the amplitude [signal unit] below which a run's motion has no frequency.

    The larger of :data:`NOISE_FLOOR_ABSOLUTE` and :data:`NOISE_FLOOR_RELATIVE` times the signal's
    largest finite magnitude over the run.
    """
    signal = np.asarray(signal, dtype=float)
    finite = signal[np.isfinite(signal)]
    peak = float(np.max(np.abs(finite))) if finite.size else 0.0
    return max(NOISE_FLOOR_ABSOLUTE, NOISE_FLOOR_RELATIVE * peak)


def steady_oscillation(t: np.ndarray, signal: np.ndarray) -> SteadyOscillation:
    """Return the steady amplitude and frequency of a run, the frequency NaN where there is none."""
    amplitude = steady_amplitude(signal)
    floor = noise_floor(signal)
    if amplitude < floor:
        return SteadyOscillation(amplitude, float("nan"), floor, "below_noise_floor")
    frequency = dominant_frequency(t, signal)
    return SteadyOscillation(amplitude, frequency, floor, None if frequency > 0 else "no_cycle")
