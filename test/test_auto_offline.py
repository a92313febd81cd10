"""Damper mode auto at a bistable point, played offline with the monitor in the loop (issue 14).

The brush tyre (beregi_table1, l = 0.02 m) at 0.13 m/s: the shipped map says bistable (straight rolling
linearly stable, a large shimmy cycle beyond a kick threshold). ``play_offline`` runs the sim's
stepping, the damper's laws as damper_node builds them and the monitor judging at its estimate rate,
no ROS. Off, a kick above the threshold ends on the cycle; the map's ``required_damping`` (x 1.5)
keeps every kick up to the map's kick size from it; ``auto``: the kick's swing passes the map's
unstable cycle, the monitor says committed shimmy (ERROR) within half a period, the active law
suppresses it and the damper steps back, having spent less energy than the constant scheduled
damping on the same run. Everything is simulated time, so no bound is a timing.

Not checked here: that a graph (``shimmy run``) of the same scenario gives the same levels and modes
per phase; a graph run takes the scenario's duration in wall time (test_main_job plays the main job).
"""

import numpy as np
import pytest

from shimmy_ros.control.laws import NoMapYet, damper_laws
from shimmy_ros.errors import ParameterError
from shimmy_ros.estimation.rules import RuleSettings
from shimmy_ros.maps.lookup import MapLookup
from shimmy_ros.models import create_model
from shimmy_ros.scenario import Scenario, phase_summary, play_offline

SPEED = 0.13  # m/s, bistable on the shipped map
BRUSH = {"caster_length": 0.02}  # m
KICK_AT_S = 1.0
KICK = 2.0  # rad/s, well above the map's threshold (about 0.24 rad/s), below its kick size (3 rad/s)
SCHEDULED = {
    "mode": "scheduled",
    "schedule_source": "map",
    "map_field": "required_damping",
    "safety_factor": 1.5,
}
AUTO = {
    "mode": "auto",
    "schedule_source": "map",
    "map_field": "required_damping_linear",  # 0 here: linearly stable, so WARN costs nothing
    "gains_file": "brush_sliding_beregi_table1_l0.02_gains.yaml",
}
# auto: from the active law's start to an amplitude below 1 % of the cycle's; measured 2.0-2.5 s
SUPPRESSED_WITHIN_S = 4.0
OK, WARN, ERROR = 0, 1, 2


def scenario(damper: dict, kick: float = KICK, duration: float = 15.0) -> Scenario:
    return Scenario(
        name="brush_bistable_auto",
        duration=duration,
        model="brush_sliding",
        parameter_set="beregi_table1",
        overrides=BRUSH,
        speed_profile=((0.0, SPEED),),
        impulses=((KICK_AT_S, kick),),
        damper=((0.0, damper),),
    )


def amplitude(played, start_s: float, end_s: float) -> float:
    """Half the peak-to-peak caster angle [rad] over [start_s, end_s)."""
    x = played.position[(played.t >= start_s) & (played.t < end_s)]
    return 0.5 * float(np.ptp(x))


@pytest.fixture(scope="module")
def answer():
    model = create_model("brush_sliding", "beregi_table1", {**BRUSH, "towing_speed": SPEED})
    lookup = MapLookup("brush_sliding", "beregi_table1", {n: float(v) for n, v in model.p.items()})
    answer = lookup.answer(towing_speed=SPEED)
    assert answer["region"] == "bistable" and 0.2 < answer["kick_threshold"] < 0.3
    return {**answer, "kick_max": lookup.map.settings.kick_max}


@pytest.fixture(scope="module")
def plays():
    return {
        "off": play_offline(scenario({"mode": "off"}, duration=12.0)),
        "scheduled": play_offline(scenario(SCHEDULED)),
        "auto": play_offline(scenario(AUTO)),
    }


def test_off_a_kick_above_the_threshold_ends_on_the_maps_cycle(plays, answer):
    off = plays["off"]
    cycle = amplitude(off, 10.0, 12.0)
    print(f"off: amplitude {cycle:.4f} rad, map's stable cycle {answer['stable_cycle_amplitude']:.4f} rad")
    assert cycle == pytest.approx(answer["stable_cycle_amplitude"], rel=0.15)
    assert off.damper_energy_j == pytest.approx(0.0, abs=1e-12)
    assert ERROR in off.monitor_level[off.monitor_t_s > KICK_AT_S]


def test_scheduled_from_the_map_keeps_kicks_up_to_the_maps_kick_size_from_shimmy(plays, answer):
    cycle = answer["stable_cycle_amplitude"]
    runs = {
        KICK: plays["scheduled"],
        answer["kick_max"]: play_offline(scenario(SCHEDULED, answer["kick_max"], 10.0)),
    }
    for kick, played in runs.items():
        end = played.t[-1]
        last, before = amplitude(played, end - 1.0, end + 1.0), amplitude(played, end - 2.0, end - 1.0)
        print(f"scheduled, kick {kick:g} rad/s: amplitude {before:.2e} then {last:.2e} rad")
        assert last < 0.01 * cycle and last < 0.5 * before, kick  # dies out
        assert set(played.damper_mode) == {"scheduled"}
        # The monitor cannot know the damper's damping: the kick's swing past the map's unstable cycle
        # is committed shimmy for the undamped wheel, a conservative ERROR from the fast path alone,
        # cleared once a period shows the swing shrinking (then held hold_s).
        errors = played.monitor_level == ERROR
        raised = {rule for i in np.nonzero(errors)[0] for rule in played.monitor_rules[i]}
        assert raised <= {"committed_shimmy", "bistable", "near_boundary"}, (kick, raised)
        if errors.any():
            error_t = played.monitor_t_s[errors]
            assert (
                error_t[-1] - error_t[0] <= RuleSettings().hold_s + 2.0 / answer["shimmy_frequency_hz"] + 0.1
            )
            assert played.monitor_level[-1] == WARN


def test_auto_detects_the_shimmy_suppresses_it_and_steps_back(plays, answer):
    auto = plays["auto"]
    cycle = answer["stable_cycle_amplitude"]
    t_level, level = auto.monitor_t_s, auto.monitor_level
    modes = np.array(auto.damper_mode)
    # before the kick: bistable, WARN; the scheduled law of the linear field applies (no damping needed)
    assert set(level[t_level < KICK_AT_S]) == {WARN}
    assert set(modes[(auto.t > 0.1) & (auto.t < KICK_AT_S)]) == {"scheduled"}
    assert np.abs(auto.yaw_torque[auto.t < KICK_AT_S]).max() < 1e-12
    # the kick starts the shimmy: the monitor says ERROR, the damper goes active on that verdict
    error_s = t_level[np.argmax(level == ERROR)]
    active = np.nonzero(modes == "active")[0]
    assert active.size and ERROR in level
    active_s = auto.t[active[0]]
    print(
        f"auto: ERROR at {error_s:.2f} s, active at {active_s:.3f} s, released at {auto.t[active[-1]]:.2f} s"
    )
    assert KICK_AT_S < error_s <= active_s < error_s + 1.5 / auto.publish_rate_hz
    # committed: the swing had passed the fast path's margin on the map's unstable cycle, and the
    # damper went active within half a period of that crossing
    committed = RuleSettings().committed_margin * answer["unstable_cycle_amplitude"]
    crossing_s = auto.t[np.argmax(np.abs(auto.position) >= committed)]
    assert KICK_AT_S < crossing_s <= active_s <= crossing_s + 0.5 / answer["shimmy_frequency_hz"]
    # suppressed: below 1 % of the cycle within the stated time, and it stays there
    small = np.abs(auto.position) < 0.01 * cycle
    settled = auto.t[np.nonzero(~small)[0][-1] + 1]
    print(f"auto: |angle| < {0.01 * cycle:.1e} rad from {settled - active_s:.2f} s after going active")
    assert settled - active_s < SUPPRESSED_WITHIN_S
    # steps back down: the level to WARN, the law to scheduled, to the end
    assert level[-1] == WARN and modes[-1] == "scheduled"
    assert auto.t[active[-1]] < auto.t[-1] - 1.0 and np.all(modes[active[-1] + 1 :] == "scheduled")


def test_auto_spends_less_damping_energy_than_constant_scheduled_damping(plays):
    auto, scheduled = plays["auto"], plays["scheduled"]
    print(
        f"damper energy over {auto.t[-1]:g} s: auto {auto.damper_energy_j:.4f} J, "
        f"scheduled {scheduled.damper_energy_j:.4f} J"
    )
    assert 0.0 < auto.damper_energy_j < scheduled.damper_energy_j
    # the energy is -integral of T psi' dt: the per-period sums agree with the trapezoid on the rates
    for played in (auto, scheduled):
        power = -played.yaw_torque * played.velocity
        trapezoid = float(np.sum(0.5 * (power[1:] + power[:-1]) * np.diff(played.t)))
        assert played.damper_energy_j == pytest.approx(trapezoid, rel=0.05)


def test_phase_summary_of_an_offline_auto_play(plays):
    auto = plays["auto"]
    phases = phase_summary(scenario(AUTO), auto.t, auto.position, **auto.summary_inputs())
    before, after = phases
    assert before["monitor_highest_level"] == "WARN" and before["damper_mode_at_end"] == "scheduled"
    assert after["monitor_highest_level"] == "ERROR" and after["monitor_level_at_end"] == "WARN"
    assert list(after["damper_time_in_mode_s"]) == ["scheduled", "active"]
    assert after["damper_mode_at_end"] == "scheduled"
    assert "committed_shimmy" in after["monitor_rules"] and "bistable" in before["monitor_rules"]


def test_damper_laws_are_built_from_parameter_values():
    laws = damper_laws({"mode": "auto", "schedule_source": "map", "rate_gain": 0.01})
    assert isinstance(laws.schedule, NoMapYet) and laws.gain_schedule is None  # no model to follow yet
    for mode in ("auto", "active"):  # no gain table and gains (0, 0): an ERROR would get 0 N m
        with pytest.raises(ValueError, match=f"mode '{mode}' needs an active law"):
            damper_laws({"mode": mode})
    with pytest.raises(ValueError, match="needs an active law"):
        damper_laws({"rate_gain": 0.0}, previous=laws)
    table = damper_laws({"mode": "scheduled", "schedule_file": "brush_sliding_beregi_table1_l0.02.yaml"})
    assert table.schedule.damping_at(SPEED) > 0
    again = damper_laws({"passive_damping": 0.5}, previous=table)
    assert again.schedule is table.schedule and again.settings.mode == "scheduled"  # kept, not reloaded
    with pytest.raises(ValueError, match="needs a damping schedule"):
        damper_laws({"mode": "scheduled"})
    with pytest.raises(ParameterError, match="unknown damper parameter"):
        damper_laws({"mode": "off", "dampnig": 1.0})
    with pytest.raises(ParameterError, match="schedule_source"):
        damper_laws({"schedule_source": "bag"})


def test_the_isola_scenarios_active_law_keeps_its_story_with_the_latency_of_a_loaded_graph():
    """The trolley's small inertia makes its loop latency-sensitive: its gains are designed for 20 ms.

    Played offline with 10 periods (20 ms) more latency than the graph's one period - the in-process
    graph's p99 on a loaded 2-core machine (bench_closed_loop) - the isola's shimmy is still detected,
    suppressed and stepped back from. (Gains designed for the one period alone, 0.175 N m/rad and
    0.0016 N m s/rad at 4 m/s, left the cycle standing 6 s long with 30 ms of delay, simulated plainly.)
    """
    from shimmy_ros.scenario import load_scenario

    story = load_scenario("rigid_caster_isola_kick")
    played = play_offline(story, loop_delay_periods=10)
    quiet, small, shimmy, ramp = phase_summary(story, played.t, played.position, **played.summary_inputs())
    assert small["monitor_highest_level"] == "WARN" and "active" not in small["damper_time_in_mode_s"]
    assert shimmy["peak_abs_caster_angle_rad"] > 0.5 and shimmy["monitor_highest_level"] == "ERROR"
    assert shimmy["damper_time_in_mode_s"].get("active", 0.0) > 0.5
    assert shimmy["final_amplitude_rad"] < 0.01 and shimmy["damper_mode_at_end"] == "scheduled"
    assert ramp["monitor_highest_level"] == "WARN" and "near_boundary" in ramp["monitor_rules"]


def test_a_negative_loop_delay_is_refused():
    with pytest.raises(ParameterError, match="loop_delay_periods"):
        play_offline(scenario(AUTO), loop_delay_periods=-1)
