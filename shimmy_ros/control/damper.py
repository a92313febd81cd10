"""King-pin damper control laws with saturation, rate limiting and a stale-state watchdog.

The controller maps the measured caster state (angle psi [rad], rate psi' [rad/s]) and the towing
speed v [m/s] to a yaw torque T [N m] on the king pin, positive in the psi direction:

- ``off``:       T = 0
- ``passive``:   T = -c psi'                       (viscous yaw damper, c = ``passive_damping``)
- ``scheduled``: T = -c(v) psi'                    (c from a :class:`DampingSchedule`)
- ``active``:    T = -k_p psi - k_d psi'           (state feedback: gains from a :class:`GainSchedule`
                                                    at v if one is given, else the parameters)
- ``auto``:      the law :class:`~shimmy_ros.control.auto.AutoEscalation` picks from the monitor's
                 estimates: ``floor`` (T = -c_floor psi'), ``scheduled`` or ``active`` as above

then |T| <= ``torque_limit`` and |dT/dt| <= ``torque_rate_limit``, whatever the law. A schedule that
cannot answer (a map without a valid value at the operating point) makes the scheduled law the
passive ``auto_fallback_damping`` (effective mode ``fallback``): a missing map never means no damping.
When no state arrived for ``watchdog_timeout`` seconds the feedback has nothing to act on, so the
command ramps (at the rate limit) to the safe command 0 N m and the controller reports itself stale
until a state comes.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Protocol

import numpy as np

from shimmy_ros.control.auto import AutoEscalation, AutoEvent, AutoSettings, MonitorEstimate
from shimmy_ros.errors import ShimmyError

MODES = ("off", "passive", "scheduled", "active", "auto")


class DampingSchedule(Protocol):
    """Anything that gives the yaw damping [N m s/rad] to apply at a towing speed [m/s]."""

    def damping_at(self, speed: float) -> float:
        """Return the yaw damping [N m s/rad] for ``speed`` [m/s]."""


class GainSchedule(Protocol):
    """Anything that gives the active law's gains at a towing speed [m/s]."""

    def gains_at(self, speed: float) -> tuple[float, float]:
        """Return (angle gain [N m/rad], rate gain [N m s/rad]) for ``speed`` [m/s]."""


@dataclass(frozen=True)
class TableSchedule:
    """Damping tabulated over speed, linearly interpolated, held constant beyond the table's ends."""

    speeds: tuple[float, ...]  # m/s, strictly increasing
    dampings: tuple[float, ...]  # N m s/rad, >= 0

    def __post_init__(self):
        """Check the table is usable."""
        s, d = np.asarray(self.speeds, float), np.asarray(self.dampings, float)
        if s.ndim != 1 or s.size < 1 or s.size != d.size:
            raise ValueError("schedule needs equally long, non-empty speed and damping lists")
        if not (np.all(np.isfinite(s)) and np.all(np.isfinite(d))):
            raise ValueError("schedule speeds and dampings must be finite")
        if np.any(np.diff(s) <= 0):
            raise ValueError("schedule speeds must be strictly increasing")
        if np.any(d < 0):
            raise ValueError("schedule dampings must be >= 0 N m s/rad")

    def damping_at(self, speed: float) -> float:
        """Return the interpolated damping [N m s/rad] at ``speed`` [m/s]."""
        return float(np.interp(abs(speed), self.speeds, self.dampings))


@dataclass
class DamperSettings:
    """Parameters of :class:`DamperController` (SI units)."""

    mode: str = "off"
    passive_damping: float = 0.0  # N m s/rad
    angle_gain: float = 0.0  # N m/rad, active mode
    rate_gain: float = 0.0  # N m s/rad, active mode
    torque_limit: float = math.inf  # N m
    torque_rate_limit: float = math.inf  # N m/s
    watchdog_timeout: float = 0.1  # s
    auto_floor_damping: float = 0.0  # N m s/rad, auto: where the monitor says OK
    auto_release_amplitude: float = 2e-3  # rad, auto: active released below it ...
    auto_release_hold: float = 2.0  # s, ... for this long (and OK -> floor after this long)
    auto_monitor_timeout: float = 0.5  # s, auto: no estimate for this long -> scheduled
    auto_fallback_damping: float = 0.0  # N m s/rad, scheduled law without a usable schedule

    def auto_settings(self) -> AutoSettings:
        """Return the settings of the auto escalation (ParameterError when out of range)."""
        return AutoSettings(
            self.auto_floor_damping,
            self.auto_release_amplitude,
            self.auto_release_hold,
            self.auto_monitor_timeout,
            self.auto_fallback_damping,
        )

    def validate(self) -> None:
        """Raise ValueError naming the first setting that is out of range."""
        if self.mode not in MODES:
            raise ValueError(f"mode must be one of {', '.join(MODES)}, got '{self.mode}'")
        for name in ("passive_damping", "angle_gain", "rate_gain"):
            value = getattr(self, name)
            if not math.isfinite(value):
                raise ValueError(f"{name} must be finite, got {value}")
        if self.passive_damping < 0:
            raise ValueError(f"passive_damping must be >= 0 N m s/rad, got {self.passive_damping}")
        for name in ("torque_limit", "torque_rate_limit", "watchdog_timeout"):
            value = getattr(self, name)
            if not value > 0 or math.isnan(value):
                raise ValueError(f"{name} must be > 0, got {value}")
        self.auto_settings()


class DamperController:
    """Turn states into torque commands; call :meth:`on_state` per state and :meth:`tick` periodically.

    In mode ``auto`` also :meth:`on_estimate` per monitor estimate (the law changes there) and
    :meth:`check_monitor` periodically (a silent monitor). :attr:`effective_mode` is the law of the
    last command: off, passive, scheduled, active, floor or fallback; :attr:`damping` [N m s/rad]
    and :attr:`gains` (angle [N m/rad], rate [N m s/rad]) what it used.
    """

    def __init__(
        self,
        settings: DamperSettings,
        schedule: DampingSchedule | None = None,
        gain_schedule: GainSchedule | None = None,
    ):
        """Validate ``settings``; ``schedule`` is required for the scheduled mode."""
        settings.validate()
        if settings.mode == "scheduled" and schedule is None:
            raise ValueError("mode 'scheduled' needs a damping schedule")
        self.settings = settings
        self.schedule = schedule
        self.gain_schedule = gain_schedule
        self.auto = AutoEscalation(settings.auto_settings()) if settings.mode == "auto" else None
        self.torque = 0.0  # N m, last command
        self._last_command_time: float | None = None
        self._last_state_time: float | None = None
        self.stale = True  # no state yet
        self.saturated = False
        self.effective_mode = self._law()
        self.damping = math.nan  # N m s/rad of the last command's law (NaN: none)
        self.gains = (math.nan, math.nan)  # (N m/rad, N m s/rad) of the last active command
        self.schedule_error = ""  # why the schedule could not answer, "" when it did

    def with_settings(
        self,
        settings: DamperSettings,
        schedule: DampingSchedule | None,
        gain_schedule: GainSchedule | None = None,
    ) -> DamperController:
        """Return a controller with new settings that continues from this one's command and watchdog.

        An auto escalation in progress continues too (under the new auto settings).
        """
        new = DamperController(settings, schedule, gain_schedule)
        new.torque, new.stale = self.torque, self.stale
        new._last_command_time, new._last_state_time = self._last_command_time, self._last_state_time
        if new.auto is not None and self.auto is not None:
            self.auto.settings = new.auto.settings
            new.auto = self.auto
            new.effective_mode = new._law()
        return new

    @property
    def has_state(self) -> bool:
        """True once any state was received."""
        return self._last_state_time is not None

    def _law(self) -> str:
        """Return the law of the mode (auto: the escalation's), before the schedule is asked."""
        return self.auto.law if self.auto is not None else self.settings.mode

    def scheduled_damping(self, speed: float) -> float | None:
        """Return the schedule's damping [N m s/rad] at ``speed`` [m/s], None if it cannot answer."""
        if self.schedule is None:
            self.schedule_error = "no schedule"
            return None
        try:
            value = float(self.schedule.damping_at(speed))
        except (ShimmyError, ValueError) as exc:
            self.schedule_error = str(exc)
            return None
        if not (math.isfinite(value) and value >= 0):
            self.schedule_error = f"schedule gave {value} N m s/rad at {speed:g} m/s"
            return None
        self.schedule_error = ""
        return value

    def active_gains(self, speed: float) -> tuple[float, float]:
        """Return the active law's (angle [N m/rad], rate [N m s/rad]) gains at ``speed`` [m/s]."""
        if self.gain_schedule is not None:
            try:
                k, d = (float(g) for g in self.gain_schedule.gains_at(speed))
            except (ShimmyError, ValueError):
                k = d = math.nan
            if math.isfinite(k) and math.isfinite(d):
                return k, d
        return self.settings.angle_gain, self.settings.rate_gain

    def desired_torque(self, angle: float, rate: float, speed: float) -> float:
        """Return the unlimited torque [N m] of the current law for one measured state."""
        s = self.settings
        law = self._law()
        self.gains = (math.nan, math.nan)
        if law == "scheduled":
            damping = self.scheduled_damping(speed)
            if damping is None:
                law, damping = "fallback", s.auto_fallback_damping
        elif law == "active":
            self.gains = self.active_gains(speed)
            damping = self.gains[1]
        else:
            damping = {"passive": s.passive_damping, "floor": s.auto_floor_damping}.get(law, math.nan)
        self.effective_mode, self.damping = law, damping
        if law == "active":
            return -self.gains[0] * angle - self.gains[1] * rate
        if law == "off":
            return 0.0
        return -damping * rate

    def on_estimate(self, now: float, estimate: MonitorEstimate) -> AutoEvent | None:
        """Take a monitor estimate received at ``now`` [s] (mode auto); return the law's change, if any."""
        if self.auto is None:
            return None
        event = self.auto.on_estimate(now, estimate)
        if event is not None:
            self.effective_mode = event.to_law
        return event

    def check_monitor(self, now: float) -> AutoEvent | None:
        """Check for a silent monitor at ``now`` [s] (mode auto); return the law's change, if any."""
        if self.auto is None:
            return None
        event = self.auto.tick(now)
        if event is not None:
            self.effective_mode = event.to_law
        return event

    def _limit(self, desired: float, now: float) -> float:
        s = self.settings
        self.saturated = abs(desired) > s.torque_limit
        target = min(max(desired, -s.torque_limit), s.torque_limit)
        if self._last_command_time is not None and math.isfinite(s.torque_rate_limit):
            max_change = s.torque_rate_limit * max(0.0, now - self._last_command_time)
            target = min(max(target, self.torque - max_change), self.torque + max_change)
        self._last_command_time = now
        self.torque = target
        return target

    def on_state(self, now: float, angle: float, rate: float, speed: float) -> float | None:
        """Return the command for a state measured at ``now`` [s]; None if the state is not finite."""
        if not all(math.isfinite(v) for v in (now, angle, rate, speed)):
            return None
        self._last_state_time = now
        self.stale = False
        return self._limit(self.desired_torque(angle, rate, speed), now)

    def tick(self, now: float) -> float | None:
        """Check the watchdog at ``now`` [s]; while stale, return the command ramping to 0 N m, else None."""
        if self._last_state_time is None or now - self._last_state_time > self.settings.watchdog_timeout:
            self.stale = True
            return self._limit(0.0, now)
        return None
