"""delayed_tyre against the brush tyre paper (Table 1, (52), (56), (103)) and Takacs' thesis ch. 3."""

import math

import numpy as np
import pytest
from scipy.optimize import fsolve

from shimmy_ros.analysis import hopf_boundaries as hb
from shimmy_ros.analysis.oscillation import dominant_frequency, steady_amplitude
from shimmy_ros.integrate.fixed_step import simulate
from shimmy_ros.models import ParameterError, create_model
from shimmy_ros.models.base import sort_rightmost
from shimmy_ros.models.delayed_tyre import DelayedTyre

A, K, M, JC = 0.04, 240000.0, 5.236, 0.164  # brush paper Table 1


def beregi(**over):
    return create_model("delayed_tyre", "beregi_table1", over)


def seed_notes_d(lam, l, v, bt=0.0):
    """J_A times brush paper (52), in the checked form of seed-notes.md."""
    ja = JC + M * l * l
    return (
        ja * lam**2
        + bt * lam
        + K * (2 * A**3 / 3 + 2 * A * l * l)
        - K * v * (l - A) / lam**2 * (v + (l - A) * lam - np.exp(-2 * A * lam / v) * (v + (A + l) * lam))
    )


# --------------------------------------------------------------------------- characteristic function
def test_characteristic_function_is_the_papers_52():
    rng = np.random.default_rng(1)
    lam = rng.normal(0, 20, 40) + 1j * rng.normal(0, 40, 40)
    for l, v, bt in [(0.02, 0.35, 0.0), (0.2, 0.1, 0.0), (0.05, 1.3, 0.61), (-0.01, 0.05, 0.2)]:
        model = beregi(caster_length=l, towing_speed=v, yaw_damping=bt)
        got = model.characteristic_function(lam)
        want = seed_notes_d(lam, l, v, bt)
        assert np.allclose(got, want, rtol=1e-11, atol=1e-9 * K * A**3)
    # near lambda = 0 the code uses series (the formula's lambda^-2 is a removable singularity)
    model = beregi(caster_length=0.1, towing_speed=0.5)
    small = np.array([1e-4 + 2e-4j, -3e-3j, 1e-2])
    assert np.allclose(model.characteristic_function(small), seed_notes_d(small, 0.1, 0.5), rtol=1e-6)


def test_damped_characteristic_function_is_the_thesis_dimensionless_form():
    """Thesis (31)-(35) / review DDE in the thesis' units (time 2a/v, lambda -> L).

    K = V^2 L^2 + (1 + 2 D V L) [1 - (L-1)/(L^2 + 1/3) int_-1^0 (L - 1 - 2 th) e^(L th) d th].
    """
    pset = create_model("delayed_tyre", "takacs2005_tyre")
    p = pset.params
    a, c, th = p["contact_half_length"], p["tyre_stiffness"], p["yaw_inertia"]
    for big_l, big_v, rel_d in [(0.4, 0.1, 0.02), (1.5, 0.05, 0.06), (2.2, 0.17, 0.0)]:
        l = big_l * a
        alpha = math.sqrt(c / th * (2 * a**3 / 3 + 2 * a * l * l))
        v = big_v * 2 * a * alpha
        model = pset.with_params(caster_length=l, towing_speed=v, tyre_damping=2 * rel_d * c / alpha)
        lam_dimless = np.array([0.3 + 2.0j, -1.0 + 7.5j, 2.0 - 0.5j])
        theta = np.linspace(-1.0, 0.0, 20001)
        integral = np.trapezoid(
            (big_l - 1 - 2 * theta)[None, :] * np.exp(lam_dimless[:, None] * theta[None, :]), theta, axis=1
        )
        k_thesis = big_v**2 * lam_dimless**2 + (1 + 2 * rel_d * big_v * lam_dimless) * (
            1 - (big_l - 1) / (big_l**2 + 1 / 3) * integral
        )
        tau = 2 * a / v  # the thesis' time unit
        d = model.characteristic_function(lam_dimless / tau)
        k_code = d / (c * (2 * a**3 / 3 + 2 * a * l * l))
        assert np.allclose(k_code, k_thesis, rtol=1e-6)


def test_simulated_equations_linearise_to_d():
    """The rhs the simulator steps has eigenvalues that are roots of D, with and without options."""
    for over in [
        {},
        {"tyre_damping": 500.0},
        {"relaxation_length": 0.03},
        {"yaw_damping": 0.5, "tyre_damping": 300.0},
    ]:
        model = beregi(patch_nodes=32, **over)
        ev = sort_rightmost(np.linalg.eigvals(model.jacobian()))[:4]
        scale = np.abs(model._ja * ev**2)
        assert np.all(np.abs(model.characteristic_function(ev)) < 1e-8 * scale), over
        roots = model.characteristic_roots(4)
        assert np.allclose(roots, ev, rtol=1e-8)


def test_relaxation_length_option():
    """With sigma > 0 the leading edge obeys the review's relaxation equation; sigma -> 0 is the brush."""
    model = beregi(relaxation_length=0.02, caster_length=0.05, towing_speed=0.4)
    x = model.initial_state(caster_angle=0.1, caster_rate=0.7)
    x[2] = 3e-3  # leading-edge deformation q(a)
    rate = model.rhs(x)[2]
    v, l, a = 0.4, 0.05, A
    assert rate == pytest.approx(
        v * math.sin(0.1) + (l - a) * 0.7 - (3e-3 / 0.02) * (v * math.cos(0.1) - 3e-3 * 0.7)
    )
    brush = beregi(caster_length=0.05, towing_speed=0.4).characteristic_roots(2)
    near = beregi(caster_length=0.05, towing_speed=0.4, relaxation_length=1e-6).characteristic_roots(2)
    assert np.allclose(near, brush, rtol=1e-4)


# --------------------------------------------------------------------------- roots and Hopf boundaries
def test_hopf_boundaries_from_roots_match_56_and_re_d():
    """Bisect the speed where the rightmost root crosses; compare with (56) and Re D(i w) = 0."""
    alphas = np.array([4.0737, 8.0244, 5.3785, 7.0782])  # l near 0.02 and 0.2, both senses of crossing
    l, v_cr, omega = hb.hopf_curve(alphas, A, K, mass=M, cg_inertia=JC)
    lo, hi = 0.97 * v_cr, 1.03 * v_cr
    sign_lo = np.sign(beregi(caster_length=l, towing_speed=lo).characteristic_roots(2)[:, 0].real)
    sign_hi = np.sign(beregi(caster_length=l, towing_speed=hi).characteristic_roots(2)[:, 0].real)
    assert np.all(sign_lo * sign_hi < 0), "no sign change of the rightmost real part in the bracket"
    for _ in range(24):
        mid = 0.5 * (lo + hi)
        s = np.sign(beregi(caster_length=l, towing_speed=mid).characteristic_roots(2)[:, 0].real)
        lo, hi = np.where(s == sign_lo, mid, lo), np.where(s == sign_lo, hi, mid)
    v_found = 0.5 * (lo + hi)
    roots = beregi(caster_length=l, towing_speed=v_found).characteristic_roots(2)[:, 0]
    omega_found = np.abs(roots.imag)
    assert np.allclose(v_found, v_cr, rtol=1e-4)
    assert np.allclose(omega_found, omega, rtol=1e-4)
    alpha_found = 2 * A * omega_found / v_found
    assert np.allclose(hb.caster_length_on_boundary(alpha_found, A), l, rtol=1e-4)


def test_derived_critical_speed_solves_d_and_printed_55_does_not():
    alphas = np.linspace(0.5, 40.0, 400)
    l, v, omega = hb.hopf_curve(alphas, A, K, mass=M, cg_inertia=JC)
    ok = np.isfinite(v)
    ja = JC + M * l[ok] ** 2
    d = seed_notes_d(1j * omega[ok], l[ok], v[ok])
    assert np.max(np.abs(d) / (ja * omega[ok] ** 2)) < 1e-10
    v55 = hb.printed_critical_speed_55(alphas[ok], A, K, ja)
    assert np.nanmax(np.abs(v55 / v[ok] - 1)) > 0.3  # seed-notes: (55) is off by up to several x


def test_long_casters_approach_asymptotes_103():
    v_n = [hb.asymptotic_speed(n, A, K, M) for n in (1, 2, 3)]
    assert v_n[0] == pytest.approx(0.7710, abs=1e-4)
    speeds = np.linspace(0.2, 0.9, 351)
    widths = []
    for l in (1.0, 5.0):
        unstable = beregi(caster_length=l, towing_speed=speeds).characteristic_roots(2)[:, 0].real > 0
        edges = np.flatnonzero(np.diff(unstable.astype(int)))
        ranges = [(speeds[i + 1], speeds[j]) for i, j in zip(edges[::2], edges[1::2], strict=True)]
        row = []
        for target in v_n:
            hit = [r for r in ranges if r[0] <= target <= r[1]]
            assert len(hit) == 1, (l, target, ranges)
            row.append(hit[0][1] - hit[0][0])
        widths.append(row)
    assert all(w5 < w1 for w1, w5 in zip(*widths, strict=True))  # the ranges shrink onto V_n as l grows


def test_equal_caster_and_half_length_is_a_hopf_line():
    speeds = np.array([0.05, 0.3, 1.0, 3.0])
    roots = beregi(caster_length=A, towing_speed=speeds).characteristic_roots(4)
    assert np.all(np.abs(roots[:, 0].real) < 1e-9)
    assert np.allclose(np.abs(roots[:, 0].imag), 15.41, atol=0.005)
    assert np.all(np.isnan(roots[:, 2]))  # the delay term vanishes: D has only these two roots
    assert hb.equal_length_frequency(A, K, JC + M * A * A) == pytest.approx(15.41, abs=0.005)


def growth_and_frequency(t, y):
    peaks = np.flatnonzero((y[1:-1] > y[:-2]) & (y[1:-1] >= y[2:])) + 1
    rate = np.polyfit(t[peaks], np.log(y[peaks]), 1)[0]
    return rate, 2 * math.pi * (len(peaks) - 1) / (t[peaks[-1]] - t[peaks[0]])


@pytest.mark.parametrize("l, v, duration", [(0.02, 0.35, 4.0), (0.05, 0.8, 4.0)])
def test_small_amplitude_simulation_grows_at_the_rightmost_root(l, v, duration):
    model = beregi(caster_length=l, towing_speed=v)  # full nonlinear kinematics
    root = model.characteristic_roots(2)[0]
    tr = simulate(model, model.initial_state(caster_angle=1e-4), duration)
    keep = tr.t > 0.5
    rate, omega = growth_and_frequency(tr.t[keep], tr.x[keep, 0])
    assert rate == pytest.approx(root.real, rel=0.02)
    assert omega == pytest.approx(abs(root.imag), rel=0.02)


# --------------------------------------------------------------------------- thesis ch. 3
def test_thesis_parameter_set_natural_frequency():
    p = create_model("delayed_tyre", "takacs2005_tyre").params
    a, l = p["contact_half_length"], p["caster_length"]
    alpha = math.sqrt(p["tyre_stiffness"] / p["yaw_inertia"] * (2 * a**3 / 3 + 2 * a * l * l))
    # thesis: 11.93 1/s = 1.899 Hz; the rounded printed inputs give 1.875 Hz (see the yaml notes)
    assert alpha / (2 * math.pi) == pytest.approx(1.899, rel=0.015)
    assert p["tyre_damping"] * alpha / (2 * p["tyre_stiffness"]) == pytest.approx(0.02, rel=1e-3)


def thesis_map_model(rel_d, big_v, big_l):
    pset = create_model("delayed_tyre", "takacs2005_tyre")
    p = pset.params
    a, c, th = p["contact_half_length"], p["tyre_stiffness"], p["yaw_inertia"]
    l = big_l * a
    alpha = np.sqrt(c / th * (2 * a**3 / 3 + 2 * a * l * l))
    return pset.with_params(
        caster_length=l, towing_speed=big_v * 2 * a * alpha, tyre_damping=2 * rel_d * c / alpha
    )


def test_tyre_damping_shrinks_the_unstable_region_as_thesis_fig7():
    big_v, big_l = np.meshgrid(np.linspace(0.02, 0.2, 19), np.linspace(0.1, 2.5, 25))
    previous, fractions = None, []
    for rel_d in (0.0, 0.02, 0.04, 0.06):
        unstable = thesis_map_model(rel_d, big_v, big_l).characteristic_roots(2)[..., 0].real > 0
        fractions.append(unstable.mean())
        if previous is not None:
            assert not np.any(unstable & ~previous)  # the unstable set only loses points
        previous = unstable
    assert all(f1 > f2 for f1, f2 in zip(fractions[:-1], fractions[1:], strict=True)), fractions
    assert fractions[0] > 0.4 and fractions[-1] < 0.15


def test_thesis_double_hopf_frequencies():
    """Thesis 3.2.4, Fig 11 (D = 0.02): two boundaries cross with omega/alpha = 0.47426 and 1.06520."""

    def equations(z):
        big_v, big_l, r1, r2 = z
        model = thesis_map_model(0.02, np.float64(big_v), np.float64(big_l))
        p = model.params
        a = p["contact_half_length"]
        alpha = math.sqrt(
            p["tyre_stiffness"] / p["yaw_inertia"] * (2 * a**3 / 3 + 2 * a * p["caster_length"] ** 2)
        )
        d = model.characteristic_function(1j * alpha * np.array([r1, r2])) / (p["yaw_inertia"] * alpha**2)
        return [d[0].real, d[0].imag, d[1].real, d[1].imag]

    big_v, big_l, r1, r2 = fsolve(equations, [0.12, 0.3, 0.474, 1.065], xtol=1e-12)
    assert max(abs(e) for e in equations([big_v, big_l, r1, r2])) < 1e-9
    assert r1 == pytest.approx(0.47426, rel=5e-3)
    assert r2 == pytest.approx(1.06520, rel=5e-3)
    roots = thesis_map_model(0.02, np.float64(big_v), np.float64(big_l)).characteristic_roots(6)
    assert np.all(np.abs(roots[:4].real) < 1e-6) and roots[4].real < -1e-3  # a genuine boundary crossing


# --------------------------------------------------------------------------- simulation
def test_ten_second_trajectory_converges():
    runs = []
    for nodes, dt in [(16, 2e-3), (32, 1e-3)]:
        model = beregi(caster_length=0.1, towing_speed=0.5, patch_nodes=nodes)
        tr = simulate(
            model, model.initial_state(caster_angle=0.05), 10.0, dt, record_every=int(round(2e-3 / dt))
        )
        runs.append((steady_amplitude(tr.x[:, 0], 0.2), dominant_frequency(tr.t, tr.x[:, 0])))
    (amp1, f1), (amp2, f2) = runs
    assert amp1 > 0.05
    assert amp1 == pytest.approx(amp2, rel=0.01)
    assert f1 == pytest.approx(f2, rel=0.01)


def test_ensemble_steps_like_single_systems():
    params = {
        "caster_length": np.array([0.02, 0.1, 0.3]),
        "towing_speed": np.array([0.35, 0.5, 0.2]),
        "nonlinear_kinematics": np.array([1.0, 0.0, 1.0]),
        "tyre_damping": np.array([0.0, 400.0, 100.0]),
    }
    ens = beregi(**params)
    x = ens.initial_state(caster_angle=0.05)
    singles = [beregi(**{k: float(v[i]) for k, v in params.items()}) for i in range(3)]
    xs = [s.initial_state(caster_angle=0.05) for s in singles]
    for _ in range(150):
        x = ens.step(x, 2e-3, np.array([0.0, 0.1, -0.1]))
        xs = [s.step(xi, 2e-3, tq) for s, xi, tq in zip(singles, xs, (0.0, 0.1, -0.1), strict=True)]
    assert np.allclose(x, np.stack(xs), rtol=1e-12, atol=1e-15)
    assert np.allclose(
        ens.rhs(x), np.stack([s.rhs(xi) for s, xi in zip(singles, xs, strict=True)]), rtol=1e-12, atol=1e-12
    )


def test_yaw_torque_enters_the_yaw_equation():
    model = beregi()
    x = model.initial_state()
    assert model.rhs(x, 0.5)[1] == pytest.approx(0.5 / (JC + M * 0.02**2))


def test_linearised_kinematics_option():
    lin, nonlin = beregi(nonlinear_kinematics=0), beregi(nonlinear_kinematics=1)
    small = nonlin.initial_state(caster_angle=1e-6, caster_rate=1e-5)
    assert np.allclose(lin.rhs(small), nonlin.rhs(small), rtol=1e-6, atol=1e-14)
    big = nonlin.initial_state(caster_angle=0.5, caster_rate=2.0)
    assert not np.allclose(lin.rhs(big), nonlin.rhs(big), rtol=1e-3)
    assert np.allclose(lin.characteristic_roots(2), nonlin.characteristic_roots(2))


def test_yaw_inertia_given_or_from_mass():
    derived = beregi(caster_length=0.2)
    assert float(derived.yaw_inertia_value()) == pytest.approx(JC + M * 0.2**2)
    assert float(beregi(caster_length=0.2, cg_ratio=0.5).yaw_inertia_value()) == pytest.approx(
        JC + M * 0.1**2
    )
    assert float(beregi(caster_length=0.2, yaw_inertia=0.5).yaw_inertia_value()) == 0.5


def test_outputs_and_validity():
    model = beregi()
    x = model.mode_state(0.01)
    out = model.output_values(x)
    assert out["tyre_torque"] == pytest.approx(out["aligning_moment"] - 0.02 * out["lateral_force"])
    assert out["relaxation_delay"] == pytest.approx(2 * A / 0.35)
    assert model.validity(x)[0]
    bad = model.initial_state(caster_angle=1.6)
    ok, reason = model.validity(bad)
    assert not ok and "90 degrees" in reason


@pytest.mark.parametrize(
    "over, name",
    [
        ({"contact_half_length": -0.01}, "contact_half_length"),
        ({"towing_speed": 0.0}, "towing_speed"),
        ({"tyre_damping": -1.0}, "tyre_damping"),
        ({"nonlinear_kinematics": 0.5}, "nonlinear_kinematics"),
        ({"patch_nodes": 16.5}, "patch_nodes"),
        ({"yaw_inertia": 0.0, "mass": 0.0, "cg_inertia": 0.0}, "yaw_inertia"),
        ({"caster_length": float("nan")}, "caster_length"),
        ({"tire_stiffness": 1.0}, "tire_stiffness"),
    ],
)
def test_bad_parameters_name_the_parameter(over, name):
    with pytest.raises(ParameterError, match=name):
        DelayedTyre(over)
