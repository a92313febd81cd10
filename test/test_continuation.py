"""Periodic orbits by collocation and continuation: the thesis' rigid-caster branches, folds and isola.

References: takacs2005thesis, ch. 4 (Hopf point (87)-(89), normal form (111)-(112), AUTO branches
Figs 29-31 and 37-47, isola birth at k = 0.2688349 N s/m, v = 5 m/s).
"""

from __future__ import annotations

import csv
import json
import math

import numpy as np
import pytest
from conftest import run_shimmy
from scipy.integrate import solve_ivp

from shimmy_ros.analysis.branch import read_branch
from shimmy_ros.analysis.collocation import CollocationMesh
from shimmy_ros.analysis.continuation import (
    ContinuationSettings,
    continue_folds,
    continue_hopf,
    continue_orbits,
    orbit_from_simulation,
)
from shimmy_ros.analysis.criticality import criticality, hopf_cycle_amplitudes
from shimmy_ros.analysis.hopf_points import locate_hopf
from shimmy_ros.errors import ParameterError, ShimmyError
from shimmy_ros.models import Model, Parameter, Signal, create_model

L_CR = 0.046032  # m, thesis (87) for (113)
ISOLA_DAMPING = 0.2688349  # N s/m, thesis Figs 40-47 at 5 m/s


def trolley(**overrides):
    return create_model("rigid_caster", parameter_set="takacs2005_trolley", overrides=overrides)


@pytest.fixture(scope="module")
def undamped_branch():
    return continue_orbits(trolley(), "caster_length", 0.03, 0.35, settings=ContinuationSettings(ds=0.002))


@pytest.fixture(scope="module")
def damped_branch():
    """K = 0.2 N s/m at 5 m/s (thesis Figs 37-39), up to the fold and back along the stable part."""
    return continue_orbits(
        trolley(lateral_damping=0.2),
        "caster_length",
        0.005,
        2.5,
        settings=ContinuationSettings(max_points=140),
    )


def test_branch_starts_at_the_hopf_point_with_the_thesis_frequency_and_is_subcritical(undamped_branch):
    first = undamped_branch.points[0]
    assert first.point_type == "HB"
    assert first.param == pytest.approx(L_CR, rel=1e-4)
    assert 2 * math.pi / first.period == pytest.approx(45.0, rel=1e-3)
    verdict = criticality(trolley(caster_length=first.param), 2 * math.pi / first.period)
    assert verdict["kind"] == "subcritical"
    # Subcritical: the cycle exists where straight rolling is stable (l > l_cr) and is unstable.
    rest = undamped_branch.points[1:]
    assert all(p.param > first.param for p in rest)
    assert not any(p.stable for p in rest)


def test_amplitude_follows_the_normal_form_within_one_percent_of_l_cr(undamped_branch):
    first = undamped_branch.points[0]
    form = hopf_cycle_amplitudes(trolley(), "caster_length", first.param, 2 * math.pi / first.period)
    assert form["side"] > 0  # the cycle exists above l_cr
    near = [p for p in undamped_branch.points[1:] if p.param - first.param < 0.01 * first.param]
    assert len(near) >= 3
    for point in near:
        for state in ("caster_angle", "caster_rate", "kingpin_displacement"):
            predicted = form["coefficients"][state] * math.sqrt(point.param - first.param)
            assert point.amplitudes[state] == pytest.approx(predicted, rel=0.05), (state, point.param)
    # and the approximation fails far from l_cr, as the thesis' AUTO runs show (Figs 29-31)
    far = undamped_branch.points[-1]
    predicted = form["coefficients"]["caster_angle"] * math.sqrt(far.param - first.param)
    assert far.amplitudes["caster_angle"] < 0.5 * predicted


def test_undamped_branch_matches_the_thesis_auto_run(undamped_branch):
    # Figs 30-31 (AUTO, 5 m/s): the caster-angle amplitude peaks near 0.2 rad at l = 0.1 m, rate 10 rad/s.
    angle = undamped_branch.column("amplitude_caster_angle")
    rate = undamped_branch.column("amplitude_caster_rate")
    peak = int(np.argmax(angle))
    assert 0.18 < angle[peak] < 0.25
    assert 0.06 < undamped_branch.points[peak].param < 0.15
    assert 8.0 < rate.max() < 11.0


def test_orbit_and_multipliers_agree_with_direct_integration(damped_branch):
    """An independent check: integrate one orbit and its variational equation with scipy (DOP853)."""
    point = next(p for p in damped_branch.points if not p.stable and 0.1 < p.param < 0.3)
    model = trolley(lateral_damping=0.2, caster_length=point.param)
    n = model.state_size

    def f(_t, y):
        x, phi = y[:n], y[n:].reshape(n, n)
        h = 1e-7 * np.maximum(1.0, np.abs(x))
        both = model.rhs(np.stack([x + np.diag(h), x - np.diag(h)]))  # one call: central differences
        jac = ((both[0] - both[1]) / (2 * h[:, None])).T
        return np.concatenate([model.rhs(x), (jac @ phi).ravel()])

    y0 = np.concatenate([point.state, np.eye(n).ravel()])
    run = solve_ivp(f, (0.0, point.period), y0, method="DOP853", rtol=1e-10, atol=1e-12)
    end = run.y[:, -1]
    assert np.max(np.abs(end[:n] - point.state)) < 1e-5 * np.max(np.abs(point.state))
    reference = np.sort(np.abs(np.linalg.eigvals(end[n:].reshape(n, n))))
    assert np.sort(np.abs(point.multipliers)) == pytest.approx(reference, abs=2e-3)


def test_with_lateral_damping_the_unstable_branch_folds_and_turns_stable(damped_branch):
    folds = damped_branch.special("LP")
    assert len(folds) == 1
    i = damped_branch.points.index(folds[0])
    before, after = damped_branch.points[i - 3 : i], damped_branch.points[i + 2 : i + 5]
    assert not any(p.stable for p in before)
    assert all(p.stable for p in after)
    # Fig 37: the fold sits near l = 1.9 m with a king-pin amplitude of about 4.5 m.
    assert 1.7 < folds[0].param < 2.1
    assert 3.5 < folds[0].amplitudes["kingpin_displacement"] < 5.5


def test_stable_cycle_is_the_one_a_simulation_settles_on(damped_branch):
    point = next(p for p in damped_branch.points if p.stable and 0.4 < p.param < 0.8)
    model = trolley(lateral_damping=0.2, caster_length=point.param)
    mesh = CollocationMesh(60, 4)
    samples, period = orbit_from_simulation(model, model.initial_state(caster_angle=1.2), 10.0, mesh)
    # a multiplier of 0.9 makes the run settle slowly: within 1 % after 10 s ...
    assert period == pytest.approx(point.period, rel=0.01)
    assert 0.5 * np.ptp(samples[:, 0]) == pytest.approx(point.amplitudes["caster_angle"], rel=0.01)
    # ... and Newton from it lands on the branch's orbit
    start = continue_orbits(
        model,
        "caster_length",
        0.005,
        2.5,
        start=(samples, period),
        settings=ContinuationSettings(max_points=1),
    ).points[0]
    assert start.param == pytest.approx(point.param, rel=1e-12)  # held at the length asked for
    assert start.period == pytest.approx(point.period, rel=2e-5)
    assert start.amplitudes["caster_angle"] == pytest.approx(point.amplitudes["caster_angle"], rel=2e-5)
    assert start.stable
    # below the unstable cycle the same run decays: refused, not mistaken for a cycle
    with pytest.raises(ShimmyError, match="not settled on a cycle"):
        orbit_from_simulation(model, model.initial_state(caster_angle=0.3), 10.0, mesh)


def test_isola_birth_located_by_two_parameter_fold_continuation():
    """Locate the isola birth as the turn of a fold curve in (l, k) (thesis Figs 40-47).

    Above the birth damping the branch from the Hopf point has one fold (Figs 45-47); its fold curve
    turns at the isola birth, where the two folds of the neck meet.
    """
    model = trolley(lateral_damping=0.3)
    settings = ContinuationSettings(max_points=300)
    branch = continue_orbits(model, "caster_length", 0.005, 2.5, settings=settings)
    folds = branch.special("LP")
    assert len(folds) == 1
    curve = continue_folds(
        model,
        folds[0],
        "caster_length",
        "lateral_damping",
        {"caster_length": (0.005, 3.0), "lateral_damping": (0.0, 1.0)},
        direction=-1,
        max_points=12,
        settings=settings,
    )
    assert curve.extrema, curve.status
    birth = curve.p2[curve.extrema[0]]
    assert birth == pytest.approx(ISOLA_DAMPING, rel=0.01)
    assert np.min(curve.p2) == pytest.approx(birth, rel=1e-6)  # a minimum: the folds exist only above it


def test_isola_is_found_from_a_simulated_cycle_and_followed_round():
    """Above the birth damping (k = 0.35 N s/m, thesis Figs 48-50) no Hopf point connects to the isola."""
    model = trolley(lateral_damping=0.35, caster_length=0.3)
    samples, period = orbit_from_simulation(
        model, model.initial_state(caster_angle=1.4), 20.0, CollocationMesh(60, 4)
    )
    island = continue_orbits(model, "caster_length", 0.005, 1.5, start=(samples, period))
    assert island.status == "complete (closed loop: an isola)"
    folds = sorted(p.param for p in island.special("LP"))
    assert len(folds) == 2
    assert folds[0] > 0.05 and folds[1] < 1.2  # inside the range: the branch closes on itself
    # the branch from the Hopf point at the same damping folds before the isola starts
    left = continue_orbits(model, "caster_length", 0.005, 1.5, settings=ContinuationSettings(max_points=100))
    assert max(p.param for p in left.points) < folds[0]
    # one stable and one unstable half, joined at the folds
    assert {p.stable for p in island.points} == {True, False}


def test_hopf_curve_of_the_trolley_is_independent_of_speed():
    model = trolley()
    hopf = locate_hopf(model, "caster_length", 0.03, 0.1)[0]
    curve = continue_hopf(
        model,
        hopf,
        "caster_length",
        "towing_speed",
        {"caster_length": (0.01, 0.2), "towing_speed": (0.5, 8.0)},
        direction=-1,
    )
    assert curve.p2.min() == pytest.approx(0.5, abs=1e-3)
    assert np.allclose(curve.p1, L_CR, rtol=1e-4)
    assert np.allclose(curve.omega, 45.0, rtol=1e-3)


def test_failed_continuation_says_where_and_keeps_its_points():
    settings = ContinuationSettings(newton_max_iter=1, ds=0.05, ds_min=0.01, max_points=50)
    branch = continue_orbits(trolley(), "caster_length", 0.03, 0.35, settings=settings)
    assert branch.status.startswith("stopped: no convergence at caster_length = ")
    assert branch.failed
    assert branch.points and branch.points[-1].point_type in ("EP", "HB")


def test_bad_input_is_refused():
    with pytest.raises(ParameterError, match="unknown parameter|no parameter"):
        continue_orbits(trolley(), "caster_lenght", 0.03, 0.35)
    with pytest.raises(ParameterError, match="LO < HI"):
        continue_orbits(trolley(), "caster_length", 0.35, 0.03)
    with pytest.raises(ParameterError, match="shooting"):
        continue_orbits(create_model("delayed_tyre", parameter_set="beregi_table1"), "towing_speed", 0.1, 1.0)
    with pytest.raises(ShimmyError, match="no Hopf point"):
        continue_orbits(trolley(), "caster_length", 0.1, 0.35)


def test_continue_command_writes_a_branch_any_csv_reader_can_use(tmp_path):
    out = tmp_path / "branch.csv"
    done = run_shimmy(
        "continue", "rigid_caster", "--params", "takacs2005_trolley", "--speed", "5", "--param",
        "caster_length=0.03:0.2", "--out", str(out), "--plot", str(tmp_path / "b.png"), "--json",
        cwd=tmp_path,
    )  # fmt: skip
    assert done.returncode == 0, done.stderr
    summary = json.loads(done.stdout)
    assert summary["special_points"][0]["type"] == "HB"
    with out.open() as handle:
        rows = list(csv.DictReader(line for line in handle if not line.startswith("#")))
    for column in ("param", "amplitude_caster_angle", "amplitude_caster_rate", "period", "stable",
                   "unstable_multipliers", "point_type"):  # fmt: skip
        assert column in rows[0]
    assert rows[0]["point_type"] == "HB" and rows[-1]["point_type"] == "EP"
    assert float(rows[-1]["param"]) == pytest.approx(0.2, rel=1e-9)
    assert {r["stable"] for r in rows[1:]} == {"false"}
    meta, parsed = read_branch(out)
    assert meta["fixed"]["towing_speed"] == pytest.approx(5.0) and len(parsed) == len(rows)
    assert (tmp_path / "b.png").stat().st_size > 10_000


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["rigid_caster", "--param", "caster_length=0.3:0.1"], "LO < HI"),
        (["rigid_caster", "--param", "caster_lenght=0.03:0.3"], "caster_lenght"),
        (["rigid_caster", "--param", "caster_length=0.03"], "NAME=LO:HI"),
        (["wheelset_rumbling", "--params", "ice_stiff_track", "--param", "towing_speed=10:80"], "rumbling"),
        (["rigid_caster", "--param", "caster_length=0.03:0.3", "--from-state", "psi=0.3"], "unknown state"),
    ],
)
def test_continue_command_refuses_bad_input_with_status_2(tmp_path, args, message):
    done = run_shimmy("continue", *args, "--out", str(tmp_path / "b.csv"), cwd=tmp_path)
    assert done.returncode == 2
    assert message in done.stderr


def _rossler_kernel(x, p, u):
    return (-x[1] - x[2], x[0] + p[0] * x[1], p[1] + x[2] * (x[0] - p[2]))


class Rossler(Model):
    """Roessler's system: a smooth 3-D ODE whose cycle period-doubles at c = 2.832 (a = b = 0.2)."""

    name = "rossler"
    periodic_orbit_method = "collocation"
    oscillation_state = "x"
    parameters = (
        Parameter("a", "1", 0.2, -10, 10),
        Parameter("b", "1", 0.2, -10, 10),
        Parameter("c", "1", 2.5, -100, 100),
    )
    states = (Signal("x", "1"), Signal("y", "1"), Signal("z", "1"))
    kernel = staticmethod(_rossler_kernel)

    def kernel_parameters(self):
        return np.stack([self.p["a"], self.p["b"], self.p["c"]])


def test_period_doubling_is_flagged_where_a_multiplier_passes_minus_one():
    model = Rossler({"c": 2.5})
    samples, period = orbit_from_simulation(model, np.array([1.0, 1.0, 0.0]), 200.0, CollocationMesh(60, 4))
    branch = continue_orbits(
        model, "c", 2.0, 3.5, start=(samples, period), settings=ContinuationSettings(max_points=80)
    )
    doublings = branch.special("PD")
    assert len(doublings) == 1
    assert doublings[0].param == pytest.approx(2.832, abs=2e-3)  # the first doubling of the cascade
    mu = doublings[0].multipliers
    assert np.min(np.abs(mu + 1.0)) < 1e-4
    assert all(p.stable for p in branch.points if p.param < doublings[0].param - 0.01)
    assert not any(p.stable for p in branch.points if p.param > doublings[0].param + 0.01)


def test_ctrl_c_keeps_the_points_computed_so_far():
    seen = []

    def progress(point):
        seen.append(point)
        if len(seen) == 6:
            raise KeyboardInterrupt  # what Ctrl-C raises in the continuation loop

    branch = continue_orbits(trolley(), "caster_length", 0.03, 0.35, progress=progress)
    assert branch.status.startswith("interrupted at caster_length = ")
    assert len(branch.points) >= 5 and branch.points[0].point_type == "HB"
