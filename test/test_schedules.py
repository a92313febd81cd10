"""Damper schedules from risk maps and the active law's gains: map numbers, design, and the bistable wheel."""

import math

import numpy as np
import pytest

from shimmy_ros.analysis.active_design import closed_loop_roots, design_gains
from shimmy_ros.config_paths import config_dir
from shimmy_ros.control import DamperController, DamperSettings, GainTable, MapDampingSchedule
from shimmy_ros.errors import ParameterError
from shimmy_ros.maps.lookup import MapLookup
from shimmy_ros.models import create_model
from shimmy_ros.scenario import graph_parameters

BRUSH = {"caster_length": 0.02}  # the main job's brush tyre (beregi_table1)
BISTABLE_SPEED = 0.13  # m/s: linearly stable, a large shimmy cycle coexists (map: bistable)
PERIOD = 0.002  # s, the sim's publish period at 500 Hz (config/graph.yaml)


def brush(speed=BISTABLE_SPEED, **changes):
    return create_model("brush_sliding", "beregi_table1", {**BRUSH, "towing_speed": speed, **changes})


def brush_lookup(**parameters):
    return MapLookup("brush_sliding", "beregi_table1", {**brush().params, **parameters})


def map_line(lookup, field, caster_length):
    """Return (speeds, values) of ``field`` on the map's grid line at ``caster_length``."""
    axes = lookup.map.axes
    j = int(np.argmin(np.abs(axes[1].values - caster_length)))
    return axes[0].values, np.asarray(lookup.map.fields[field], dtype=float)[:, j]


# ----------------------------------------------------------------- MapDampingSchedule
def test_map_schedule_applies_the_maps_required_damping_times_the_factor():
    lookup = brush_lookup()
    speeds, required = map_line(lookup, "required_damping", 0.02)
    schedule = MapDampingSchedule(lookup, safety_factor=1.5)
    for i in (4, 5, 10):  # grid speeds 0.125, 0.15 (bistable) and 0.275 m/s (shimmy)
        assert schedule.damping_at(speeds[i]) == pytest.approx(1.5 * required[i], rel=1e-9)
    # between grid speeds, the map's answer there (in the refined cell of 0.13 m/s, whose thresholds
    # differ by more than the refinement's tolerance, the largest of its corners)
    answer = lookup.answer(towing_speed=BISTABLE_SPEED)
    assert schedule.damping_at(BISTABLE_SPEED) == pytest.approx(1.5 * answer["required_damping"], rel=1e-9)
    assert 0.4 < answer["required_damping"] < 0.5  # N m s/rad: far more than linear stability asks there
    linear = MapDampingSchedule(lookup, field="required_damping_linear", safety_factor=2.0)
    assert linear.damping_at(BISTABLE_SPEED) == pytest.approx(0.0, abs=1e-12)  # linearly stable
    _, needed = map_line(lookup, "required_damping_linear", 0.02)
    assert linear.damping_at(speeds[10]) == pytest.approx(2.0 * needed[10], rel=1e-9)


def test_map_schedule_subtracts_the_models_own_damping_and_clamps_speeds_to_the_map():
    lookup = brush_lookup()
    speeds, required = map_line(lookup, "required_damping", 0.02)
    schedule = MapDampingSchedule(lookup, safety_factor=1.5)
    lo, hi = schedule.speed_range
    assert (lo, hi) == pytest.approx((speeds[0], speeds[-1]))
    assert schedule.damping_at(0.001) == pytest.approx(schedule.damping_at(lo), rel=1e-12)
    assert schedule.damping_at(5.0) == pytest.approx(1.5 * required[-1], rel=1e-9)
    assert schedule.damping_at(-BISTABLE_SPEED) == pytest.approx(schedule.damping_at(BISTABLE_SPEED))
    # The map's dampings are totals: a model with its own 0.1 N m s/rad needs that much less,
    # and nothing where its own damping already exceeds the map's.
    lookup.parameters["yaw_damping"] = 0.1
    assert schedule.own_damping == pytest.approx(0.1)
    assert schedule.damping_at(speeds[5]) == pytest.approx(1.5 * (required[5] - 0.1), rel=1e-9)
    assert schedule.damping_at(speeds[0]) == pytest.approx(0.0, abs=1e-12)  # map: 0.022 < 0.1


def test_map_schedule_stands_in_the_largest_value_of_the_line_where_the_map_is_empty():
    # At l = a = 0.04 m the map has no required_damping at the two lowest speeds.
    lookup = brush_lookup()
    length = float(lookup.map.axes[1].values[3])
    speeds, required = map_line(lookup, "required_damping", length)
    assert np.isnan(required[0]) and np.isfinite(required[2:]).all()
    lookup.update_parameters({"caster_length": length})
    schedule = MapDampingSchedule(lookup, safety_factor=1.5)
    assert schedule.damping_at(speeds[0]) == pytest.approx(1.5 * np.nanmax(required), rel=1e-9)
    assert schedule.damping_at(speeds[10]) == pytest.approx(1.5 * required[10], rel=1e-9)


def test_map_schedule_refuses_what_it_cannot_schedule_from(tmp_path):
    with pytest.raises(ParameterError, match="field must be one of"):
        MapDampingSchedule(brush_lookup(), field="kick_threshold")
    for factor in (0.0, -1.0, math.nan, math.inf):
        with pytest.raises(ParameterError, match="safety_factor"):
            MapDampingSchedule(brush_lookup(), safety_factor=factor)
    # What depends on the lookup's parameters is refused when asked (they may still arrive).
    missing = MapLookup("brush_sliding", "beregi_table1", brush().params, tmp_path / "none.nc")
    other = brush_lookup(friction_coefficient=0.5)
    for lookup, reason in (
        (missing, "no valid map"),
        (other, "built for other parameters"),
        (None, "no lookup"),
    ):
        with pytest.raises(ParameterError, match=reason):
            MapDampingSchedule(lookup).damping_at(BISTABLE_SPEED)
    with pytest.raises(ParameterError, match="no value of required_damping"):
        MapDampingSchedule(brush_lookup(caster_length=0.5)).damping_at(BISTABLE_SPEED)  # off its lengths
    # a lookup whose parameters come to match the map answers from then on
    other.update_parameters({"friction_coefficient": 0.6})
    assert MapDampingSchedule(other).damping_at(BISTABLE_SPEED) > 0


# ----------------------------------------------------------------- GainTable
def test_gain_table_round_trips_and_interpolates(tmp_path):
    table = GainTable((0.1, 0.2, 0.3), (1.0, 2.0, 4.0), (0.5, 0.25, 0.0), {"model": "brush_sliding"})
    path = tmp_path / "gains.yaml"
    table.to_yaml(path)
    back = GainTable.from_yaml(path)
    assert back == table
    assert back.gains_at(0.15) == pytest.approx((1.5, 0.375))
    assert back.gains_at(0.01) == pytest.approx((1.0, 0.5))  # held beyond the ends
    assert back.gains_at(-0.25) == pytest.approx((3.0, 0.125))
    with pytest.raises(ParameterError, match="increasing"):
        GainTable((0.2, 0.1), (1.0, 1.0), (0.0, 0.0), {})
    with pytest.raises(ParameterError, match="finite"):
        GainTable((0.1,), (math.nan,), (0.0,), {})
    with pytest.raises(ParameterError, match="not a gain table"):
        (tmp_path / "bad.yaml").write_text("speeds: [1]\n")
        GainTable.from_yaml(tmp_path / "bad.yaml")


# ----------------------------------------------------------------- the active design
def _decay_rate(t, angle, start, end):
    """Return the decay rate [1/s] of the envelope of ``angle``: minus the slope of log |peaks|."""
    a = np.abs(angle)
    peaks = np.where((a[1:-1] > a[:-2]) & (a[1:-1] >= a[2:]))[0] + 1
    peaks = peaks[(t[peaks] > start) & (t[peaks] < end)]
    return -np.polyfit(t[peaks], np.log(a[peaks]), 1)[0]


def test_designed_gains_put_the_closed_loops_rightmost_root_at_the_target():
    table = design_gains(brush(), [BISTABLE_SPEED], 2.0, loop_delay_s=PERIOD)
    kp, kd = table.gains_at(BISTABLE_SPEED)
    assert kp >= 0 and kd >= 0
    roots = closed_loop_roots(brush(), kp, kd, PERIOD, decay_1_s=2.0)
    assert -2.01 <= np.nanmax(roots.real) <= -2.0
    assert table.provenance["unreached_speeds"] == []
    # Independently: the linear brush (delayed tyre, linear kinematics) on its own RK4 stepping, the
    # law applied one loop delay late (8 steps of 0.25 ms); the envelope decays at the target rate.
    linear = create_model(
        "delayed_tyre",
        "beregi_table1",
        {**BRUSH, "towing_speed": BISTABLE_SPEED, "nonlinear_kinematics": 0, "patch_nodes": 32},
    )
    dt, lag = PERIOD / 8, 8
    step, gain = linear.linear_propagator(dt)
    x = linear.initial_state(caster_angle=1e-3)
    n = int(5.0 / dt)
    angle = np.empty(n)
    pending = [0.0] * lag
    for k in range(n):
        x = step @ x + gain * pending[k]
        angle[k] = x[0]
        pending.append(-kp * x[0] - kd * x[1])
    t = (np.arange(n) + 1) * dt
    assert _decay_rate(t, angle, 1.0, 4.5) == pytest.approx(2.0, abs=0.05)


def test_designed_gains_of_the_trolley_decay_at_the_target_on_its_own_equations():
    trolley = create_model("rigid_caster", "takacs2005_trolley", {"caster_length": 0.05, "towing_speed": 2.0})
    table = design_gains(trolley, [2.0], 2.0, loop_delay_s=PERIOD)
    kp, kd = table.gains_at(2.0)
    assert -2.01 <= np.nanmax(closed_loop_roots(trolley, kp, kd, PERIOD, decay_1_s=2.0).real) <= -2.0
    dt, lag = PERIOD / 8, 8
    x = trolley.initial_state(caster_angle=1e-4)
    n = int(3.0 / dt)
    angle = np.empty(n)
    pending = [0.0] * lag
    for k in range(n):
        x = trolley.advance(x, dt, 1, pending[k])
        angle[k] = x[0]
        pending.append(-kp * float(x[0]) - kd * float(x[1]))
    t = (np.arange(n) + 1) * dt
    assert _decay_rate(t, angle, 0.5, 2.5) == pytest.approx(2.0, abs=0.05)


def test_design_refuses_or_flags_a_target_out_of_reach():
    trolley = create_model("rigid_caster", "takacs2005_trolley", {"caster_length": 0.05})
    with pytest.raises(ParameterError, match=r"speeds \[2.0\] m/s"):
        design_gains(trolley, [2.0], 2.0, max_gain_norm=1e-5)
    flagged = design_gains(trolley, [2.0, 5.0], 2.0, max_gain_norm=1e-5, strict=False)
    assert flagged.provenance["unreached_speeds"] == [2.0, 5.0]
    assert all(r > -2.0 for r in flagged.provenance["rightmost_real_1_s"])
    with pytest.raises(ParameterError, match="caster angle and rate"):
        design_gains(create_model("wheelset_rumbling", "ice_stiff_track"), [50.0], 1.0)


# ----------------------------------------------------------------- the bistable wheel (issue 14)
def run_loop(model, x, controller, duration, speed=BISTABLE_SPEED):
    """Step ``model`` period by period, each command held over the next period, as the graph does."""
    n = int(round(duration / PERIOD))
    angle, torque = np.empty(n), np.empty(n)
    command = 0.0
    for k in range(n):
        x = model.advance(x, PERIOD, 1, command)
        angle[k] = x[0]
        out = controller.on_state((k + 1) * PERIOD, float(x[0]), float(x[1]), speed)
        command = 0.0 if out is None else out
        torque[k] = command
    return x, angle, torque


def amplitude(angle):
    return 0.5 * (np.max(angle) - np.min(angle))


@pytest.fixture(scope="module")
def bistable():
    """Return the map's answer at the bistable point and a state on the shimmy cycle (kick, damper off)."""
    lookup = brush_lookup()
    answer = lookup.answer(towing_speed=BISTABLE_SPEED)
    model = brush()
    off = DamperController(DamperSettings(mode="off"))
    kick = 2.0 * answer["kick_threshold"]
    state, angle, _ = run_loop(model, model.apply_yaw_rate_kick(model.initial_state(), kick), off, 20.0)
    return {"lookup": lookup, "answer": answer, "model": model, "cycle_state": state, "off_angle": angle}


def limits():
    damper = graph_parameters("shimmy_damper")
    return float(damper["torque_limit"]), float(damper["torque_rate_limit"])


def test_map_says_bistable_and_a_kick_above_its_threshold_ends_on_its_cycle(bistable):
    answer = bistable["answer"]
    assert answer["region"] == "bistable"
    assert 0.2 < answer["kick_threshold"] < 0.3  # rad/s
    tail = bistable["off_angle"][-int(2.0 / PERIOD) :]
    assert amplitude(tail) == pytest.approx(answer["stable_cycle_amplitude"], rel=0.1)


def test_scheduled_damping_from_the_map_keeps_kicks_up_to_the_maps_kick_size_from_shimmy(bistable):
    model, answer = bistable["model"], bistable["answer"]
    schedule = MapDampingSchedule(bistable["lookup"], field="required_damping", safety_factor=1.5)
    torque_limit, rate_limit = limits()
    settings = DamperSettings(mode="scheduled", torque_limit=torque_limit, torque_rate_limit=rate_limit)
    kick_max = bistable["lookup"].map.settings.kick_max
    for kick in (2.0 * answer["kick_threshold"], kick_max):
        controller = DamperController(settings, schedule)
        _, angle, _ = run_loop(
            model, model.apply_yaw_rate_kick(model.initial_state(), kick), controller, 10.0
        )
        second = int(1.0 / PERIOD)
        last, before = amplitude(angle[-second:]), amplitude(angle[-2 * second : -second])
        print(f"scheduled, kick {kick:.3f} rad/s: amplitude {before:.2e} then {last:.2e} rad")
        assert last < 0.01 * answer["stable_cycle_amplitude"] and last < 0.5 * before, kick  # dies out


def test_active_gains_suppress_the_shimmy_cycle_with_the_torque_inside_its_limits(bistable):
    model, answer = bistable["model"], bistable["answer"]
    table = GainTable.from_yaml(config_dir() / "damping" / "brush_sliding_beregi_table1_l0.02_gains.yaml")
    assert table.provenance["overrides"] == BRUSH
    kp, kd = table.gains_at(BISTABLE_SPEED)
    torque_limit, rate_limit = limits()
    settings = DamperSettings(
        mode="active", angle_gain=kp, rate_gain=kd, torque_limit=torque_limit, torque_rate_limit=rate_limit
    )
    start = bistable["cycle_state"]
    # switched on while the wheel shimmies, as the graph does: from the off mode's last command
    off = DamperController(
        DamperSettings(mode="off", torque_limit=torque_limit, torque_rate_limit=rate_limit)
    )
    off.on_state(0.0, float(start[0]), float(start[1]), BISTABLE_SPEED)
    _, angle, torque = run_loop(model, start, off.with_settings(settings, None), 6.0)
    assert np.max(np.abs(angle[: int(0.3 / PERIOD)])) > 0.5 * answer["stable_cycle_amplitude"]  # on the cycle
    below = np.nonzero(np.abs(angle) > 0.01 * answer["stable_cycle_amplitude"])[0]
    settled_s = (below[-1] + 1) * PERIOD
    assert settled_s < 4.0  # s until the angle stays within 1 % of the cycle's amplitude
    peak = float(np.max(np.abs(torque)))
    assert 0.1 < peak < torque_limit  # N m: it acts, never saturated
    slew = float(np.max(np.abs(np.diff(np.concatenate(([0.0], torque))))) / PERIOD)
    print(f"active: peak torque {peak:.3f} N m, slew {slew:.1f} N m/s, settled in {settled_s:.2f} s")
    # N m/s: switched on while the wheel shimmies, the command jumps, so the slew limit acts at once
    assert slew <= rate_limit * (1 + 1e-12)


# ----------------------------------------------------------------- shimmy schedule
def test_schedule_command_writes_map_and_gain_tables(tmp_path, capsys):
    from shimmy_ros.analysis.damping_schedule import ScheduleTable
    from shimmy_ros.cli import schedule_cmd
    from shimmy_ros.cli.main import main
    from shimmy_ros.config_paths import file_sha256
    from shimmy_ros.control.schedules import DAMPING_FIELDS

    assert schedule_cmd._FIELDS == DAMPING_FIELDS
    out = tmp_path / "map.yaml"
    common = ["brush_sliding", "--params", "beregi_table1", "--set", "caster_length=0.02"]
    args = ["schedule", *common, "--from-map", "--field", "required_damping", "--safety-factor", "1.5"]
    assert main([*args, "--speeds", "0.01:0.13:3", "--out", str(out)]) == 0
    table = ScheduleTable.from_yaml(out)
    schedule = MapDampingSchedule(brush_lookup(), safety_factor=1.5)
    assert table.dampings == pytest.approx([schedule.damping_at(v) for v in (0.01, 0.07, 0.13)], rel=1e-12)
    info = table.provenance
    assert info["map_file"] == "config/maps/brush_sliding_beregi_table1.nc"
    assert info["map_sha256"] == file_sha256(config_dir() / "maps" / "brush_sliding_beregi_table1.nc")
    assert info["clamped_speeds"] == [0.01]  # below the map's lowest speed
    gains = tmp_path / "gains.yaml"
    trolley = ["rigid_caster", "--params", "takacs2005_trolley", "--set", "caster_length=0.05"]
    assert (
        main(
            ["schedule", *trolley, "--gains", "--target-decay", "2", "--speeds", "1:3:2", "--out", str(gains)]
        )
        == 0
    )
    table = GainTable.from_yaml(gains)
    assert table.speeds == pytest.approx((1.0, 3.0)) and table.provenance["loop_delay_s"] == pytest.approx(
        PERIOD
    )
    assert all(-2.01 <= r <= -2.0 for r in table.provenance["rightmost_real_1_s"])
    assert main(["schedule", *trolley, "--gains", "--speeds", "1:3:2"]) == 2  # no --target-decay
    assert "--target-decay" in capsys.readouterr().err
