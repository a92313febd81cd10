"""The damper's auto escalation: every transition, hysteresis, release hold, a silent monitor, events."""

import math

import pytest

from shimmy_ros.control.auto import AutoEscalation, AutoSettings, MonitorEstimate
from shimmy_ros.control.damper import DamperController, DamperSettings, TableSchedule
from shimmy_ros.control.schedules import GainTable, MapDampingSchedule
from shimmy_ros.errors import ParameterError
from shimmy_ros.maps.lookup import MapLookup

OK, WARN, ERROR, STALE = 0, 1, 2, 3
NS = 1_000_000_000
SETTINGS = AutoSettings(floor_damping=0.01, release_amplitude=2e-3, release_hold=1.0, monitor_timeout=0.5)


class Feed:
    """A monitor at 20 Hz: estimates with stamps and receive times of one clock."""

    def __init__(self, machine: AutoEscalation):
        self.machine = machine
        self.k = 0
        self.events = []

    def run(
        self, seconds: float, level: int, amplitude: float = math.nan, region: str = "bistable", rules=()
    ):
        for _ in range(round(seconds * 20)):
            self.k += 1
            stamp = self.k * NS // 20
            estimate = MonitorEstimate(stamp, level, amplitude, region, rules)
            event = self.machine.on_estimate(stamp / NS, estimate)
            if event is not None:
                self.events.append(event)
        return self.machine.law

    @property
    def now(self) -> float:
        return self.k / 20


def test_before_any_estimate_the_law_is_scheduled_never_off():
    machine = AutoEscalation(SETTINGS)
    assert machine.law == "scheduled" and machine.silent
    assert machine.tick(100.0) is None  # not heard yet is silence already: nothing changes


def test_ok_steps_down_to_floor_only_after_the_hold():
    feed = Feed(AutoEscalation(SETTINGS))
    assert feed.run(0.95, OK, region="stable") == "scheduled"  # OK for less than the hold
    assert feed.run(0.1, OK, region="stable") == "floor"
    (event,) = feed.events
    assert (event.from_law, event.to_law, event.level) == ("scheduled", "floor", OK)
    assert event.reason == "monitor OK for 1 s"
    assert event.message().startswith("auto: scheduled -> floor: ")


def test_warn_escalates_at_once_and_error_at_once():
    feed = Feed(AutoEscalation(SETTINGS))
    feed.run(1.5, OK)
    assert feed.run(0.05, WARN, rules=("bistable",)) == "scheduled"  # the first WARN estimate
    assert feed.run(0.05, ERROR, 0.2, rules=("growing", "rms")) == "active"
    assert [(e.from_law, e.to_law, e.level) for e in feed.events] == [
        ("scheduled", "floor", OK),
        ("floor", "scheduled", WARN),
        ("scheduled", "active", ERROR),
    ]
    # the rules that fired, not the map's region
    assert [e.reason for e in feed.events[1:]] == ["monitor WARN (bistable)", "monitor ERROR (growing, rms)"]


def test_rules_arriving_after_the_estimate_are_named_in_its_reason():
    machine = AutoEscalation(SETTINGS)
    feed = Feed(machine)
    feed.run(0.05, ERROR, 0.2, region="shimmy", rules=None)  # the monitor's status is still on its way
    (event,) = feed.events
    assert event.reason == "monitor ERROR (rules not heard; map region shimmy)" and not event.rules_known
    assert machine.reason == event.reason
    named = machine.name_rules(event, ("linearly_unstable",))
    assert named.reason == "monitor ERROR (linearly_unstable)" and named.rules_known
    assert machine.reason == named.reason and (named.from_law, named.to_law) == ("scheduled", "active")


def test_ok_to_error_goes_straight_to_active():
    feed = Feed(AutoEscalation(SETTINGS))
    feed.run(1.5, OK)
    assert feed.run(0.05, ERROR, 0.1) == "active"
    assert (feed.events[-1].from_law, feed.events[-1].to_law) == ("floor", "active")


def test_a_level_flickering_between_ok_and_warn_does_not_toggle_the_damping():
    feed = Feed(AutoEscalation(SETTINGS))
    feed.run(0.05, WARN)
    for _ in range(10):  # OK for 0.5 s, WARN for 0.1 s: OK never lasts the 1 s hold
        feed.run(0.5, OK)
        assert feed.run(0.1, WARN) == "scheduled"
    assert feed.events == []


def test_active_is_held_until_the_amplitude_stayed_below_the_release_for_the_hold():
    feed = Feed(AutoEscalation(SETTINGS))
    feed.run(0.05, WARN)
    feed.run(0.05, ERROR, 0.3)
    # the monitor drops to WARN while the shimmy is still there: active stays
    assert feed.run(2.0, WARN, 0.05) == "active"
    # decaying: below the release amplitude, but a relapse above it restarts the hold
    feed.run(0.8, WARN, 1e-3)
    feed.run(0.05, WARN, 3e-3)
    assert feed.run(0.9, WARN, 1e-3) == "active"
    assert feed.run(0.15, WARN, 1e-3) == "scheduled"
    event = feed.events[-1]
    assert (event.from_law, event.to_law, event.level) == ("active", "scheduled", WARN)
    assert "released: amplitude 0.001 rad, below 0.002 rad for 1 s" in event.reason


def test_release_waits_for_the_monitor_to_leave_error_then_goes_to_its_levels_law():
    feed = Feed(AutoEscalation(SETTINGS))
    feed.run(0.05, ERROR, 0.3)
    # suppressed at once, but the monitor holds ERROR: the law of ERROR is active
    assert feed.run(3.0, ERROR, 1e-3) == "active"
    # the hold is long over: the step down follows the monitor's level at once, here to floor
    assert feed.run(0.05, OK, math.nan) == "floor"  # NaN amplitude: nothing above the noise floor
    assert [(e.from_law, e.to_law) for e in feed.events] == [("scheduled", "active"), ("active", "floor")]
    assert "no oscillation above the noise floor" in feed.events[-1].reason


def test_active_lasts_at_least_the_hold_and_re_escalation_is_a_fresh_error():
    feed = Feed(AutoEscalation(SETTINGS))
    feed.run(0.05, WARN)
    feed.run(0.05, ERROR, 1e-3)  # ERROR with a small amplitude (e.g. linearly unstable)
    assert feed.run(0.9, WARN, 1e-3) == "active"  # dwell: the hold counts from entering active
    assert feed.run(0.2, WARN, 1e-3) == "scheduled"
    assert feed.run(0.05, ERROR, 0.2) == "active"  # shimmy again: at once
    assert [e.to_law for e in feed.events] == ["active", "scheduled", "active"]


def test_a_silent_monitor_gives_the_scheduled_law_from_floor_and_from_active():
    for level, amplitude, law in ((OK, math.nan, "floor"), (ERROR, 0.3, "active")):
        machine = AutoEscalation(SETTINGS)
        feed = Feed(machine)
        feed.run(1.5, level, amplitude)
        assert machine.law == law
        assert machine.tick(feed.now + 0.5) is None  # within the timeout
        event = machine.tick(feed.now + 0.51)
        assert machine.law == "scheduled" and machine.silent
        assert (event.from_law, event.to_law, event.level) == (law, "scheduled", WARN)
        assert "monitor silent for 0.5 s" in event.reason
        assert machine.tick(feed.now + 5.0) is None  # one event per silence
        # heard again: an ERROR escalates at once, an OK steps down after the hold
        feed.k += 100
        feed.run(0.05, level, amplitude)
        assert machine.law == ("active" if level == ERROR else "scheduled")
        assert "monitor heard again" in machine.reason


def test_unknown_levels_count_as_warn():
    feed = Feed(AutoEscalation(SETTINGS))
    feed.run(1.5, OK)
    assert feed.run(0.05, math.nan) == "scheduled"
    assert feed.run(1.5, 7) == "scheduled" and not feed.machine.silent


def test_a_stale_monitor_is_a_silent_one_from_floor_and_from_active():
    """STALE (3, no caster state): the scheduled law at once, as after monitor_timeout of silence."""
    for level, amplitude, law in ((OK, math.nan, "floor"), (ERROR, 0.3, "active")):
        machine = AutoEscalation(SETTINGS)
        feed = Feed(machine)
        feed.run(1.5, level, amplitude)
        assert machine.law == law
        feed.run(0.05, STALE)
        assert machine.law == "scheduled" and machine.silent and machine.level is None
        (event,) = feed.events[-1:]
        assert (event.from_law, event.to_law, event.level) == (law, "scheduled", WARN)
        assert "monitor STALE" in event.reason and "safe scheduled damping" in event.reason
        n = len(feed.events)
        feed.run(2.0, STALE)  # one event per silence, and the timeout adds none
        assert machine.tick(feed.now + 5.0) is None and len(feed.events) == n
        # states back: the monitor's levels again, as after silence
        feed.run(0.05, level, amplitude)
        assert machine.law == ("active" if level == ERROR else "scheduled")
        assert "monitor heard again" in machine.reason


@pytest.mark.parametrize("name", ["floor_damping", "release_amplitude", "release_hold", "monitor_timeout"])
def test_bad_auto_settings_are_refused_by_name(name):
    with pytest.raises(ParameterError, match=f"auto_{name}"):
        AutoSettings(**{name: -1.0})
    with pytest.raises(ValueError, match=f"auto_{name}"):
        DamperController(DamperSettings(mode="auto", **{f"auto_{name}": math.nan}))


# -- the controller in mode auto ----------------------------------------------------------------


TABLE = TableSchedule((1.0, 3.0), (0.1, 0.3))


def _controller(schedule=TABLE, gains=None, **settings):
    values = dict(
        mode="auto", angle_gain=3.0, rate_gain=0.5, auto_floor_damping=0.01, auto_release_hold=1.0,
        auto_fallback_damping=0.05,
    )  # fmt: skip
    values.update(settings)
    return DamperController(DamperSettings(**values), schedule, gains)


def test_each_law_of_auto_gives_its_torque_within_the_limits():
    c = _controller(torque_limit=1.0)
    state = (0.1, 2.0, 2.0)  # angle rad, rate rad/s, speed m/s: the table's c = 0.2
    assert c.on_state(0.0, *state) == pytest.approx(-0.2 * 2.0)
    assert c.effective_mode == "scheduled" and c.damping == pytest.approx(0.2)
    for k in range(25):
        c.on_estimate(0.05 * k, MonitorEstimate(k * NS // 20, OK))
    assert c.on_state(1.3, *state) == pytest.approx(-0.01 * 2.0)
    assert c.effective_mode == "floor" and c.damping == pytest.approx(0.01)
    event = c.on_estimate(1.35, MonitorEstimate(27 * NS // 20, ERROR, 0.2))
    assert (event.from_law, event.to_law) == ("floor", "active") and c.effective_mode == "active"
    # -3 * 0.1 - 0.5 * 2 = -1.3 N m, saturated at the limit as in every mode
    assert c.on_state(1.4, *state) == pytest.approx(-1.0) and c.saturated
    assert c.gains == pytest.approx((3.0, 0.5))


def test_active_gains_come_from_a_gain_schedule_in_auto_and_active():
    table = GainTable((1.0, 3.0), (1.0, 3.0), (0.1, 0.3))
    for mode in ("auto", "active"):
        c = _controller(gains=table, mode=mode)
        c.on_estimate(0.0, MonitorEstimate(0, ERROR, 0.2))
        assert c.on_state(0.0, 0.1, 2.0, 2.0) == pytest.approx(-2.0 * 0.1 - 0.2 * 2.0)
        assert c.gains == pytest.approx((2.0, 0.2))


def test_scheduled_law_without_a_usable_schedule_is_the_fallback_damping_never_off():
    c = _controller(schedule=None)
    assert c.on_state(0.0, 0.1, 2.0, 2.0) == pytest.approx(-0.05 * 2.0)
    assert c.effective_mode == "fallback" and c.schedule_error == "no schedule"
    # a map built for other parameters cannot answer: the same fallback, with the map's reason
    lookup = MapLookup("rigid_caster", "takacs2005_trolley", {"normal_load": 1.0})
    c = _controller(schedule=MapDampingSchedule(lookup))
    assert c.on_state(0.0, 0.1, 2.0, 2.0) == pytest.approx(-0.05 * 2.0)
    assert c.effective_mode == "fallback" and "no valid map" in c.schedule_error


def test_map_schedule_is_the_required_damping_times_the_factor_minus_the_models_own():
    lookup = MapLookup("rigid_caster", "takacs2005_trolley", {"caster_length": 0.05, "yaw_damping": 0.0})
    need = lookup.answer(towing_speed=2.0)["required_damping"]
    assert need > 0
    assert MapDampingSchedule(lookup).damping_at(2.0) == pytest.approx(1.5 * need, rel=1e-12)
    assert MapDampingSchedule(lookup, safety_factor=2.0).damping_at(-2.0) == pytest.approx(
        2 * need, rel=1e-12
    )
    with pytest.raises(ParameterError, match="no valid map"):
        MapDampingSchedule(MapLookup("rigid_caster", "takacs2005_trolley", {"normal_load": 1.0})).damping_at(
            2
        )


def test_auto_escalation_survives_a_parameter_change_and_slew_limit_applies_to_the_switch():
    c = _controller(torque_rate_limit=10.0)
    c.on_state(0.0, 0.0, 0.0, 2.0)
    c.on_estimate(0.0, MonitorEstimate(0, ERROR, 0.2))
    c = c.with_settings(DamperSettings(**{**vars(c.settings), "rate_gain": 1.0}), c.schedule)
    assert c.effective_mode == "active" and c.auto.law == "active"
    # demanded -3 * 0.1 - 1 * 2 = -2.3 N m; in 0.01 s at 10 N m/s the command moves 0.1 N m
    assert c.on_state(0.01, 0.1, 2.0, 2.0) == pytest.approx(-0.1)
