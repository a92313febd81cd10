"""Streaming estimate of a noisy oscillation in one scalar channel (caster angle, caster rate...).

Feed samples with :meth:`OscillationEstimator.update` (one) or :meth:`~OscillationEstimator.update_block`
(arrays). Stamps are integer nanoseconds (a ROS ``builtin_interfaces/Time`` is ``sec * 10**9 +
nanosec``; :func:`seconds_to_ns` converts float seconds). Each call returns the latest
:class:`Estimate`: dominant frequency, amplitude, envelope growth rate (with its standard deviation)
and damping ratio; a second mode when the motion is quasi-periodic; the amplitude of the last cycle;
a band-limited sliding RMS; and a validity flag for each. Samples are buffered and the estimate is
refreshed every ``refit_interval_s`` of stamps, so one sample costs a list append.

Methods, and why:

1. **Uniform grid.** Samples are linearly interpolated onto the grid of ``sample_rate_hz``: jitter
   and isolated lost samples cost only the interpolation error. A gap longer than ``max_gap_s``
   restarts the estimate (filters, buffers, periods seen): bridging it would invent a signal.
   Repeated or out-of-order stamps and non-finite values are dropped and counted
   (:class:`EstimatorStats`), never raised.
2. **Causal band-pass kept in filter state**, run per block of new samples at each refit (scipy
   ``lfilter`` per second-order section with carried ``zi``; ``sosfilt``'s per-call cost is ten
   times higher for a few samples). An order-4 Butterworth low-pass an octave above the band
   (its start-up transient dies within a period of the band's top) is the anti-alias filter for a
   block-mean decimation to at least 16 samples per period of ``band_high_hz``; an order-2
   Butterworth high-pass at ``band_low_hz`` follows at the decimated rate, and for the RMS an
   order-4 low-pass at ``band_high_hz``.
3. **Matrix pencil on a sliding window of a few periods** (Hua & Sarkar 1990, :mod:`.pencil`).
   The poles of the last ``window_periods`` periods of the slowest mode give the frequency and the
   growth rate (the damping ratio is ``-Re(s)/|s|`` of ``s = ln(z) * fs``) of up to two modes at
   once, near the Cramer-Rao bound and without a bias from white noise, where an AR model fitted
   by RLS is biased by noise and needs a forgetting factor that suits one frequency only, and a
   sliding DFT needs a window of ``1 / delta_f`` to split two modes. The window is block-mean
   decimated to ``points_per_period`` samples per period of its fastest mode, which keeps the
   bound (averaging raises the SNR per sample as it lowers their number) and makes one fit cost
   the same at 0.2 Hz as at 30 Hz. Two spare poles take the filters' transients, the high-pass
   filter's known poles join them while its transient lasts, and spare poles that split a mode
   (closer than the window resolves) cost the subspace a dimension pair. Amplitudes are refitted
   by least squares on the chosen modes and transients alone (the pencil's own are noisier),
   divided by the filter chain's response at each mode's complex frequency (exact for growing
   and decaying modes too), and given at the window's end. A mode whose growth rate is not
   significant (Student's t at 99.9 %) is refitted as steady, with its frequency refined to the
   least-squares (maximum-likelihood) value: otherwise the rate's noise, carried over half a
   window, would make a steady amplitude 1.5 times noisier than the bound.
4. **Search for modes** when none is tracked, and every few refits while some are: peaks of
   Hann-windowed spectra of buffer segments a factor 4 apart in length, each looking for peaks
   with 2 to 8 periods in it (the short segments find an oscillation that has only just grown,
   the long ones a weak but old one, and a swept frequency's past does not come back). The
   window then follows the modes found.
5. **Quadrature envelope**: the cycle amplitude is the in-phase/quadrature least-squares amplitude
   at the dominant frequency over the last period (what on-board detectors compare per cycle).
6. **Sliding RMS** of the band-passed signal over ``rms_window_s`` (the EN 14363 / UIC 518
   running-stability quantity when the band is ``f0 +- 2 Hz``).
7. **Restart on a kick or a stop**: the RMS over half a period of the mode rising fourfold (a
   kick, :meth:`~OscillationEstimator._onset`) or, for a lone tracked mode, falling fourfold
   (:mod:`.change_detection`: a damper or a stick phase catching the wheel) is more than any mode
   within ``max_damping_ratio`` does in half a period; the fit window and the periods seen
   restart there, since any exponential model fits a window reaching back across it as growth
   (a kick) or as the old amplitude slowly decaying (0.056 rad read for 6e-6 rad, six seconds
   after a damper stopped a 0.2 rad cycle).

Validity: a mode is valid when it lies in the band, is damped less than ``max_damping_ratio``,
has an amplitude of at least ``noise_floor`` and a detection SNR (matched filter: twice its energy
in the window over the noise density, white input noise assumed; the density comes from the fit's
residual) of at least ``detection_snr_db``, has at least 1.5 periods in the window,
``min_periods`` of it have been seen since the (re)start, the band-passed signal can hold it (at
most 4/pi, a square wave's fundamental, times its largest |sample| over the mode's last period,
allowing for growth and for what a second mode cancels there; a fit with a mode it cannot hold
leaves the modes tracked as they were), and no in-band pole too damped or growing too fast to
oscillate is larger at the window's end (then that is the motion: a kick's onset, or what a
damper leaves of a stopped cycle). The growth rate's standard deviation is
the Cramer-Rao value ``sqrt(6 / snr) / window`` times the pencil's measured scatter over it (2).
Frequency and growth rate are window averages that refer to ``reference_ns`` (the window's centre
less the filters' group delay: a swept frequency lags by about half a window); amplitudes and the
RMS refer to ``stamp_ns``, the newest sample in.

Cost: about 1 ms of one core per refit (measured on a shared 2-core machine), so 2 % of a core at
the default 20 refits per second, nearly whatever the sample rate; ``refit_interval_s`` trades it
against the update rate. Matrices stay small (a Gram matrix of at most 25 x 25) because OpenBLAS threads
larger LAPACK calls, which on a loaded machine made one 33 x 33 eigendecomposition take 15 ms
instead of 0.2 ms; a node should run with ``OPENBLAS_NUM_THREADS=1`` all the same.
"""

from __future__ import annotations

import cmath
import math
from dataclasses import asdict, dataclass, fields, replace
from functools import lru_cache

import numpy as np
from scipy import signal, special

from shimmy_ros.errors import ParameterError
from shimmy_ros.estimation.change_detection import amplitudes_held, drop_index
from shimmy_ros.estimation.pencil import MatrixPencil, least_squares_amplitudes
from shimmy_ros.estimation.ring import RingBuffer

__all__ = ["Estimate", "EstimatorSettings", "EstimatorStats", "OscillationEstimator", "seconds_to_ns"]

_ORDER = 6  # poles: two modes plus two spare for filter transients and noise
_MIN_POINTS = 32  # fewer window points make the pencil's noise subspace too thin
_MAX_POINTS = 120  # caps one fit's cost when the two modes are far apart...
_HARD_MAX_POINTS = 200  # ...unless that would alias the faster one
_MAX_PENCIL = 24  # larger Gram matrices cost a cube, and from about 28 OpenBLAS threads them
_SAMPLES_PER_BAND_PERIOD = 16  # decimated rate per period of band_high
_MIN_SEARCH_POINTS = 32
_SEARCH_POINTS = 128  # a long search segment is block-averaged to about this many points
_SEARCH_RANGE = 1e-3  # a peak 30 dB below the segment's largest is left alone
_SEARCH_Q = 30.0  # peak over median power: white noise exceeds it in about 1e-9 of the bins
_SEARCH_EVERY = 8  # refits between two searches for new modes while modes are tracked
_TRACK_RATIO = 0.1  # a second mode sets the window from a tenth of the first's amplitude
_MIN_WINDOW_PERIODS = 1.5  # a mode with fewer periods in the window is not resolved
_MIN_SEPARATION_CYCLES = 1.0  # two modes need a frequency difference of this many cycles per window
_PENCIL_EFFICIENCY = 2.0  # growth-rate scatter over the Cramer-Rao bound, measured at 2-25 Hz: 1.9-2.2
# A mode damped or growing within max_damping_ratio (0.3 at most) changes its RMS over half a period
# by e^(pi * 0.3 / sqrt(1 - 0.09)) = 2.7 times at most: a rise of 4 times is a kick, not growth.
_ONSET_RATIO = 4.0
_ONSET_MIN_BLOCK = 16  # samples: the RMS of 16 samples of noise rises 4 times in about 1e-6 of the blocks
_ONSET_LEVEL = 0.25  # the onset is the first sample above this fraction of the peak after the rise
_NS = 1_000_000_000


def seconds_to_ns(seconds) -> np.ndarray | int:
    """Return float seconds as integer nanoseconds (an int for a scalar, an int64 array otherwise)."""
    if np.ndim(seconds) == 0:
        return int(round(float(seconds) * _NS))
    return np.round(np.asarray(seconds, dtype=float) * _NS).astype(np.int64)


@dataclass(frozen=True)
class EstimatorSettings:
    """Settings of :class:`OscillationEstimator` (SI units; amplitudes in the channel's unit).

    The defaults suit caster shimmy (0.2-30 Hz, sampled at 100-1000 Hz); wheelset rumbling
    harmonics take e.g. ``band_low_hz=20, band_high_hz=150, sample_rate_hz=2000``.

    - ``sample_rate_hz`` [Hz]: the estimator's uniform grid; set it to the channel's nominal rate.
    - ``band_low_hz``, ``band_high_hz`` [Hz]: the band of interest; ``band_high_hz`` at most 0.4 of
      ``sample_rate_hz``.
    - ``window_periods``: the fit window in periods of the slowest mode tracked.
    - ``min_periods``: periods seen since the (re)start before an estimate counts as valid.
    - ``noise_floor`` [channel unit]: amplitudes below it are never valid.
    - ``detection_snr_db`` [dB]: least matched-filter SNR of a valid mode.
    - ``max_damping_ratio``: modes more damped than this are transients, not oscillations.
    - ``points_per_period``: samples per period of the fastest mode in the fit window.
    - ``rms_window_s`` [s]: the sliding RMS window.
    - ``refit_interval_s`` [s]: time between two refits (the estimate's update interval).
    - ``max_gap_s`` [s]: a longer gap between two samples restarts the estimate.
    """

    sample_rate_hz: float = 1000.0
    band_low_hz: float = 0.2
    band_high_hz: float = 30.0
    window_periods: float = 3.0
    min_periods: float = 2.0
    noise_floor: float = 1e-4
    detection_snr_db: float = 20.0
    max_damping_ratio: float = 0.3
    points_per_period: float = 16.0
    rms_window_s: float = 2.0
    refit_interval_s: float = 0.05
    max_gap_s: float = 0.05

    def __post_init__(self) -> None:
        """Refuse settings that cannot work, naming the setting."""
        for f in fields(self):
            value = getattr(self, f.name)
            if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value):
                raise ParameterError(f"estimator setting {f.name} must be a finite number, got {value!r}")
        positive = ("sample_rate_hz", "band_low_hz", "rms_window_s", "refit_interval_s", "max_gap_s")
        for name in positive:
            if getattr(self, name) <= 0:
                raise ParameterError(f"estimator setting {name} must be > 0, got {getattr(self, name)}")
        if not self.band_low_hz < self.band_high_hz <= 0.4 * self.sample_rate_hz:
            raise ParameterError(
                "estimator settings need band_low_hz < band_high_hz <= 0.4 * sample_rate_hz, got "
                f"{self.band_low_hz}, {self.band_high_hz}, {self.sample_rate_hz}"
            )
        if not 1.5 <= self.window_periods <= 50:
            raise ParameterError(
                f"estimator setting window_periods must be in [1.5, 50], got {self.window_periods}"
            )
        if not 0 <= self.min_periods <= 100:
            raise ParameterError(f"estimator setting min_periods must be in [0, 100], got {self.min_periods}")
        if self.noise_floor < 0:
            raise ParameterError(f"estimator setting noise_floor must be >= 0, got {self.noise_floor}")
        if not 0 < self.max_damping_ratio < 1:
            raise ParameterError(
                f"estimator setting max_damping_ratio must be in (0, 1), got {self.max_damping_ratio}"
            )
        if not 4 <= self.points_per_period <= 64:
            raise ParameterError(
                f"estimator setting points_per_period must be in [4, 64], got {self.points_per_period}"
            )


@dataclass(frozen=True)
class Estimate:
    """What the estimator makes of its channel at ``stamp_ns`` (values are meaningless when not valid).

    ``frequency_hz`` [Hz], ``amplitude`` [channel unit, zero to peak], ``growth_rate_1_s`` [1/s] (the
    envelope's, positive when growing) with ``growth_rate_std_1_s``, ``damping_ratio`` (-) and
    ``snr_db`` describe the dominant (largest) mode; ``second_*`` the next mode when two are present;
    ``cycle_amplitude`` is the quadrature amplitude over the last period; ``rms`` the band-passed
    signal's sliding RMS; ``periods_seen`` the dominant mode's periods since the (re)start and
    ``window_s`` [s] the fit window.
    """

    stamp_ns: int = 0
    reference_ns: int = 0
    frequency_hz: float = math.nan
    amplitude: float = math.nan
    growth_rate_1_s: float = math.nan
    growth_rate_std_1_s: float = math.nan
    damping_ratio: float = math.nan
    snr_db: float = math.nan
    frequency_valid: bool = False
    amplitude_valid: bool = False
    growth_valid: bool = False
    second_frequency_hz: float = math.nan
    second_amplitude: float = math.nan
    second_growth_rate_1_s: float = math.nan
    second_valid: bool = False
    cycle_amplitude: float = math.nan
    cycle_amplitude_valid: bool = False
    rms: float = math.nan
    rms_valid: bool = False
    periods_seen: float = 0.0
    window_s: float = 0.0

    def as_dict(self) -> dict:
        """Return the fields as a plain dict (e.g. for diagnostic key-values)."""
        return asdict(self)


@dataclass(frozen=True)
class EstimatorStats:
    """Counts of what happened to the samples fed in since construction (a snapshot).

    ``gaps`` counts restarts after a gap longer than ``max_gap_s``; ``grid_samples`` the samples
    produced on the uniform grid; ``refits`` the window fits.
    """

    accepted: int = 0
    dropped_nonfinite: int = 0
    dropped_repeated: int = 0
    dropped_out_of_order: int = 0
    gaps: int = 0
    grid_samples: int = 0
    refits: int = 0

    @property
    def dropped(self) -> int:
        """Return the number of samples dropped for any reason."""
        return self.dropped_nonfinite + self.dropped_repeated + self.dropped_out_of_order


@dataclass(frozen=True)
class _Mode:
    frequency_hz: float
    amplitude: float
    growth_rate_1_s: float
    growth_rate_std_1_s: float
    damping_ratio: float
    snr: float
    valid: bool


def _block_mean(x: np.ndarray, d: int) -> np.ndarray:
    """Return the means of consecutive blocks of ``d`` samples (``x.size`` a multiple of ``d``)."""
    return np.add.reduce(x.reshape(-1, d), axis=1) * (1.0 / d)


def _median(x: np.ndarray) -> float:
    """Return the median (upper median for an even count) of ``x``, without ``np.median``'s overhead."""
    k = x.size // 2
    return float(np.partition(x, k)[k])


@lru_cache(maxsize=32)
def _hann(n: int) -> np.ndarray:
    return np.hanning(n)


@lru_cache(maxsize=256)
def _significant(dof: int) -> float:
    """Return the two-sided 99.9 % quantile of Student's t with ``dof`` degrees of freedom (3.3 for many)."""
    return float(special.stdtrit(dof, 0.9995))


def _distinct(a: _Mode, b: _Mode) -> bool:
    """Tell whether two modes are two motions: apart in frequency and neither a harmonic of the other."""
    ratio = max(a.frequency_hz, b.frequency_hz) / min(a.frequency_hz, b.frequency_hz)
    return ratio > 1.1 and all(abs(ratio - h) > 0.03 * h for h in (2, 3, 4, 5))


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


class OscillationEstimator:
    """Streaming frequency, amplitude, growth rate, second mode and RMS of one channel (see module).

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
        self._fs = float(s.sample_rate_hz)
        self._decimation = max(1, int(self._fs // (_SAMPLES_PER_BAND_PERIOD * s.band_high_hz)))
        self._fs_c = self._fs / self._decimation
        # The anti-alias low-pass sits an octave above the band so that its start-up transient dies
        # within a period of the band's top; the band's own low-pass edge is applied for the RMS only.
        f_alias = min(2.0 * s.band_high_hz, 0.45 * self._fs)
        self._f_alias = f_alias
        self._alias = _Sections(signal.butter(4, f_alias, btype="low", fs=self._fs, output="sos"))
        self._high = _Sections(signal.butter(2, s.band_low_hz, btype="high", fs=self._fs_c, output="sos"))
        self._band = _Sections(signal.butter(4, s.band_high_hz, btype="low", fs=self._fs_c, output="sos"))
        self._snr_min = 10.0 ** (s.detection_snr_db / 10.0)
        # The high-pass filter's start-up transient lasts about 1 / band_low_hz: its known poles
        # [1/s] join the fit's transients while it lasts.
        self._high_poles = np.log(signal.sos2zpk(self._high.sos)[1]) * self._fs_c
        self._high_settle_s = 7.0 / float(np.min(np.abs(self._high_poles.real)))
        longest = max(s.window_periods / s.band_low_hz, s.rms_window_s)
        self._ring = RingBuffer(int(math.ceil(1.1 * longest * self._fs_c)) + _MIN_POINTS)
        # the same samples before the high-pass, whose transient outlasts a stop by a period or two
        self._low_ring = RingBuffer(self._ring.size)
        self._rms_ring = RingBuffer(int(math.ceil(s.rms_window_s * self._fs_c)) + 1)
        self._n_rms = max(1, int(round(s.rms_window_s * self._fs_c)))
        self._n_search = int(round(s.window_periods / s.band_low_hz * self._fs_c))
        self._search_decimation = max(1, int(self._fs_c // (2.0 * f_alias)))
        self._refit_ns = int(round(s.refit_interval_s * _NS))
        # samples held between refits before they are filtered anyway (a long refit interval)
        self._max_pending = self._ring.size * self._decimation
        self._max_gap = float(s.max_gap_s)
        self._counts = dict.fromkeys(f.name for f in fields(EstimatorStats))
        self._bandwidths: dict[int, float] = {}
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

    # ----- resampling and filtering -----

    def _drain(self) -> None:
        """Resample and filter the samples held since the last refit."""
        self._flush_scalars()
        if self._pending_blocks:
            stamps = np.concatenate([b[0] for b in self._pending_blocks])
            x = np.concatenate([b[1] for b in self._pending_blocks])
            self._pending_blocks = []
            self._n_pending = 0
            self._ingest(stamps, x)

    def _flush_scalars(self) -> None:
        if self._pending_ns:
            self._pending_blocks.append(
                (np.array(self._pending_ns, dtype=np.int64), np.array(self._pending_x))
            )
            self._pending_ns = []
            self._pending_x = []

    def _restart(self, t: float, x: float) -> None:
        """Start a new continuous record at time ``t`` [s since origin] with value ``x``."""
        self._t_prev, self._x_prev = t, x
        self._k_next = math.ceil(t * self._fs - 1e-9)
        self._t_start = t
        # steady states: a constant start (an offset) sets off no filter transient
        self._alias.settle(x)
        self._high.settle(x)
        self._band.settle(0.0)
        self._carry = np.empty(0)
        self._ring.clear()
        self._low_ring.clear()
        self._rms_ring.clear()
        self._refits_since_search = 0
        self._t_last_c = t
        self._tracked = ()
        self._largest_hz = math.nan  # the last fit's largest mode that the signal can hold

    def _ingest(self, stamps: np.ndarray, x: np.ndarray) -> None:
        if self._origin is None:
            self._origin = int(stamps[0])
            self._restart(0.0, float(x[0]))
        t = (stamps - self._origin) * 1e-9
        dt = np.diff(np.concatenate(([self._t_prev], t)))
        breaks = np.flatnonzero(dt > self._max_gap)
        start = 0
        for b in [*breaks.tolist(), t.size]:
            if b > start:
                self._resample(t[start:b], x[start:b])
            if b < t.size:
                self._counts["gaps"] += 1
                self._restart(float(t[b]), float(x[b]))
                start = b + 1

    def _resample(self, t: np.ndarray, x: np.ndarray) -> None:
        k_last = math.floor(float(t[-1]) * self._fs + 1e-9)
        if k_last >= self._k_next:
            grid = np.arange(self._k_next, k_last + 1) / self._fs
            values = np.interp(grid, np.concatenate(([self._t_prev], t)), np.concatenate(([self._x_prev], x)))
            self._k_next = k_last + 1
            self._counts["grid_samples"] += values.size
            self._filter(values)
        self._t_prev, self._x_prev = float(t[-1]), float(x[-1])

    def _filter(self, values: np.ndarray) -> None:
        low = self._alias.filter(values)
        d = self._decimation
        if d > 1:
            low = np.concatenate((self._carry, low))
            n = low.size // d * d
            self._carry = low[n:]
            low = _block_mean(low[:n], d)
        if low.size == 0:
            return
        wide = self._high.filter(low)
        self._ring.extend(wide)
        self._low_ring.extend(low)
        band = self._band.filter(wide)
        self._rms_ring.extend(band)
        # time of the newest band-passed sample: the last grid sample of its block
        self._t_last_c = (self._k_next - 1 - self._carry.size) / self._fs

    # ----- fitting -----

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

    def _search(self, wide: np.ndarray) -> tuple[list[float], float]:
        """Return the frequencies [Hz] of significant spectral peaks, and of the most prominent one.

        Segments of the buffer a factor 4 apart in length each look for peaks that have between 2
        and 8 periods in them: a mode counts where it dominates its last few periods, so a swept
        frequency's past does not come back as a mode, and a newly grown one is seen at once. Long
        segments are block-averaged first, to no less than twice the anti-alias edge: more would
        fold what lies above the band onto the segment's few periods (a 9 Hz tone showed up as a
        0.4 Hz peak).
        """
        s = self.settings
        n = min(wide.size, self._n_search)
        peaks: list[tuple[float, float]] = []
        best_q, best_f = 0.0, math.nan
        while n >= _MIN_SEARCH_POINTS:
            d = max(1, min(self._search_decimation, n // _SEARCH_POINTS))
            m = n // d
            seg = wide[wide.size - m * d :]
            if d > 1:
                seg = _block_mean(seg, d)
            nfft = max(1 << (m - 1).bit_length(), 256)  # zero-padded: enough bins in a short segment
            power = np.abs(np.fft.rfft(seg * _hann(m), nfft)) ** 2
            df = self._fs_c / d / nfft
            shorter = n // 4 >= _MIN_SEARCH_POINTS
            f_min = max(2.0 * self._fs_c / n, s.band_low_hz)
            f_max = min(8.0 * self._fs_c / n if shorter else s.band_high_hz, s.band_high_hz)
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

    def _window(self, freqs: list[float], n_avail: int) -> tuple[int, int]:
        """Return the decimation and the number of points of the window for modes at ``freqs``."""
        s = self.settings
        f_lo, f_hi = min(freqs), max(freqs)
        d1 = max(1, int(self._fs_c // (s.points_per_period * f_hi)))
        n_win = max(int(round(s.window_periods / f_lo * self._fs_c)), _MIN_POINTS * d1)
        n_win = min(n_win, n_avail)
        if n_win // d1 > _MAX_POINTS:
            # too many points: fewer per period of the fastest mode, down to a safe margin to aliasing
            d1 = min(int(math.ceil(n_win / _MAX_POINTS)), max(1, int(self._fs_c // (3.0 * f_hi))))
            n_win = min(n_win, _HARD_MAX_POINTS * d1)
        if n_win // d1 < _MIN_POINTS:
            d1 = max(1, n_win // _MIN_POINTS)
        return d1, n_win // d1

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
            peaks, best = self._search(wide)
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
        d1, k = self._window(freqs, n_avail)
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

    def _onset(self, wide: np.ndarray, f_hz: float) -> int | None:
        """Return the index in ``wide`` where an oscillation set in at once (a kick), or None.

        The RMS over a half period of the mode rising ``_ONSET_RATIO`` times above every half
        period of the last half period of ``band_low_hz`` is more than any oscillating mode does
        (see the constant): a kick or a kerb. (The look back that long keeps a slower oscillation's
        zero crossings, seen in blocks of a faster mode or of noise, from counting as quiet.) The
        periods seen then restart there (validity needs ``min_periods`` after it) and the fit
        window starts there too: a window reaching back into the quiet before a kick is fitted as
        growth by any exponential model (a decaying kick response read +0.5 1/s).
        """
        half = max(_ONSET_MIN_BLOCK, int(round(0.5 * self._fs_c / f_hz)))
        n_blocks = wide.size // half
        if n_blocks < 2:
            return None
        seg = wide[wide.size - n_blocks * half :].reshape(n_blocks, half)
        rms = np.sqrt(np.einsum("ij,ij->i", seg, seg) / half)
        look = max(1, int(math.ceil(0.5 * self._fs_c / self.settings.band_low_hz / half)))
        before = np.maximum.accumulate(rms[:-1])  # the loudest block before each, from the start...
        if n_blocks - 1 >= look:  # ...or within the look back
            before[look - 1 :] = np.lib.stride_tricks.sliding_window_view(rms[:-1], look).max(axis=1)
        floor = self.settings.noise_floor / math.sqrt(2.0)  # the RMS of a sinusoid at the floor
        loud = rms[1:]
        risen = (loud >= _ONSET_RATIO * np.maximum(before, floor)) & (loud >= floor) & (loud > 0)
        rises = np.flatnonzero(risen)
        if rises.size == 0:
            return None
        j = int(rises[-1])  # the last quiet block; the rise is in block j + 1
        start = wide.size - (n_blocks - j) * half
        pair = np.abs(wide[start : start + 2 * half])
        onset = start + int(np.argmax(pair >= _ONSET_LEVEL * pair[half:].max()))
        t_onset = self._t_last_c - (wide.size - 1 - onset) / self._fs_c
        if t_onset > self._t_start:
            self._t_start = t_onset
        return onset

    def _stop(self, low: np.ndarray, wide: np.ndarray) -> int | None:
        """Return the index in ``low`` (the fit's samples before the high-pass) where the motion stopped.

        :func:`.drop_index` in half periods of the tracked mode, when it is alone and the last fit's
        largest: a larger motion looks stopped near its peaks in shorter blocks, and two modes'
        RMS about a half period's mean can fall fourfold from one to the next (0.1 at 2 Hz with
        0.05 at 4.4 Hz). A second mode growing twofold across the window is no mode but the fit's
        answer to a stop (a 0.7 Hz tone quenched in 0.1 s read as a 1 Hz mode growing in
        antiphase). As after a kick, the periods seen and the window restart there, the modes
        tracked forgotten. None: no stop.
        """
        mode, *second = self._tracked
        if not abs(self._largest_hz / mode.frequency_hz - 1.0) <= 0.1:  # also for NaN
            return None
        if second and second[0].growth_rate_1_s * self._estimate.window_s < math.log(2.0):
            return None
        half = max(_ONSET_MIN_BLOCK, int(round(0.5 * self._fs_c / mode.frequency_hz)))
        floor_rms = self.settings.noise_floor / math.sqrt(2.0)  # a sinusoid's at the floor
        stop = drop_index(low, wide, half, floor_rms)
        if stop is None:
            return None
        t_stop = self._t_last_c - (low.size - 1 - stop) / self._fs_c
        self._t_start = max(self._t_start, min(t_stop, self._t_last_c))
        self._tracked = ()
        return stop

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

    def _refit(self, y: np.ndarray, modes: list[complex], transients: np.ndarray, d1: int):
        """Return SNR, growth-rate standard deviation [1/s] and amplitude now of the poles ``modes``.

        Amplitudes are refitted by least squares on the chosen modes and the transients alone,
        which attains the Cramer-Rao bound (the pencil's own are 1.3 times noisier, as poles that
        fit noise near a mode take from it), and what that leaves is the noise. Per-mode values
        are plain Python: for one or two modes, numpy's per-call cost would dominate.
        """
        k = y.size
        fs_fit = self._fs_c / d1
        m = len(modes)
        poles = np.concatenate((modes, np.conj(modes), transients))
        c, residual = least_squares_amplitudes(y, poles)
        # The input's noise density from the residual, block-averaged down to a rate at which the
        # noise the anti-alias filter left is white: oversampled coloured noise looks smaller per
        # sample than its density at the mode says (the SNR came out 3 dB too high at 25 Hz).
        d_w = max(1, int(fs_fit / (2.5 * self._f_alias)))
        k_w = k // d_w
        r_w = _block_mean(residual[k - k_w * d_w :], d_w) if d_w > 1 else residual
        dof = max(k_w - 2 * poles.size, 1)
        density = max(float(r_w @ r_w) / dof / self._noise_bandwidth(d1 * d_w), 1e-300)
        # The amplitude now is the mode's at the window's end, refitted as a steady mode unless its
        # growth rate is significant (a likelihood-ratio choice between the two models): at 3
        # periods of 25 Hz and 20 dB the rate's own noise, carried over half a window, made the
        # amplitude 1.5 times noisier than the Cramer-Rao bound. The noise comes from few degrees
        # of freedom in a short window, hence Student's t rather than the normal quantile.
        limit = _significant(dof)
        snr, std, s_now, gains = [], [], [], []
        for j, zj in enumerate(modes):
            sj = cmath.log(zj) * fs_fit
            gain = self._gain(sj, d1)
            r2 = abs(zj) ** 2
            sums = (1.0 - r2**k) / (1.0 - r2) if abs(r2 - 1.0) > 1e-9 else float(k)
            # matched-filter SNR: twice the mode's input-referred energy [unit^2 s] over the density
            snr_j = 4.0 * abs(complex(c[j])) ** 2 * sums / (gain**2 * fs_fit * density)
            std_j = _PENCIL_EFFICIENCY * math.sqrt(6.0 / max(snr_j, 1e-300)) * fs_fit / k
            snr.append(snr_j)
            std.append(std_j)
            steady = abs(sj.real) <= limit * std_j
            s_now.append(1j * sj.imag if steady else sj)
            gains.append(self._gain(1j * sj.imag, d1) if steady else gain)
        now = [cmath.exp(sj / fs_fit) for sj in s_now]
        poles[: 2 * m] = np.concatenate((now, np.conj(now)))
        if s_now[0].real == 0.0:
            # A steady first mode: its frequency by maximum likelihood (least squares), one
            # parabolic step from the pencil's, which has 1.5 times the bound's scatter; the
            # amplitudes are those at the pencil's frequency (a second-order difference).
            w, c = self._refine(y, s_now[0].imag / fs_fit, poles, m)
            s_now[0] = 1j * w * fs_fit
            gains[0] = self._gain(s_now[0], d1)
        elif s_now != [cmath.log(zj) * fs_fit for zj in modes]:
            c, _ = least_squares_amplitudes(y, poles)
        amplitude = [2.0 * abs(complex(c[j])) * abs(now[j]) ** (k - 1) / gains[j] for j in range(m)]
        frequency = [sj.imag / (2 * math.pi) for sj in s_now]
        return snr, std, amplitude, frequency

    @staticmethod
    def _refine(y: np.ndarray, w: float, poles: np.ndarray, m: int) -> tuple[float, np.ndarray]:
        """Return the frequency [rad/sample] near ``w`` of the steady first mode that best fits ``y``.

        ``poles`` holds ``m`` modes, their conjugates and the transients; the first mode's pair is
        varied. The residual of the least-squares fit is quadratic in its frequency near the
        minimum: three residuals a tenth of a bin apart place the minimum by a parabola. Returns
        the amplitudes at ``w`` too.
        """
        step = 0.1 / y.size
        trial = poles.copy()
        r = []
        for wj in (w - step, w + step, w):
            z = cmath.exp(1j * wj)
            trial[0], trial[m] = z, z.conjugate()
            c, residual = least_squares_amplitudes(y, trial)
            r.append(float(residual @ residual))
        below, above, centre = r
        curvature = below - 2.0 * centre + above
        if curvature <= 0.0:
            return w, c
        shift = 0.5 * step * (below - above) / curvature
        return (w + shift if abs(shift) <= 2.0 * step else w), c

    def _cycle_amplitude(self, band: np.ndarray, mode: _Mode) -> tuple[float, bool]:
        """Return the in-phase/quadrature amplitude at the mode's frequency over the last period."""
        n = int(round(self._fs_c / mode.frequency_hz))
        if n < 4 or n > band.size:
            return math.nan, False
        w = 2 * math.pi * mode.frequency_hz
        phase = (w / self._fs_c) * np.arange(n)
        cos, sin = np.cos(phase), np.sin(phase)
        x = band[-n:]
        # the 2x2 normal equations of x ~ a cos + b sin, solved in closed form
        cc, ss, cs, xc, xs = (
            float(cos @ cos),
            float(sin @ sin),
            float(cos @ sin),
            float(x @ cos),
            float(x @ sin),
        )
        det = cc * ss - cs * cs
        a, b = (xc * ss - xs * cs) / det, (xs * cc - xc * cs) / det
        amplitude = math.hypot(a, b) / self._gain(1j * w, 1)
        return amplitude, bool(mode.valid and amplitude >= self.settings.noise_floor)
