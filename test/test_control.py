"""Damper laws: modes, saturation, slew limit, watchdog, bad settings; schedules from stability."""

import math

import numpy as np
import pytest

from shimmy_ros.analysis.damping_schedule import build_schedule, rightmost_real_part
from shimmy_ros.control.damper import DamperController, DamperSettings, TableSchedule
from shimmy_ros.models import create_model


def test_modes_give_their_laws():
    sched = TableSchedule((1.0, 3.0), (0.1, 0.3))
    cases = {
        "off": (DamperSettings(mode="off"), 0.0),
        "passive": (DamperSettings(mode="passive", passive_damping=0.5), -0.5 * 2.0),
        "scheduled": (DamperSettings(mode="scheduled"), -0.2 * 2.0),  # v = 2 m/s: c = 0.2
        "active": (DamperSettings(mode="active", angle_gain=3.0, rate_gain=0.5), -3.0 * 0.1 - 0.5 * 2.0),
    }
    for mode, (settings, expected) in cases.items():
        c = DamperController(settings, sched)
        assert c.on_state(0.0, 0.1, 2.0, 2.0) == pytest.approx(expected), mode


def test_saturation_and_slew_limit():
    settings = DamperSettings(mode="passive", passive_damping=10.0, torque_limit=1.0, torque_rate_limit=50.0)
    c = DamperController(settings)
    assert c.on_state(0.0, 0.0, 5.0, 1.0) == pytest.approx(-1.0) and c.saturated
    # Reversing demand: the command may move by at most 50 N m/s * 0.01 s = 0.5 N m.
    assert c.on_state(0.01, 0.0, -5.0, 1.0) == pytest.approx(-0.5)


def test_watchdog_ramps_to_zero_when_states_stop_and_recovers():
    settings = DamperSettings("passive", passive_damping=1.0, torque_rate_limit=5.0, watchdog_timeout=0.1)
    c = DamperController(settings)
    c.on_state(0.0, 0.0, 1.0, 1.0)
    assert c.torque == pytest.approx(-1.0) and not c.stale
    assert c.tick(0.05) is None  # still fresh
    torques = [c.tick(0.1 + 0.02 * k) for k in range(1, 10)]
    assert c.stale and torques[0] == pytest.approx(-1.0 + 5.0 * 0.12)  # slew-limited from t = 0
    assert torques[-1] == 0.0
    assert c.on_state(0.5, 0.0, 1.0, 1.0) is not None and not c.stale
    assert c.on_state(0.6, math.nan, 1.0, 1.0) is None  # non-finite states are refused


@pytest.mark.parametrize(
    "bad, word",
    [
        (dict(mode="fast"), "mode"),
        (dict(mode="passive", passive_damping=-1.0), "passive_damping"),
        (dict(torque_limit=0.0), "torque_limit"),
        (dict(watchdog_timeout=math.nan), "watchdog_timeout"),
    ],
)
def test_bad_settings_are_refused_by_name(bad, word):
    with pytest.raises(ValueError, match=word):
        DamperController(DamperSettings(**bad))


def test_scheduled_mode_needs_a_schedule_and_tables_are_checked():
    with pytest.raises(ValueError, match="schedule"):
        DamperController(DamperSettings(mode="scheduled"))
    with pytest.raises(ValueError, match="increasing"):
        TableSchedule((2.0, 1.0), (0.1, 0.2))


def test_schedule_from_stability_gives_the_required_decay_with_its_safety_factor():
    model = create_model("rigid_caster", "takacs2005_trolley")
    speeds = np.array([1.0, 3.0, 5.0])
    table = build_schedule(model, speeds, decay_rate=1.0, safety_factor=2.0)
    for v, c_applied, c_min in zip(speeds, table.dampings, table.provenance["minimal_dampings"], strict=True):
        at = model.with_params(towing_speed=float(v))
        assert c_applied == pytest.approx(2.0 * c_min)
        assert rightmost_real_part(at.with_params(yaw_damping=c_min)) <= -1.0 + 1e-9
        assert rightmost_real_part(at.with_params(yaw_damping=0.9 * c_min)) > -1.0
