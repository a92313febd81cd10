"""Creep-force tyre model (review section 3): l_cr = a + sigma, linearisation, saturation, integration."""

from functools import cache

import numpy as np
import pytest
from scipy.optimize import brentq

from shimmy_ros.integrate.fixed_step import simulate
from shimmy_ros.models import Model, ParameterError, create_model
from shimmy_ros.models.creep_tyre import CreepTyre

# Brush tyre paper, Table 1.
A, K_BRUSH, F_Z, MU, MASS, J_C = 0.04, 240000.0, 51.3651, 0.6, 5.236, 0.164


def test_parameter_set_is_derived_from_brush_table_1():
    model = create_model("creep_tyre", "creep_brush_table1")
    p = model.params
    assert p["cornering_stiffness"] == pytest.approx(2 * K_BRUSH * A**2)  # 768 N/rad
    assert p["relaxation_length"] == p["contact_half_length"] == A
    assert p["pneumatic_trail"] == pytest.approx(A / 3, rel=1e-5)
    assert (p["normal_load"], p["friction_coefficient"], p["mass"], p["cg_inertia"]) == (F_Z, MU, MASS, J_C)
    assert float(model.kingpin_inertia()) == pytest.approx(J_C + MASS * p["caster_length"] ** 2)
    # The Magic Formula has the cornering stiffness at zero slip and approximates Fiala's brush
    # characteristics (parabolic pressure) to the accuracy stated in the YAML notes.
    sigma, c_alpha, peak = p["relaxation_length"], p["cornering_stiffness"], MU * F_Z
    h = 1e-7
    fy, mz = model.tyre_forces(np.array([-h, h]) * sigma)
    assert (fy[1] - fy[0]) / (2 * h) == pytest.approx(c_alpha, rel=1e-6)
    assert (mz[1] - mz[0]) / (2 * h) == pytest.approx(c_alpha * A / 3, rel=1e-5)
    alpha = np.linspace(0.0, 3.0 * 3.0 * peak / c_alpha, 301)
    u = np.minimum(c_alpha * alpha / (3 * peak), 1.0)
    fy, mz = model.tyre_forces(alpha * sigma)
    assert np.max(np.abs(fy - peak * (1 - (1 - u) ** 3))) < 0.045 * peak
    m_brush = peak * A * u * (1 - u) ** 3
    assert np.sqrt(np.mean((mz - m_brush) ** 2)) < 0.12 * np.max(m_brush)


def growth(l, **params):
    return float(CreepTyre({"caster_length": l, **params}).characteristic_roots()[0].real)


@pytest.mark.parametrize("v", [0.1, 1.0, 5.0, 20.0])
@pytest.mark.parametrize("a, sigma", [(0.04, 0.04), (0.03, 0.1), (0.08, 0.02)])
def test_undamped_critical_caster_length_is_a_plus_sigma(v, a, sigma):
    params = {"towing_speed": v, "contact_half_length": a, "relaxation_length": sigma}
    l_cr = brentq(lambda l: growth(l, **params), 1e-3, 2.0, xtol=1e-15, rtol=1e-15)
    assert l_cr == pytest.approx(a + sigma, abs=1e-12)
    model = CreepTyre({"caster_length": l_cr, **params})
    k_tyre = (l_cr + A / 3) * 768.0 / sigma
    omega = abs(model.characteristic_roots()[0].imag)
    assert omega == pytest.approx(np.sqrt(k_tyre * sigma / float(model.kingpin_inertia())), rel=1e-9)
    # The base class's roots (eigenvalues of the numerical Jacobian of the nonlinear rhs) agree.
    for dl, sign in ((-1e-6, 1.0), (1e-6, -1.0)):
        shifted = CreepTyre({"caster_length": l_cr + dl, **params})
        assert sign * Model.characteristic_roots(shifted)[0].real > 0


@pytest.mark.parametrize(
    "params",
    [
        {},
        {"yaw_damping": 2.0, "towing_speed": 5.0},
        {"caster_length": 0.03, "mass": 0.0, "cg_inertia": 0.05},
        {"relaxation_length": 0.12, "towing_speed": 15.0, "mf_curvature_factor": -1.0},
    ],
)
def test_numerical_jacobian_equals_analytic_linear_matrix(params):
    model = CreepTyre(params)
    analytic = model.linear_matrix()
    numerical = model.jacobian()
    assert np.allclose(numerical, analytic, rtol=1e-7, atol=1e-7 * np.max(np.abs(analytic)))
    roots = np.sort_complex(model.characteristic_roots())
    assert np.allclose(roots, np.sort_complex(np.roots(model.characteristic_polynomial())), rtol=1e-10)
    assert np.allclose(roots, np.sort_complex(np.linalg.eigvals(numerical)), rtol=1e-6)


@cache
def nonlinear_runs():
    # 0: l = 0.07 m < l_cr at 2 m/s grows into large shimmy, its tyre force saturated;
    # 1, 2: l = l_cr + 0.1 mm at 1 m/s (linearly stable): 0.01 rad decays, 0.2 rad grows.
    model = CreepTyre({"caster_length": [0.07, 0.0801, 0.0801], "towing_speed": [2.0, 1.0, 1.0]})
    x0 = model.initial_state()
    x0[:, 0] = [0.05, 0.01, 0.2]
    return model, simulate(model, x0, 20.0, record_every=2)


def test_lateral_force_saturates_at_mu_fz_in_large_shimmy():
    model, tr = nonlinear_runs()
    assert tr.stopped_reason == ""
    out = {name: value[:, 0] for name, value in model.output_values(tr.x).items()}
    peak = MU * F_Z
    assert np.max(np.abs(tr.x[:, 0, 0])) > 0.8
    assert np.max(np.abs(out["lateral_force"])) <= peak * (1 + 1e-12)
    assert np.max(np.abs(out["lateral_force"])) > 0.999 * peak
    assert np.max(np.abs(out["deformation_slip"])) > 3 * 3 * peak / 768.0  # well into full sliding
    assert np.max(out["force_utilisation"]) <= 1 + 1e-12


def test_hopf_bifurcation_is_subcritical_as_the_review_states():
    model, tr = nonlinear_runs()
    assert np.all(model.characteristic_roots()[1:, 0].real < 0)
    first = np.max(np.abs(tr.x[1000:2000, 1:, 0]), axis=0)  # 2-4 s, after the tyre transient
    last = np.max(np.abs(tr.x[-1000:, 1:, 0]), axis=0)  # 18-20 s
    assert last[0] < 0.95 * first[0]
    assert last[1] > 1.05 * first[1]


def test_halving_the_step_changes_10_s_runs_little_with_order_4():
    model = CreepTyre(
        {"caster_length": [0.1, 0.07, 0.1], "towing_speed": [1.0, 2.0, 5.0], "yaw_damping": [0.0, 0.0, 1.0]}
    )
    x0 = model.initial_state()
    x0[:, 0] = [0.3, 0.05, 0.5]
    dt = CreepTyre.default_time_step
    runs = [
        simulate(model, x0, 10.0, dt=h, record_every=int(round(2 * dt / h))) for h in (2 * dt, dt, dt / 2)
    ]
    assert all(tr.stopped_reason == "" for tr in runs)
    d_coarse = np.max(np.abs(runs[0].x - runs[1].x)[..., 0], axis=0)
    d_fine = np.max(np.abs(runs[1].x - runs[2].x)[..., 0], axis=0)
    assert np.all(d_fine < 5e-6), d_fine  # caster_angle [rad], max over 10 s (measured 3e-8 .. 2.3e-6)
    order = np.log2(d_coarse / d_fine)
    # Measured 4.2, 4.2, 4.6: the 5 m/s member's fast transient (-123 1/s) is not yet asymptotic at 2 ms.
    assert np.all(np.abs(order - 4.0) < 0.7), order


def test_ensemble_steps_equal_single_steps():
    rng = np.random.default_rng(3)
    params = {
        "caster_length": rng.uniform(0.02, 0.3, 4),
        "towing_speed": rng.uniform(0.2, 10.0, 4),
        "yaw_damping": rng.uniform(0.0, 2.0, 4),
        "relaxation_length": rng.uniform(0.02, 0.2, 4),
    }
    ens = CreepTyre(params)
    x0 = np.column_stack([rng.uniform(-0.5, 0.5, 4), rng.uniform(-5, 5, 4), rng.uniform(-0.01, 0.01, 4)])
    x = x0.copy()
    for _ in range(300):
        x = ens.step(x, 1e-3, yaw_torque=0.1)
    for i in range(4):
        single = CreepTyre({k: float(v[i]) for k, v in params.items()})
        xi = x0[i].copy()
        for _ in range(300):
            xi = single.step(xi, 1e-3, yaw_torque=0.1)
        np.testing.assert_allclose(x[i], xi, rtol=1e-13, atol=1e-15)
        np.testing.assert_allclose(ens.characteristic_roots()[i], single.characteristic_roots(), rtol=1e-12)


def test_large_angle_runs_stop_with_a_reason_not_nan():
    model = CreepTyre({"caster_length": 0.05, "towing_speed": 2.0})
    tr = simulate(model, model.initial_state(caster_angle=1.5, caster_rate=5.0), 2.0)
    assert np.all(np.isfinite(tr.x))
    assert "90 deg limit" in tr.stopped_reason and tr.t[-1] < 1.0
    ok, reason = CreepTyre({"towing_speed": 200.0}).validity(np.zeros(3))
    assert not ok and "too fast" in reason
    assert not CreepTyre().validity(np.array([np.nan, 0.0, 0.0]))[0]
    assert CreepTyre().validity(np.array([1.0, 3.0, 0.01])) == (True, "")


def test_bad_parameters_are_rejected_naming_them():
    bad = [
        ("caster_length", -0.1),
        ("relaxation_length", 0.0),
        ("contact_half_length", 0.0),
        ("cornering_stiffness", 0.0),
        ("mf_shape_factor", 2.0),
        ("mf_curvature_factor", 1.5),
        ("friction_coefficient", float("inf")),
        ("yaw_damping", -1.0),
    ]
    for name, value in bad:
        with pytest.raises(ParameterError, match=name):
            CreepTyre({name: value})
    with pytest.raises(ParameterError, match="cg_inertia"):
        CreepTyre({"mass": 0.0, "cg_inertia": 0.0})
    with pytest.raises(ParameterError, match="unknown parameter"):
        CreepTyre({"sigma": 0.04})
