"""Split a recorded caster angle into kick responses, each at one towing speed.

The treadmill test of beregi2019brush (sect. 2) kicks the caster with an impact hammer at several
towing speeds and watches each response decay or grow; a vehicle's kerb strikes are the same test
in service. A response starts at a kick, from the bag's ``caster/kick`` messages when it has them,
else where the angle's RMS over half a period rises fourfold (the streaming estimator's kick rule,
``_Restarts._onset`` in :mod:`shimmy_ros.estimation.estimator.restarts`, with its constants), and it
ends at the next kick, at the end of the data or where it decayed into the noise. Its towing speed
is the speed series over it: constant within a tolerance, else the response is skipped or its mean
is used (``speed_policy``), as each response's ``speed_note`` says.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from scipy.ndimage import maximum_filter1d

from shimmy_ros.errors import ParameterError
from shimmy_ros.estimation.estimator import EstimatorSettings
from shimmy_ros.estimation.estimator.restarts import _ONSET_LEVEL, _ONSET_MIN_BLOCK, _ONSET_RATIO

__all__ = ["Response", "ResponseSettings", "find_responses", "noise_std", "dominant_frequency_hz"]

_ESTIMATOR = EstimatorSettings()
SPEED_POLICIES = ("skip", "mean")


@dataclass(frozen=True)
class ResponseSettings:
    """How responses are found and which are kept.

    ``noise_ratio``: a half period whose RMS falls below this many times the noise's standard
    deviation has decayed into the noise (twice: the response's own RMS is then below sqrt(3) times
    the noise's, about 5 dB). ``min_periods``: fewer periods above the noise hold too little for a
    decay rate. ``band_low_hz`` / ``band_high_hz`` / ``noise_floor``: the estimator's defaults
    (:class:`~shimmy_ros.estimation.estimator.EstimatorSettings`).
    """

    speed_tolerance: float = 0.02  # relative change of the towing speed over a response
    speed_policy: str = "skip"  # or "mean": use the mean speed of a response whose speed changed
    min_periods: float = 3.0
    noise_ratio: float = 2.0
    band_low_hz: float = _ESTIMATOR.band_low_hz
    band_high_hz: float = _ESTIMATOR.band_high_hz
    noise_floor: float = _ESTIMATOR.noise_floor  # rad: amplitudes below it are never a response

    def __post_init__(self) -> None:
        """Refuse settings no response could meet."""
        if self.speed_policy not in SPEED_POLICIES:
            raise ParameterError(
                f"speed policy must be one of {', '.join(SPEED_POLICIES)}, not {self.speed_policy}"
            )
        if not self.speed_tolerance >= 0 or not self.min_periods > 0 or not self.noise_ratio > 0:
            raise ParameterError("speed_tolerance must be >= 0, min_periods and noise_ratio > 0")


@dataclass
class Response:
    """One kick's response: samples from the kick [s, rad], its speed [m/s] and why it ends or is skipped."""

    index: int
    kick_ns: int
    end_ns: int
    kick_source: str  # "topic" (a caster/kick message) or "detected" (the RMS rise)
    end_reason: str  # "next kick", "end of data", "decayed into the noise"
    t_s: np.ndarray = field(repr=False)
    angle_rad: np.ndarray = field(repr=False)
    frequency_hz: float
    periods_above_noise: float
    noise_std_rad: float
    speed_m_s: float = math.nan
    speed_note: str = ""
    skipped: str = ""  # why the response is not measured; "" when it is
    source: str = ""  # the bag it came from

    def as_dict(self) -> dict:
        """Return a JSON-friendly summary (no samples)."""
        return {
            "index": self.index,
            "source": self.source,
            "kick_ns": self.kick_ns,
            "duration_s": (self.end_ns - self.kick_ns) * 1e-9,
            "kick_source": self.kick_source,
            "end_reason": self.end_reason,
            "frequency_hz": _finite(self.frequency_hz),
            "periods_above_noise": round(self.periods_above_noise, 2),
            "speed_m_s": _finite(self.speed_m_s),
            "speed_note": self.speed_note,
            "skipped": self.skipped,
        }


def _finite(value: float) -> float | None:
    return float(value) if math.isfinite(value) else None


def noise_std(x: np.ndarray) -> float:
    """Return the standard deviation [unit of ``x``] of white noise on a well-sampled signal.

    From the median absolute second difference: a sinusoid sampled 20 times per period keeps
    (2 pi / 20)^2 = 10 % of its amplitude there, white noise sqrt(6) times its deviation, and the
    median ignores the kicks.
    """
    if x.size < 5:
        return 0.0
    d2 = np.diff(x, 2)
    return float(1.4826 * np.median(np.abs(d2 - np.median(d2))) / math.sqrt(6.0))


def dominant_frequency_hz(x: np.ndarray, fs_hz: float, low_hz: float, high_hz: float) -> float:
    """Return the frequency [Hz] of the largest spectral peak of ``x`` in [low_hz, high_hz], NaN if none."""
    n = x.size
    if n < 8:
        return math.nan
    padded = 1 << int(math.ceil(math.log2(4 * n)))  # zero padding: the peak to a quarter bin
    spectrum = np.abs(np.fft.rfft((x - x.mean()) * np.hanning(n), padded))
    freqs = np.fft.rfftfreq(padded, 1.0 / fs_hz)
    band = (freqs >= low_hz) & (freqs <= min(high_hz, 0.45 * fs_hz))
    if not band.any() or not spectrum[band].max() > 0:
        return math.nan
    return float(freqs[band][np.argmax(spectrum[band])])


def _block_rms(x: np.ndarray, half: int) -> np.ndarray:
    """Return the RMS of ``x`` over the ``half`` samples ending at each index >= half (sliding)."""
    c = np.concatenate(([0.0], np.cumsum(x * x)))
    return np.sqrt(np.maximum(c[half:] - c[:-half], 0.0) / half)


def _detect_kicks(x: np.ndarray, half: int, floor_rms: float) -> list[int]:
    """Return the indices where an oscillation set in at once: the estimator's onset rule, offline.

    As ``_Restarts._onset``: the RMS over half a period rising ``_ONSET_RATIO`` times above every
    half period before it (within a period here: offline, the record's own frequency is known, so
    the estimator's look back over half a period of ``band_low_hz`` is not needed) and above the
    floor; the onset is the first sample past ``_ONSET_LEVEL`` of the loud block's peak. Sliding,
    not in fixed blocks: a kick late in a block would otherwise raise two blocks by less than four
    times each. A kick into a response still ringing at more than a quarter of the new one's RMS is
    not seen (a bag with ``caster/kick`` messages has no such blind spot).
    """
    rms = _block_rms(x, half)  # rms[k]: over x[k : k + half]
    if rms.size <= 2 * half:
        return []
    # the loudest half period of the period before each k: max(rms[k - 2 half .. k - half])
    # (a running maximum in O(n): a long bag's view of n x half samples would not be)
    loudest = maximum_filter1d(rms, size=half + 1, origin=-((half + 1) // 2))  # max(rms[j .. j + half])
    prior = np.maximum(loudest[: rms.size - 2 * half], floor_rms)
    k = np.arange(2 * half, rms.size)
    risen = rms[k] >= _ONSET_RATIO * prior
    kicks: list[int] = []
    for start in k[risen]:
        if kicks and start < kicks[-1] + 2 * half:
            continue  # the same rise seen from the next samples
        pair = np.abs(x[start : start + 2 * half])
        loud = pair[half:].max() if pair.size > half else pair.max()
        onset = int(start + np.argmax(pair >= _ONSET_LEVEL * loud))
        kicks.append(onset)
    return kicks


def _speed_over(
    settings: ResponseSettings,
    speed: tuple[np.ndarray, np.ndarray] | None,
    constant: float,
    start: int,
    end: int,
) -> tuple[float, str, str]:
    """Return (speed [m/s], note, skip reason) over stamps [start, end]."""
    if speed is None or speed[0].size == 0:
        if not math.isfinite(constant):
            return math.nan, "", "no towing speed (no speed topic, none in the run configuration)"
        return constant, "the run configuration's towing_speed", ""
    stamps, values = speed
    inside = (stamps >= start) & (stamps <= end)
    held = np.searchsorted(stamps, start, side="right") - 1  # the speed in force at the kick
    picked = values[inside]
    if held >= 0:
        picked = np.concatenate(([values[held]], picked))
    if picked.size == 0:
        picked = values[:1]  # the speed topic starts after the kick: its first value
    mean = float(np.mean(picked))
    change = float(np.ptp(picked) / abs(mean)) if mean != 0 else math.inf
    tol = settings.speed_tolerance
    if change <= tol:
        return mean, f"constant within {tol:.0%}", ""
    if settings.speed_policy == "mean":
        return mean, f"mean of a {change:.1%} change (> {tol:.0%})", ""
    return (
        mean,
        f"changed {change:.1%}",
        f"towing speed changed {change:.1%} (> {tol:.0%}) during the response",
    )


def find_responses(
    stamps_ns: np.ndarray,
    angle_rad: np.ndarray,
    *,
    speed: tuple[np.ndarray, np.ndarray] | None = None,
    constant_speed: float = math.nan,
    kick_stamps_ns: np.ndarray | None = None,
    settings: ResponseSettings | None = None,
    source: str = "",
) -> list[Response]:
    """Return every kick response in the series, the skipped ones with their reason.

    ``stamps_ns``: integer-ns stamps (increasing), ``angle_rad`` the caster angle; ``speed``: the
    towing speed's (stamps [ns], values [m/s]), else ``constant_speed``; ``kick_stamps_ns``: the kicks'
    stamps on the angle's clock (None: detected from the samples).
    """
    settings = settings or ResponseSettings()
    stamps = np.asarray(stamps_ns, dtype=np.int64)
    x = np.asarray(angle_rad, dtype=float)
    if stamps.size < 16:
        return []
    fs = 1e9 / float(np.median(np.diff(stamps)))
    dev = x - np.median(x)  # a steady turn is no response
    noise = noise_std(dev)
    floor_rms = max(settings.noise_ratio * noise, settings.noise_floor / math.sqrt(2.0))
    f0 = dominant_frequency_hz(dev, fs, settings.band_low_hz, settings.band_high_hz)
    if not math.isfinite(f0):
        return []
    half0 = max(_ONSET_MIN_BLOCK, int(round(0.5 * fs / f0)))
    if kick_stamps_ns is not None and len(kick_stamps_ns):
        kicks = sorted({int(np.searchsorted(stamps, k)) for k in np.asarray(kick_stamps_ns, dtype=np.int64)})
        kicks = [k for k in kicks if k < stamps.size - 1]
        origin = "topic"
    else:
        # a rise above the noise itself, as the estimator's above its floor: 16 samples of white noise
        # have an RMS four times their deviation about never (``_ONSET_MIN_BLOCK``)
        quiet_rms = max(noise, settings.noise_floor / math.sqrt(2.0))
        kicks, origin = _detect_kicks(dev, half0, quiet_rms), "detected"
    responses = []
    for i, start in enumerate(kicks):
        stop = kicks[i + 1] if i + 1 < len(kicks) else stamps.size
        end_reason = "next kick" if i + 1 < len(kicks) else "end of data"
        seg = dev[start:stop]
        f = dominant_frequency_hz(seg, fs, settings.band_low_hz, settings.band_high_hz)
        f = f if math.isfinite(f) else f0
        half = max(_ONSET_MIN_BLOCK, int(round(0.5 * fs / f)))
        above = 0
        if seg.size >= half:
            rms = _block_rms(seg, half)[::half]  # consecutive half periods from the kick
            loud = np.flatnonzero(rms >= floor_rms)
            if loud.size:
                # after the loudest half period, the first one in the noise ends a decay
                peak = int(np.argmax(rms))
                quiet = np.flatnonzero(rms[peak:] < floor_rms)
                if quiet.size:
                    above = peak + int(quiet[0])
                    stop, end_reason = start + above * half, "decayed into the noise"
                else:
                    above = rms.size
        response = Response(
            index=len(responses),
            kick_ns=int(stamps[start]),
            end_ns=int(stamps[min(stop, stamps.size) - 1]),
            kick_source=origin,
            end_reason=end_reason,
            t_s=(stamps[start:stop] - stamps[start]) * 1e-9,
            angle_rad=x[start:stop],
            frequency_hz=f,
            periods_above_noise=above * half / fs * f,
            noise_std_rad=noise,
            source=source,
        )
        response.speed_m_s, response.speed_note, response.skipped = _speed_over(
            settings, speed, constant_speed, response.kick_ns, response.end_ns
        )
        if not response.skipped and response.periods_above_noise < settings.min_periods:
            above = response.periods_above_noise
            response.skipped = f"only {above:.1f} periods above the noise (< {settings.min_periods:g})"
        responses.append(response)
    return responses
