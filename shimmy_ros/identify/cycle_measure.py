"""A settled cycle in a kick response: its half peak-to-peak amplitude and frequency, with std devs.

The treadmill test of beregi2019brush (sect. 2) watches a hard kick grow, or fall, onto the stable
cycle of a bistable wheel; the maps state that cycle by its half peak-to-peak caster angle
(:mod:`shimmy_ros.maps.compute`), and so does this. The last periods of the response (up to
:data:`TAIL_PERIODS`) are cut into whole periods ending at its last sample; each period's amplitude is
the half peak-to-peak of its band-limited fit
(:func:`~shimmy_ros.estimation.cycle_shape.band_limited_half_range`: raw noisy samples read a 20 dB
cycle about 12 % large). The response has settled when those
amplitudes change by at most :data:`SETTLED_CHANGE` (1 %) per period and their trend is lost in their
scatter (below three of its std devs) or below :data:`STEADY_CHANGE` (0.1 %) per period: a weakly
damped mode losing 0.7 % a period over many periods is a decay, not a cycle, and a cycle still
approached at 0.5 % a period would read off its final amplitude by several times that.

The frequency and the amplitude come from one Fourier series (constant, the fundamental and its
harmonics up to :data:`MAX_HARMONICS`, at most a sixth of the samples per period) fitted to the whole
tail by nonlinear least squares in the frequency, from the tail's spectral peak; the frequency's std
dev from the fit's Jacobian and residual variance (Gauss-Newton ``s^2 inv(J^T J)``, right for white
noise: over 24 noise draws of the trolley's cycles at 20 dB its scatter was 0.85-1.0 times it). The
amplitude is the half peak-to-peak of the series, harmonics that do not stand out of their noise
(:data:`~shimmy_ros.estimation.cycle_shape.SIGNIFICANCE` std devs) left out, less its bias: a
nearly flat-topped cycle's extremes rise with the noise left in the coefficients (+0.010 to +0.014
rad, two std devs, on the trolley's 1.2-1.3 rad cycles), estimated from draws of the coefficients
from their covariance (a parametric bootstrap); its std dev is the scatter of that corrected value
over the draws (a double bootstrap, as the correction's own noise is most of it) or, where larger,
the periods' scatter over the square root of their number (cycle-to-cycle wander). Over the same
draws the amplitude's error was +0.4 and +0.7 std devs on average, scattering 1.0-1.3 times its
std dev. A trend the scatter does not explain adds itself times the periods measured. The frequency
needs the same care: the trolley's cycle at 5 m/s (multiplier 0.93 a period) 16 s after a start at
1.1 rad still ran 0.02 % fast, four of its std devs at 20 dB, while its amplitude changed by 2e-5 a
period; so the frequency's std dev takes in the change between the tail's halves where it is
larger than their noise can explain, and is never below :data:`FREQUENCY_FLOOR` of it (a recording
should hold the cycle for tens of periods).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.optimize import least_squares

from shimmy_ros.estimation.cycle_shape import SIGNIFICANCE, band_limited_half_range
from shimmy_ros.identify.responses import dominant_frequency_hz

__all__ = ["FREQUENCY_FLOOR", "CycleMeasurement", "measure_cycle", "MIN_PERIODS", "TAIL_PERIODS"]

TAIL_PERIODS = 12
MIN_PERIODS = 4  # fewer whole periods hold no trend to judge the settling by
MAX_HARMONICS = 80  # as the cycle_shape fit: a large trolley cycle has sharp turns
SETTLED_CHANGE = 0.01  # relative change per period: above it the response still grows or decays
STEADY_CHANGE = 1e-3  # relative change per period accepted even where the scatter is smaller
_TREND_STDS = 3.0
_DRAWS = 64
_OUTER = 32  # draws whose corrected amplitude gives the std dev
_SEED = 26  # the bootstrap's draws: the same data measure the same
_GRID = 1024  # points of one period the fitted series' extremes are found on
# Relative std dev below which a cycle's frequency is not trusted: a cycle still approached runs off
# its final frequency with no trend the tail shows (the trolley's isola cycle at 4 m/s, 24 s after a
# 120 rad/s hit: 0.026 % fast while its amplitude was within 0.7 % and steady to 0.1 % a period).
FREQUENCY_FLOOR = 5e-4
_NOISE_MARGIN = 5.0  # the cycle's amplitude over the noise's std dev: a smaller one is not measured


@dataclass(frozen=True)
class CycleMeasurement:
    """A settled cycle: half peak-to-peak [rad] and frequency [Hz] with std devs, over ``periods``."""

    amplitude_rad: float
    amplitude_std_rad: float
    frequency_hz: float
    frequency_std_hz: float
    periods: int
    start_s: float  # of the periods measured, on the response's clock
    change_per_period: float  # the amplitudes' relative trend

    def as_dict(self) -> dict:
        """Return a JSON-friendly description."""
        return {
            "amplitude_rad": self.amplitude_rad,
            "amplitude_std_rad": self.amplitude_std_rad,
            "frequency_hz": self.frequency_hz,
            "frequency_std_hz": self.frequency_std_hz,
            "periods": self.periods,
            "start_s": self.start_s,
            "change_per_period": self.change_per_period,
        }


def _fourier_fit(t: np.ndarray, y: np.ndarray, f0: float, harmonics: int, rng: np.random.Generator):
    """Return (frequency, its std dev [Hz], amplitude, its std dev [rad]) of one Fourier series fit.

    The amplitude is the half peak-to-peak of the fitted series, less its bias: the noise left in the
    coefficients raises the peaks of a flat-topped cycle (the extreme of a noisy plateau), by a few
    std devs on the trolley's 1 rad cycles at 20 dB. The bias and the std dev are those of
    :data:`_DRAWS` draws of the coefficients from their covariance (a parametric bootstrap).
    """
    tau = t - t[0]
    orders = np.arange(1, harmonics + 1)

    def basis(times: np.ndarray, omega: float) -> np.ndarray:
        phase = np.outer(times, orders * omega)
        return np.column_stack((np.ones_like(times), np.cos(phase), np.sin(phase)))

    omega0 = 2.0 * math.pi * f0
    coef0, *_ = np.linalg.lstsq(basis(tau, omega0), y, rcond=None)

    def residual(p: np.ndarray) -> np.ndarray:
        return basis(tau, p[0]) @ p[1:] - y

    def jacobian(p: np.ndarray) -> np.ndarray:
        omega, c = p[0], p[1:]
        phase = np.outer(tau, orders * omega)
        a, b = c[1 : harmonics + 1], c[harmonics + 1 :]
        rate = tau[:, None] * orders
        d_omega = (rate * (np.cos(phase) * b - np.sin(phase) * a)).sum(axis=1)
        return np.column_stack((d_omega, basis(tau, omega)))

    fit = least_squares(residual, np.concatenate(([omega0], coef0)), jac=jacobian, method="lm", x_scale="jac")
    dof = max(1, y.size - fit.x.size)
    variance = float(fit.fun @ fit.fun) / dof
    try:
        cov = np.linalg.inv(fit.jac.T @ fit.jac) * variance
    except np.linalg.LinAlgError:
        return math.nan, math.nan, math.nan, math.nan
    omega = float(fit.x[0])
    coef, cov_c = fit.x[1:], cov[1:, 1:]
    # harmonics that do not stand out of their noise only add ripple to the extremes
    sd = np.sqrt(np.maximum(np.diag(cov_c), 0.0))
    magnitude = np.hypot(coef[1 : harmonics + 1], coef[harmonics + 1 :])
    noise = np.hypot(sd[1 : harmonics + 1], sd[harmonics + 1 :]) / math.sqrt(2.0)
    kept = magnitude > SIGNIFICANCE * noise
    kept[0] = True
    columns = np.concatenate(([True], kept, kept))
    grid = basis(np.linspace(0.0, 2.0 * math.pi / omega, _GRID, endpoint=False), omega)[:, columns]
    mean, cov_kept = coef[columns], cov_c[np.ix_(columns, columns)]
    lower = np.linalg.cholesky(cov_kept + 1e-300 * np.eye(mean.size))
    shifts = rng.standard_normal((_DRAWS, mean.size)) @ lower.T  # one set for both levels

    def corrected(centres: np.ndarray) -> np.ndarray:
        # The extremes' bias grows with the noise: draws about a noisy fit, noisy twice over, are
        # biased sqrt(2) times as much as the fit, so their excess is (sqrt(2) - 1) times its bias.
        own = 0.5 * np.ptp(centres @ grid.T, axis=-1)
        drawn = 0.5 * np.ptp((centres[:, None, :] + shifts[None, :, :]) @ grid.T, axis=-1)
        return own - (drawn.mean(axis=1) - own) / (math.sqrt(2.0) - 1.0)

    # The correction's own scatter is most of the estimate's: its std dev from the corrected values
    # of the draws themselves (a double bootstrap), not from the draws' spread alone.
    estimate = float(corrected(mean[None, :])[0])
    spread = float(np.std(corrected(mean[None, :] + shifts[:_OUTER]), ddof=1))
    return omega / (2.0 * math.pi), math.sqrt(max(float(cov[0, 0]), 0.0)) / (2.0 * math.pi), estimate, spread


def _frequency_drift(t: np.ndarray, y: np.ndarray, edges: np.ndarray, f0: float, harmonics: int) -> float:
    """Return the change of frequency [Hz] between the tail's halves where it exceeds their noise, else 0.

    A cycle still approached runs off its final frequency by about that change (the trolley's at 5 m/s
    16 s after its start: 0.02 %, four std devs of the whole tail's fit); added to the std dev, it
    widens the fit's interval instead of letting an unsettled frequency pin a parameter.
    """
    middle = edges[(edges.size - 1) // 2]
    halves = [(t > edges[0]) & (t <= middle), t > middle]
    fits = [_fourier_fit(t[h], y[h], f0, harmonics, np.random.default_rng(_SEED))[:2] for h in halves]
    (f1, s1), (f2, s2) = fits
    change = abs(f2 - f1)
    if not math.isfinite(change):
        return 0.0
    return change if change > _TREND_STDS * math.hypot(s1, s2) else 0.0


def measure_cycle(
    t_s: np.ndarray, angle_rad: np.ndarray, frequency_hz: float, noise_std_rad: float = 0.0
) -> CycleMeasurement | None:
    """Return the cycle the response settled on at its end (module docstring), None if it did not.

    ``t_s`` [s] and ``angle_rad`` are the response's samples, ``frequency_hz`` a first guess (the
    spectral peak), ``noise_std_rad`` the sensor noise's std dev (a cycle must stand out of it).
    """
    t = np.asarray(t_s, dtype=float)
    y = np.asarray(angle_rad, dtype=float)
    if t.size < 16 or not (math.isfinite(frequency_hz) and frequency_hz > 0):
        return None
    start = max(t[0], t[-1] - (TAIL_PERIODS + 1) / frequency_hz)
    tail = t >= start
    offset = float(np.median(y[tail]))
    fs = (t.size - 1) / (t[-1] - t[0])
    f0 = dominant_frequency_hz(y[tail] - offset, fs, 0.5 * frequency_hz, 2.0 * frequency_hz)
    if not math.isfinite(f0):
        return None
    n_periods = min(TAIL_PERIODS, int((t[-1] - t[0]) * f0))
    if n_periods < MIN_PERIODS:
        return None
    period = 1.0 / f0
    edges = t[-1] - period * np.arange(n_periods, -1, -1)
    amplitudes = []
    for lo, hi in zip(edges[:-1], edges[1:], strict=True):
        inside = (t > lo) & (t <= hi)
        amplitudes.append(band_limited_half_range(t[inside], y[inside], f0))
    a = np.array(amplitudes)
    if not np.all(np.isfinite(a)) or not a.mean() > _NOISE_MARGIN * noise_std_rad:
        return None
    index = np.arange(a.size, dtype=float)
    slope, intercept = np.polyfit(index, a, 1)
    fitted = intercept + slope * index
    spread = math.sqrt(float(np.sum((a - fitted) ** 2)) / max(1, a.size - 2))
    slope_std = spread / math.sqrt(float(np.sum((index - index.mean()) ** 2)))
    mean = float(a.mean())
    change = float(slope) / mean
    steady = abs(slope) <= _TREND_STDS * slope_std or abs(change) <= STEADY_CHANGE
    if abs(change) > SETTLED_CHANGE or not steady:
        return None
    measured = t > edges[0]
    samples_per_period = measured.sum() / n_periods
    harmonics = int(max(1, min(MAX_HARMONICS, samples_per_period // 6)))
    f, f_std, amplitude, amplitude_std = _fourier_fit(
        t[measured], y[measured], f0, harmonics, np.random.default_rng(_SEED)
    )
    if not (math.isfinite(f) and f > 0 and abs(f - f0) < 0.1 * f0 and math.isfinite(amplitude)):
        return None
    # A trend the scatter does not explain is a cycle still approached: it would be off its final
    # amplitude by about the trend over as many periods again (the trolley's multiplier of 0.93 a
    # period: 14 periods to close the gap by e).
    drift = abs(float(slope)) * a.size if abs(slope) > _TREND_STDS * slope_std else 0.0
    scatter = float(np.std(a, ddof=1)) / math.sqrt(a.size)
    return CycleMeasurement(
        amplitude_rad=amplitude,
        amplitude_std_rad=math.sqrt(max(amplitude_std, scatter) ** 2 + drift**2),
        frequency_hz=f,
        frequency_std_hz=max(
            math.hypot(f_std, _frequency_drift(t, y, edges, f0, harmonics)), FREQUENCY_FLOOR * f
        ),
        periods=int(a.size),
        start_s=float(edges[0]),
        change_per_period=change,
    )
