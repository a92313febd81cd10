"""Rigid caster (thesis ch. 4): equations, linear roots, Hopf, damped boundary, energy, integration."""

from functools import cache

import numpy as np
import pytest
from scipy.integrate import cumulative_simpson
from scipy.optimize import brentq, minimize_scalar

from shimmy_ros.integrate.fixed_step import simulate
from shimmy_ros.models import ParameterError, create_model
from shimmy_ros.models.rigid_caster import RigidCaster

# Thesis eq. (113).
M_W, TH_WY, TH_WZ, R = 0.3519, 4.63e-5, 2.38e-5, 0.04
M_C, L_C, TH_CZ, S = 0.0668, 0.012, 3.48e-6, 100.0
L_CR_THESIS = 0.04603  # eq. (87), printed on Figs 24-31
M0 = M_W + M_C  # eq. (62)


def thesis_m1_m2(l):
    return M_W * l + M_C * L_C, M_W * l**2 + M_C * L_C**2 + TH_WZ + TH_CZ


def thesis_poly_129(l, v, k):
    """Coefficients of eq. (129), highest power first."""
    m1, m2 = thesis_m1_m2(l)
    return [m2 - 2 * m1 * l + M0 * l**2, (M0 * l - m1) * v + k * l**2, S * l**2 + k * l * v, S * l * v]


def growth(l, v, k=0.0):
    model = RigidCaster({"caster_length": l, "towing_speed": v, "lateral_damping": k})
    return float(model.characteristic_roots()[0].real)


def test_parameter_set_is_thesis_eq_113():
    model = create_model("rigid_caster", "takacs2005_trolley")
    p = model.params
    expected = {
        "wheel_mass": M_W,
        "wheel_spin_inertia": TH_WY,
        "wheel_yaw_inertia": TH_WZ,
        "wheel_radius": R,
        "caster_mass": M_C,
        "caster_cg_distance": L_C,
        "caster_yaw_inertia": TH_CZ,
        "lateral_stiffness": S,
    }
    assert {k: p[k] for k in expected} == expected
    assert model.state_names()[:2] == ["caster_angle", "caster_rate"]
    assert float(model.critical_caster_length_undamped()) == pytest.approx(L_CR_THESIS, abs=5e-6)


@pytest.mark.parametrize("v", [0.1, 1.0, 5.0, 20.0])
def test_undamped_stable_iff_longer_than_0_04603_m_with_hopf_at_45_rad_s(v):
    l_cr = brentq(growth, 0.02, 0.2, args=(v,), xtol=1e-14)
    assert l_cr == pytest.approx(L_CR_THESIS, abs=1e-5)
    assert growth(l_cr - 1e-4, v) > 0.0 > growth(l_cr + 1e-4, v)
    roots = RigidCaster({"caster_length": l_cr, "towing_speed": v}).characteristic_roots()
    assert abs(roots[0].imag) == pytest.approx(45.0, abs=0.05)  # eq. (89)
    assert roots[2].real == pytest.approx(-v / l_cr, rel=1e-9)  # eq. (89): lambda_3 = -v/l


@pytest.mark.parametrize(
    "l, v, k, yaw_damping",
    [
        (0.05, 5.0, 0.0, 0.0),
        (0.03, 1.5, 0.25, 0.0),
        (0.2, 5.0, 0.2688349, 0.0),
        (0.02, 0.5, 1.0, 0.0),
        (0.05, 2.0, 0.1, 2e-4),
    ],
)
def test_jacobian_of_nonlinear_rhs_has_the_roots_of_polynomial_129(l, v, k, yaw_damping):
    model = RigidCaster(
        {"caster_length": l, "towing_speed": v, "lateral_damping": k, "yaw_damping": yaw_damping}
    )
    coeffs = thesis_poly_129(l, v, k)
    coeffs[1] += yaw_damping  # a torsional damper adds to the psi' coefficient
    expected = np.sort_complex(np.roots(coeffs))
    scale = np.max(np.abs(expected))
    assert np.allclose(np.sort_complex(model.characteristic_roots()), expected, atol=1e-9 * scale)
    numerical = np.sort_complex(np.linalg.eigvals(model.jacobian()))
    assert np.allclose(numerical, expected, atol=1e-6 * scale)
    assert np.allclose(model.jacobian(), model.linear_matrix(), rtol=1e-6, atol=1e-6)


def test_rhs_equals_thesis_eq_127_at_large_angles():
    rng = np.random.default_rng(1)
    l, v, k = 0.07, 3.0, 0.3
    model = RigidCaster({"caster_length": l, "towing_speed": v, "lateral_damping": k})
    m1, m2 = thesis_m1_m2(l)
    x = np.column_stack([rng.uniform(-1.45, 1.45, 50), rng.uniform(-80, 80, 50), rng.uniform(-0.5, 0.5, 50)])
    psi, w, q = x.T
    c, t = np.cos(psi), np.tan(psi)
    # Eq. (127) as printed (divided by cos^2 psi), read from the garbled extraction.
    num = (
        (M0 * l * v / c**2 - m1 * v + TH_WY * l * v * t**2 / R**2 + k * l**2 / c) * w / c
        + (M0 * l**2 + TH_WY * l**2 / R**2) * w**2 * np.sin(psi) / c**3
        + S * l * q / c
        + k * l * v * t / c
    )
    inertia = m2 - 2 * m1 * l + M0 * l**2 / c**2 + TH_WY * l**2 * t**2 / R**2
    f = model.rhs(x)
    assert np.allclose(f[:, 1], -num / inertia, rtol=1e-11, atol=1e-9)
    assert np.allclose(f[:, 2], v * t + l * w / c, rtol=1e-12)  # eq. (73)
    # The external king-pin torque enters as torque / inertia.
    assert np.allclose(model.rhs(x, 1e-3)[:, 1] - f[:, 1], 1e-3 / inertia, rtol=1e-9)


def test_hopf_bifurcation_is_subcritical():
    # l_cr + 1 mm and + 4 mm at 5 m/s, undamped: linearly stable, yet large perturbations grow.
    # (From rest, the threshold at l = 0.05 m lies between 0.1225 and 0.125 rad.)
    model = RigidCaster({"caster_length": [0.047, 0.047, 0.05, 0.05], "towing_speed": 5.0})
    x = model.initial_state()
    psi0 = np.array([0.03, 0.1, 0.1, 0.2])
    x[:, 0] = psi0
    assert np.all(model.characteristic_roots()[:, 0].real < 0)
    tr = simulate(model, x, 8.0, record_every=2)
    assert tr.stopped_reason == ""
    last = np.max(np.abs(tr.x[-1000:, :, 0]), axis=0)  # envelope over the last second
    assert last[0] < 0.9 * psi0[0] and last[2] < 0.6 * psi0[2]  # small ones decay
    assert last[1] > 1.0 and last[3] > 1.0  # 0.1 rad (l = 0.047) and 0.2 rad (l = 0.05) grow to > 57 deg
    # Such shimmy needs far more lateral contact force than friction gives: the no-slip assumption breaks.
    margin = model.output_values(tr.x[-1000:])["rolling_margin"]
    assert np.min(margin[:, 3]) < 0.0 < np.min(margin[:, 2])


@cache
def damped_boundary(k):
    l_cr0 = RigidCaster().critical_caster_length_undamped()

    def l_cr(v):
        return brentq(growth, 1e-4, float(l_cr0), args=(v, k), xtol=1e-15, rtol=1e-14)

    speeds = np.linspace(0.1, 8.0, 25)
    boundary = np.array([l_cr(v) for v in speeds])
    peak = minimize_scalar(lambda v: -l_cr(v), bounds=(0.1, 8.0), method="bounded", options={"xatol": 1e-9})
    return speeds, boundary, peak.x, -peak.fun, l_cr


@pytest.mark.parametrize("k", [0.05, 0.25, 1.0])
def test_damped_stability_boundary_rises_peaks_and_falls_like_figs_27_28(k):
    speeds, boundary, v_pk, l_pk, l_cr = damped_boundary(k)
    i = int(np.argmax(boundary))
    assert 0 < i < speeds.size - 1
    assert np.all(np.diff(boundary[: i + 1]) > 0) and np.all(np.diff(boundary[i:]) < 0)
    assert l_pk < L_CR_THESIS
    # Eq. (132): the maximum lies at v_cr = l sqrt(s l / (m_c (l - l_c))).
    assert v_pk == pytest.approx(l_pk * np.sqrt(S * l_pk / (M_C * (l_pk - L_C))), rel=1e-4)
    # Eq. (133): Hopf frequency on the boundary, omega^2 = l (s l + k v) / J_P.
    v = 3.0
    lb = l_cr(v)
    omega = abs(
        RigidCaster({"caster_length": lb, "towing_speed": v, "lateral_damping": k})
        .characteristic_roots()[0]
        .imag
    )
    jp = M_C * (lb - L_C) ** 2 + TH_WZ + TH_CZ
    assert omega == pytest.approx(np.sqrt(lb * (S * lb + k * v) / jp), rel=1e-9)


def test_more_damping_lowers_the_boundary_fig_28():
    peaks = [damped_boundary(k)[3] for k in (0.05, 0.25, 1.0)]
    assert peaks[0] > peaks[1] > peaks[2]
    _, _, v_pk, l_pk, _ = damped_boundary(0.25)  # Fig. 27 (k = 0.25 N s/m) peaks inside its frame
    assert 0.02 < l_pk < 0.04 and 0.5 < v_pk < 4.0


# One ensemble, integrated at three steps, serves the energy and the convergence tests:
# 0: v = 0 (scleronomic: energy conserved), 1: v = 5 small decaying, 2: v = 5 violent shimmy,
# 3: lateral damping, 4: Coulomb friction below l_cr, 5: yaw damping with an initial rate.
ENSEMBLE = {
    "caster_length": [0.05, 0.05, 0.05, 0.05, 0.044, 0.06],
    "towing_speed": [0.0, 5.0, 5.0, 5.0, 5.0, 5.0],
    "lateral_damping": [0.0, 0.0, 0.0, 0.25, 0.0, 0.1],
    "kingpin_friction_torque": [0.0, 0.0, 0.0, 0.0, 2e-3, 0.0],
    "yaw_damping": [0.0, 0.0, 0.0, 0.0, 0.0, 1e-4],
}
X0 = np.array(
    [[0.6, 3.0, 0.0], [0.1, 0.0, 0.0], [0.3, 0.0, 0.0], [0.1, 0.0, 0.0], [0.1, 0.0, 0.0], [0.1, 5.0, 0.0]]
)


@cache
def ensemble_run(dt):
    """Run the ensemble for 10 s at step ``dt``, recording every step up to dt = 5e-4 s, else every 1 ms."""
    model = RigidCaster(ENSEMBLE)
    return model, simulate(model, X0, 10.0, dt=dt, record_every=1 if dt >= 5e-4 else int(round(1e-3 / dt)))


def test_energy_conserved_at_rest_and_balanced_by_towing_power():
    model, tr = ensemble_run(RigidCaster.default_time_step)
    assert tr.stopped_reason == ""
    out = model.output_values(tr.x)
    energy = out["mechanical_energy"]
    work = cumulative_simpson(out["towing_force"] * model.p["towing_speed"], x=tr.t, axis=0, initial=0.0)
    error = np.abs(energy - energy[0] - work)
    # v = 0: no towing work, a large-angle (0.72 rad) oscillation keeps its energy to 1e-8 relative over 10 s.
    assert np.max(error[:, 0]) < 1e-8 * energy[0, 0]
    assert np.max(np.abs(tr.x[:, 0, 0])) > 0.7
    # v = 5 m/s: dE/dt = v F_x (the rolling constraint does no work): balance to 1e-8 J ...
    assert np.max(error[:, 1]) < 1e-8
    # ... and in violent shimmy (energy swings of ~350 J) to 1 % of the swing.
    assert np.ptp(energy[:, 2]) > 100.0
    assert error[-1, 2] < 0.01 * np.ptp(energy[:, 2])


def test_halving_the_step_changes_10_s_runs_little_with_order_4():
    dt = RigidCaster.default_time_step
    coarse, mid, fine = (ensemble_run(h)[1] for h in (2 * dt, dt, dt / 2))
    runs = [coarse.x, mid.x[::2], fine.x]  # all at 1 ms spacing
    assert all(tr.t[-1] == pytest.approx(10.0) for tr in (coarse, mid, fine)) and fine.t[1] == pytest.approx(
        1e-3
    )
    d_coarse = np.max(np.abs(runs[0] - runs[1])[..., 0], axis=0)
    d_fine = np.max(np.abs(runs[1] - runs[2])[..., 0], axis=0)  # caster_angle [rad], max over 10 s
    smooth = [0, 1, 3, 5]
    assert np.all(d_fine[smooth] < 5e-8)
    order = np.log2(d_coarse / d_fine)
    assert np.all(np.abs(order[smooth] - 4.0) < 0.15), order
    # Smoothed Coulomb friction: the tanh width (0.1 rad/s) is crossed in a few steps, order ~3.3.
    assert d_fine[4] < 2e-6 and order[4] > 3.0
    # Violent shimmy (rates ~800 rad/s): still 5 mrad after 10 s at the default step.
    assert d_fine[2] < 1e-2


def test_ensemble_steps_equal_single_steps():
    rng = np.random.default_rng(7)
    params = {
        "caster_length": rng.uniform(0.03, 0.3, 5),
        "towing_speed": rng.uniform(0.5, 8.0, 5),
        "lateral_damping": rng.uniform(0.0, 0.5, 5),
        "kingpin_friction_torque": rng.uniform(0.0, 1e-3, 5),
    }
    ens = RigidCaster(params)
    x0 = np.column_stack([rng.uniform(-0.5, 0.5, 5), rng.uniform(-5, 5, 5), rng.uniform(-0.01, 0.01, 5)])
    x = x0.copy()
    for _ in range(200):
        x = ens.step(x, 5e-4, yaw_torque=1e-4)
    for i in range(5):
        single = RigidCaster({k: float(v[i]) for k, v in params.items()})
        xi = x0[i].copy()
        for _ in range(200):
            xi = single.step(xi, 5e-4, yaw_torque=1e-4)
        np.testing.assert_allclose(x[i], xi, rtol=1e-13, atol=1e-15)
        np.testing.assert_allclose(ens.characteristic_roots()[i], single.characteristic_roots(), rtol=1e-12)
        out_e, out_s = ens.output_values(x), single.output_values(xi)
        for name in out_s:
            np.testing.assert_allclose(out_e[name][i], out_s[name], rtol=1e-12)


def test_contact_force_obeys_lateral_momentum_balance():
    model = RigidCaster({"caster_length": 0.06, "lateral_damping": 0.1})
    dt = 1e-4
    tr = simulate(model, model.initial_state(caster_angle=0.8), 0.3, dt=dt)
    psi, w, q = tr.x[:, 0], tr.x[:, 1], tr.x[:, 2]
    out = model.output_values(tr.x)
    qdot = out["kingpin_velocity"]
    p_y = M0 * qdot - (M_W * 0.06 + M_C * L_C) * w * np.cos(psi)  # d T / d q'
    dp_dt = (p_y[:-4] - 8 * p_y[1:-3] + 8 * p_y[3:-1] - p_y[4:]) / (12 * dt)  # 4th-order central difference
    forces = (
        -S * q
        - 0.1 * qdot
        + out["lateral_contact_force"] * np.cos(psi)
        + out["longitudinal_contact_force"] * np.sin(psi)
    )[2:-2]
    assert np.max(np.abs(forces)) > 100.0  # a violent swing: the balance is tested far from linear
    assert np.max(np.abs(dp_dt - forces)) < 1e-6 * np.max(np.abs(forces))
    assert np.allclose(
        out["rolling_margin"],
        0.6 * 50.0 - np.hypot(out["lateral_contact_force"], out["longitudinal_contact_force"]),
    )


def test_kingpin_friction_widens_bistability_without_chatter():
    # l = 0.044 m < l_cr: unstable without friction. 2 mN m of Coulomb friction holds small
    # perturbations (review: dry friction worsens bistability) while a large one still shimmies.
    assert growth(0.044, 5.0) > 0
    model = RigidCaster(
        {"caster_length": 0.044, "towing_speed": 5.0, "kingpin_friction_torque": [2e-3, 2e-3, 0.0]}
    )
    x0 = model.initial_state(caster_angle=0.1)
    x0[1, 0] = 0.3
    tr = simulate(model, x0, 5.0)
    assert tr.stopped_reason == ""
    last = np.max(np.abs(tr.x[-2000:, :, 0]), axis=0)
    assert last[0] < 0.02  # friction: 0.1 rad is held (creeps towards 0)
    assert last[1] > 1.0  # friction: 0.3 rad still grows into violent shimmy
    assert last[2] > 0.1  # no friction: 0.1 rad grows
    # No step-to-step chatter: caster_rate never flips sign on three consecutive steps.
    rate = tr.x[:, :2, 1]
    flips = np.sign(rate[1:]) * np.sign(rate[:-1]) < 0
    assert not np.any(flips[1:] & flips[:-1])
    # Too narrow a smoothing for the step is rejected instead of chattering.
    with pytest.raises(ParameterError, match="friction_smoothing_rate"):
        RigidCaster({"kingpin_friction_torque": 0.05, "friction_smoothing_rate": 1e-3})


@pytest.mark.parametrize("v", [5.0, 8.0])
def test_runs_near_the_90_deg_singularity_stop_with_a_reason_not_nan(v):
    model = RigidCaster({"caster_length": 0.05, "towing_speed": v})
    for psi0, rate0 in [(1.50, 0.0), (1.50, 200.0), (1.55, 0.0), (1.52, 500.0), (1.3, 500.0), (-1.55, -50.0)]:
        tr = simulate(model, model.initial_state(caster_angle=psi0, caster_rate=rate0), 1.0)
        assert np.all(np.isfinite(tr.x)), (psi0, rate0)
        if tr.stopped_reason:
            assert "singularity" in tr.stopped_reason or "too fast" in tr.stopped_reason
        else:
            assert np.max(np.abs(tr.x[:, 0])) < np.radians(89.0)
    tr = simulate(model, model.initial_state(caster_angle=1.55), 1.0)
    assert "+-90 deg singularity" in tr.stopped_reason and tr.t[-1] < 0.01
    ok, reason = model.validity(np.array([np.radians(89.5), 0.0, 0.0]))
    assert not ok and "singularity" in reason
    assert model.validity(np.array([0.3, 10.0, 0.01])) == (True, "")
    ok, reason = model.validity(np.array([np.nan, 0.0, 0.0]))
    assert not ok and "not finite" in reason


def test_bad_parameters_are_rejected_naming_them():
    for name, value in [
        ("caster_length", 0.0),
        ("caster_length", -0.1),
        ("towing_speed", -1.0),
        ("lateral_stiffness", 0.0),
        ("lateral_damping", -0.1),
        ("wheel_mass", 0.0),
        ("wheel_radius", float("nan")),
        ("normal_load", 0.0),
        ("kingpin_friction_torque", -1.0),
    ]:
        with pytest.raises(ParameterError, match=name):
            RigidCaster({name: value})
    with pytest.raises(ParameterError, match="unknown parameter"):
        RigidCaster({"caster_lenght": 0.05})
    with pytest.raises(ParameterError, match="caster_mass"):
        RigidCaster({"caster_mass": 0.0, "wheel_yaw_inertia": 0.0, "caster_yaw_inertia": 0.0})
