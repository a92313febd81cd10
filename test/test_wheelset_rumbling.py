"""Wheelset rumbling model against ice_rumbling (eigenvalues, spectrum, Figs 9-10)."""

import numpy as np
import pytest
from scipy.linalg import expm

from shimmy_ros.integrate.fixed_step import simulate
from shimmy_ros.models import ParameterError, create_model, get_parameter_set
from shimmy_ros.models.wheelset_rumbling import (
    CALIBRATED,
    PAPER_LAMBDA_ANTI_PHASE,
    PAPER_LAMBDA_IN_PHASE,
    WheelsetRumbling,
    calibrate_to_paper,
    harmonic_amplitude_name,
    harmonic_phase_name,
    hertz_contact_stiffness,
)

NAME = "wheelset_rumbling"
V_MEASURED = 72.22  # m/s, the measured ICE run (260 km/h)
LAMBDA_4 = complex(-44.7, 630.5)  # 1/s, Fig 7 (in phase)
LAMBDA_5 = complex(-62.8, 719.0)  # 1/s, Fig 8 (anti-phase)


def stiff(**overrides):
    return create_model(NAME, "ice_stiff_track", overrides)


def soft(**overrides):
    return create_model(NAME, "ice_soft_track", overrides)


def hz(root):
    return np.asarray(root).imag / (2 * np.pi)


def fit_sine(t, y, omega):
    """Least-squares amplitude (complex, Re X e^{j omega t}) of y at the known angular frequency omega."""
    basis = np.column_stack([np.cos(omega * t), -np.sin(omega * t), np.ones_like(t)])
    c, *_ = np.linalg.lstsq(basis, y, rcond=None)
    return complex(c[0], c[1])


# ------------------------------------------------------------------ eigenvalues (Figs 6-9)
def test_stiff_track_roots_equal_paper_lambda_4_and_lambda_5():
    assert PAPER_LAMBDA_IN_PHASE == LAMBDA_4 and PAPER_LAMBDA_ANTI_PHASE == LAMBDA_5
    model = stiff()
    lam_in, lam_anti = model.vertical_mode_roots()
    for got, want in ((lam_in, LAMBDA_4), (lam_anti, LAMBDA_5)):
        assert abs(got - want) <= 1e-3 * abs(want)
        assert abs(got.real - want.real) <= 1e-3 * abs(want.real)  # damping to 0.1 % as well
    roots = model.characteristic_roots()
    assert roots.shape == (9,)
    # Rightmost first: the two vertical modes lead, every other root (P1 pairs, fast node) is far left.
    np.testing.assert_allclose(roots[:4], [lam_in, np.conj(lam_in), lam_anti, np.conj(lam_anti)], rtol=1e-12)
    assert np.all(roots[4:].real < -1000.0)


def test_analytic_roots_equal_numerical_jacobian_of_rhs_plus_two_neutral_roots():
    model = stiff()
    numeric = np.linalg.eigvals(model.jacobian(eps=1e-9))
    neutral = np.sort(np.abs(numeric))[:2]
    assert np.all(neutral < 1e-6)  # wheel angle and track position
    kept = numeric[np.argsort(np.abs(numeric))[2:]]
    analytic = model.characteristic_roots()
    for root in analytic:
        assert np.min(np.abs(kept - root)) <= 1e-6 * abs(root)


def test_rhs_obeys_newton_for_wheelset_and_rails_with_the_output_forces():
    """Assembled matrices vs the force outputs: M a = -sum F, J theta'' = -sum b F, rail balance."""
    model = stiff(sleeper_excitation_amplitude=3e-6, wheel_harmonic_2_amplitude_right=4e-6)
    rng = np.random.default_rng(1)
    x = (
        rng.normal(size=(6, model.state_size))
        * np.r_[[1e-5] * 2, [1e-2] * 2, [1e-5] * 2, [1e-2] * 2, 1e-6, 3, 2]
    )
    dx = model.rhs(x)
    out = model.output_values(x)
    p = model.p
    fb_l, fb_r = out["bogie_force_left"], out["bogie_force_right"]
    fc_l = out["contact_force_left"] - p["static_wheel_load"]
    fc_r = out["contact_force_right"] - p["static_wheel_load"]
    b0, bp = p["contact_half_distance"], p["primary_half_distance"]
    bounce = 0.5 * (dx[:, 2] + dx[:, 3])
    roll = 0.5 * (dx[:, 2] - dx[:, 3]) / b0
    np.testing.assert_allclose(p["wheelset_mass"] * bounce, -(fb_l + fb_r + fc_l + fc_r), rtol=1e-9)
    np.testing.assert_allclose(
        p["wheelset_roll_inertia"] * roll, -(bp * (fb_l - fb_r) + b0 * (fc_l - fc_r)), rtol=1e-9
    )
    kt, ct, mt = model._kt, model._ct, model._mt
    np.testing.assert_allclose(mt * dx[:, 6], fc_l - kt * x[:, 4] - ct * x[:, 6], rtol=1e-9)
    np.testing.assert_allclose(mt * dx[:, 7], fc_r - kt * x[:, 5] - ct * x[:, 7], rtol=1e-9)
    np.testing.assert_allclose(dx[:, 9], V_MEASURED / 0.46)
    np.testing.assert_allclose(dx[:, 10], V_MEASURED)


def test_soft_track_modes_lie_close_together_near_70_hz_and_move_apart_with_stiffness():
    """Fig 9 text: soft track -> vertical modes close together, about 70 Hz; stiff -> apart, about 110 Hz."""
    f_in_soft, f_anti_soft = hz(soft().vertical_mode_roots())
    f_in_stiff, f_anti_stiff = hz(stiff().vertical_mode_roots())
    assert 63.0 < f_in_soft < f_anti_soft < 77.0  # "about 70 Hz" (model: 66.3 and 71.2 Hz)
    assert f_anti_soft - f_in_soft < 0.5 * (f_anti_stiff - f_in_stiff)  # 4.9 Hz vs 14.1 Hz
    assert 100.0 < 0.5 * (f_in_stiff + f_anti_stiff) < 120.0  # "about 110 Hz"
    # Sweep k_rw and b_rw together (as Fig 9 does) from the soft to the stiff values: monotone trend.
    base = get_parameter_set("ice_stiff_track").parameters
    factor = np.geomspace(0.2, 1.0, 9)
    sweep = stiff(
        track_foundation_stiffness=base["track_foundation_stiffness"] * factor,
        track_foundation_damping=base["track_foundation_damping"] * factor,
    )
    f_in, f_anti = hz(sweep.vertical_mode_roots())
    assert np.all(np.diff(f_in) > 0) and np.all(np.diff(f_anti) > 0)
    assert np.all(np.diff(f_anti - f_in) > 0)


# ------------------------------------------------------------------ parameter derivations
def test_hertz_stiffness_of_the_parameter_sets_and_the_circular_limit():
    e_star = 210e9 / (2 * (1 - 0.3**2))
    a = (3 * 60e3 * 0.46 / (4 * e_star)) ** (1 / 3)  # sphere-like contact, R' = 0.46 m
    circ = hertz_contact_stiffness(60e3, 0.46, 0.46)
    assert circ["approach"] == pytest.approx(a * a / 0.46, rel=1e-9)
    assert circ["a"] == pytest.approx(circ["b"], rel=1e-6)
    ice = hertz_contact_stiffness(60e3, 0.46, 0.30)
    for name in ("ice_stiff_track", "ice_soft_track"):
        assert get_parameter_set(name).parameters["hertz_contact_stiffness"] == pytest.approx(
            ice["stiffness"], rel=1e-3
        )
    assert ice["a"] > ice["b"]  # ellipse long along the rolling direction (smaller curvature)


def test_calibration_reproduces_the_stiff_track_values():
    given = get_parameter_set("ice_stiff_track").parameters
    start = dict(zip(CALIBRATED, (2.0, 0.5, 0.6, 1.8), strict=True))  # start far from the solution
    fixed = {k: v * start.get(k, 1.0) for k, v in given.items()}
    solved = calibrate_to_paper(fixed)
    for name in CALIBRATED:
        assert solved[name] == pytest.approx(given[name], rel=1e-5), name


# ------------------------------------------------------------------ time response and spectrum
def test_simulated_bogie_force_spectrum_has_wheel_harmonics_and_sleeper_peak():
    """72.22 m/s, R = 0.46 m: peaks at k * 24.99 Hz (k = 1..5) and, with sleepers, at 120.4 Hz."""
    amps = {1: 6e-6, 2: 3e-6, 3: 2e-6, 4: 2e-6, 5: 4e-6}
    over = {harmonic_amplitude_name(n, "left"): a for n, a in amps.items()}
    over.update({harmonic_phase_name(n, "left"): 0.7 * n for n in amps})
    over[harmonic_amplitude_name(5, "right")] = 1e-6
    over["sleeper_excitation_amplitude"] = np.array([0.0, 2e-6])  # ensemble: sleepers off / on
    model = stiff(**over)
    f_rot = model.excitation_frequencies()
    assert f_rot["wheel_rotation"][0] == pytest.approx(24.99, abs=0.005)
    assert f_rot["sleeper_passing"][0] == pytest.approx(120.4, abs=0.05)
    settle, record, every = 0.3, 1.6, 4
    traj = simulate(model, model.initial_state(), settle + record, record_every=every)
    assert traj.stopped_reason == ""
    keep = traj.t >= settle
    force = model.output_values(traj.x[keep])["bogie_force_left"]  # (n, 2)
    dt = traj.t[1] - traj.t[0]
    window = np.hanning(force.shape[0])[:, None]
    spec = np.abs(np.fft.rfft((force - force.mean(0)) * window, axis=0))
    freqs = np.fft.rfftfreq(force.shape[0], dt)
    band = (freqs > 10) & (freqs < 140)
    expected_wheel = 24.99 * np.arange(1, 6)
    for member, expected in ((0, expected_wheel), (1, np.sort(np.r_[expected_wheel, 120.37]))):
        s = spec[:, member]
        is_peak = band[1:-1] & (s[1:-1] > s[:-2]) & (s[1:-1] > s[2:]) & (s[1:-1] > 1e-3 * s[band].max())
        idx = np.nonzero(is_peak)[0] + 1
        # parabolic interpolation of log magnitude for the peak frequency
        lo, mid, hi = np.log(s[idx - 1]), np.log(s[idx]), np.log(s[idx + 1])
        peaks = freqs[idx] + 0.5 * (lo - hi) / (lo - 2 * mid + hi) * (freqs[1] - freqs[0])
        assert peaks.size == expected.size, peaks
        np.testing.assert_allclose(peaks, expected, atol=0.1)


def test_frequency_response_matches_time_simulation():
    """Steady forced response = simulated steady state (20 um fifth harmonic, stiff track, 60 m/s)."""
    model = stiff(towing_speed=60.0)
    omega = 5 * 60.0 / 0.46
    traj = simulate(model, model.initial_state(), 0.45, record_every=2)
    keep = traj.t >= 0.3
    out = model.output_values(traj.x[keep])
    frf = model.forced_response(5.0)
    for key in ("bogie_force_left", "bogie_force_right", "contact_force_left", "wheel_displacement_right"):
        sim = fit_sine(traj.t[keep], out[key], omega)
        assert abs(sim - frf[key]) <= 1e-2 * abs(frf[key]), key  # amplitude and phase to 1 %


def test_fig10_resonance_peaks_where_n_omega_meets_the_modes_and_stiff_peak_is_higher_and_wider():
    """Fig 10: 20 um cos(n phi) on wheel 1, F_b versus a continuous order n; curve 5 (stiff) vs 1 (soft)."""
    order = np.linspace(1.5, 7.0, 2201)
    omega_rot = V_MEASURED / 0.46
    result = {}
    for label, model in (("stiff", stiff()), ("soft", soft())):
        amp = np.abs(model.forced_response(order, amplitude=20e-6)["bogie_force_left"])
        i = np.argmax(amp)
        band = order[amp >= amp[i] / np.sqrt(2)]
        lam_in, lam_anti = model.vertical_mode_roots()
        n_in, n_anti = abs(lam_in) / omega_rot, abs(lam_anti) / omega_rot
        assert 0.97 * n_in <= order[i] <= 1.03 * n_anti, label  # peak where n Omega meets the modes
        result[label] = (amp[i], band.max() - band.min())
    # "The peak for the stiff track is higher and wider than the peak of the soft track."
    assert result["stiff"][0] > 1.1 * result["soft"][0]  # 353 N vs 299 N
    assert result["stiff"][1] > 1.5 * result["soft"][1]  # half-power widths 1.40 vs 0.60 orders
    # Versus speed for the fifth harmonic (vectorised over speeds): the paper's 60-70 m/s band.
    speeds = np.linspace(30.0, 100.0, 1401)
    amp = np.abs(stiff().forced_response(5.0, speed=speeds)["bogie_force_left"])
    v_peak = speeds[np.argmax(amp)]
    lam_in, lam_anti = stiff().vertical_mode_roots()
    assert 0.97 * abs(lam_in) <= 5 * v_peak / 0.46 <= 1.03 * abs(lam_anti)
    assert 55.0 < v_peak < 70.0
    # Vectorised over speed and order at once.
    grid = stiff().forced_response(np.array([4.0, 5.0, 6.0])[:, None], speed=speeds[None, :])
    np.testing.assert_allclose(np.abs(grid["bogie_force_left"][1]), amp, rtol=1e-12)


def test_contact_loss_stops_the_run_with_a_reason():
    model = stiff(**{harmonic_amplitude_name(4, "left"): 2e-4, harmonic_amplitude_name(5, "left"): 0.0})
    traj = simulate(model, model.initial_state(), 0.2, record_every=10)
    assert "lost contact" in traj.stopped_reason


# ------------------------------------------------------------------ interface properties
def test_bad_parameters_are_rejected_naming_the_parameter():
    with pytest.raises(ParameterError, match="wheel_radius"):
        stiff(wheel_radius=0.0)
    with pytest.raises(ParameterError, match="wheel_harmonic_3_amplitude_right"):
        stiff(wheel_harmonic_3_amplitude_right=-1e-6)
    with pytest.raises(ParameterError, match="track_foundation_stiffness"):
        stiff(track_foundation_stiffness=float("nan"))
    with pytest.raises(ParameterError, match="wheel_harmonic_11_amplitude_left"):
        stiff(wheel_harmonic_11_amplitude_left=1e-6)
    with pytest.raises(ParameterError, match="towing_speed"):
        stiff(towing_speed=-1.0)
    with pytest.raises(ParameterError, match="excitation"):
        stiff().forced_response(5.0, excitation="front")


def test_ensemble_stepping_equals_one_by_one_stepping():
    base = get_parameter_set("ice_stiff_track").parameters
    speeds = np.array([50.0, 72.22, 90.0])
    krw = base["track_foundation_stiffness"] * np.array([1.0, 0.2, 0.5])
    amp4 = np.array([0.0, 5e-6, 1e-5])
    ens = stiff(towing_speed=speeds, track_foundation_stiffness=krw, wheel_harmonic_4_amplitude_right=amp4)
    x0 = ens.initial_state(wheel_displacement_left=1e-5)
    x = x0.copy()
    for _ in range(300):
        x = ens.step(x, 5e-5)
    for k in range(3):
        single = stiff(
            towing_speed=speeds[k],
            track_foundation_stiffness=krw[k],
            wheel_harmonic_4_amplitude_right=amp4[k],
        )
        y = x0[k].copy()
        for _ in range(300):
            y = single.step(y, 5e-5)
        np.testing.assert_allclose(x[k], y, rtol=1e-12, atol=1e-18)
    assert ens.characteristic_roots().shape == (3, 9)


def test_rk4_converges_with_fourth_order_and_default_step_is_accurate():
    model = stiff(towing_speed=60.0, sleeper_excitation_amplitude=2e-6)
    x0 = model.initial_state(wheel_displacement_left=2e-5, rail_velocity_right=1e-3)
    duration = 0.02

    def run(dt):
        x = x0.copy()
        for _ in range(int(round(duration / dt))):
            x = model.step(x, dt)
        return x[:9]

    ref = run(6.25e-6)
    err = [np.max(np.abs(run(dt) - ref)) for dt in (1e-4, 5e-5, 2.5e-5)]
    orders = np.log2(np.array(err[:-1]) / np.array(err[1:]))
    assert np.all((orders > 3.6) & (orders < 4.4)), orders
    # Unforced: against the exact solution expm(A t) x0 at the default step.
    free = stiff(**{harmonic_amplitude_name(5, "left"): 0.0})
    x = x0.copy()
    steps = int(round(duration / free.default_time_step))
    for _ in range(steps):
        x = free.step(x, free.default_time_step)
    exact = expm(free.jacobian() * duration) @ x0
    assert np.max(np.abs(x[:9] - exact[:9])) <= 1e-6 * np.max(np.abs(x0))


def test_parameter_set_and_overrides_build_the_documented_excitation():
    model = stiff(**{harmonic_amplitude_name(3, "right"): 7e-6, harmonic_phase_name(3, "right"): 0.5})
    el, er = model.rim_heights(np.array([0.0, 0.3]), np.zeros(2))
    np.testing.assert_allclose(el, 20e-6 * np.cos(5 * np.array([0.0, 0.3])))
    np.testing.assert_allclose(er, 7e-6 * np.cos(3 * np.array([0.0, 0.3]) + 0.5))
    assert isinstance(model, WheelsetRumbling)
    x = model.initial_state(wheel_rotation_angle=0.3)
    np.testing.assert_array_equal(model.rhs(x, 50.0), model.rhs(x))  # no king pin: yaw_torque ignored
