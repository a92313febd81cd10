"""Harmonic orders of the wheel's rotation in a channel and whether one sits in a wheelset mode's band.

Method: computed order tracking (Potter & Gribler 1989; Fyfe & Munck 1997; Brandt, *Noise and
Vibration Analysis*, ch. 12). The wheel angle is the integral of the rotation frequency,
r(t) = int f_rot dt [revolutions]; the channel is resampled at equal steps of r, so the n-th
harmonic of the rotation (the rim-height term cos(n phi) of ice_rumbling eq (2.27)) becomes a fixed
line at order n however the speed varies, and a DFT over a whole number of revolutions puts every
integer order exactly on a bin (no scalloping, no smearing by a speed ramp). A Vold-Kalman filter
would track the same orders with a tunable bandwidth; on a recorded run the resampling is simpler,
has no tuning and gives the spectral floor between the orders for free, which is what the
significance needs.

Steps, per run of samples without a gap (longer than ``max_gap_s``) or a standstill (rotation below
``min_rotation_hz``):

1. r(t) by the trapezoidal rule over the samples' integer-ns stamps;
2. an anti-alias low-pass (zero-phase Butterworth, order 8) below the angle grid's Nyquist order at
   the slowest rotation, only where that lies below 0.45 of the sample rate;
3. the channel at ``samples_per_revolution`` = 8 ``max_order`` equal angle steps, by a cubic spline
   in time (amplitude error 0.06 % at 8 samples per period of a harmonic, 1.4 % at 4);
4. windows of ``window_revolutions`` with 50 % overlap, mean removed, Hann window; the amplitude of
   order n is 2 |X| / sum(w) at bin n W (zero to peak, the channel's unit), power-averaged over the
   windows (an order whose frequency exceeds 0.25 of the sample rate in a window, fewer than 4
   samples per period, is left out of that window);
5. the floor of order n is the median power of the bins within half an order of it, outside the
   Hann main lobes (2 bins) of every integer order, expressed as the amplitude of a tone of that
   power; ``significance_db`` = 20 log10(amplitude / floor). An order is *present* at
   ``significance_db`` >= ``min_significance_db`` (default 10 dB: for white noise in a single
   window the chance that a bin exceeds its neighbourhood's median by 10 dB is exp(-10 ln 2) = 1e-3,
   smaller with more windows), amplitude >= ``noise_floor`` and no more than ``dynamic_range_db``
   (60 dB) below the strongest order: the spline's error (-64 dB at 8 samples per period) and the
   transient of a record's start put lines that weak between the orders of a clean simulated record.

Each present order is then judged against the resonance bands of the modes given (:func:`_judge`;
the bands, and when an order *sits in a band* or is *resonant*: :mod:`.modes`).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import replace

import numpy as np

from shimmy_ros.errors import ParameterError
from shimmy_ros.estimation.harmonics.modes import WheelsetMode
from shimmy_ros.estimation.harmonics.records import HarmonicAnalysis, HarmonicOrder, HarmonicSettings

_NS = 1_000_000_000
_MAX_FREQUENCY_FRACTION = 0.25  # of the sample rate: at least 4 samples per period (spline error <= 1.4 %)
_LOWPASS_ORDER = 8
_MAIN_LOBE_BINS = 2  # Hann


def rotation_frequency_hz(speed_m_s, rolling_radius_m: float):
    """Return the wheel's rotation frequency v / (2 pi R) [Hz] for speed [m/s] and rolling radius [m]."""
    if not rolling_radius_m > 0:
        raise ParameterError(f"rolling radius must be > 0 m, got {rolling_radius_m}")
    return np.asarray(speed_m_s, dtype=float) / (2.0 * math.pi * rolling_radius_m)


def _clean(stamps_ns, values, rotation_hz) -> tuple[np.ndarray, np.ndarray, np.ndarray, int]:
    """Return samples sorted by stamp, without repeats and non-finite values, and how many were dropped."""
    stamps = np.asarray(stamps_ns)
    if stamps.dtype.kind not in "iu":
        raise ParameterError(f"stamps must be integer nanoseconds, got dtype {stamps.dtype}")
    stamps = stamps.astype(np.int64).reshape(-1)
    x = np.asarray(values, dtype=float).reshape(-1)
    f = np.broadcast_to(np.asarray(rotation_hz, dtype=float), x.shape) if np.ndim(rotation_hz) == 0 else None
    if f is None:
        f = np.asarray(rotation_hz, dtype=float).reshape(-1)
    if not stamps.size == x.size == f.size:
        raise ParameterError(
            f"stamps, values and rotation frequency need one entry per sample, got {stamps.size}, {x.size}, "
            f"{f.size}"
        )
    order = np.argsort(stamps, kind="stable")
    stamps, x, f = stamps[order], x[order], f[order]
    keep = np.isfinite(x) & np.isfinite(f)
    keep[1:] &= np.diff(stamps) != 0
    return stamps[keep], x[keep], f[keep], int(x.size - np.count_nonzero(keep))


def _segments(stamps: np.ndarray, f: np.ndarray, settings: HarmonicSettings) -> list[slice]:
    """Return the runs of samples without a gap or a standstill."""
    ok = f >= settings.min_rotation_hz
    breaks = np.ones(stamps.size + 1, dtype=bool)
    breaks[1:-1] = (np.diff(stamps) > settings.max_gap_s * _NS) | ~ok[1:] | ~ok[:-1]
    edges = np.flatnonzero(breaks)
    return [slice(a, b) for a, b in zip(edges[:-1], edges[1:], strict=True) if b - a >= 4 and ok[a]]


def _angle_samples(t: np.ndarray, x: np.ndarray, f: np.ndarray, spr: int) -> tuple[np.ndarray, np.ndarray]:
    """Return (times [s], values) of one segment at equal angle steps 1/spr rev, anti-aliased first."""
    from scipy.interpolate import CubicSpline
    from scipy.signal import butter, sosfiltfilt

    rev = np.concatenate(([0.0], np.cumsum(0.5 * (f[1:] + f[:-1]) * np.diff(t))))
    dt = float(np.median(np.diff(t)))
    cutoff_hz = 0.4 * spr * float(f.min())  # 0.8 of the angle grid's Nyquist order at the slowest rotation
    grid_t = t
    if cutoff_hz < 0.45 / dt and t.size > 3 * 2 * _LOWPASS_ORDER:
        # a uniform grid for the filter; the record's own (nearly uniform) stamps carry it there
        grid_t = t[0] + dt * np.arange(int((t[-1] - t[0]) / dt) + 1)
        x = CubicSpline(t, x)(grid_t)
        sos = butter(_LOWPASS_ORDER, cutoff_hz, fs=1.0 / dt, output="sos")
        x = sosfiltfilt(sos, x)
    first, last = math.ceil(rev[0] * spr), math.floor(rev[-1] * spr)
    if last <= first:
        return np.empty(0), np.empty(0)
    rev_grid = np.arange(first, last + 1) / spr
    t_at = np.interp(rev_grid, rev, t)
    return t_at, CubicSpline(grid_t, x)(t_at)


def analyse_harmonics(
    stamps_ns,
    values,
    rotation_hz,
    modes: Sequence[WheelsetMode] = (),
    settings: HarmonicSettings | None = None,
) -> HarmonicAnalysis:
    """Find the orders of the rotation frequency in one channel and judge them against ``modes``.

    ``stamps_ns`` integer nanoseconds, ``values`` the channel, ``rotation_hz`` the wheel's rotation
    frequency [Hz] per sample or one constant. Samples out of order are sorted, repeated stamps and
    non-finite values dropped (counted in ``dropped``). See the module docstring for the method.
    """
    settings = settings or HarmonicSettings()
    stamps, x, f, dropped = _clean(stamps_ns, values, rotation_hz)
    n_max, w_rev, spr = (
        int(settings.max_order),
        int(settings.window_revolutions),
        settings.samples_per_revolution,
    )
    n_win, hop = w_rev * spr, w_rev * spr // 2
    from scipy.signal import get_window

    window = get_window("hann", n_win)  # periodic: an on-bin order leaks only into its two neighbours
    gain = window.sum() / 2.0
    orders = np.arange(1, n_max + 1)
    spectra, usable, track_t, track_f, track_a = [], [], [], [], []
    revolutions = 0.0
    t0 = stamps[0] if stamps.size else 0
    for seg in _segments(stamps, f, settings):
        t = (stamps[seg] - t0) / _NS
        t_at, y = _angle_samples(t, x[seg], f[seg], spr)
        revolutions += max(y.size - 1, 0) / spr
        fs = 1.0 / float(np.median(np.diff(t)))
        for start in range(0, y.size - n_win + 1, hop):
            chunk = y[start : start + n_win]
            spec = np.fft.rfft((chunk - chunk.mean()) * window) / gain
            t_a, t_b = t_at[start], t_at[start + n_win - 1]
            rot = (n_win - 1) / spr / (t_b - t_a)
            ok = orders * rot <= _MAX_FREQUENCY_FRACTION * fs
            spectra.append(np.abs(spec) ** 2)
            usable.append(ok)
            track_t.append(0.5 * (t_a + t_b))
            track_f.append(rot)
            track_a.append(np.where(ok, np.abs(spec[orders * w_rev]), np.nan))
    track_t_s, track_rotation = np.asarray(track_t), np.asarray(track_f)
    track_amplitude = np.asarray(track_a).reshape(-1, n_max)
    found = []
    if spectra:
        power, usable = np.asarray(spectra), np.asarray(usable)
        k = np.arange(power.shape[1])
        near_order = np.abs(k - np.round(k / w_rev) * w_rev) <= _MAIN_LOBE_BINS
        for n in orders:
            use = usable[:, n - 1]
            if not use.any():
                continue
            mean_power = power[use].mean(axis=0)
            neighbours = (np.abs(k - n * w_rev) <= w_rev // 2) & ~near_order
            amplitude = math.sqrt(mean_power[n * w_rev])
            floor = math.sqrt(float(np.median(mean_power[neighbours]))) if neighbours.any() else math.nan
            if amplitude == 0:
                significance = -math.inf
            elif floor > 0:
                significance = 20.0 * math.log10(amplitude / floor)
            else:
                significance = math.inf
            freqs = n * track_rotation[use]
            found.append(
                HarmonicOrder(
                    order=int(n),
                    frequency_hz=float(freqs.mean()),
                    frequency_min_hz=float(freqs.min()),
                    frequency_max_hz=float(freqs.max()),
                    amplitude=amplitude,
                    floor=floor,
                    significance_db=significance,
                    present=significance >= settings.min_significance_db
                    and amplitude >= settings.noise_floor,
                    windows=int(use.sum()),
                )
            )
        strongest = max((o.amplitude for o in found if o.present), default=0.0)
        least = strongest * 10.0 ** (-settings.dynamic_range_db / 20.0)
        found = [
            _judge(
                replace(o, present=o.present and o.amplitude >= least),
                o.order * track_rotation[usable[:, o.order - 1]],
                tuple(modes),
            )
            for o in found
        ]
    return HarmonicAnalysis(
        found,
        tuple(modes),
        int(stamps.size),
        dropped,
        revolutions,
        track_t_s,
        track_rotation,
        track_amplitude,
        settings,
    )


def _judge(order: HarmonicOrder, freqs: np.ndarray, modes: tuple[WheelsetMode, ...]) -> HarmonicOrder:
    """Return ``order`` with its resonance verdict from its frequency in each window."""
    if not modes:
        return order
    detunings = [float(m.detuning(order.frequency_hz)) for m in modes]
    nearest = int(np.argmin(np.abs(detunings)))
    fractions = [float(np.mean(np.abs(m.detuning(freqs)) <= 1.0)) for m in modes]
    best = int(np.argmax(fractions))
    inside = fractions[best] > 0
    return replace(
        order,
        resonant=bool(order.present and inside),
        mode=modes[best].name if inside else None,
        band_fraction=fractions[best],
        nearest_mode=modes[nearest].name,
        detuning=detunings[nearest],
    )
