"""Answers that must not depend on round-off: each recomputed with its inputs moved by a few 1e-12.

A result that flips when an input moves by 1e-12 (relative) flips between CPUs too (another SIMD width,
another BLAS kernel, another summation order): this is how a developer on one machine finds what breaks
on another. Each test recomputes an answer the other tests pin (a fold, a branch's stability pattern, a
Hopf point, a threshold, a map's region and cycles, an estimate) with perturbed inputs and asserts it
equal within a tolerance far above round-off and far below what the answer is used for.
"""

from __future__ import annotations

import math
import re

import numpy as np
import pytest

from shimmy_ros.analysis.hopf_points import locate_hopf, nearest_hopf
from shimmy_ros.analysis.shooting import continue_by_shooting, periodic_orbit_by_shooting, treadmill_threshold
from shimmy_ros.estimation.estimator import EstimatorSettings, OscillationEstimator
from shimmy_ros.integrate.fixed_step import simulate
from shimmy_ros.maps import MapSettings
from shimmy_ros.maps.compute import REGIONS, risk_fields
from shimmy_ros.models import create_model

L = 0.02  # m, the brush paper's caster length of Figs 7 and 10
TINY = (1e-12, -1e-12, 3e-12)
TABLE = (0.0, 1e-12, -1e-12, 1e-10, -1e-10, 1e-8, -1e-8, 1e-6, -1e-6)


def brush(**over):
    return create_model("brush_sliding", "beregi_table1", over)


def _fold_note(branch) -> float:
    """Return the fold's parameter located between the two orbits that bracket the turn (a note)."""
    notes = [n for n in branch.notes if n.startswith("fold (LP) at")]
    assert len(notes) == 1, branch.notes
    return float(re.search(r"= ([0-9.eE+-]+),", notes[0]).group(1))


def _branch(case: str, eps: float):
    length = L * (1.0 + eps)
    if case == "undamped":  # Fig 7
        return continue_by_shooting(
            brush(caster_length=length), "towing_speed", 0.08, 0.16, hopf_near=0.155, tol=1e-7
        )
    return continue_by_shooting(  # Fig 10, b_t = 0.61 N m s
        brush(yaw_damping=0.61, caster_length=length), "towing_speed", 0.15, 0.225, tol=1e-7, max_points=20
    )


@pytest.mark.parametrize("case", ["undamped", "damped"])
def test_the_fold_and_the_stable_return_survive_perturbations_of_the_caster_length(case):
    """beregi2019brush Figs 7 and 10 with l moved by 0, +-1e-12 ... +-1e-6 (relative): one fold, then stable.

    Before the stepping was made continuous in its state (the friction-limit switches blended across a
    band, the rear zone's excess integral continuous in its coefficients), the damped branch lost its
    fold for eps = 0, -1e-12 and -1e-10 and the undamped one moved its fold by 1e-4 m/s at +1e-12.
    """
    folds, refined, kept = [], [], 0
    for eps in TABLE:
        branch = _branch(case, eps)
        where = f"{case}, eps = {eps:g}: {branch.status}"
        lps = branch.special("LP")
        assert len(lps) == 1, where
        index = branch.points.index(lps[0])
        after = branch.points[index + 1 :]
        assert len(after) >= 4 and all(p.stable for p in after), where
        assert all(p.unstable_multipliers == 1 for p in branch.points[1 : index - 1]), where
        assert all(p.param >= lps[0].param - 1e-6 for p in branch.points[1:]), where  # it turns at the LP
        kept += sum(
            int(re.match(r"(\d+) orbit\(s\) kept", n).group(1)) for n in branch.notes if " kept " in n
        )
        folds.append(lps[0].param)
        refined.append(_fold_note(branch))
    # Newton converges to tol at every orbit: none kept above it here, nor with every parameter moved by
    # +-3e-12 as well (with the limit band at 0.1 % one of the table's ~200 orbits stalled at 2.7e-5).
    assert kept <= 2
    assert np.max(np.abs(np.array(folds) - folds[0])) < 1e-4
    assert np.max(np.abs(np.array(refined) - refined[0])) < 1e-4
    # the located fold lies at or below the extreme computed orbit (the turn is a minimum of the speed)
    assert refined[0] <= folds[0] + 1e-9


def test_newton_converges_fast_on_the_orbits_either_side_of_the_damped_fold():
    """The orbits either side of the damped fold (unstable, stable) re-shot with inputs moved by 1e-12.

    (At the fold itself the fixed-parameter problem is singular; the continuation's corrector, with the
    parameter free, passes it: the table above.)
    """
    branch = _branch("damped", 0.0)
    index = branch.points.index(branch.special("LP")[0])
    for point in (branch.points[index - 1], branch.points[index + 1]):
        for eps in (0.0,) + TINY:
            model = brush(yaw_damping=0.61, towing_speed=point.param * (1 + eps), caster_length=L * (1 - eps))
            guess = point.state * (1.0 + eps)
            # The branch's steps per period: another dt is another discretised model, whose fold lies
            # elsewhere by more than these orbits' distance from it (1e-4 m/s).
            steps = len(point.profile) - 1
            orbit = periodic_orbit_by_shooting(model, guess, point.period, tol=1e-9, steps=steps)
            assert orbit.iterations <= 6 and orbit.residual < 1e-9
            assert orbit.amplitudes["caster_angle"] == pytest.approx(
                point.amplitudes["caster_angle"], rel=1e-5
            )
            assert orbit.stable == point.stable


def test_a_stable_cycle_and_its_multipliers_do_not_depend_on_round_off():
    """The large stable cycle at 0.15 m/s (test_shooting.py): amplitude, period, stability."""
    model = brush(towing_speed=0.15)
    run = simulate(model, model.initial_state(caster_angle=0.3), 20.0)
    base = periodic_orbit_by_shooting(model, run.x[-1], 1.4)
    for eps in TINY:
        moved = brush(towing_speed=0.15 * (1.0 + eps), caster_length=L * (1.0 + eps))
        orbit = periodic_orbit_by_shooting(moved, run.x[-1] * (1.0 + eps), 1.4)
        assert orbit.stable == base.stable
        assert orbit.amplitudes["caster_angle"] == pytest.approx(base.amplitudes["caster_angle"], rel=1e-8)
        assert orbit.period == pytest.approx(base.period, rel=1e-8)
        assert np.sort(np.abs(orbit.multipliers)) == pytest.approx(
            np.sort(np.abs(base.multipliers)), abs=1e-5
        )


def test_hopf_points_do_not_depend_on_round_off():
    """V_cr of the brush tyre (0.1556 m/s) and the trolley's boundary speed, inputs moved by 1e-12."""
    base = nearest_hopf(locate_hopf(brush(), "towing_speed", 0.145, 0.165, samples=5), 0.1556)
    for eps in TINY:
        moved = nearest_hopf(
            locate_hopf(brush(caster_length=L * (1 + eps)), "towing_speed", 0.145, 0.165, samples=5), 0.1556
        )
        assert moved.param == pytest.approx(base.param, abs=1e-9)
        assert moved.omega == pytest.approx(base.omega, rel=1e-9)


def test_the_treadmill_threshold_does_not_depend_on_round_off():
    """V = 0.12 m/s: the bisected kick and the lingering amplitude with the speed moved by 1e-12."""
    results = [
        treadmill_threshold(
            brush(towing_speed=0.12 * (1.0 + eps)),
            kick_lo=0.2,
            kick_hi=0.5,
            tol=1e-3,
            duration=25.0,
            kicks_per_round=8,
        )
        for eps in (0.0, 1e-12, -1e-12)
    ]
    for result in results[1:]:
        assert result.threshold == pytest.approx(results[0].threshold, abs=2e-3)
        assert result.amplitude == pytest.approx(results[0].amplitude, rel=2e-2)
        assert result.final_amplitudes[0] < 0.5 * result.amplitude < result.final_amplitudes[1]


def test_map_answers_do_not_depend_on_round_off():
    """Region, thresholds, cycles and required damping of brush map points, speeds moved by 1e-12."""
    settings = MapSettings(kick_max=1.0, damping_steps=3)
    speeds = np.array([0.12, 0.145, 0.17])  # bistable, bistable, shimmy (test_maps.py)
    fields = [risk_fields(brush(towing_speed=speeds * (1.0 + eps)), settings) for eps in (0.0, 1e-12, -1e-12)]
    base = fields[0]
    assert [REGIONS[int(r)] for r in base["region"]] == ["bistable", "bistable", "shimmy"]
    for moved in fields[1:]:
        assert np.array_equal(moved["region"], base["region"])
        assert np.array_equal(moved["linearly_stable"], base["linearly_stable"])
        rel = settings.kick_tolerance
        assert moved["kick_threshold"] == pytest.approx(base["kick_threshold"], rel=2 * rel, abs=1e-12)
        for key in ("stable_cycle_amplitude", "unstable_cycle_amplitude", "shimmy_frequency_hz"):
            assert moved[key] == pytest.approx(base[key], rel=1e-4, nan_ok=True)
        assert moved["required_damping"] == pytest.approx(base["required_damping"], rel=1e-9)


def test_estimates_do_not_depend_on_round_off():
    """A kicked brush run's estimates with the samples moved by 1e-12: the same validity and values."""
    model = brush(towing_speed=0.13)
    run = simulate(model, model.apply_yaw_rate_kick(model.initial_state(), 2.0), 12.0)
    stamps = np.round(run.t * 1e9).astype(np.int64)
    angle = run.x[:, model.state_index("caster_angle")]
    outs = []
    for eps in (0.0, 1e-12, -1e-12):
        est = OscillationEstimator(EstimatorSettings(sample_rate_hz=100.0))
        rows = []
        for k in range(0, angle.size, 50):
            e = est.update_block(stamps[k : k + 50], angle[k : k + 50] * (1.0 + eps))
            rows.append((e.frequency_valid and e.amplitude_valid, e.frequency_hz, e.amplitude))
        outs.append(rows)
    for rows in outs[1:]:
        assert [r[0] for r in rows] == [r[0] for r in outs[0]]
        for (_, f, a), (_, f0, a0) in zip(rows, outs[0], strict=True):
            assert math.isclose(f, f0, rel_tol=1e-6, abs_tol=1e-9) or (math.isnan(f) and math.isnan(f0))
            assert math.isclose(a, a0, rel_tol=1e-6, abs_tol=1e-12) or (math.isnan(a) and math.isnan(a0))
