"""Shooting of brush-tyre cycles: cone (102), folds (Figs 7, 10), treadmill bisection; bad input refused."""

import math

import numpy as np
import pytest

from shimmy_ros.analysis import hopf_boundaries as hb
from shimmy_ros.analysis.branch import read_branch, write_branch
from shimmy_ros.analysis.hopf_points import locate_hopf, nearest_hopf
from shimmy_ros.analysis.shooting import (
    ConvergenceError,
    UnsupportedModelError,
    continue_by_shooting,
    periodic_orbit_by_shooting,
    treadmill_threshold,
)
from shimmy_ros.errors import ShimmyError
from shimmy_ros.integrate.fixed_step import simulate
from shimmy_ros.models import Model, Signal, create_model

A, K, M, JC, FZ, MU = 0.04, 240000.0, 5.236, 0.164, 51.3651, 0.6  # brush paper Table 1
L = 0.02
JA = JC + M * L**2


def brush(**over):
    return create_model("brush_sliding", "beregi_table1", over)


def exact_hopf(yaw_damping, near):
    """V_cr and omega of D(i omega) = 0 and the normal form's cone slope (102) there."""
    hopf = nearest_hopf(
        locate_hopf(brush(yaw_damping=yaw_damping), "towing_speed", near - 0.01, near + 0.01, samples=5), near
    )
    nf = hb.normal_form(hopf.omega, hopf.param, L, A, K, JA, FZ, MU, yaw_damping=yaw_damping)
    return hopf.param, hopf.omega, nf["slope"]


@pytest.fixture(scope="module")
def undamped():
    """Fig 7 (l = 0.02 m, b_t = 0): subcritical Hopf at 0.1556 m/s, unstable cycles fold near 0.089 m/s."""
    return continue_by_shooting(brush(), "towing_speed", 0.08, 0.16, hopf_near=0.155, tol=1e-7)


@pytest.fixture(scope="module")
def damped():
    """Fig 10 (l = 0.02 m, b_t = 0.61 N m s): Hopf at 0.2198 m/s, fold near 0.164 m/s."""
    return continue_by_shooting(brush(yaw_damping=0.61), "towing_speed", 0.15, 0.225, tol=1e-7, max_points=20)


def test_unstable_and_stable_cycles_converge_at_one_speed():
    """V = 0.15 m/s, b_t = 0: the small unstable cycle and the large stable one coexist with rolling."""
    v = 0.15
    model = brush(towing_speed=v)
    assert model.characteristic_roots(2)[0].real < 0  # straight rolling is stable here
    v_cr, omega, slope = exact_hopf(0.0, 0.1556)
    guess = slope * (v - v_cr)  # normal-form cone (102): 4.7e-3 rad
    unstable = periodic_orbit_by_shooting(model, model.mode_state(guess), 2 * math.pi / omega)
    assert unstable.residual < 1e-9 and unstable.iterations <= 8
    assert unstable.amplitudes["caster_angle"] == pytest.approx(5.52e-3, rel=0.01)  # measured 5.5235e-3
    assert not unstable.stable
    mu = np.sort(np.abs(unstable.multipliers))
    assert mu[-1] == pytest.approx(1.151, abs=0.01)  # one real multiplier outside, growth per period
    # the stable cycle from a simulated run (20 s after a 0.3 rad kick)
    run = simulate(model, model.initial_state(caster_angle=0.3), 20.0)
    tail = np.abs(run.x[-300:, 0]).max()
    stable = periodic_orbit_by_shooting(model, run.x[-1], 1.4)
    assert stable.stable
    assert stable.amplitudes["caster_angle"] == pytest.approx(tail, rel=2e-3)  # 0.23482 vs 0.23485
    assert stable.period == pytest.approx(1.461, abs=0.005)
    # the raw monodromy eigenvalue along the flow is off 1 on this sliding cycle; the reported set has 1
    assert np.min(np.abs(stable.multipliers - 1.0)) < 1e-12


@pytest.mark.parametrize("case, yaw_damping, near", [("undamped", 0.0, 0.1556), ("damped", 0.61, 0.2198)])
def test_unstable_cycle_grows_from_the_hopf_point_as_the_normal_form_cone(request, case, yaw_damping, near):
    """Amplitude of psi ~ slope (V - V_cr), slope from beregi2019brush (102) (measured within 0.5 %)."""
    branch = request.getfixturevalue(case)
    v_cr, _, slope = exact_hopf(yaw_damping, near)
    assert branch.points[0].point_type == "HB"
    assert branch.points[0].param == pytest.approx(v_cr, abs=1e-9)
    small = [p for p in branch.points[1:] if p.amplitudes["caster_angle"] < 0.02]
    assert len(small) >= 4
    amp = np.array([p.amplitudes["caster_angle"] for p in small])
    speed = np.array([p.param for p in small])
    assert all(not p.stable for p in small) and np.all(speed < v_cr)  # subcritical: unstable, below V_cr
    # V(A) = V0 + A / s0 + c A^2: the cone's slope s0 at A -> 0 (the cycles' own curvature removed)
    c2, c1, v0 = np.polyfit(amp, speed, 2)
    assert 1.0 / c1 == pytest.approx(slope, rel=0.03)  # measured +1.25 % (undamped), +0.56 % (damped)
    secant = (amp[1] - amp[0]) / (speed[1] - speed[0])
    assert secant == pytest.approx(slope, rel=0.10)  # the two smallest cycles: +4.4 %, +3.5 %
    # the discretised model's Hopf point (20 patch intervals) lies 0.67 / 1.0 mm/s above the exact D root
    assert 0 < v0 - v_cr < 1.5e-3


@pytest.mark.parametrize(
    "case, v_cr, fold, fold_amp, rolling_check",
    [("undamped", 0.15558, 0.0888, 0.135, 0.13), ("damped", 0.21976, 0.1636, 0.076, 0.19)],
)
def test_branch_folds_and_the_stable_cycle_coexists_with_stable_rolling(
    request, case, v_cr, fold, fold_amp, rolling_check
):
    """Figs 7 and 10: the unstable cycle turns at a fold (LP) into the stable large cycle, below V_cr."""
    branch = request.getfixturevalue(case)
    folds = branch.special("LP")
    assert len(folds) == 1
    lp = folds[0]
    index = branch.points.index(lp)
    assert lp.param == pytest.approx(fold, abs=1.5e-3)
    assert lp.amplitudes["caster_angle"] == pytest.approx(fold_amp, rel=0.1)
    before, after = branch.points[1 : index - 1], branch.points[index + 1 :]
    assert all(p.unstable_multipliers == 1 for p in before)
    assert len(after) >= 4 and all(p.stable for p in after)
    assert all(p.param >= lp.param - 1e-6 for p in branch.points[1:])  # the parameter turns at the LP
    below = [p for p in after if p.param < v_cr]
    assert len(below) >= 3  # the stable cycle exists below V_cr ...
    speeds = np.array([rolling_check])
    assert (
        brush(towing_speed=speeds, yaw_damping=0.61 if case == "damped" else 0.0)
        .characteristic_roots(2)[0, 0]
        .real
        < 0
    )  # ... where straight rolling is stable too: bistability
    stable_amp = np.interp(
        rolling_check, [p.param for p in after], [p.amplitudes["caster_angle"] for p in after]
    )
    unstable_amp = np.interp(
        rolling_check, [p.param for p in before[::-1]], [p.amplitudes["caster_angle"] for p in before[::-1]]
    )
    assert stable_amp > unstable_amp > 0
    assert any("fold (LP) at towing_speed" in note for note in branch.notes)
    assert branch.points[-1].point_type == "EP"
    assert branch.status == "complete" or "max_points" in branch.status


def test_treadmill_bisection_finds_the_unstable_cycle_of_shooting(undamped, tmp_path):
    """V = 0.12 m/s, b_t = 0: near-threshold kicks linger on the unstable cycle that shooting finds."""
    v = 0.12
    model = brush(towing_speed=v)
    result = treadmill_threshold(model, kick_lo=0.2, kick_hi=0.5, tol=1e-4, duration=25.0, kicks_per_round=24)
    assert result.bracket[1] - result.bracket[0] <= 1e-4
    assert result.bracket[0] < result.threshold < result.bracket[1]
    # measured 0.33412 rad/s (0.33368 before the friction-limit switches blended over 1 % of the limit)
    assert result.threshold == pytest.approx(0.33412, abs=2e-4)
    assert result.final_amplitudes[0] < 0.5 * result.amplitude < result.final_amplitudes[1]
    assert result.linger[1] - result.linger[0] > 3.0  # it lingers several periods
    # shoot the unstable cycle at exactly this speed from the nearest branch point
    near = min((p for p in undamped.points[1:] if not p.stable), key=lambda p: abs(p.param - v))
    orbit = periodic_orbit_by_shooting(model, near.state, near.period)
    shot = orbit.amplitudes["caster_angle"]
    assert shot == pytest.approx(0.039972, rel=1e-3)
    # measured: 0.039979 vs 0.039972 (1.8e-4 relative); the bracket trajectories differ by 8.7e-5 rad
    assert abs(result.amplitude - shot) <= result.amplitude_spread
    assert result.amplitude_spread < 5e-3 * shot
    # and the branch file round-trips
    meta, rows = read_branch(write_branch(undamped, tmp_path / "branch.csv"))
    assert meta["param_name"] == "towing_speed" and meta["status"] == undamped.status
    assert [r["point_type"] for r in rows].count("LP") == 1
    assert rows[0]["point_type"] == "HB" and rows[-1]["point_type"] == "EP"


def test_continuation_from_a_simulated_cycle():
    """start=(state, period): the stable large cycle at 0.15 m/s continued upwards stays stable."""
    model = brush(towing_speed=0.15)
    run = simulate(model, model.initial_state(caster_angle=0.3), 15.0)
    branch = continue_by_shooting(model, "towing_speed", 0.1, 0.17, start=(run.x[-1], 1.46), max_points=3)
    assert [p.param for p in branch.points][0] == pytest.approx(0.15, abs=1e-9)
    assert branch.points[0].amplitudes["caster_angle"] == pytest.approx(0.2348, rel=2e-3)
    assert all(p.stable for p in branch.points)
    assert np.all(np.diff([p.param for p in branch.points]) > 0)
    assert branch.status.startswith("stopped after max_points")


def test_delayed_tyre_cycles_exist_only_through_the_full_kinematics():
    """Thesis ch. 3 tyre (damped): linear kinematics is refused; the full one has a near-vertical branch."""
    linear = create_model("delayed_tyre", "takacs2005_tyre", {"nonlinear_kinematics": 0})
    with pytest.raises(UnsupportedModelError, match="linear in its states"):
        continue_by_shooting(linear, "towing_speed", 0.15, 0.6)
    model = create_model("delayed_tyre", "takacs2005_tyre")
    branch = continue_by_shooting(model, "towing_speed", 0.15, 0.6, max_points=4, amplitude_scale=0.05)
    amp = [p.amplitudes["caster_angle"] for p in branch.points]
    speeds = [p.param for p in branch.points]
    assert branch.points[0].point_type == "HB" and speeds[0] == pytest.approx(0.17695, abs=1e-4)
    assert amp[-1] > 0.01
    # only the geometric nonlinearity (sin psi, q dpsi/dt) bends it: measured 1e-6 m/s at 0.018 rad
    assert max(speeds) - min(speeds) < 1e-4


class _NoStepping(Model):
    name = "no_stepping"
    states = (Signal("caster_angle", "rad"), Signal("caster_rate", "rad/s"))


@pytest.mark.parametrize(
    "call, error, text",
    [
        (lambda: continue_by_shooting(brush(), "speed", 0.1, 0.2), ShimmyError, "unknown parameter 'speed'"),
        (lambda: continue_by_shooting(brush(), "towing_speed", 0.2, 0.1), ShimmyError, "lo < hi"),
        (lambda: continue_by_shooting(brush(), "towing_speed", 0.2, 0.2), ShimmyError, "lo < hi"),
        (lambda: continue_by_shooting(brush(), "patch_nodes", 10, 20), ShimmyError, "discretisation"),
        (
            lambda: continue_by_shooting(_NoStepping(), "towing_speed", 0.1, 0.2),
            UnsupportedModelError,
            "no time stepping",
        ),
        (
            lambda: periodic_orbit_by_shooting(_NoStepping(), np.zeros(2), 1.0),
            UnsupportedModelError,
            "no time stepping",
        ),
        (
            lambda: continue_by_shooting(brush(towing_speed=np.array([0.1, 0.2])), "towing_speed", 0.1, 0.2),
            ShimmyError,
            "single parameter point",
        ),
        (
            lambda: periodic_orbit_by_shooting(brush(), np.zeros(23), 1.0),
            ShimmyError,
            "straight rolling",
        ),
        (
            lambda: continue_by_shooting(brush(), "towing_speed", 0.3, 0.4),
            ShimmyError,
            "no Hopf point",
        ),
        (
            lambda: treadmill_threshold(
                brush(towing_speed=0.12), kick_lo=0.5, kick_hi=0.2, tol=1e-3, duration=1.0
            ),
            ShimmyError,
            "kick_lo < kick_hi",
        ),
    ],
)
def test_bad_input_is_refused_with_a_clear_message(call, error, text):
    with pytest.raises(error, match=text):
        call()


def test_non_convergence_says_where_and_why():
    model = brush(towing_speed=0.15)
    with pytest.raises(ConvergenceError, match="no convergence in 1 Newton iterations") as info:
        periodic_orbit_by_shooting(model, model.mode_state(0.05), 0.9, max_iter=1)
    assert isinstance(info.value, ShimmyError) and "shooting brush_sliding" in str(info.value)


def _fold_rows(note: str) -> tuple[float, float]:
    """Return (parameter, caster amplitude) of the table row a fold note names."""
    import re

    found = re.search(r"row at \w+ = ([0-9.eE+-]+), caster amplitude ([0-9.eE+-]+) rad\)$", note)
    return float(found.group(1)), float(found.group(2))


def test_each_fold_note_names_its_own_row_and_no_warning_escapes():
    """The trolley's isola (lateral damping 0.35 N s/m) shot from a settled cycle: one note per fold."""
    import warnings

    from shimmy_ros.analysis.shooting import cycle_guess_from_run

    model = create_model(
        "rigid_caster", "takacs2005_trolley", {"lateral_damping": 0.35, "caster_length": 0.3}
    )
    with warnings.catch_warnings(record=True) as record:
        warnings.simplefilter("always")
        guess = cycle_guess_from_run(model, model.initial_state(caster_angle=1.4), 20.0)
        branch = continue_by_shooting(
            model,
            "caster_length",
            0.005,
            1.5,
            start=guess,
            max_points=60,
            max_amplitude=1.5,
            ds=0.1,
            ds_max=0.4,
        )
    assert [w for w in record if issubclass(w.category, RuntimeWarning)] == []
    notes = [n for n in branch.notes if n.startswith("fold (LP) at")]
    rows = [(p.param, p.amplitudes["caster_angle"]) for p in branch.special("LP")]
    assert len(rows) >= 2 and len(notes) == len(rows)
    named = [_fold_rows(n) for n in notes]
    assert len({round(a, 6) for _, a in named}) == len(named)  # every fold its own amplitude
    for (p_note, a_note), (p_row, a_row) in zip(named, rows, strict=True):
        assert p_note == pytest.approx(p_row, rel=1e-7) and a_note == pytest.approx(a_row, rel=1e-5)
    assert rows[0][0] == pytest.approx(0.9401, abs=1e-3)  # the isola's fold at large caster length


def test_a_trial_orbit_that_overflows_is_rejected_and_counted_without_a_warning():
    """The period map of the thesis' tyre from a state far outside its domain: overflow, handled."""
    import warnings

    from shimmy_ros.analysis.shooting.period_map import _PeriodMap

    model = create_model("delayed_tyre", "takacs2005_tyre")
    pmap = _PeriodMap(model, "towing_speed", 100)
    start = np.full(model.state_size, 1e200)
    with warnings.catch_warnings(record=True) as record:
        warnings.simplefilter("always")
        with pytest.raises(ConvergenceError, match="not finite"):
            pmap.evaluate(start, 0.5, 0.2, np.full(model.state_size, 1e190), True)
    assert [w for w in record if issubclass(w.category, RuntimeWarning)] == []
    assert pmap.left_domain == 1
