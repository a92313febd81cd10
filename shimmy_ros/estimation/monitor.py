"""One monitored caster joint: estimators of its angle and rate, the alarm rules, and what is published.

The monitor node and ``shimmy monitor BAG`` both run this, so a bag gives the estimates and levels the
live node gave on the same messages. The map answer is passed in (``shimmy_ros.maps.lookup``): this
module only combines.

The numeric estimate (topic ``monitor/estimate``, CSV columns, JSON keys) is the tuple
:data:`ESTIMATE_FIELDS`, in that order, SI units in the names; NaN where a value does not exist (no
valid estimate, no map, no cycle there). ``level`` is the rules' (0 OK, 1 WARN, 2 ERROR) or
:data:`STALE` when the input stopped (the node's input check, with
:meth:`MonitorState.without_estimates`). ``amplitude_rad`` is half the peak-to-peak caster angle over
the last estimated period, as the maps and the papers' bifurcation diagrams measure a cycle, of the
band-limited fit of the samples (fundamental and the harmonics that stand out of the noise);
``fundamental_amplitude_rad`` the estimator's amplitude of the dominant sinusoid. They agree for a
harmonic motion; a large trolley cycle near 90 degrees is nearly a square wave, whose fundamental is
4/pi times larger.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, replace

import numpy as np

from shimmy_ros.estimation.cycle_shape import band_limited_half_range
from shimmy_ros.estimation.deviation import smoothed_deviation
from shimmy_ros.estimation.estimator import Estimate, EstimatorSettings, OscillationEstimator
from shimmy_ros.estimation.ring import RingBuffer
from shimmy_ros.estimation.rules import AlarmRules, Level, RuleSettings, Verdict

__all__ = ["ESTIMATE_FIELDS", "REGION_CODES", "STALE", "JointMonitor", "MonitorState", "towing_speed_of"]

ESTIMATE_FIELDS = (
    "level",
    "frequency_hz",
    "amplitude_rad",
    "fundamental_amplitude_rad",
    "rate_amplitude_rad_s",
    "growth_rate_1_s",
    "rms_rad",
    "second_frequency_hz",
    "second_amplitude_rad",
    "estimate_valid",
    "region_code",
    "kick_threshold_rad_s",
    "unstable_cycle_amplitude_rad",
    "amplitude_ratio",
    "speed_margin_m_s",
    "towing_speed_m_s",
)
# region_code: index into this tuple (as in the map files), -1 without a valid map
REGION_CODES = ("stable", "bistable", "shimmy", "micro_shimmy", "divergent")
# The level without input (diagnostic_msgs/DiagnosticStatus.STALE), beside the rules' OK, WARN, ERROR.
STALE = 3


def towing_speed_of(msg) -> float:
    """Return linear.x [m/s] of a Twist, TwistStamped (``twist``) or Odometry (``twist.twist``) message.

    Duck-typed, so rclpy messages and ones decoded from a bag without ROS are read alike.
    """
    twist = getattr(msg, "twist", msg)
    twist = getattr(twist, "twist", twist)
    return float(twist.linear.x)


def _value(answer: Mapping | None, key: str) -> float:
    if answer is None or answer.get(key) is None:
        return math.nan
    return float(answer[key])


@dataclass(frozen=True)
class MonitorState:
    """What the monitor makes of its joint at one time: estimates, map answer, verdict."""

    stamp_ns: int
    angle: Estimate
    rate: Estimate
    verdict: Verdict
    map_answer: dict | None
    map_reason: str
    towing_speed: float
    peak_amplitude: float = math.nan

    def row(self) -> tuple[float, ...]:
        """Return the numeric estimate in the order of :data:`ESTIMATE_FIELDS`."""
        a, r = self.angle, self.rate
        unstable = _value(self.map_answer, "unstable_cycle_amplitude")
        fundamental = a.amplitude if a.amplitude_valid else math.nan
        amplitude = self.peak_amplitude if math.isfinite(fundamental) else math.nan
        region = self.map_answer.get("region") if self.map_answer else None
        return (
            float(int(self.verdict.level)),
            a.frequency_hz if a.frequency_valid else math.nan,
            amplitude,
            fundamental,
            r.amplitude if r.amplitude_valid else math.nan,
            a.growth_rate_1_s if a.growth_valid else math.nan,
            a.rms if a.rms_valid else math.nan,
            a.second_frequency_hz if a.second_valid else math.nan,
            a.second_amplitude if a.second_valid else math.nan,
            1.0 if (a.frequency_valid and a.amplitude_valid) else 0.0,
            float(REGION_CODES.index(region)) if region in REGION_CODES else -1.0,
            _value(self.map_answer, "kick_threshold"),
            unstable,
            amplitude / unstable if unstable > 0 and math.isfinite(amplitude) else math.nan,
            _value(self.map_answer, "speed_margin"),
            self.towing_speed,
        )

    def without_estimates(self) -> MonitorState:
        """Return this state with every estimate invalid (NaN, ``estimate_valid`` 0), the map answer kept."""
        return replace(self, angle=Estimate(), rate=Estimate(), peak_amplitude=math.nan)

    def key_values(self) -> dict[str, str]:
        """Return the diagnostic key-values (numbers formatted, 'nan' where none)."""
        values = dict(zip(ESTIMATE_FIELDS, self.row(), strict=True))
        values.pop("level")
        out = {k: f"{v:.6g}" for k, v in values.items()}
        out["region"] = (self.map_answer or {}).get("region") or "none"
        out["map"] = self.map_reason or "valid"
        out["rules"] = ",".join(r.rule for r in self.verdict.reasons) or "none"  # raised, highest level first
        return out


class JointMonitor:
    """Estimate one caster joint's oscillation and judge it (see the module docstring).

    Feed samples with :meth:`feed` (integer-nanosecond stamps, angle [rad], rate [rad/s]; bad
    samples are dropped and counted by the estimators), then :meth:`judge` with the map answer.
    """

    def __init__(self, estimator: EstimatorSettings | None = None, rules: RuleSettings | None = None) -> None:
        self.estimator_settings = estimator or EstimatorSettings()
        self.angle = OscillationEstimator(self.estimator_settings)
        self.rate = OscillationEstimator(self.estimator_settings)
        self.rules = AlarmRules(rules or RuleSettings())
        self.last_stamp_ns: int | None = None
        # the raw angle of the last two slowest periods of the band, for the peak-to-peak amplitudes
        keep = int(2 * self.estimator_settings.sample_rate_hz / self.estimator_settings.band_low_hz) + 1
        self._recent_ns = RingBuffer(keep, dtype=np.int64)
        self._recent = RingBuffer(keep)
        self._judged_ns: int | None = None  # the last sample's stamp at the previous judgement

    def feed(self, stamps_ns: Sequence[int], angles: Sequence[float], rates: Sequence[float]) -> None:
        """Add samples (any number, in arrival order)."""
        if len(stamps_ns) == 0:
            return
        stamps = np.asarray(stamps_ns, dtype=np.int64)
        self.angle.update_block(stamps, np.asarray(angles, dtype=float))
        self._recent_ns.extend(stamps)
        self._recent.extend(np.asarray(angles, dtype=float))
        self.rate.update_block(stamps, np.asarray(rates, dtype=float))
        self.last_stamp_ns = (
            int(stamps.max()) if self.last_stamp_ns is None else max(self.last_stamp_ns, int(stamps.max()))
        )

    def judge(self, map_answer: dict | None, map_reason: str, towing_speed: float) -> MonitorState | None:
        """Return the state at the last sample's stamp (None before any sample)."""
        if self.last_stamp_ns is None:
            return None
        angle, rate = self.angle.estimate, self.rate.estimate
        peak, before = self._peaks(angle)
        ratio = peak / before if before > 0 else math.nan
        deviation, recent = self._deviations(angle, map_answer)
        self._judged_ns = self.last_stamp_ns
        verdict = self.rules.evaluate(
            self.last_stamp_ns,
            angle,
            map_answer,
            map_reason,
            cycle_ratio=ratio if math.isfinite(ratio) else None,
            deviation=deviation,
            recent_deviation=recent,
        )
        return MonitorState(
            self.last_stamp_ns, angle, rate, verdict, map_answer, map_reason, towing_speed, peak
        )

    def _peaks(self, angle: Estimate) -> tuple[float, float]:
        """Half the peak-to-peak angle over the last estimated period and the one before (NaN: none).

        Each from the band-limited fit of the period's raw samples
        (:mod:`~shimmy_ros.estimation.cycle_shape`), so noise peaks do not add to it.
        """
        if not (angle.frequency_valid and angle.frequency_hz > 0) or not self._recent.count:
            return math.nan, math.nan
        stamps = self._recent_ns.last(self._recent_ns.size)
        values = self._recent.last(self._recent.size)
        period = int(1e9 / angle.frequency_hz)
        ok = np.isfinite(values)
        last = ok & (stamps >= stamps[-1] - period)
        before = ok & (stamps < stamps[-1] - period) & (stamps >= stamps[-1] - 2 * period)
        t_s = (stamps - stamps[-1]) * 1e-9
        f = angle.frequency_hz
        peak = band_limited_half_range(t_s[last], values[last], f) if last.any() else math.nan
        # the period before only when the buffer reaches back that far
        full = stamps[0] <= stamps[-1] - 2 * period + period // 20
        earlier = (
            band_limited_half_range(t_s[before], values[before], f) if before.any() and full else math.nan
        )
        return peak, earlier

    def _deviations(self, angle: Estimate, map_answer: Mapping | None) -> tuple[float | None, float | None]:
        """Return the largest de-noised deviation [rad] since the last judgement and over the last period.

        :mod:`~shimmy_ros.estimation.deviation`, about the median of the buffer (two periods of the
        band's slowest frequency; of at most 512 of its samples, evenly spaced). The reference
        frequency is the fastest known of the map's shimmy cycle and the estimate (the least
        smoothing: never a peak read low), else the band's top; "the last period" is the slowest
        known, else the band's bottom. None without samples.
        """
        if not self._recent.count:
            return None, None
        known = [
            f
            for f in (
                _value(map_answer, "shimmy_frequency_hz"),
                angle.frequency_hz if angle.frequency_valid else math.nan,
            )
            if math.isfinite(f) and f > 0
        ]
        st = self.estimator_settings
        fastest = max(known, default=st.band_high_hz)
        slowest = min(known, default=st.band_low_hz)
        stamps = self._recent_ns.last(self._recent_ns.size)
        values = self._recent.last(self._recent.size)
        finite = values[np.isfinite(values)]
        if not finite.size:
            return None, None
        centre = float(np.median(finite[:: max(1, finite.size // 512)]))  # as good as all, 10x cheaper
        since = stamps[-1] - int(1e9 / slowest)
        recent = smoothed_deviation(stamps, values, fastest, centre, since)
        tail = stamps[stamps.size - recent.size :]
        new = recent[tail > self._judged_ns] if self._judged_ns is not None else recent
        peak_new = float(np.nanmax(new)) if new.size and np.isfinite(new).any() else None
        peak_recent = float(np.nanmax(recent)) if recent.size and np.isfinite(recent).any() else None
        return peak_new, peak_recent

    @staticmethod
    def level_name(level: Level | int) -> str:
        """Return 'OK', 'WARN' or 'ERROR'."""
        return Level(int(level)).name
