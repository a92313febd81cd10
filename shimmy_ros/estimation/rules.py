"""Alarm rules: a pure state machine from oscillation estimates and a risk-map answer to OK/WARN/ERROR.

Modelled on running-stability practice: railway tests (EN 14363 / UIC 518) judge a sliding RMS of
the signal band-passed around the hunting frequency against a limit, and on-board instability
detectors alarm when the peak stays above a limit for several (about 6) consecutive cycles.
Here the caster-angle estimate (:class:`~shimmy_ros.estimation.estimator.Estimate`) gives the
amplitude, its growth rate and the band-limited RMS, and the risk map says what the operating
point is (a :meth:`shimmy_ros.maps.query.MapQuery.at` answer, or any mapping or object with the
keys ``region``, ``linearly_stable``, ``stable_cycle_amplitude`` [rad], ``unstable_cycle_amplitude``
[rad], ``kick_threshold`` [rad/s], ``speed_margin`` [m/s] and ``inside_grid``; ``None`` when no
valid map is at hand, with a reason).

Levels are those of ``diagnostic_msgs/DiagnosticStatus`` (OK 0, WARN 1, ERROR 2). Each rule is
raised when its condition holds (the cycle-counting ones once it has held for their number of
consecutive cycles, counted as the integral of the estimated frequency over time), stays raised
while a relaxed condition holds (hysteresis: amplitude, RMS and growth limits times
``clear_ratio``, the speed margin divided by it), and is held ``hold_s`` after that, so that the
level does not chatter. The level is the highest of the raised rules; :func:`rules_table` renders
the rules as a Markdown table.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass

from shimmy_ros.estimation.rule_catalogue import RULES, Level, RuleInfo, RuleSettings, rules_table

__all__ = ["RULES", "AlarmRules", "Level", "Reason", "RuleInfo", "RuleSettings", "Verdict", "rules_table"]

_NS = 1_000_000_000


@dataclass(frozen=True)
class Reason:
    """One raised rule: its name, level and a message; ``held`` once its condition has cleared."""

    rule: str
    level: Level
    message: str
    held: bool = False


@dataclass(frozen=True)
class Verdict:
    """The outcome of one evaluation: level, a message for people, and the raised rules behind it."""

    stamp_ns: int
    level: Level
    message: str
    reasons: tuple[Reason, ...]


class _Rule:
    """State of one rule: counting, raised, and since when cleared."""

    __slots__ = ("cycles", "counting", "raised", "cleared_ns", "message")

    def __init__(self):
        self.cycles = 0.0
        self.counting = False
        self.raised = False
        self.cleared_ns: int | None = None
        self.message = ""


def _field(answer, key: str):
    """Return ``answer[key]`` of a mapping or ``answer.key`` of an object (None when missing)."""
    if isinstance(answer, Mapping):
        return answer.get(key)
    return getattr(answer, key, None)


def _number(value) -> float | None:
    """Return a finite float, or None for None, NaN and what is not a number."""
    try:
        x = float(value)
    except (TypeError, ValueError):
        return None
    return x if math.isfinite(x) else None


def _bistable_message(kick: float | None, angle: float | None, cycle: float | None) -> str:
    """Say how large a disturbance starts shimmy: a kick [rad/s], else an initial angle [rad]."""
    shimmy = f"{_amount(cycle, 'rad')} shimmy"
    if kick is not None:
        start = f"a kick above {kick:.2g} rad/s starts {shimmy}"
    elif angle is not None:
        start = (
            f"no kick within the map's range starts shimmy, an angle above {angle:.2g} rad starts {shimmy}"
        )
    else:
        start = f"a large enough disturbance starts {shimmy}"
    return f"bistable: straight rolling stable, {start}"


def _amount(value: float | None, unit: str) -> str:
    return f"{value:.2g} {unit}" if value is not None else f"an unknown {unit}"


class AlarmRules:
    """Evaluate the rules of :data:`RULES` on a stream of estimates and map answers (see module)."""

    def __init__(self, settings: RuleSettings | None = None):
        """Start with every rule cleared."""
        self.settings = settings or RuleSettings()
        self.reset()

    def reset(self) -> None:
        """Clear every rule (as after construction)."""
        self._rules = {rule.name: _Rule() for rule in RULES}
        self._last_ns: int | None = None
        self._damped_floor: float | None = None  # [rad] least amplitude since seen damped below the cycle
        self._committed_peak = 0.0  # [rad] largest swing since committed_shimmy was raised

    def evaluate(
        self,
        stamp_ns: int,
        estimate,
        map_answer=None,
        map_reason: str = "",
        cycle_ratio: float | None = None,
        deviation: float | None = None,
        recent_deviation: float | None = None,
    ) -> Verdict:
        """Return the verdict at ``stamp_ns`` [ns] for the caster-angle ``estimate`` and ``map_answer``.

        ``estimate`` is an :class:`~shimmy_ros.estimation.estimator.Estimate` (or None when there is
        none yet: the oscillation rules then hold nothing); ``map_answer`` the map's answer at the
        operating point, or None with ``map_reason`` saying why there is no valid map.
        ``cycle_ratio`` is the last period's peak-to-peak amplitude over the one before's, when
        known: a drop below ``clear_ratio`` in one period is decaying whatever the growth estimate
        (which a non-smooth decay, no exponential, leaves insignificant). ``deviation`` [rad] is the
        largest de-noised caster angle's deviation from its median since the previous call and
        ``recent_deviation`` [rad] that over the last period (:mod:`.deviation`), None when not
        known: they raise and keep ``committed_shimmy``. Call it at every new estimate: cycles are
        counted over the time between calls.
        """
        st = self.settings
        stamp_ns = int(stamp_ns)
        dt = 0.0 if self._last_ns is None else max(stamp_ns - self._last_ns, 0) / _NS
        self._last_ns = stamp_ns
        r = st.clear_ratio
        e = estimate
        valid = e is not None and bool(e.amplitude_valid) and bool(e.frequency_valid)
        f = float(e.frequency_hz) if valid else 0.0
        amplitude = float(e.amplitude) if valid else 0.0

        growth_ok = valid and e is not None and bool(e.growth_valid)
        g = float(e.growth_rate_1_s) if growth_ok else 0.0
        g_std = float(e.growth_rate_std_1_s) if growth_ok else math.inf
        g_limit = max(st.growth_rate_limit_1_s, st.growth_significance * g_std) if growth_ok else math.inf
        # A kick's response above the limits that dies out is no shimmy: significantly decaying
        # is the mirror of significantly growing.
        shrank = valid and cycle_ratio is not None and cycle_ratio < r
        decaying = (growth_ok and g <= -g_limit) or shrank
        # A fitted growth the samples contradict (the last period clearly smaller than the one
        # before) is the fit's: an amplitude-dependent frequency sweeping through a decaying window
        # reads as growth (the creep tyre at 0.6 m/s, its frequency rising from 0.9 to 1.5 Hz as a
        # 0.3 rad swing dies out, read +0.3 +- 0.05 1/s).

        # oscillation rules, counted over consecutive cycles
        self._count(
            "sustained_shimmy",
            stamp_ns,
            on=valid and amplitude >= st.shimmy_amplitude and not decaying,
            keep=valid and amplitude >= r * st.shimmy_amplitude and not decaying,
            cycles=dt * f,
            needed=st.shimmy_cycles,
            message=lambda: (
                f"sustained shimmy: {amplitude:.2g} rad at {f:.3g} Hz for "
                f"{self._rules['sustained_shimmy'].cycles:.0f} cycles (limit {st.shimmy_amplitude:.2g} rad)"
            ),
        )
        self._count(
            "growing",
            stamp_ns,
            on=growth_ok and g >= g_limit and not shrank,
            keep=growth_ok and g >= r * g_limit and not shrank,
            cycles=dt * f,
            needed=st.growth_cycles,
            message=lambda: (
                f"growing oscillation: amplitude {amplitude:.2g} rad at {f:.3g} Hz growing at "
                f"{g:.2g} 1/s (doubling in {math.log(2) / g:.2g} s)"
            ),
        )
        self._count(
            "micro_shimmy",
            stamp_ns,
            on=valid and amplitude < st.shimmy_amplitude and not decaying,
            keep=valid and amplitude < st.shimmy_amplitude / r and not decaying,
            cycles=dt * f,
            needed=st.micro_cycles,
            message=lambda: (
                f"micro-shimmy: sustained {amplitude:.2g} rad at {f:.3g} Hz, below the "
                f"{st.shimmy_amplitude:.2g} rad shimmy limit"
            ),
        )
        rms_ok = e is not None and bool(e.rms_valid)
        rms = float(e.rms) if rms_ok else 0.0
        self._count(
            "rms",
            stamp_ns,
            on=valid and rms_ok and rms >= st.rms_limit and not decaying,
            keep=valid and rms_ok and rms >= r * st.rms_limit and not decaying,
            cycles=dt * f,
            needed=st.shimmy_cycles,
            message=lambda: (
                f"band-limited RMS {rms:.2g} rad above the {st.rms_limit:.2g} rad limit for "
                f"{self._rules['rms'].cycles:.0f} cycles at {f:.3g} Hz"
            ),
        )

        # map rules
        usable = map_answer is not None and bool(_field(map_answer, "inside_grid"))
        if map_answer is None:
            # the map's own reasons already say "no valid map: ..."
            if map_reason.startswith("no valid map"):
                no_map = map_reason
            else:
                no_map = f"no valid map: {map_reason}" if map_reason else "no valid map"
        else:
            no_map = "no valid map: the operating point is outside the map's grid"
        self._level_rule("no_map", stamp_ns, on=not usable, keep=not usable, message=lambda: no_map)
        region = str(_field(map_answer, "region")) if usable else ""
        stable = _field(map_answer, "linearly_stable") if usable else None
        cycle = _number(_field(map_answer, "stable_cycle_amplitude")) if usable else None
        kick = _number(_field(map_answer, "kick_threshold")) if usable else None
        unstable = usable and stable is not None and not bool(stable)
        self._level_rule(
            "linearly_unstable",
            stamp_ns,
            on=unstable,
            keep=unstable,
            message=lambda: (
                f"linearly unstable ({region.replace('_', '-')}): straight rolling is unstable here"
                + (f", shimmy grows to a {cycle:.2g} rad cycle" if cycle is not None else ", shimmy grows")
            ),
        )
        bistable = usable and region == "bistable"
        separatrix = _number(_field(map_answer, "unstable_cycle_amplitude")) if bistable else None
        # Between the two cycles the mapped system grows (above the stable one it decays onto it);
        # decaying clearly below the stable cycle means damping the map does not know of (a damper
        # engaged): not shimmy, until the amplitude rises again (1 / clear_ratio above its least
        # since), since a non-smooth decay reads as significant only now and then.
        if valid and decaying and (cycle is None or amplitude < r * cycle):
            self._damped_floor = (
                amplitude if self._damped_floor is None else min(self._damped_floor, amplitude)
            )
        elif self._damped_floor is not None and (not valid or amplitude >= self._damped_floor / r):
            self._damped_floor = None
        damped_below = self._damped_floor is not None
        self._level_rule(
            "past_unstable_cycle",
            stamp_ns,
            on=valid and separatrix is not None and amplitude >= separatrix and not damped_below,
            keep=valid and separatrix is not None and amplitude >= r * separatrix and not damped_below,
            message=lambda: (
                f"shimmy starting: {amplitude:.2g} rad at {f:.3g} Hz is past the map's {separatrix:.2g} rad "
                f"unstable cycle, beyond which it grows to the {_amount(cycle, 'rad')} shimmy cycle"
            ),
        )
        committed = math.inf if separatrix is None else st.committed_margin * separatrix
        # Kept while the swing stays large and has not shrunk below clear_ratio of its largest since
        # raised, and raised again while held only by a swing back to that: a damped kick response
        # (damping the map lacks) clears after a period, before the estimator can say it decays.
        rule = self._rules["committed_shimmy"]
        if not rule.raised:
            self._committed_peak = 0.0
        self._level_rule(
            "committed_shimmy",
            stamp_ns,
            on=deviation is not None
            and deviation >= max(committed, r * self._committed_peak)
            and not damped_below,
            keep=recent_deviation is not None
            and recent_deviation >= r * max(committed, self._committed_peak)
            and not damped_below,
            message=lambda: (
                f"shimmy committed: the caster angle swings "
                f"{max(recent_deviation or 0.0, deviation or 0.0):.2g} rad, past "
                f"{st.committed_margin:.3g} x the map's {separatrix:.2g} rad unstable cycle; it grows to the "
                f"{_amount(cycle, 'rad')} shimmy cycle"
            ),
        )
        if rule.raised and rule.cleared_ns is None:
            self._committed_peak = max(self._committed_peak, recent_deviation or 0.0, deviation or 0.0)
        self._level_rule(
            "bistable",
            stamp_ns,
            on=bistable,
            keep=bistable,
            message=lambda: _bistable_message(kick, _number(_field(map_answer, "angle_threshold")), cycle),
        )
        margin = _number(_field(map_answer, "speed_margin")) if usable else None
        self._level_rule(
            "near_boundary",
            stamp_ns,
            on=margin is not None and abs(margin) <= st.speed_margin_m_s,
            keep=margin is not None and abs(margin) <= st.speed_margin_m_s / r,
            message=lambda: (
                f"near a region boundary: the region changes {abs(margin):.2g} m/s "
                f"{'above' if margin > 0 else 'below'} this speed"
            ),
        )
        return self._verdict(stamp_ns, region, stable)

    # ----- state machine -----

    def _count(self, name, stamp_ns, *, on, keep, cycles, needed, message) -> None:
        """Count consecutive cycles while the condition holds; raise the rule at ``needed`` cycles."""
        rule = self._rules[name]
        if rule.counting and keep:
            rule.cycles += cycles
        elif on:
            rule.counting, rule.cycles = True, 0.0
        else:
            rule.counting, rule.cycles = False, 0.0
        self._settle(rule, stamp_ns, rule.counting and rule.cycles >= needed, message)

    def _level_rule(self, name, stamp_ns, *, on, keep, message) -> None:
        """Raise the rule while its condition holds (``keep``, once raised by ``on``)."""
        rule = self._rules[name]
        self._settle(rule, stamp_ns, on or (rule.raised and rule.cleared_ns is None and keep), message)

    def _settle(self, rule: _Rule, stamp_ns: int, holds: bool, message) -> None:
        if holds:
            rule.raised, rule.cleared_ns, rule.message = True, None, message()
        elif rule.raised:
            if rule.cleared_ns is None:
                rule.cleared_ns = stamp_ns
            if stamp_ns - rule.cleared_ns >= self.settings.hold_s * _NS:
                rule.raised, rule.cleared_ns = False, None

    def _verdict(self, stamp_ns: int, region: str, stable) -> Verdict:
        levels = {rule.name: rule.level for rule in RULES}
        reasons = []
        for name, rule in self._rules.items():
            if rule.raised:
                held = rule.cleared_ns is not None
                text = rule.message
                if held:
                    ago = (stamp_ns - rule.cleared_ns) / _NS
                    text += f" (cleared {ago:.1f} s ago, held for {self.settings.hold_s:.3g} s)"
                reasons.append(Reason(name, levels[name], text, held))
        reasons.sort(key=lambda x: (-int(x.level), x.held))
        level = max((x.level for x in reasons), default=Level.OK)
        if reasons:
            message = "; ".join(x.message for x in reasons)
        else:
            point = f"straight rolling stable (region {region})" if stable else "operating point stable"
            message = f"ok: {point}, no sustained oscillation"
        return Verdict(stamp_ns, level, message, tuple(reasons))
