"""Committed shimmy at the physical limit: ERROR within half a period of the angle passing the margin.

The model's own runs at the shipped maps' bistable points: straight rolling with sensor noise 20 dB
below the map's unstable cycle (white, on the angle), then a kick (or a released initial angle
where the map gives only an angle threshold), fed to the monitor's core at 500 Hz and judged every
50 ms with the map's answer at the point, as monitor_node does at its default rate. The crossing
is the first sample where the noise-free angle passes ``committed_margin`` times the unstable
cycle; the half period is measured on the run (zero crossings), not taken from the map.

The trolley of Figs 29-31 at 5 m/s (l = 0.05 m) is bistable too, but so weakly damped that a
response 20 % below its angle threshold rings for tens of seconds at 0.09 rad: the estimator's
sustained-shimmy rule rightly calls that ERROR, so it is not among the "no ERROR" points. The
delayed tyre's map has no bistable point.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from shimmy_ros.config_paths import config_dir
from shimmy_ros.estimation.deviation import smoothed_deviation
from shimmy_ros.estimation.estimator import EstimatorSettings
from shimmy_ros.estimation.monitor import JointMonitor
from shimmy_ros.estimation.rules import AlarmRules, Level, RuleSettings
from shimmy_ros.maps.query import MapQuery
from shimmy_ros.maps.risk_map import read_map
from shimmy_ros.models import create_model

SAMPLE_RATE_HZ = 500.0
JUDGE_S = 0.05  # monitor_node's default estimate_rate, 20 Hz
PRE_S = 2.0  # straight rolling before the kick
MARGIN = RuleSettings().committed_margin
POINTS = {  # model, parameter set, shipped map, operating point
    "brush": (
        "brush_sliding",
        "beregi_table1",
        "brush_sliding_beregi_table1.nc",
        {"towing_speed": 0.13, "caster_length": 0.02},
    ),
    "isola": (
        "rigid_caster",
        "takacs2005_trolley_isola",
        "rigid_caster_takacs2005_trolley_isola.nc",
        {"towing_speed": 4.0, "caster_length": 0.06},
    ),
    "trolley": (
        "rigid_caster",
        "takacs2005_trolley",
        "rigid_caster_takacs2005_trolley.nc",
        {"towing_speed": 5.0, "caster_length": 0.05},
    ),
    "creep": (
        "creep_tyre",
        "creep_brush_table1",
        "creep_tyre_creep_brush_table1.nc",
        {"towing_speed": 0.6, "caster_length": 0.09},
    ),
}


def _answer(point: str) -> dict:
    _, _, map_file, at = POINTS[point]
    answer = MapQuery(read_map(config_dir() / "maps" / map_file)).at(**at)
    assert answer["region"] == "bistable"
    return answer


def _initial(point: str, kind: str, factor: float) -> dict[str, float]:
    """Return the initial state: ``factor`` times the map's kick or angle threshold, or a kick [rad/s]."""
    answer = _answer(point)
    if kind == "kick":
        return {"caster_rate": factor * answer["kick_threshold"]}
    if kind == "angle":
        return {"caster_angle": factor * answer["angle_threshold"]}
    return {"caster_rate": factor}  # an absolute kick [rad/s]


def _run(
    point: str, initial: dict[str, float], duration_s: float, seed: int = 0, perturb: float = 0.0
) -> dict:
    """Run the model from ``initial`` after PRE_S of straight rolling, monitor it; return the times.

    ``perturb`` scales the map's amplitudes and frequency and the samples by ``1 + perturb``.
    """
    name, parameter_set, _, at = POINTS[point]
    answer = _answer(point)
    if perturb:
        scaled = ("unstable_cycle_amplitude", "stable_cycle_amplitude", "shimmy_frequency_hz")
        answer = {k: v * (1 + perturb) if k in scaled and v else v for k, v in answer.items()}
    unstable = answer["unstable_cycle_amplitude"]
    model = create_model(name, parameter_set, dict(at), {})
    traj, _ = model.simulate_run(
        model.checked_initial_state(**initial), duration_s, dt=model.default_time_step
    )
    public = model.public_state(traj.x)
    t = np.arange(0.0, PRE_S + duration_s, 1.0 / SAMPLE_RATE_HZ)
    after = t >= PRE_S
    clean = np.where(after, np.interp(t - PRE_S, traj.t, public[:, model.state_index("caster_angle")]), 0.0)
    rate = np.where(after, np.interp(t - PRE_S, traj.t, public[:, model.state_index("caster_rate")]), 0.0)
    sigma = unstable / math.sqrt(2.0) / 10.0  # 20 dB below the unstable cycle
    noisy = (clean + np.random.default_rng(seed).normal(0.0, sigma, t.size)) * (1 + perturb)
    stamps = 1_700_000_000_000_000_000 + np.round(t * 1e9).astype(np.int64)
    monitor = JointMonitor(EstimatorSettings(sample_rate_hz=SAMPLE_RATE_HZ))
    block = round(JUDGE_S * SAMPLE_RATE_HZ)
    errors = []
    for k in range(0, t.size, block):
        monitor.feed(stamps[k : k + block], noisy[k : k + block], rate[k : k + block])
        state = monitor.judge(answer, "", at["towing_speed"])
        if state.verdict.level == Level.ERROR:
            errors.append((t[min(k + block, t.size) - 1], [r.rule for r in state.verdict.reasons]))
    past = np.flatnonzero(np.abs(clean) >= MARGIN * unstable)
    signs = np.signbit(clean[after][1:]) != np.signbit(clean[after][:-1])
    zeros = t[after][1:][signs]
    half_period = float(np.median(np.diff(zeros[:8]))) if zeros.size > 2 else math.nan
    return {
        "crossing_s": t[past[0]] if past.size else None,
        "errors": errors,
        "half_period_s": half_period,
        "peak_over_unstable": float(np.max(np.abs(clean)) / unstable),
    }


@pytest.mark.parametrize(
    ("point", "kind", "factor"),
    [
        ("brush", "kick", 1.3),
        ("brush", "kick", 3.0),
        ("brush", "absolute", 2.0),  # the main job's large kick [rad/s]
        ("isola", "kick", 1.3),
        ("isola", "absolute", 120.0),  # the isola scenario's hit [rad/s]
        ("trolley", "angle", 2.0),
        ("creep", "angle", 1.1),
    ],
)
def test_committed_shimmy_is_an_error_within_half_a_period_of_the_crossing(point, kind, factor):
    run = _run(point, _initial(point, kind, factor), duration_s=6.0)
    assert run["crossing_s"] is not None, run
    first_s, rules = run["errors"][0]
    assert first_s >= PRE_S  # nothing before the kick
    lag_s = first_s - run["crossing_s"]
    periods = 0.5 * lag_s / run["half_period_s"]
    print(f"{point} {kind} {factor}: ERROR {lag_s:.3f} s = {periods:.2f} periods after the crossing")
    assert lag_s <= run["half_period_s"], (lag_s, run["half_period_s"], rules)
    assert "committed_shimmy" in rules or lag_s < 0, rules  # the fast path, unless the slow one was first


@pytest.mark.parametrize(("point", "kind"), [("brush", "kick"), ("isola", "kick"), ("creep", "angle")])
def test_no_error_for_a_response_20_percent_below_the_threshold(point, kind):
    run = _run(point, _initial(point, kind, 0.8), duration_s=20.0)
    assert run["crossing_s"] is None and run["peak_over_unstable"] > 0.7  # it does swing near the cycle
    assert run["errors"] == []


@pytest.mark.parametrize(("point", "kind", "factor"), [("brush", "kick", 3.0), ("isola", "kick", 0.8)])
def test_the_verdicts_do_not_move_under_1e_12_moves_of_the_map_and_the_samples(point, kind, factor):
    """Another CPU's roundoff: the first ERROR's judging block (or none) stays where it was."""
    runs = [_run(point, _initial(point, kind, factor), 6.0, perturb=e) for e in (0.0, 1e-12, -1e-12)]
    firsts = [r["errors"][0][0] if r["errors"] else None for r in runs]
    assert firsts == [firsts[0]] * 3, firsts


def test_ten_minutes_of_noise_20_db_below_the_unstable_cycle_raise_no_error():
    """The whole monitor at the main job's point; the fast path alone at the other points."""
    minutes = 10.0
    rng = np.random.default_rng(7)
    block = round(JUDGE_S * SAMPLE_RATE_HZ)
    n_blocks = round(minutes * 60.0 / JUDGE_S)
    brush = _answer("brush")
    sigma = brush["unstable_cycle_amplitude"] / math.sqrt(2.0) / 10.0
    monitor = JointMonitor(EstimatorSettings(sample_rate_hz=SAMPLE_RATE_HZ))
    for k in range(n_blocks):
        stamps = 10**18 + (np.arange(k * block, (k + 1) * block) * round(1e9 / SAMPLE_RATE_HZ)).astype(
            np.int64
        )
        monitor.feed(stamps, rng.normal(0.0, sigma, block), rng.normal(0.0, 10.0 * sigma, block))
        verdict = monitor.judge(brush, "", 0.13).verdict
        assert verdict.level < Level.ERROR, (k * JUDGE_S, verdict.message)

    for point in ("isola", "trolley", "creep"):
        answer = _answer(point)
        unstable = answer["unstable_cycle_amplitude"]
        sigma = unstable / math.sqrt(2.0) / 10.0
        n = round(minutes * 60.0 * SAMPLE_RATE_HZ)
        stamps = 10**18 + np.arange(n, dtype=np.int64) * round(1e9 / SAMPLE_RATE_HZ)
        frequency = answer["shimmy_frequency_hz"] or EstimatorSettings().band_high_hz  # as the monitor
        deviation = smoothed_deviation(stamps, rng.normal(0.0, sigma, n), frequency, 0.0, stamps[0])
        rules = AlarmRules()
        for k in range(0, n, block):
            verdict = rules.evaluate(
                stamps[k], None, answer, deviation=float(np.nanmax(deviation[k : k + block]))
            )
            assert verdict.level < Level.ERROR, (point, k / SAMPLE_RATE_HZ, verdict.message)


def test_committed_margin_is_checked():
    from shimmy_ros.errors import ParameterError

    with pytest.raises(ParameterError, match="committed_margin"):
        RuleSettings(committed_margin=0.9)
