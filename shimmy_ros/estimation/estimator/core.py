"""The streaming estimator, :class:`OscillationEstimator`: samples in, an :class:`.Estimate` per refit out.

The input checks, the refit schedule and the refit, which runs the package's concerns in turn
(:mod:`shimmy_ros.estimation.estimator`, whose docstring explains the methods): resampling and
filtering, the search for modes, kicks and stops, the pencil fit and its modes, the cycle amplitude
and the sliding RMS (method 6).
"""

from __future__ import annotations

import cmath
import math
from dataclasses import fields, replace

import numpy as np

from shimmy_ros.errors import ParameterError
from shimmy_ros.estimation.change_detection import amplitudes_held
from shimmy_ros.estimation.estimator.cycle import quadrature_amplitude
from shimmy_ros.estimation.estimator.filters import _block_mean, _FilterChain
from shimmy_ros.estimation.estimator.modes import (
    _MAX_PENCIL,
    _MIN_POINTS,
    _distinct,
    _Mode,
    _ModeSelection,
    fit_window,
)
from shimmy_ros.estimation.estimator.refit import _Refit
from shimmy_ros.estimation.estimator.resampling import _Resampling
from shimmy_ros.estimation.estimator.restarts import _Restarts
from shimmy_ros.estimation.estimator.search import _SEARCH_EVERY, spectral_peaks
from shimmy_ros.estimation.estimator.settings import _NS, Estimate, EstimatorSettings, EstimatorStats
from shimmy_ros.estimation.pencil import MatrixPencil
from shimmy_ros.estimation.ring import RingBuffer

_TRACK_RATIO = 0.1  # a second mode sets the window from a tenth of the first's amplitude


class OscillationEstimator(_Resampling, _Restarts, _ModeSelection, _Refit, _FilterChain):
    """Streaming frequency, amplitude, growth rate, second mode and RMS of a channel (see :mod:`.estimator`).

    One estimator per channel::

        angle = OscillationEstimator(EstimatorSettings(sample_rate_hz=1000.0))
        for msg in states:  # sensor_msgs/JointState, say
            estimate = angle.update(msg.header.stamp.sec * 10**9 + msg.header.stamp.nanosec, msg.position[0])
        if estimate.amplitude_valid:
            ...
    """

    def __init__(self, settings: EstimatorSettings | None = None):
        """Design the filters and size the buffers for ``settings``."""
        self.settings = s = settings or EstimatorSettings()
        self._design_filters(s)
        self._snr_min = 10.0 ** (s.detection_snr_db / 10.0)
        longest = max(s.window_periods / s.band_low_hz, s.rms_window_s)
        self._ring = RingBuffer(int(math.ceil(1.1 * longest * self._fs_c)) + _MIN_POINTS)
        # the same samples before the high-pass, whose transient outlasts a stop by a period or two
        self._low_ring = RingBuffer(self._ring.size)
        self._rms_ring = RingBuffer(int(math.ceil(s.rms_window_s * self._fs_c)) + 1)
        self._n_rms = max(1, int(round(s.rms_window_s * self._fs_c)))
        self._n_search = int(round(s.window_periods / s.band_low_hz * self._fs_c))
        self._search_decimation = max(1, int(self._fs_c // (2.0 * self._f_alias)))
        self._refit_ns = int(round(s.refit_interval_s * _NS))
        # samples held between refits before they are filtered anyway (a long refit interval)
        self._max_pending = self._ring.size * self._decimation
        self._max_gap = float(s.max_gap_s)
        self._counts = dict.fromkeys(f.name for f in fields(EstimatorStats))
        self.reset()

    # ----- public API -----

    def reset(self) -> None:
        """Forget every sample and statistic (as after construction)."""
        self._counts = dict.fromkeys(self._counts, 0)
        self._origin: int | None = None  # ns; grid times are seconds since this stamp
        self._last_ns: int | None = None
        self._next_refit_ns = 0
        self._pending_ns: list[int] = []
        self._pending_x: list[float] = []
        self._pending_blocks: list[tuple[np.ndarray, np.ndarray]] = []
        self._n_pending = 0
        self._estimate = Estimate()
        self._tracked: tuple[_Mode, ...] = ()

    @property
    def estimate(self) -> Estimate:
        """Return the latest estimate (an all-invalid one before the first refit)."""
        return self._estimate

    @property
    def stats(self) -> EstimatorStats:
        """Return the sample counts so far."""
        return EstimatorStats(**self._counts)

    def update(self, stamp_ns: int, value: float) -> Estimate:
        """Feed one sample (``stamp_ns`` integer nanoseconds) and return the latest estimate.

        The estimate is refreshed when ``refit_interval_s`` has passed since the last refresh (in
        stamps); in between the previous one is returned. A sample whose value is not a finite
        number or whose stamp is not an integer later than the last accepted one is dropped and
        counted in :attr:`stats`.
        """
        try:
            value = float(value)
            stamp_ns = int(stamp_ns)
        except (TypeError, ValueError, OverflowError):
            self._counts["dropped_nonfinite"] += 1
            return self._estimate
        if not math.isfinite(value):
            self._counts["dropped_nonfinite"] += 1
            return self._estimate
        last = self._last_ns
        if last is not None and stamp_ns <= last:
            self._counts["dropped_repeated" if stamp_ns == last else "dropped_out_of_order"] += 1
            return self._estimate
        self._last_ns = stamp_ns
        self._counts["accepted"] += 1
        self._pending_ns.append(stamp_ns)
        self._pending_x.append(value)
        self._n_pending += 1
        if stamp_ns >= self._next_refit_ns:
            self.refresh()
        elif self._n_pending >= self._max_pending:
            self._drain()
        return self._estimate

    def update_block(self, stamps_ns, values) -> Estimate:
        """Feed arrays of stamps (integer nanoseconds) and values; return the latest estimate.

        Samples are taken in the order given; each is dropped (and counted) when its value is not
        finite or its stamp is not later than every stamp accepted before it.
        """
        stamps = np.asarray(stamps_ns)
        try:
            x = np.asarray(values, dtype=float)
        except (TypeError, ValueError):
            raise ParameterError("update_block needs numeric values") from None
        if stamps.dtype.kind not in "iuf":
            raise ParameterError(f"update_block needs numeric stamps (integer ns), got dtype {stamps.dtype}")
        if stamps.shape != x.shape or stamps.ndim != 1:
            raise ParameterError(
                f"update_block needs two 1-d arrays of one length, got {stamps.shape}, {x.shape}"
            )
        if stamps.size == 0:
            return self._estimate
        if stamps.dtype.kind == "f":
            finite_stamps = np.isfinite(stamps) & (np.abs(stamps) < 9.2e18)  # and within int64
            stamps = np.where(finite_stamps, stamps, 0).astype(np.int64)
        else:
            finite_stamps = np.ones(stamps.size, bool)
            stamps = stamps.astype(np.int64)
        finite = np.isfinite(x) & finite_stamps
        self._counts["dropped_nonfinite"] += int(stamps.size - np.count_nonzero(finite))
        stamps, x = stamps[finite], x[finite]
        if stamps.size == 0:
            return self._estimate
        first = np.iinfo(np.int64).min if self._last_ns is None else self._last_ns
        before = np.maximum.accumulate(np.concatenate(([first], stamps)))[:-1]
        keep = stamps > before
        repeated = int(np.count_nonzero(stamps == before))
        self._counts["dropped_repeated"] += repeated
        self._counts["dropped_out_of_order"] += int(stamps.size - np.count_nonzero(keep)) - repeated
        stamps, x = stamps[keep], x[keep]
        if stamps.size == 0:
            return self._estimate
        self._flush_scalars()
        self._pending_blocks.append((stamps, x))
        self._n_pending += stamps.size
        self._last_ns = int(stamps[-1])
        self._counts["accepted"] += int(stamps.size)
        if self._last_ns >= self._next_refit_ns:
            self.refresh()
        elif self._n_pending >= self._max_pending:
            self._drain()
        return self._estimate

    def refresh(self) -> Estimate:
        """Filter the samples fed since the last refit and refit the window now."""
        if self._last_ns is None:
            return self._estimate
        self._next_refit_ns = self._last_ns + self._refit_ns
        self._drain()
        self._estimate = self._fit()
        return self._estimate

    def _fit(self) -> Estimate:
        self._counts["refits"] += 1
        ring = self._ring
        # only what came since the (re)start or the last onset: a kick's quiet past is no evidence
        since_start = int(round((self._t_last_c - self._t_start) * self._fs_c)) + 1
        n_avail = min(ring.count, ring.size, since_start)
        stamp_ns = self._origin + int(round(self._t_last_c * _NS))
        band = self._rms_ring.last(self._n_rms)
        rms = float(math.sqrt(band @ band / band.size)) if band.size else math.nan
        base = {
            "stamp_ns": stamp_ns,
            "reference_ns": stamp_ns,
            "rms": rms,
            "rms_valid": self._rms_ring.count >= self._n_rms,
        }
        if n_avail < _MIN_POINTS:
            return Estimate(**base)
        wide = ring.last(n_avail)
        freqs = [m.frequency_hz for m in self._tracked]
        self._refits_since_search += 1
        if not freqs or self._refits_since_search >= _SEARCH_EVERY:
            self._refits_since_search = 0
            peaks, best = spectral_peaks(
                wide, self.settings, self._fs_c, self._n_search, self._search_decimation
            )
            freqs += [f for f in peaks if all(abs(f / g - 1) > 0.1 for g in freqs)]
            if not freqs and math.isfinite(best):
                freqs = [best]
        if not freqs:
            self._tracked = ()
            return Estimate(**base)
        # the tracked modes are the oscillation; a fresh search's weaker peaks may be noise
        onset = self._onset(wide, min(m.frequency_hz for m in self._tracked) if self._tracked else freqs[0])
        if onset is not None:
            wide = wide[onset:]
        stop = self._stop(self._low_ring.last(wide.size), wide) if self._tracked else None
        if stop is not None:
            wide = wide[stop:]
        if onset is not None or stop is not None:
            n_avail = wide.size
            if n_avail < _MIN_POINTS:
                return Estimate(**base)
        d1, k = fit_window(freqs, n_avail, self._fs_c, self.settings)
        y = wide[wide.size - k * d1 :]
        if d1 > 1:
            y = _block_mean(y, d1)
        window_s = k * d1 / self._fs_c
        t_seen = self._t_last_c - self._t_start
        modes = self._modes(MatrixPencil(y, min(k // 3, _MAX_PENCIL)), d1, t_seen)
        # the amplitudes as the fit's samples have them, through the chain
        gains = [self._gain(2j * math.pi * m.frequency_hz, 1) for m in modes]
        seen = [
            (m.frequency_hz, m.amplitude * g, m.growth_rate_1_s) for m, g in zip(modes, gains, strict=True)
        ]
        held = amplitudes_held(wide, self._fs_c, seen)
        modes = [m if ok else replace(m, valid=False) for m, ok in zip(modes, held, strict=True)]
        valid = [m for m in modes if m.valid]
        # A much weaker second mode does not set the window: in a swept frequency the one-mode
        # model's misfit shows up as one, slower, and lengthening the window after it smears. Nor
        # does a fit with a mode the signal cannot hold: a search's spurious slow peak had made the
        # window too long for a decay (0.065 rad read at 0.016), and would again at every refit.
        if all(held):
            self._tracked = tuple(m for m in valid[:2] if m.amplitude >= _TRACK_RATIO * valid[0].amplitude)
        self._largest_hz = next((m.frequency_hz for m, ok in zip(modes, held, strict=True) if ok), math.nan)
        if not modes:
            return Estimate(**base, window_s=window_s)
        # The largest mode is the motion, valid or not yet: a harmonic of a large, young cycle that
        # has had its periods already must not pass for the oscillation (0.004 rad at 4 Hz read
        # for a 0.5 rad cycle at 0.65 Hz a second after a kick).
        dom = modes[0]
        second = next((m for m in valid if m is not dom and _distinct(m, dom)), None)
        if second is None:
            second = next((m for m in modes if m is not dom and _distinct(m, dom)), None)
        w = 2 * math.pi * dom.frequency_hz
        s_dom = complex(dom.growth_rate_1_s, w)
        dphi = cmath.phase(self._response(s_dom + 1e-3j * w, d1) / self._response(s_dom - 1e-3j * w, d1))
        delay = -dphi / (2e-3 * w)
        centre = self._t_last_c - 0.5 * (k - 1) * d1 / self._fs_c - delay
        cycle, cycle_valid = self._cycle_amplitude(wide, dom)
        return Estimate(
            **(base | {"reference_ns": self._origin + int(round(centre * _NS))}),
            frequency_hz=dom.frequency_hz,
            amplitude=dom.amplitude,
            growth_rate_1_s=dom.growth_rate_1_s,
            growth_rate_std_1_s=dom.growth_rate_std_1_s,
            damping_ratio=dom.damping_ratio,
            snr_db=10.0 * math.log10(dom.snr) if dom.snr > 0 else -math.inf,
            frequency_valid=dom.valid,
            amplitude_valid=dom.valid,
            growth_valid=dom.valid,
            second_frequency_hz=second.frequency_hz if second else math.nan,
            second_amplitude=second.amplitude if second else math.nan,
            second_growth_rate_1_s=second.growth_rate_1_s if second else math.nan,
            second_valid=bool(second and second.valid),
            cycle_amplitude=cycle,
            cycle_amplitude_valid=cycle_valid,
            periods_seen=t_seen * dom.frequency_hz,
            window_s=window_s,
        )

    def _cycle_amplitude(self, band: np.ndarray, mode: _Mode) -> tuple[float, bool]:
        """Return the in-phase/quadrature amplitude at the mode's frequency over the last period."""
        amplitude = quadrature_amplitude(band, mode.frequency_hz, self._fs_c)
        if amplitude is None:
            return math.nan, False
        w = 2 * math.pi * mode.frequency_hz
        amplitude = amplitude / self._gain(1j * w, 1)
        return amplitude, bool(mode.valid and amplitude >= self.settings.noise_floor)
