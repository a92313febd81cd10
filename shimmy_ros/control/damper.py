"""King-pin damper control laws with saturation, rate limiting and a stale-state watchdog.

The controller maps the measured caster state (angle psi [rad], rate psi' [rad/s]) and the towing
speed v [m/s] to a yaw torque T [N m] on the king pin, positive in the psi direction:

- ``off``:       T = 0
- ``passive``:   T = -c psi'                       (viscous yaw damper, c = ``passive_damping``)
- ``scheduled``: T = -c(v) psi'                    (c from a :class:`DampingSchedule`)
- ``active``:    T = -k_p psi - k_d psi'           (state feedback, gains as parameters)

then |T| <= ``torque_limit`` and |dT/dt| <= ``torque_rate_limit``. When no state arrived for
``watchdog_timeout`` seconds the feedback has nothing to act on, so the command ramps (at the
rate limit) to the safe command 0 N m and the controller reports itself stale until a state comes.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Protocol

import numpy as np

MODES = ("off", "passive", "scheduled", "active")


class DampingSchedule(Protocol):
    """Anything that gives the yaw damping [N m s/rad] to apply at a towing speed [m/s]."""

    def damping_at(self, speed: float) -> float:
        """Return the yaw damping [N m s/rad] for ``speed`` [m/s]."""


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


class DamperController:
    """Turn states into torque commands; call :meth:`on_state` per state and :meth:`tick` periodically."""

    def __init__(self, settings: DamperSettings, schedule: DampingSchedule | None = None):
        """Validate ``settings``; ``schedule`` is required for the scheduled mode."""
        settings.validate()
        if settings.mode == "scheduled" and schedule is None:
            raise ValueError("mode 'scheduled' needs a damping schedule")
        self.settings = settings
        self.schedule = schedule
        self.torque = 0.0  # N m, last command
        self._last_command_time: float | None = None
        self._last_state_time: float | None = None
        self.stale = True  # no state yet
        self.saturated = False

    def with_settings(self, settings: DamperSettings, schedule: DampingSchedule | None) -> DamperController:
        """Return a controller with new settings that continues from this one's command and watchdog."""
        new = DamperController(settings, schedule)
        new.torque, new.stale = self.torque, self.stale
        new._last_command_time, new._last_state_time = self._last_command_time, self._last_state_time
        return new

    @property
    def has_state(self) -> bool:
        """True once any state was received."""
        return self._last_state_time is not None

    def desired_torque(self, angle: float, rate: float, speed: float) -> float:
        """Return the unlimited torque [N m] of the current mode for one measured state."""
        s = self.settings
        if s.mode == "passive":
            return -s.passive_damping * rate
        if s.mode == "scheduled":
            return -self.schedule.damping_at(speed) * rate
        if s.mode == "active":
            return -s.angle_gain * angle - s.rate_gain * rate
        return 0.0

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
