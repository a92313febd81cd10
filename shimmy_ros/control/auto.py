"""The damper's ``auto`` escalation: a pure state machine from the monitor's estimates to a damper law.

The monitor (``monitor/estimate``, :mod:`shimmy_ros.estimation.monitor`) says how the wheel is doing
(level OK/WARN/ERROR, amplitude [rad], map region); the machine picks the law the damper applies:

| monitor | law | damping |
|---|---|---|
| OK | ``floor`` | ``floor_damping`` (default 0: nothing where the wheel is safe) |
| WARN | ``scheduled`` | the schedule's (the map's required damping at the operating point) |
| ERROR | ``active`` | PD gains (gain schedule, else the fixed gains) |
| silent for ``monitor_timeout`` (or not heard yet) | ``scheduled`` | the safe value, never off |
| STALE (no caster state: its estimates are invalid) | ``scheduled`` | as silent |

Hysteresis: a step *up* happens on the first estimate asking for it. A step *down* needs its reason to
last ``release_hold`` [s] of estimate stamps: out of ``active`` when the amplitude stayed below
``release_amplitude`` [rad] that long (counted from entering ``active``, so ``active`` lasts at
least the hold), then to the law of the monitor's level at that moment (still ERROR: stay, and step
down at once when it drops); out of ``scheduled`` to ``floor`` when the monitor said OK that long. A
NaN amplitude (no valid oscillation above the estimator's noise floor) counts as below. So a level
flickering between OK and WARN does not toggle the damping, and ``active`` is left only once the
shimmy has died out and the monitor no longer sees it.

A change's reason names the monitor's rules at its level that asked for it, "monitor ERROR
(linearly_unstable)", when the estimate comes with them (the node reads them from the monitor's
diagnostics, which may arrive just after the estimate: :meth:`AutoEscalation.name_rules` names them
then); else the map region, "monitor ERROR (rules not heard; map region shimmy)".
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

from shimmy_ros.errors import ParameterError

__all__ = ["AUTO_LAWS", "STALE_LEVEL", "AutoEscalation", "AutoEvent", "AutoSettings", "MonitorEstimate"]

AUTO_LAWS = ("floor", "scheduled", "active")  # in escalation order
_LAW_OF_LEVEL = {0: "floor", 1: "scheduled", 2: "active"}
_LEVEL_NAMES = {0: "OK", 1: "WARN", 2: "ERROR"}
# The monitor's level without input (diagnostic_msgs STALE): it knows nothing, as if silent.
STALE_LEVEL = 3
_NS = 1_000_000_000


@dataclass(frozen=True)
class AutoSettings:
    """Parameters of :class:`AutoEscalation` (SI units)."""

    floor_damping: float = 0.0  # N m s/rad, the law where the monitor says OK
    release_amplitude: float = 2e-3  # rad, amplitude below which active may be released
    release_hold: float = 2.0  # s, how long a step-down reason must last
    monitor_timeout: float = 0.5  # s without an estimate: the monitor is silent
    fallback_damping: float = 0.0  # N m s/rad, the scheduled law without a usable schedule

    def __post_init__(self) -> None:
        """Refuse values out of range, naming the setting."""
        for name in ("floor_damping", "release_amplitude", "release_hold", "fallback_damping"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value >= 0):
                raise ParameterError(f"auto_{name} must be finite and >= 0, got {value}")
        if not (math.isfinite(self.monitor_timeout) and self.monitor_timeout > 0):
            raise ParameterError(f"auto_monitor_timeout must be > 0 s, got {self.monitor_timeout}")


@dataclass(frozen=True)
class MonitorEstimate:
    """What the machine needs of one monitor estimate; NaN amplitude where there is none."""

    stamp_ns: int  # when it was made (or received), integer ns of one monotonic clock
    level: int  # 0 OK, 1 WARN, 2 ERROR, 3 STALE (counts as silent; anything else counts as WARN)
    amplitude_rad: float = math.nan
    region: str = ""  # the map's region name, "" without a map
    rules: tuple[str, ...] | None = None  # the monitor's raised rules at this level; None: not known


@dataclass(frozen=True)
class AutoEvent:
    """One change of the law: from, to, why, and the monitor level that caused it."""

    time_s: float
    from_law: str
    to_law: str
    reason: str
    level: int  # 0 OK, 1 WARN, 2 ERROR (a silent monitor: WARN)
    heard: str = ""  # the part of the reason saying what the monitor said ("" for a silent monitor)
    rules_known: bool = True  # False: the monitor's rules were not known when it happened

    def message(self) -> str:
        """Return 'auto: from -> to: reason'."""
        return f"auto: {self.from_law} -> {self.to_law}: {self.reason}"


def heard_text(level: int, rules: tuple[str, ...] | None, region: str = "") -> str:
    """Return what the monitor said: 'monitor ERROR (linearly_unstable)', or the region without rules."""
    name = f"monitor {_LEVEL_NAMES[level]}"
    if level == 0:  # no rule raises OK
        return name
    if rules is None:
        return f"{name} (rules not heard" + (f"; map region {region})" if region else ")")
    return f"{name} ({', '.join(rules)})" if rules else name


def _level_of(value: float) -> int:
    if isinstance(value, float) and not math.isfinite(value):
        return 1
    level = int(value)
    return level if level in _LAW_OF_LEVEL else 1


class AutoEscalation:
    """Pick the damper law from monitor estimates (see the module docstring)."""

    def __init__(self, settings: AutoSettings | None = None):
        """Start in ``scheduled``: nothing heard from the monitor yet counts as a silent one."""
        self.settings = settings or AutoSettings()
        self.law = "scheduled"
        self.silent = True
        self.level: int | None = None  # the last estimate's level
        self.amplitude_rad = math.nan
        self.reason = "no monitor estimate yet"
        self._last_heard_s = math.nan  # receive time [s] of the last estimate
        self._down_since_ns: int | None = None  # first stamp of the current step-down reason

    def _switch(
        self, now_s: float, to_law: str, reason: str, level: int, heard: str = "", known: bool = True
    ) -> AutoEvent | None:
        self.reason = reason
        self._down_since_ns = None
        if to_law == self.law:
            return None
        event = AutoEvent(now_s, self.law, to_law, reason, level, heard, known)
        self.law = to_law
        return event

    def name_rules(self, event: AutoEvent, rules: tuple[str, ...]) -> AutoEvent:
        """Return ``event`` with the monitor's ``rules`` named in its reason (they arrived after it).

        The current reason is renamed too while it still says the same.
        """
        if not event.heard:
            return event
        heard = heard_text(event.level, tuple(rules))
        self.reason = self.reason.replace(event.heard, heard)
        return replace(event, reason=event.reason.replace(event.heard, heard), heard=heard, rules_known=True)

    def on_estimate(self, now_s: float, estimate: MonitorEstimate) -> AutoEvent | None:
        """Take one estimate received at ``now_s`` [s]; return the event if the law changed."""
        s = self.settings
        if estimate.level == STALE_LEVEL:
            return self._silence(now_s, "monitor STALE (no caster state)")
        level = _level_of(estimate.level)
        amplitude = float(estimate.amplitude_rad)
        was_silent = self.silent and math.isfinite(self._last_heard_s)  # silent after being heard
        self.silent, self._last_heard_s = False, now_s
        self.level, self.amplitude_rad = level, amplitude
        wanted = _LAW_OF_LEVEL[level]
        rules = estimate.rules
        heard = heard_text(level, None if rules is None else tuple(rules), estimate.region)
        known = level == 0 or rules is not None
        again = " (monitor heard again)" if was_silent else ""
        rank = AUTO_LAWS.index
        if rank(wanted) > rank(self.law):
            return self._switch(now_s, wanted, heard + again, level, heard, known)
        if self.law == "active":
            below = not math.isfinite(amplitude) or amplitude < s.release_amplitude
            if not below:
                self._down_since_ns = None
                return None
            if self._down_since_ns is None:
                self._down_since_ns = estimate.stamp_ns
            held = (estimate.stamp_ns - self._down_since_ns) / _NS >= s.release_hold
            if not held or wanted == "active":
                return None
            # a NaN amplitude: nothing above the monitor's noise floor
            shown = (
                "no oscillation above the noise floor"
                if not math.isfinite(amplitude)
                else (f"amplitude {amplitude:.3g} rad")
            )
            reason = f"released: {shown}, below {s.release_amplitude:g} rad for {s.release_hold:g} s; {heard}"
            return self._switch(now_s, wanted, reason + again, level, heard, known)
        if rank(wanted) == rank(self.law):
            self._down_since_ns = None
            self.reason = heard + again
            return None
        # scheduled, monitor OK: floor once OK lasted the hold
        self.reason = heard + again
        if self._down_since_ns is None:
            self._down_since_ns = estimate.stamp_ns
        if (estimate.stamp_ns - self._down_since_ns) / _NS >= s.release_hold:
            return self._switch(now_s, wanted, f"{heard} for {s.release_hold:g} s", level, heard, known)
        return None

    def tick(self, now_s: float) -> AutoEvent | None:
        """Check for a silent monitor at ``now_s`` [s]; return the event if the law changed."""
        if self.silent or now_s - self._last_heard_s <= self.settings.monitor_timeout:
            return None
        return self._silence(now_s, f"monitor silent for {self.settings.monitor_timeout:g} s")

    def _silence(self, now_s: float, why: str) -> AutoEvent | None:
        """Go to the safe scheduled law at once: the monitor knows nothing now (``why``)."""
        if self.silent:
            return None
        self.silent = True
        self.level = None
        return self._switch(now_s, "scheduled", f"{why}: safe scheduled damping", 1)
