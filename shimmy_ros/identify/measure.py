"""A kick response's dominant mode: frequency and decay or growth rate, with their standard deviations.

One damped sinusoid and an offset, ``y = exp(sigma tau) (a cos(omega tau) + b sin(omega tau)) + c``,
is fitted to the response by nonlinear least squares (:func:`scipy.optimize.least_squares`) from the
matrix pencil's pole (:class:`~shimmy_ros.estimation.pencil.MatrixPencil`, Hua & Sarkar 1990) on a
decimated copy. The standard deviations of sigma and omega follow from the fit's Jacobian and the
residual variance (the Gauss-Newton covariance ``s^2 inv(J^T J)``), right for white noise on the
samples; correlated noise or a second mode left in the residual make them optimistic.

The fit starts ``skip_periods`` (one period) after the kick. A caster-rate kick excites every mode of
straight rolling, and the faster ones (the rigid caster's real root, the tyre's relaxation lag, about
-v/sigma, the brush's higher pairs) must have rung out before one sinusoid describes the motion: a
mode faster than the dominant one by its rate rho is down to exp(-rho / f) of its start by then. Half
a period was not enough on the models' own runs: the trolley's real root at 2 m/s (-34 1/s at 7 Hz)
still biased sigma by 0.9 % (0.13 % after one period), as large as its std dev at 20 dB; waiting
longer costs the decay the information in its loudest samples. Responses whose faster modes are
slow (low speeds: -17 1/s at 1 m/s left 0.7 % after one period) need a larger
``skip_periods``. A response that grows and settles on a cycle is fitted up to where its half-period
RMS first passes a quarter of the cycle's: beyond it the motion bends towards the cycle. Even below, a
small cycle bends it: the brush tyre's growth towards its 8 mrad sliding cycle (l = 0.05 m, 0.3 m/s,
root +0.158 1/s) read +0.120 1/s fitted to half the cycle, +0.135 to a quarter, +0.144 to a tenth.

A response that settled on a cycle at its end has it measured (:mod:`~shimmy_ros.identify.cycle_measure`:
half peak-to-peak and frequency with std devs, ``cycle``; ``cycle_amplitude_rad`` is that amplitude,
or the rough half peak-to-peak of the last two periods where the settling is not steady enough to
measure). One that sat on its cycle from the start (a hard hit of a bistable wheel lands near it) holds
no linear mode: its sigma and omega are NaN (``mode_measured`` False) and only its cycle is fitted.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.optimize import least_squares

from shimmy_ros.errors import ShimmyError
from shimmy_ros.estimation.pencil import MatrixPencil, least_squares_amplitudes
from shimmy_ros.identify.cycle_measure import CycleMeasurement, measure_cycle
from shimmy_ros.identify.responses import noise_std

__all__ = ["MeasurementError", "ModeMeasurement", "measure_response"]

_PENCIL_POINTS_PER_PERIOD = 16  # the estimator's points_per_period: enough for the pole, cheap
_PENCIL_MAX_POINTS = 600
_PLATEAU_SPREAD = 0.2  # the last two periods' half-period RMS within 20 %: settled on a cycle
_LINEAR_FRACTION = 0.25  # of the cycle's half-period RMS: the growth fitted stops there


class MeasurementError(ShimmyError, ValueError):
    """A response holds no measurable damped oscillation."""


@dataclass(frozen=True)
class ModeMeasurement:
    """The dominant mode of one response: sigma [1/s] (< 0 decays), omega [rad/s], their std devs."""

    sigma_1_s: float
    sigma_std_1_s: float
    omega_rad_s: float
    omega_std_rad_s: float
    amplitude_rad: float  # at the fit's start
    fit_start_s: float  # after the kick
    fit_end_s: float
    samples: int
    residual_rms_rad: float
    cycle_amplitude_rad: float = math.nan  # half peak-to-peak of a cycle the response settled on
    cycle: CycleMeasurement | None = None  # that cycle measured, std devs included

    @property
    def mode_measured(self) -> bool:
        """Return False for a response that sat on its cycle from the start: no linear mode in it."""
        return math.isfinite(self.sigma_1_s)

    @property
    def frequency_hz(self) -> float:
        """Return the damped frequency omega / (2 pi) [Hz]."""
        return self.omega_rad_s / (2.0 * math.pi)

    @property
    def frequency_std_hz(self) -> float:
        """Return the standard deviation of the frequency [Hz]."""
        return self.omega_std_rad_s / (2.0 * math.pi)

    def as_dict(self) -> dict:
        """Return a JSON-friendly description."""

        def finite(value: float) -> float | None:
            return float(value) if math.isfinite(value) else None

        return {
            "frequency_hz": finite(self.frequency_hz),
            "frequency_std_hz": finite(self.frequency_std_hz),
            "omega_rad_s": finite(self.omega_rad_s),
            "omega_std_rad_s": finite(self.omega_std_rad_s),
            "sigma_1_s": finite(self.sigma_1_s),
            "sigma_std_1_s": finite(self.sigma_std_1_s),
            "amplitude_rad": finite(self.amplitude_rad),
            "fit_start_s": self.fit_start_s,
            "fit_end_s": self.fit_end_s,
            "samples": self.samples,
            "residual_rms_rad": self.residual_rms_rad,
            "cycle_amplitude_rad": None if math.isnan(self.cycle_amplitude_rad) else self.cycle_amplitude_rad,
            "cycle": None if self.cycle is None else self.cycle.as_dict(),
        }


def _pencil_start(tau: np.ndarray, y: np.ndarray, f_hz: float) -> tuple[float, float]:
    """Return (sigma, omega) of the pencil's strongest oscillating pole on a decimated copy of ``y``."""
    dt = float(np.median(np.diff(tau)))
    step = max(1, int(round(1.0 / (f_hz * _PENCIL_POINTS_PER_PERIOD * dt))))
    step = max(step, int(math.ceil(y.size / _PENCIL_MAX_POINTS)))
    yd = y[::step] - np.mean(y[::step])
    if yd.size < 8:
        raise MeasurementError(f"{y.size} samples are too few for a mode")
    pencil = MatrixPencil(yd)
    best = None
    for order in (2, 4):
        if order > pencil.pencil:
            break
        poles = pencil.poles(order)
        amplitudes, _ = least_squares_amplitudes(yd, poles)
        s = np.log(poles.astype(complex)) / (step * dt)
        for pole, c in zip(s, amplitudes, strict=True):
            if pole.imag > 0 and (best is None or abs(c) > best[0]):
                best = (abs(c), pole)
        if best is not None:
            break
    if best is None:
        raise MeasurementError("the response holds no oscillation")
    return float(best[1].real), float(best[1].imag)


def _settled_end(tau: np.ndarray, y: np.ndarray, f_hz: float) -> tuple[int, float]:
    """Return (samples to fit, cycle amplitude [rad] or NaN) of a response that may settle on a cycle."""
    dt = float(np.median(np.diff(tau)))
    half = max(4, int(round(0.5 / (f_hz * dt))))
    n_blocks = y.size // half
    if n_blocks < 8:
        return y.size, math.nan
    blocks = (y[: n_blocks * half] - np.mean(y)).reshape(n_blocks, half)
    rms = np.sqrt(np.mean(blocks * blocks, axis=1))
    last = rms[-4:]
    grew = last.mean() > 2.0 * rms[0]
    if not grew or np.ptp(last) > _PLATEAU_SPREAD * last.mean():
        return y.size, math.nan
    end = int(np.argmax(rms >= _LINEAR_FRACTION * last.mean())) * half + half
    tail = y[-4 * half :]
    return max(end, 8), 0.5 * float(np.ptp(tail))


def _cycle_only(t: np.ndarray, y: np.ndarray, cycle: CycleMeasurement) -> ModeMeasurement:
    """Return the measurement of a response with its cycle but no linear mode (NaN sigma, omega)."""
    nan = math.nan
    return ModeMeasurement(
        nan, nan, nan, nan, nan, float(t[0]), float(t[-1]), int(y.size), nan, cycle.amplitude_rad, cycle
    )


def measure_response(
    t_s: np.ndarray, angle_rad: np.ndarray, frequency_hz: float, *, skip_periods: float = 1.0
) -> ModeMeasurement:
    """Fit the dominant mode of one response (module docstring); ``t_s`` from the kick [s].

    ``frequency_hz`` is a first guess (the response's spectral peak). Raises
    :class:`MeasurementError` where no damped sinusoid fits.
    """
    t = np.asarray(t_s, dtype=float)
    y = np.asarray(angle_rad, dtype=float)
    if not (math.isfinite(frequency_hz) and frequency_hz > 0):
        raise MeasurementError("no frequency to start the fit from")
    keep = t >= skip_periods / frequency_hz
    t, y = t[keep], y[keep]
    if y.size < 16:
        raise MeasurementError(f"{y.size} samples after the first {skip_periods:g} period(s) are too few")
    settled = measure_cycle(t, y, frequency_hz, noise_std(y))
    tau = t - t[0]
    n_fit, cycle = _settled_end(tau, y, frequency_hz)
    if settled is not None:
        if math.isnan(cycle):  # no growth from small towards it: the kick landed near the cycle
            return _cycle_only(t, y, settled)
        cycle = settled.amplitude_rad
    tau, y = tau[:n_fit], y[:n_fit]
    sigma0, omega0 = _pencil_start(tau, y, frequency_hz)
    offset0 = float(np.mean(y))
    envelope = np.exp(sigma0 * tau)
    basis = np.column_stack((envelope * np.cos(omega0 * tau), envelope * np.sin(omega0 * tau)))
    (a0, b0), *_ = np.linalg.lstsq(basis, y - offset0, rcond=None)

    def model(p: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        a, b, sigma, omega, _ = p
        e = np.exp(sigma * tau)
        cos, sin = np.cos(omega * tau), np.sin(omega * tau)
        return e, cos, sin, e * (a * cos + b * sin)

    def residual(p: np.ndarray) -> np.ndarray:
        return model(p)[3] + p[4] - y

    def jacobian(p: np.ndarray) -> np.ndarray:
        a, b, _, _, _ = p
        e, cos, sin, osc = model(p)
        return np.column_stack(
            (e * cos, e * sin, tau * osc, tau * e * (b * cos - a * sin), np.ones_like(tau))
        )

    start = np.array([a0, b0, sigma0, omega0, offset0])
    fit = least_squares(residual, start, jac=jacobian, method="lm", x_scale="jac")
    if not fit.success or not np.all(np.isfinite(fit.x)):
        raise MeasurementError(f"the damped-sinusoid fit did not converge ({fit.message})")
    a, b, sigma, omega, _ = fit.x
    dof = y.size - fit.x.size
    variance = float(np.sum(fit.fun**2)) / dof
    jtj = fit.jac.T @ fit.jac
    try:
        cov = np.linalg.inv(jtj) * variance
    except np.linalg.LinAlgError:
        raise MeasurementError("the damped-sinusoid fit is singular (no oscillation)") from None
    if not omega > 0 or not np.all(np.diag(cov) >= 0):
        raise MeasurementError("the damped-sinusoid fit found no oscillation")
    return ModeMeasurement(
        sigma_1_s=float(sigma),
        sigma_std_1_s=float(math.sqrt(cov[2, 2])),
        omega_rad_s=float(omega),
        omega_std_rad_s=float(math.sqrt(cov[3, 3])),
        amplitude_rad=float(math.hypot(a, b)),
        fit_start_s=float(t[0]),
        fit_end_s=float(t[0] + tau[-1]),
        samples=int(y.size),
        residual_rms_rad=math.sqrt(variance),
        cycle_amplitude_rad=cycle,
        cycle=settled,
    )
