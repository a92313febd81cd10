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

Resonance band of a mode with characteristic root lambda = -sigma + j omega_d (the model's own
linearisation, :meth:`WheelsetRumbling.vertical_mode_roots`): the mode's pole term
1/(j omega - lambda) of the frequency response falls to 1/sqrt(2) of its peak (half power) at
omega = omega_d +- sigma, so the band is f_d +- sigma/(2 pi), f_d = omega_d/(2 pi). It equals the
half-power band f_n (1 +- zeta) of a single-degree-of-freedom oscillator to first order in
zeta = sigma/|lambda| (f_n = |lambda|/(2 pi)). On the stiff track (paper's lambda_4, lambda_5):
in phase 100.35 +- 7.11 Hz, anti-phase 114.43 +- 9.99 Hz. An order *sits in a band* in a window when
n f_rot of that window lies in it; the detuning (n f_rot - f_d)/(sigma/(2 pi)) is in half-bandwidths
(|detuning| <= 1 inside). A present order is *resonant* when it sits in a band in at least one
window; its ``mode`` is the mode it sits in for the most windows.
"""

from __future__ import annotations

import math
import os
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field, fields, replace

import numpy as np

from shimmy_ros.errors import ParameterError, ShimmyError

__all__ = [
    "BagHarmonics",
    "HarmonicAnalysis",
    "HarmonicOrder",
    "HarmonicSettings",
    "WheelsetMode",
    "analyse_harmonics",
    "harmonics_of_bag",
    "modes_of_model",
    "rotation_frequency_hz",
]

_NS = 1_000_000_000
_MAX_FREQUENCY_FRACTION = 0.25  # of the sample rate: at least 4 samples per period (spline error <= 1.4 %)
_LOWPASS_ORDER = 8
_MAIN_LOBE_BINS = 2  # Hann


def rotation_frequency_hz(speed_m_s, rolling_radius_m: float):
    """Return the wheel's rotation frequency v / (2 pi R) [Hz] for speed [m/s] and rolling radius [m]."""
    if not rolling_radius_m > 0:
        raise ParameterError(f"rolling radius must be > 0 m, got {rolling_radius_m}")
    return np.asarray(speed_m_s, dtype=float) / (2.0 * math.pi * rolling_radius_m)


@dataclass(frozen=True)
class WheelsetMode:
    """A mode by its characteristic root ``root`` [1/s] (lambda = -sigma + j omega_d, omega_d > 0)."""

    name: str
    root: complex

    @classmethod
    def from_frequency(cls, name: str, natural_frequency_hz: float, damping_ratio: float) -> WheelsetMode:
        """Return the mode of natural frequency f_n [Hz] and damping ratio zeta (0 <= zeta < 1)."""
        if not (natural_frequency_hz > 0 and 0 <= damping_ratio < 1):
            raise ParameterError(
                f"mode {name}: need natural frequency > 0 Hz and 0 <= damping ratio < 1, "
                f"got {natural_frequency_hz}, {damping_ratio}"
            )
        w = 2.0 * math.pi * natural_frequency_hz
        return cls(name, complex(-damping_ratio * w, w * math.sqrt(1.0 - damping_ratio**2)))

    @property
    def natural_frequency_hz(self) -> float:
        """Return f_n = |lambda| / (2 pi) [Hz]."""
        return abs(self.root) / (2.0 * math.pi)

    @property
    def damped_frequency_hz(self) -> float:
        """Return f_d = Im lambda / (2 pi) [Hz], the band's centre."""
        return abs(self.root.imag) / (2.0 * math.pi)

    @property
    def damping_ratio(self) -> float:
        """Return the damping ratio zeta = -Re lambda / |lambda|."""
        return -self.root.real / abs(self.root)

    @property
    def half_bandwidth_hz(self) -> float:
        """Return sigma / (2 pi) [Hz], half the width of the half-power band."""
        return abs(self.root.real) / (2.0 * math.pi)

    @property
    def band_hz(self) -> tuple[float, float]:
        """Return the resonance (half-power) band f_d +- sigma/(2 pi) [Hz] (see the module docstring)."""
        return (
            self.damped_frequency_hz - self.half_bandwidth_hz,
            self.damped_frequency_hz + self.half_bandwidth_hz,
        )

    def detuning(self, frequency_hz):
        """Return (f - f_d) / (sigma / (2 pi)): in half-bandwidths, |detuning| <= 1 inside the band."""
        return (np.asarray(frequency_hz, dtype=float) - self.damped_frequency_hz) / self.half_bandwidth_hz

    def as_dict(self) -> dict:
        """Return the mode as plain numbers (JSON)."""
        return {
            "name": self.name,
            "root_1_s": [self.root.real, self.root.imag],
            "natural_frequency_hz": self.natural_frequency_hz,
            "damped_frequency_hz": self.damped_frequency_hz,
            "damping_ratio": self.damping_ratio,
            "band_hz": list(self.band_hz),
        }


def modes_of_model(model) -> tuple[WheelsetMode, ...]:
    """Return the wheelset modes of a single-point ``model`` from its own linearisation.

    Uses ``vertical_mode_roots()`` (wheelset_rumbling: the lowest oscillatory root of the in-phase and
    of the anti-phase pattern, the paper's lambda_4 and lambda_5); a model without it has none.
    """
    picker = getattr(model, "vertical_mode_roots", None)
    if picker is None:
        return ()
    in_phase, anti_phase = (complex(np.asarray(r).reshape(-1)[0]) for r in picker())
    return (WheelsetMode("in_phase", in_phase), WheelsetMode("anti_phase", anti_phase))


@dataclass(frozen=True)
class HarmonicSettings:
    """Settings of :func:`analyse_harmonics` (see the module docstring for their role).

    - ``max_order``: highest order n looked for (the wheelset model has rim harmonics 1..10).
    - ``window_revolutions``: revolutions per DFT window; the order resolution is its inverse.
    - ``min_significance_db`` [dB]: least amplitude over floor of a present order.
    - ``noise_floor`` [channel unit]: amplitudes below it are never present.
    - ``dynamic_range_db`` [dB]: orders further below the strongest one are never present.
    - ``max_gap_s`` [s]: a longer gap between two samples splits the record.
    - ``min_rotation_hz`` [Hz]: slower rotation (standstill) splits the record.
    """

    max_order: int = 10
    window_revolutions: int = 16
    min_significance_db: float = 10.0
    noise_floor: float = 0.0
    dynamic_range_db: float = 60.0
    max_gap_s: float = 0.05
    min_rotation_hz: float = 0.1

    def __post_init__(self) -> None:
        """Refuse settings that cannot work, naming the setting."""
        for f in fields(self):
            value = getattr(self, f.name)
            if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value):
                raise ParameterError(f"harmonic setting {f.name} must be a finite number, got {value!r}")
        for name in ("max_order", "window_revolutions"):
            value = getattr(self, name)
            if int(value) != value or not 1 <= value <= 1000:
                raise ParameterError(f"harmonic setting {name} must be an integer in [1, 1000], got {value}")
        if self.window_revolutions < 4:
            raise ParameterError(
                f"harmonic setting window_revolutions must be >= 4 (the floor needs bins between orders), "
                f"got {self.window_revolutions}"
            )
        for name in ("max_gap_s", "min_rotation_hz", "dynamic_range_db"):
            if getattr(self, name) <= 0:
                raise ParameterError(f"harmonic setting {name} must be > 0, got {getattr(self, name)}")
        if self.noise_floor < 0:
            raise ParameterError(f"harmonic setting noise_floor must be >= 0, got {self.noise_floor}")

    @property
    def samples_per_revolution(self) -> int:
        """Return the angle-grid points per revolution: 8 per period of the highest order."""
        return 8 * int(self.max_order)


@dataclass(frozen=True)
class HarmonicOrder:
    """One order n of the rotation frequency in the channel (amplitudes zero to peak, channel unit).

    ``frequency_hz`` is n times the mean rotation frequency over the windows used, ``frequency_min_hz``
    / ``frequency_max_hz`` its extremes over them; ``mode`` names the mode band it sits in (None if
    none), ``band_fraction`` the share of windows in that band, ``nearest_mode`` and ``detuning`` the
    mode whose band centre is nearest to ``frequency_hz`` and the distance in half-bandwidths.
    """

    order: int
    frequency_hz: float
    frequency_min_hz: float
    frequency_max_hz: float
    amplitude: float
    floor: float
    significance_db: float
    present: bool
    windows: int
    resonant: bool = False
    mode: str | None = None
    band_fraction: float = 0.0
    nearest_mode: str | None = None
    detuning: float = math.nan

    def as_dict(self) -> dict:
        """Return the order as plain values (JSON: NaN as None)."""
        return {f.name: _plain(getattr(self, f.name)) for f in fields(self)}


@dataclass
class HarmonicAnalysis:
    """Orders found in a channel, the modes judged against, and the order track per window.

    ``track_amplitude`` has one row per window (``track_t_s`` [s] from the first sample, the window's
    mean ``track_rotation_hz``) and one column per order 1..max_order, NaN where an order was left out.
    """

    orders: list[HarmonicOrder]
    modes: tuple[WheelsetMode, ...]
    samples: int
    dropped: int
    revolutions: float
    track_t_s: np.ndarray
    track_rotation_hz: np.ndarray
    track_amplitude: np.ndarray
    settings: HarmonicSettings = field(default_factory=HarmonicSettings)

    def present(self) -> list[HarmonicOrder]:
        """Return the present orders, most significant first."""
        return sorted((o for o in self.orders if o.present), key=lambda o: -o.significance_db)

    def left_out(self) -> list[int]:
        """Return the orders up to ``max_order`` not analysed: no window, or above 0.25 of the sample rate."""
        done = {o.order for o in self.orders}
        return [n for n in range(1, int(self.settings.max_order) + 1) if n not in done]

    def resonant(self) -> list[HarmonicOrder]:
        """Return the present orders that sit in a mode's band."""
        return [o for o in self.present() if o.resonant]

    def verdict(self) -> str:
        """Return one line a person understands: the orders found and which is resonant with which mode."""
        found = self.present()
        if self.track_t_s.size == 0:
            return f"no window of {self.settings.window_revolutions} revolutions without a gap in the record"
        if not found:
            return "no harmonic of the wheel rotation above the floor"
        names = ", ".join(
            f"{o.order} ({o.frequency_hz:.1f} Hz)" for o in sorted(found, key=lambda o: o.order)
        )
        hot = self.resonant()
        if not self.modes:
            tail = "no modes given: resonance not judged"
        elif not hot:
            tail = "none in a mode's resonance band"
        else:
            tail = "; ".join(
                f"order {o.order} in the {o.mode} band ({_band_text(self._mode(o.mode))})" for o in hot
            )
        return f"orders {names}; {tail}"

    def _mode(self, name: str | None) -> WheelsetMode:
        return next(m for m in self.modes if m.name == name)

    def as_dict(self) -> dict:
        """Return everything as plain values (JSON)."""
        rotation = self.track_rotation_hz
        return {
            "verdict": self.verdict(),
            "orders": [o.as_dict() for o in self.orders],
            "present": [o.order for o in self.present()],
            "left_out": self.left_out(),
            "resonant": [{"order": o.order, "mode": o.mode} for o in self.resonant()],
            "modes": [m.as_dict() for m in self.modes],
            "samples": self.samples,
            "dropped": self.dropped,
            "revolutions": self.revolutions,
            "windows": int(rotation.size),
            "rotation_hz": {
                "mean": _plain(float(rotation.mean())) if rotation.size else None,
                "min": _plain(float(rotation.min())) if rotation.size else None,
                "max": _plain(float(rotation.max())) if rotation.size else None,
            },
            "settings": {f.name: getattr(self.settings, f.name) for f in fields(self.settings)},
        }


def _plain(value):
    if isinstance(value, float | np.floating):
        return float(value) if math.isfinite(value) else None
    if isinstance(value, np.integer | np.bool_):
        return value.item()
    return value


def _band_text(mode: WheelsetMode) -> str:
    lo, hi = mode.band_hz
    return f"{lo:.1f}-{hi:.1f} Hz"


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


# ------------------------------------------------------------------------------------------ on a bag
JOINT_STATE = "sensor_msgs/msg/JointState"
WRENCH = "geometry_msgs/msg/WrenchStamped"
SPEED_TYPES = ("geometry_msgs/msg/TwistStamped", "geometry_msgs/msg/Twist", "nav_msgs/msg/Odometry")
JOINT_FIELDS = ("position", "velocity", "effort")
WRENCH_FIELDS = tuple(f"{v}.{a}" for v in ("force", "torque") for a in "xyz")


@dataclass
class BagHarmonics:
    """The harmonic analysis of one bag channel, with where the channel and rotation came from."""

    channel: str
    topic: str
    rotation_source: str
    modes_source: str
    analysis: HarmonicAnalysis

    def as_dict(self) -> dict:
        """Return everything as plain values (JSON)."""
        return {
            "channel": self.channel,
            "topic": self.topic,
            "rotation_source": self.rotation_source,
            "modes_source": self.modes_source,
            **self.analysis.as_dict(),
        }


def _header_ns(msg, log_time_ns: int) -> int:
    header = getattr(msg, "header", None)
    if header is None:
        return log_time_ns
    return int(header.stamp.sec) * _NS + int(header.stamp.nanosec)


def _hold(at_ns: np.ndarray, stamps_ns: list[int], values: list[float], before: float) -> np.ndarray:
    """Return the last value at or before each of ``at_ns`` (``before`` ahead of the first)."""
    if not stamps_ns:
        return np.full(at_ns.shape, before)
    order = np.argsort(np.asarray(stamps_ns), kind="stable")
    s, v = np.asarray(stamps_ns)[order], np.asarray(values, dtype=float)[order]
    i = np.searchsorted(s, at_ns, side="right") - 1
    first = before if math.isfinite(before) else v[0]
    return np.where(i >= 0, v[np.maximum(i, 0)], first)


def harmonics_of_bag(
    bag,
    *,
    joint: str | None = None,
    channel: str = "position",
    state_topic: str | None = None,
    wrench_topic: str | None = None,
    speed_topic: str | None = None,
    rotation_hz: float | None = None,
    wheel_radius_m: float | None = None,
    modes: Sequence[WheelsetMode] | None = None,
    parameters: Mapping[str, float] | None = None,
    settings: HarmonicSettings | None = None,
) -> BagHarmonics:
    """Run :func:`analyse_harmonics` on a channel of ``bag`` (a :class:`~shimmy_ros.bag.reader.Bag` or path).

    ``channel`` is a JointState field (``position``, ``velocity``, ``effort``) of ``joint`` (default:
    the first joint of the bag's model, e.g. ``wheel_left``) or a WrenchStamped field (``force.z``...,
    the sim's ``caster/tyre_wrench``: the wheelset's total bogie force). The rotation frequency is
    ``rotation_hz`` if given, else the towing speed of the speed topic (held from message to message,
    as the sim applies each speed on receipt; before the first one the run's ``towing_speed``) over
    2 pi R, else the run's constant ``towing_speed`` over 2 pi R. R and the modes come from the bag's
    model (run configuration: model, parameter set, parameters, ``parameters`` overriding them) unless
    ``wheel_radius_m`` / ``modes`` are given.
    """
    from shimmy_ros.bag.reader import Bag, read_bag, schema_decoders
    from shimmy_ros.models import create_model

    if not isinstance(bag, Bag):
        bag = read_bag(os.fspath(bag))
    config = dict(bag.run_config or {})
    params = {k: float(v) for k, v in dict(config.get("parameters", {})).items()}
    params |= {k: float(v) for k, v in (parameters or {}).items()}
    model_name = str(config.get("model", ""))
    model = None
    if model_name:
        try:
            model = create_model(model_name, str(config.get("parameter_set", "")) or None, params)
        except ShimmyError as exc:
            raise ParameterError(f"the bag's model {model_name} cannot be built: {exc}") from exc
    if modes is not None:
        modes_source = "given"
    elif model is not None and modes_of_model(model):
        modes, modes_source = modes_of_model(model), f"{model_name} linearisation (vertical_mode_roots)"
    else:
        modes, modes_source = (), "none (give modes)"
    if wheel_radius_m is None and model is not None and "wheel_radius" in model.p:
        wheel_radius_m = float(model.p["wheel_radius"])
    config_speed = (
        float(model.p["towing_speed"]) if model is not None else params.get("towing_speed", math.nan)
    )

    if channel in JOINT_FIELDS:
        topic = bag.pick_topic(state_topic, (JOINT_STATE,), "state")
        if joint is None and model is not None and getattr(model, "joints", ()):
            joint = model.joints[0][0]
        if joint is None:
            raise ParameterError("give the joint: the bag names no model with joints")
        label = f"{joint}.{channel}"
    elif channel in WRENCH_FIELDS:
        topic = bag.pick_topic(wrench_topic, (WRENCH,), "wrench")
        label = channel
    else:
        raise ParameterError(
            f"channel must be one of {', '.join(JOINT_FIELDS + WRENCH_FIELDS)}, got {channel!r}"
        )
    if topic is None:
        raise ParameterError(
            f"no {'JointState' if channel in JOINT_FIELDS else 'WrenchStamped'} topic in the bag"
        )
    speed_topic = None if rotation_hz is not None else bag.pick_topic(speed_topic, SPEED_TYPES, "speed")
    if rotation_hz is None and wheel_radius_m is None:
        raise ParameterError("give the rotation frequency or the wheel radius: the bag names no wheel model")
    if rotation_hz is None and speed_topic is None and not math.isfinite(config_speed):
        raise ParameterError("give the rotation frequency: the bag has no speed topic and no towing_speed")

    decoders = schema_decoders(bag.mcap_path)
    stamps: list[int] = []
    values: list[float] = []
    speed_stamps: list[int] = []
    speeds: list[float] = []
    topics = [topic] + ([speed_topic] if speed_topic else [])
    for message in bag.messages(topics):
        decoded = decoders[message.type_name](message.data)
        stamp = _header_ns(decoded, message.log_time_ns)
        if message.topic == speed_topic:
            twist = getattr(decoded, "twist", decoded)
            speed_stamps.append(stamp)
            speeds.append(float(getattr(twist, "twist", twist).linear.x))
            continue
        if channel in WRENCH_FIELDS:
            vector, axis = channel.split(".")
            value = float(getattr(getattr(decoded.wrench, vector), axis))
        else:
            names = list(decoded.name)
            if joint not in names:
                continue
            column = getattr(decoded, channel)
            i = names.index(joint)
            value = float(column[i]) if len(column) > i else math.nan
        stamps.append(stamp)
        values.append(value)
    if not stamps:
        raise ParameterError(f"no samples of {label} on {topic}")
    at = np.asarray(stamps, dtype=np.int64)
    if rotation_hz is not None:
        rotation, source = float(rotation_hz), f"given: {float(rotation_hz):g} Hz"
    elif speed_topic is not None and speeds:
        rotation = rotation_frequency_hz(_hold(at, speed_stamps, speeds, config_speed), wheel_radius_m)
        source = f"{speed_topic} linear.x / (2 pi {wheel_radius_m:g} m)"
    else:
        if not math.isfinite(config_speed):
            raise ParameterError(
                f"no speed on {speed_topic} and no towing_speed: give the rotation frequency"
            )
        rotation = float(rotation_frequency_hz(config_speed, wheel_radius_m))
        source = f"run towing_speed {config_speed:g} m/s / (2 pi {wheel_radius_m:g} m)"
    analysis = analyse_harmonics(at, values, rotation, tuple(modes), settings)
    return BagHarmonics(label, topic, source, modes_source, analysis)
