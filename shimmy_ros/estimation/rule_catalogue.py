"""The alarm rules' catalogue: levels, settings with units and defaults, and the rules for the documentation.

:class:`~shimmy_ros.estimation.rules.AlarmRules` evaluates them; :func:`rules_table` renders them as
the README's Markdown table (a test keeps the two equal).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, fields
from enum import IntEnum

from shimmy_ros.errors import ParameterError

__all__ = ["RULES", "Level", "RuleInfo", "RuleSettings", "rules_table"]


class Level(IntEnum):
    """Alarm level, numbered as ``diagnostic_msgs/DiagnosticStatus`` (OK 0, WARN 1, ERROR 2)."""

    OK = 0
    WARN = 1
    ERROR = 2


def _setting(default: float, unit: str, doc: str):
    # The one source of a setting's unit and meaning: the rules table, the error messages, the
    # monitor's ``rules.*`` parameter descriptions (``ros2 param describe``) and docs/nodes.md.
    return field(default=default, metadata={"unit": unit, "doc": doc})


@dataclass(frozen=True)
class RuleSettings:
    """Thresholds of :class:`AlarmRules` (SI units; amplitudes are caster angle, zero to peak).

    Each field's meaning and unit: :meth:`descriptions`. Why ``committed_margin`` is 1.25: kicks
    20 % below the map's threshold peak at 0.83-0.84 times the unstable-cycle amplitude on the brush
    and trolley (isola) points and kicks just below it at 1.02 times (the unstable cycle bounds the
    basin in the whole state space, not in the angle alone); 1.25 keeps those clear with room for the
    map's interpolation error and noise.
    """

    shimmy_amplitude: float = _setting(
        5e-3,
        "rad",
        "sustained oscillation at or above this amplitude is shimmy (ERROR), below it micro-shimmy "
        "(after beregi2019brush, as in the maps)",
    )
    shimmy_cycles: float = _setting(
        6.0,
        "cycles",
        "consecutive cycles above shimmy_amplitude (or rms_limit) for ERROR (on-board detectors use about 6)",
    )
    rms_limit: float = _setting(
        5e-3 / math.sqrt(2.0),
        "rad",
        "band-limited sliding RMS limit (the EN 14363 / UIC 518 criterion); default the RMS of a "
        "shimmy_amplitude sinusoid",
    )
    growth_rate_limit_1_s: float = _setting(
        0.05,
        "1/s",
        "least envelope growth rate of a growing oscillation (ERROR); a rate below minus it is decaying, "
        "which raises none of the shimmy rules",
    )
    growth_significance: float = _setting(
        3.0,
        "standard deviations",
        "a growing or decaying rate must exceed this many standard deviations of its estimate",
    )
    growth_cycles: float = _setting(1.0, "cycles", "consecutive cycles of growth for the growing ERROR")
    micro_cycles: float = _setting(
        6.0,
        "cycles",
        "consecutive cycles of a valid oscillation below shimmy_amplitude for the micro-shimmy WARN",
    )
    speed_margin_m_s: float = _setting(
        0.5,
        "m/s",
        "an operating point closer than this to a region boundary (along the towing speed) is a WARN",
    )
    committed_margin: float = _setting(
        1.25,
        "x the unstable cycle",
        "at a bistable point, a de-noised caster angle this many times the map's unstable-cycle amplitude "
        "away from its median is committed shimmy (ERROR at once); at least 1",
    )
    clear_ratio: float = _setting(
        0.8,
        "",
        "hysteresis: a raised rule clears only below this times its limit (a speed margin: above its "
        "limit divided by this); in (0, 1]",
    )
    hold_s: float = _setting(3.0, "s", "a rule stays raised at least this long after its condition cleared")

    @classmethod
    def descriptions(cls) -> dict[str, tuple[float, str]]:
        """Return field name -> (default, one-line description ending in its unit in brackets; 1: none)."""
        return {
            f.name: (f.default, f"{f.metadata['doc']} [{f.metadata['unit'] or '1'}]") for f in fields(cls)
        }

    def __post_init__(self) -> None:
        """Refuse settings that cannot work, naming the setting and its unit."""
        for f in fields(self):
            value = getattr(self, f.name)
            if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value):
                raise ParameterError(f"rule setting {f.name} must be a finite number, got {value!r}")
            if value < 0:
                raise ParameterError(f"rule setting {f.name} must be >= 0 {_UNITS[f.name]}, got {value}")
        if not 0 < self.clear_ratio <= 1:
            raise ParameterError(f"rule setting clear_ratio must be in (0, 1], got {self.clear_ratio}")
        if self.committed_margin < 1:
            raise ParameterError(
                f"rule setting committed_margin must be >= 1 (x the unstable cycle), "
                f"got {self.committed_margin}"
            )
        if self.shimmy_amplitude <= 0 or self.rms_limit <= 0:
            raise ParameterError("rule settings shimmy_amplitude and rms_limit must be > 0 rad")


# unit of each setting, for the table and the error messages
_UNITS = {f.name: f.metadata["unit"] for f in fields(RuleSettings)}


@dataclass(frozen=True)
class RuleInfo:
    """One rule for the documentation: name, level, condition, settings, what it needs and how fast."""

    name: str
    level: Level
    condition: str
    settings: tuple[str, ...]
    timing: str


RULES = (
    RuleInfo(
        "committed_shimmy",
        Level.ERROR,
        "at a bistable point, the de-noised caster angle's deviation from its median >= committed_margin "
        "times the map's unstable-cycle amplitude, unless decaying below the stable cycle; from the "
        "samples, no estimate needed",
        ("committed_margin",),
        "the map and the raw angle; a 32nd of a period plus one judging interval after the crossing",
    ),
    RuleInfo(
        "sustained_shimmy",
        Level.ERROR,
        "amplitude valid and >= shimmy_amplitude for shimmy_cycles consecutive cycles, not decaying",
        ("shimmy_amplitude", "shimmy_cycles"),
        "a valid estimate (min_periods after a (re)start, e.g. a kick) then shimmy_cycles: about 8 periods",
    ),
    RuleInfo(
        "rms",
        Level.ERROR,
        "band-limited sliding RMS valid and >= rms_limit for shimmy_cycles consecutive cycles of a valid "
        "oscillation, not decaying",
        ("rms_limit", "shimmy_cycles"),
        "a valid estimate and the RMS window, then shimmy_cycles: about 8 periods",
    ),
    RuleInfo(
        "growing",
        Level.ERROR,
        "growth rate valid (amplitude above the noise floor), >= growth_rate_limit_1_s and >= "
        "growth_significance standard deviations, for growth_cycles consecutive cycles, and the last "
        "period's half peak-to-peak not below clear_ratio times the one before's",
        ("growth_rate_limit_1_s", "growth_significance", "growth_cycles"),
        "a valid growth rate (min_periods after a (re)start) then growth_cycles: about 3 periods",
    ),
    RuleInfo(
        "past_unstable_cycle",
        Level.ERROR,
        "at a bistable point, amplitude valid and >= the map's unstable-cycle amplitude (beyond it the "
        "motion grows to the shimmy cycle), unless decaying below the stable cycle (damping the map lacks)",
        (),
        "the map and a valid estimate: min_periods (2 periods) after a (re)start",
    ),
    RuleInfo(
        "linearly_unstable",
        Level.ERROR,
        "the map says straight rolling is linearly unstable here: at once, before any growth",
        (),
        "the map alone: the first judgement",
    ),
    RuleInfo(
        "bistable",
        Level.WARN,
        "the map's region is bistable: stable straight rolling, but a large enough kick starts shimmy",
        (),
        "the map alone: the first judgement",
    ),
    RuleInfo(
        "near_boundary",
        Level.WARN,
        "the map's speed margin to another region is <= speed_margin_m_s",
        ("speed_margin_m_s",),
        "the map alone: the first judgement",
    ),
    RuleInfo(
        "micro_shimmy",
        Level.WARN,
        "amplitude valid (above the noise floor) and < shimmy_amplitude for micro_cycles consecutive cycles, "
        "not decaying",
        ("shimmy_amplitude", "micro_cycles"),
        "a valid estimate then micro_cycles: about 8 periods",
    ),
    RuleInfo(
        "no_map",
        Level.WARN,
        "no valid map, or the operating point is outside the map's grid",
        (),
        "the first judgement",
    ),
)


def rules_table(settings: RuleSettings | None = None) -> str:
    """Return the rules as a Markdown table (rule, level, condition, settings with defaults, timing)."""
    settings = settings or RuleSettings()
    common = ", ".join(
        f"`{n}` = {_format(getattr(settings, n))} {_UNITS[n]}" for n in ("clear_ratio", "hold_s")
    )
    rows = [
        "| rule | level | condition | settings (default) | needs, and how fast |",
        "|---|---|---|---|---|",
    ]
    for rule in RULES:
        used = ", ".join(f"`{n}` = {_format(getattr(settings, n))} {_UNITS[n]}" for n in rule.settings) or "-"
        rows.append(f"| `{rule.name}` | {rule.level.name} | {rule.condition} | {used} | {rule.timing} |")
    rows.append("")
    rows.append(f"Every rule: hysteresis and hold time {common}.")
    return "\n".join(rows) + "\n"


def _format(value: float) -> str:
    return f"{value:.3g}"
