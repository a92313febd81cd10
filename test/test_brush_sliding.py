"""brush_sliding against the brush tyre paper: bistability (Figs 7, 10), micro-shimmy (Fig 8), cone (102)."""

import math

import numpy as np
import pytest

from shimmy_ros.analysis import hopf_boundaries as hb
from shimmy_ros.analysis.oscillation import dominant_frequency, steady_amplitude
from shimmy_ros.integrate.fixed_step import simulate
from shimmy_ros.models import ParameterError, create_model
from shimmy_ros.models.brush_sliding import BrushSliding

A, K, M, JC, FZ, MU = 0.04, 240000.0, 5.236, 0.164, 51.3651, 0.6  # brush paper Table 1


def brush(**over):
    return create_model("brush_sliding", "beregi_table1", over)


def amplitudes(tr, tail=0.15):
    psi = tr.x[..., 0]
    return np.array([steady_amplitude(psi[:, i], tail) for i in range(psi.shape[1])])


def test_friction_limit_is_eq_6_and_full_sliding_saturates_at_mu_fz():
    model = brush(patch_nodes=400)  # the trapezoid of the parabola is O(h^2) off
    x_nodes = A * model.patch.xi
    n_lim = 3 * FZ * MU / (4 * A**3 * K)
    assert np.allclose(model.friction_limit(), n_lim * (A * A - x_nodes**2), atol=1e-15)
    # every bristle at the limit on one side: the lateral force is mu F_z
    x = model.initial_state(caster_angle=0.3)
    x[2:] = model.friction_limit()
    assert model.output_values(x)["lateral_force"] == pytest.approx(MU * FZ, rel=1e-4)


def test_linearisation_is_the_delayed_tyre():
    pset = {"caster_length": 0.02, "towing_speed": 0.35}
    assert np.allclose(
        brush(**pset).characteristic_roots(4),
        create_model("delayed_tyre", "beregi_table1", pset).characteristic_roots(4),
    )


def test_short_caster_is_bistable_below_the_subcritical_boundary():
    """Fig 7, l = 0.02 m, b_t = 0: rolling is linearly stable, yet a large kick ends in shimmy."""
    alpha = 4.0737  # the boundary at l = 0.02 m, V = 0.1556 m/s (stable below it)
    l_cr, v_cr, omega = (float(v) for v in hb.hopf_curve(alpha, A, K, mass=M, cg_inertia=JC))
    nf = hb.normal_form(omega, v_cr, l_cr, A, K, JC + M * l_cr**2, FZ, MU)
    assert nf["delta"] > 0 and nf["mu_prime"] > 0  # subcritical: unstable cycles for V < V_cr
    speeds = np.array([0.13, 0.15, 0.13, 0.15])
    model = brush(towing_speed=speeds)
    assert np.all(model.characteristic_roots(2)[:, 0].real < 0)
    x0 = model.initial_state()
    x0[:, 0] = [1e-3, 1e-3, 0.3, 0.3]
    amp = amplitudes(simulate(model, x0, 30.0, record_every=5))
    assert np.all(amp[:2] < 1e-4)  # small perturbations die out
    assert np.all(amp[2:] > 0.1)  # large ones end in persistent shimmy


def test_short_caster_shimmy_is_violent_in_the_unstable_range():
    """Fig 7 near V = 0.35 m/s: the paper's reduced equations reach pi/2; full kinematics saturates lower."""
    model = brush(towing_speed=0.35)
    tr = simulate(model, model.initial_state(caster_angle=1e-3), 60.0, record_every=2)
    amp = steady_amplitude(tr.x[:, 0], 0.2)
    assert 0.6 < amp < 0.5 * math.pi  # about 0.77 rad (44 deg), see the module report
    assert tr.stopped_reason == ""


def test_damped_short_caster_is_bistable_as_fig10():
    """Fig 10, l = 0.02 m, b_t = 0.61 N m s: the rolling loses stability near 0.22 m/s, subcritically."""
    speeds = np.array([0.19, 0.21, 0.19, 0.21])
    model = brush(towing_speed=speeds, yaw_damping=0.61)
    roots = model.characteristic_roots(2)[:, 0]
    assert np.all(roots.real < 0)
    above = brush(towing_speed=0.23, yaw_damping=0.61).characteristic_roots(2)[0]
    assert above.real > 0
    nf = hb.normal_form(abs(above.imag), 0.2198, 0.02, A, K, JC + M * 0.02**2, FZ, MU, yaw_damping=0.61)
    assert nf["delta"] > 0  # subcritical
    x0 = model.initial_state()
    x0[:, 0] = [1e-3, 1e-3, 0.3, 0.3]
    amp = amplitudes(simulate(model, x0, 30.0, record_every=5))
    assert np.all(amp[:2] < 5e-4)
    assert np.all(amp[2:] > 0.05)


def test_long_caster_shimmy_stays_micro():
    """Fig 8, l = 0.2 m: in the unstable speed range the oscillation settles at about 1e-3 rad."""
    speeds = np.array([0.55, 0.6, 0.55, 0.6])
    model = brush(caster_length=0.2, towing_speed=speeds)
    assert np.all(model.characteristic_roots(2)[:, 0].real > 0)
    x0 = model.initial_state()
    x0[:, 0] = [1e-4, 1e-4, 0.05, 0.05]
    tr = simulate(model, x0, 30.0, record_every=5)
    amp = amplitudes(tr)
    assert np.all((amp > 1e-3) & (amp < 1e-2)), amp
    assert np.allclose(amp[:2], amp[2:], rtol=0.02)  # the same cycle from small and large kicks


def test_limit_cycle_grows_linearly_from_a_supercritical_boundary():
    """Non-smooth Hopf: amplitude ~ (V_cr - V)^1 (a cone), slope from the normal form (102)."""
    alpha = 8.0244  # l = 0.02 m, V_cr = 0.1099 m/s, unstable below (supercritical)
    l_cr, v_cr, omega = (float(v) for v in hb.hopf_curve(alpha, A, K, mass=M, cg_inertia=JC))
    nf = hb.normal_form(omega, v_cr, l_cr, A, K, JC + M * l_cr**2, FZ, MU)
    assert nf["delta"] < 0 and nf["mu_prime"] < 0
    dv = np.array([0.0016, 0.0024, 0.0032])
    predicted = nf["slope"] * (-dv)
    speeds = np.concatenate([v_cr - dv, v_cr - dv])
    model = brush(caster_length=l_cr, towing_speed=speeds, patch_nodes=64)
    start = np.concatenate([0.7 * predicted, 1.4 * predicted])  # approach the cycle from both sides
    tr = simulate(model, model.mode_state(start), 80.0, 5e-3, record_every=4)
    amp = amplitudes(tr, 0.05)
    low, high = amp[:3], amp[3:]
    assert np.allclose(low, high, rtol=0.02)  # converged to one cycle
    cycle = 0.5 * (low + high)
    exponent, log_c = np.polyfit(np.log(dv), np.log(cycle), 1)
    assert exponent == pytest.approx(1.0, abs=0.05)  # a cone; a smooth Hopf would give 0.5
    assert cycle / predicted == pytest.approx(np.ones(3), rel=0.03)
    # (99) exactly as printed (with the extracted (77)) would predict a slope 20 % too small
    printed = hb.paper_poincare_lyapunov(omega, v_cr, l_cr, A, K, JC + M * l_cr**2, FZ, MU, printed=True)
    assert np.all(np.abs(cycle / (-nf["mu_prime"] / printed * (-dv)) - 1) > 0.1)


def test_normal_form_matches_the_papers_chain_once_its_typos_are_fixed():
    """The PDE-form delta equals (76)-(99) with kappa = D'(i w)/(2 J_A) and (99)'s d11/d22 swap undone."""
    for alpha in (4.0737, 8.0244, 5.3785, 7.0782):
        l_cr, v_cr, omega = (float(v) for v in hb.hopf_curve(alpha, A, K, mass=M, cg_inertia=JC))
        ja = JC + M * l_cr**2
        args = (omega, v_cr, l_cr, A, K, ja, FZ, MU)
        delta = hb.normal_form(*args)["delta"]
        assert hb.paper_poincare_lyapunov(*args, kappa="exact") == pytest.approx(delta, rel=1e-9)
        exact, printed = hb.kappa_exact(*args[:6]), hb.kappa_printed(*args[:6])
        assert printed[0] == pytest.approx(exact[0], rel=1e-8)  # (76) is right as printed
        assert abs(printed[1] / exact[1] - 1) > 1e-3  # (77) as extracted is not
        assert np.sign(delta) == np.sign(hb.paper_poincare_lyapunov(*args, printed=True))
        assert hb.normal_form(*args)["slope"] < 0  # both kinds of boundary tilt the cycles to lower V


def test_bristles_slide_anywhere_and_stick_again():
    model = brush(towing_speed=0.35)
    tr = simulate(model, model.initial_state(caster_angle=0.3), 8.0, record_every=2)
    q = tr.x[:, 2:]
    limit = model.friction_limit()
    assert np.all(np.abs(q) <= limit + 1e-15)
    at = np.abs(q) >= limit * (1 - 1e-12)
    front = model.patch.xi > 0.3
    inner = np.abs(model.patch.xi) < 0.99
    assert np.any(at[:, front & inner])  # sliding in the front of the patch, not only at the rear
    # some node goes from the limit back inside the admissible set: it sticks again
    assert np.any(at[:-1, inner] & ~at[1:, inner])


def test_ten_second_trajectories_converge():
    cases = [(0.02, 0.35, 0.05), (0.2, 0.6, 1e-3)]
    for l, v, psi0 in cases:
        runs = []
        for nodes, dt in [(20, 1e-2), (40, 5e-3)]:
            model = brush(caster_length=l, towing_speed=v, patch_nodes=nodes)
            tr = simulate(model, model.mode_state(psi0), 10.0, dt, record_every=int(round(1e-2 / dt)))
            runs.append((steady_amplitude(tr.x[:, 0], 0.2), dominant_frequency(tr.t, tr.x[:, 0])))
        (a1, f1), (a2, f2) = runs
        assert a1 == pytest.approx(a2, rel=0.01), (l, v)
        assert f1 == pytest.approx(f2, rel=0.01), (l, v)


def test_ensemble_steps_like_single_systems():
    params = {
        "caster_length": np.array([0.02, 0.2, 0.05]),
        "towing_speed": np.array([0.35, 0.3, 0.2]),  # one sub-step each (an ensemble takes its finest)
        "yaw_damping": np.array([0.0, 0.0, 0.61]),
        "tyre_damping": np.array([0.0, 0.0, 50.0]),
    }
    ens = brush(**params)
    singles = [brush(**{k: float(v[i]) for k, v in params.items()}) for i in range(3)]
    x = np.stack([s.mode_state(0.2) for s in singles])
    for _ in range(30):
        new = ens.step(x, 1e-2, np.array([0.05, 0.0, -0.05]))
        want = np.stack(
            [s.step(xi, 1e-2, t) for s, xi, t in zip(singles, x, (0.05, 0.0, -0.05), strict=True)]
        )
        assert np.allclose(new, want, rtol=1e-12, atol=1e-15)
        x = new
    out_e = ens.output_values(x)
    for i, s in enumerate(singles):
        out_s = s.output_values(x[i])
        for key in ("tyre_torque", "lateral_force", "sliding_fraction"):
            assert out_e[key][i] == pytest.approx(float(out_s[key]), rel=1e-12, abs=1e-15)


# (caster_length, towing_speed, kick): violent shimmy, bistable cycle, near the boundary, micro-shimmy.
COMPILED_POINTS = [(0.02, 0.35, 0.5), (0.02, 0.14, 0.5), (0.02, 0.108, 0.3), (0.2, 0.6, 0.05)]
# The compiled and the numpy path differ only in the order of the matrix products' sums and in libm's
# against numpy's sin/cos (1 ulp each): per step by round-off. Over 10 s on these cycles the states
# stayed within 5e-14 of their largest value (measured); 1e-9 leaves four decades of margin, while a
# changed term of the equations moves the states by far more (a 1e-9 change of mu alone moves psi by
# 2-15 % of its amplitude within 10 s: the friction limit's stick/slip decisions amplify it).
COMPILED_RTOL = 1e-9


def assert_runs_agree(fast, slow):
    """States (any leading shape) agree to COMPILED_RTOL of the largest psi, omega and q of ``slow``."""
    for part in (np.s_[..., 0], np.s_[..., 1], np.s_[..., 2:]):
        scale = np.max(np.abs(slow[part]))
        np.testing.assert_allclose(fast[part], slow[part], rtol=COMPILED_RTOL, atol=COMPILED_RTOL * scale)


def paired_runs(model, x0, seconds=10.0, yaw_torque=0.0):
    """Step the compiled and the numpy path side by side from ``x0``; return both trajectories."""
    dt = model.default_time_step
    fast, slow = [x0], [x0]
    for _ in range(int(round(seconds / dt))):
        fast.append(model.step(fast[-1], dt, yaw_torque))
        slow.append(model.numpy_step(slow[-1], dt, yaw_torque))
    return np.array(fast), np.array(slow)


@pytest.mark.parametrize("length, speed, kick", COMPILED_POINTS)
def test_compiled_single_system_steps_like_the_numpy_path(length, speed, kick):
    model = brush(caster_length=length, towing_speed=speed)
    fast, slow = paired_runs(model, model.apply_yaw_rate_kick(model.initial_state(), kick))
    assert np.max(np.abs(slow[:, 0])) > 1e-3  # a shimmy run, not straight rolling
    assert_runs_agree(fast, slow)
    # advance() (the real-time node, simulate) is the same compiled stepping in one call
    assert_runs_agree(model.advance(fast[0], model.default_time_step, len(fast) - 1), fast[-1])


def test_compiled_ensemble_steps_like_the_numpy_path():
    length, speed, kick = (np.array(c) for c in zip(*COMPILED_POINTS, strict=True))
    model = brush(caster_length=length, towing_speed=speed)
    assert model.substeps(model.default_time_step) == 2  # lock-step: the V = 0.6 member's count for all
    fast, slow = paired_runs(model, model.apply_yaw_rate_kick(model.initial_state(), kick))
    assert_runs_agree(fast, slow)


def test_compiled_path_covers_damping_linear_kinematics_torques_and_grids():
    """A 2 x 2 ensemble mixing full and linearised kinematics, tyre damping, per-member torques."""
    params = {
        "caster_length": np.array([[0.02, 0.05], [0.1, 0.2]]),
        "towing_speed": np.array([[0.35, 0.2], [0.6, 1.5]]),  # 4 sub-steps (V = 1.5 m/s)
        "nonlinear_kinematics": np.array([[1.0, 0.0], [1.0, 0.0]]),
        "tyre_damping": np.array([[0.0, 50.0], [10.0, 0.0]]),
        "yaw_damping": 0.1,
    }
    torque = np.array([[0.0, 0.1], [-0.2, 0.05]])
    model = brush(**params)
    fast, slow = paired_runs(model, model.apply_yaw_rate_kick(model.initial_state(), 0.5), 5.0, torque)
    assert_runs_agree(fast, slow)
    for nodes in (6, 64):  # the coarsest grid (padded stencils at both edges) and a fine one
        model = brush(patch_nodes=nodes, tyre_damping=30.0)
        fast, slow = paired_runs(model, model.apply_yaw_rate_kick(model.initial_state(), 0.5), 2.0, 0.02)
        assert_runs_agree(fast, slow)


def test_without_numba_the_numpy_path_steps(monkeypatch):
    from shimmy_ros.integrate import compiled

    model = brush()
    x0 = model.apply_yaw_rate_kick(model.initial_state(), 0.5)
    reference = model.advance(x0, 1e-2, 100)
    monkeypatch.setattr(compiled, "HAVE_NUMBA", False)
    assert model._compiled(x0, 1e-2, 1, 0.0) is None
    assert_runs_agree(model.advance(x0, 1e-2, 100), reference)


@pytest.mark.parametrize(
    "over, name",
    [
        ({"normal_load": 0.0}, "normal_load"),
        ({"friction_coefficient": -0.1}, "friction_coefficient"),
        ({"patch_nodes": 4.0}, "patch_nodes"),
        ({"relaxation_length": 0.01}, "relaxation_length"),
    ],
)
def test_bad_parameters_name_the_parameter(over, name):
    with pytest.raises(ParameterError, match=name):
        BrushSliding(over)
