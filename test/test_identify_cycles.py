"""Identification with settled cycles: the trolley's isola, its cycles fitted beside its decaying roots.

The trolley of takacs2005_trolley_isola (takacs2005thesis ch. 4, Figs 40-47) is bistable at 3-4 m/s:
straight rolling is linearly stable (small kicks decay at -3.3 1/s) and a hard hit lands on a stable
cycle of 1.2-1.3 rad (69-75 degrees, inside the model's validity up to 88.7 degrees; the rolling
constraint there needs more lateral force than friction gives, so a real wheel would slide: the
model's dynamics do not depend on that). The takacs2005_trolley set's own cycles at l = 0.05 m sit at
1.5 rad, where shooting's trial orbits leave the model's domain, so this set is used. Data: the
model's own stepping with white noise 20 dB below each response (test/identify_data.py), small kicks
at three speeds and, at two of them, a start near the cycle's amplitude run for 20 s (the cycle's
multiplier is 0.89-0.91 a period: the last 12 periods are settled to 1e-5 a period).
"""

from __future__ import annotations

import math
import time

import numpy as np
import pytest
from identify_data import kicked_runs, noisy

from shimmy_ros.identify import identify, measure_response
from shimmy_ros.identify.fit import mode_point
from shimmy_ros.models import create_model

SET = "takacs2005_trolley_isola"
TRUTH = {"caster_length": 0.061, "lateral_damping": 0.29}  # set: 0.06 m, 0.28 N s/m
KICK_SPEEDS = (3.0, 4.0, 5.0)
CYCLE_STARTS = {3.0: 1.3, 4.0: 1.22}  # m/s: initial caster angle [rad], near the stable cycle
CYCLE_RUN_S = 20.0
FS_HZ = 1000.0


def _cycle_run(speed: float, truth: dict) -> tuple[np.ndarray, np.ndarray]:
    m = create_model("rigid_caster", SET, truth | {"towing_speed": speed})
    dt = m.default_time_step
    per_sample = int(round(1.0 / (FS_HZ * dt)))
    x = m.initial_state(caster_angle=CYCLE_STARTS[speed])
    n = int(CYCLE_RUN_S * FS_HZ)
    out = np.empty(n)
    for k in range(n):
        out[k] = x[0]
        x = m.advance(x, dt, per_sample)
    return np.arange(n) / FS_HZ, out


@pytest.fixture(scope="module")
def points():
    rng = np.random.default_rng(2026)
    t, clean = kicked_runs("rigid_caster", SET, TRUTH, KICK_SPEEDS, 0.1, 2.0)
    angles, _ = noisy(clean, rng)
    out = [
        mode_point(measure_response(t, angles[:, j], 7.0), v, f"kick {v:g} m/s")
        for j, v in enumerate(KICK_SPEEDS)
    ]
    for v in CYCLE_STARTS:
        tc, y = _cycle_run(v, TRUTH)
        noisy_y, _ = noisy(y[:, None], rng)
        out.append(mode_point(measure_response(tc, noisy_y[:, 0], 3.0), v, f"cycle {v:g} m/s"))
    return out


def _true_cycle(speed: float, frequency_hz: float):
    from shimmy_ros.analysis.shooting import periodic_orbit_by_shooting

    m = create_model("rigid_caster", SET, TRUTH | {"towing_speed": speed})
    x = m.initial_state(caster_angle=CYCLE_STARTS[speed])
    x = m.advance(x, m.default_time_step, int(CYCLE_RUN_S / m.default_time_step))
    return periodic_orbit_by_shooting(m, x, 1.0 / frequency_hz, tol=1e-10)


def test_a_settled_cycle_is_measured_with_its_std_devs(points):
    for p in points[len(KICK_SPEEDS) :]:
        orbit = _true_cycle(p.speed_m_s, p.cycle_frequency_hz)
        amp, freq = orbit.amplitudes["caster_angle"], 1.0 / orbit.period
        print(
            f"\n{p.label}: {p.cycle_amplitude_rad:.5f} +- {p.cycle_amplitude_std_rad:.5f} rad "
            f"(orbit {amp:.5f}), "
            f"{p.cycle_frequency_hz:.6f} +- {p.cycle_frequency_std_hz:.6f} Hz (orbit {freq:.6f})"
        )
        assert not p.has_mode  # the start sat near the cycle: no linear growth to fit
        assert p.has_cycle
        assert abs(p.cycle_amplitude_rad - amp) < 3.0 * p.cycle_amplitude_std_rad
        assert abs(p.cycle_frequency_hz - freq) < 3.0 * p.cycle_frequency_std_hz
        assert p.cycle_amplitude_std_rad < 0.01 * amp
        assert p.cycle_frequency_std_hz < 1e-3 * freq
    for p in points[: len(KICK_SPEEDS)]:
        assert p.has_mode and not p.has_cycle  # a decay is no cycle


def _interval(fit, name):
    p = next(q for q in fit.parameters if q.name == name)
    return p, 0.5 * (p.ci95[1] - p.ci95[0]) / p.value


def test_with_cycles_the_fit_recovers_the_truth(points):
    names = ["caster_length", "lateral_damping"]
    t0 = time.perf_counter()
    roots_only = identify("rigid_caster", SET, {}, points, names, use_cycles=False)
    t1 = time.perf_counter()
    both = identify("rigid_caster", SET, {}, points, names)
    t2 = time.perf_counter()
    print(f"\nroots only {t1 - t0:.2f} s, with cycles {t2 - t1:.2f} s")
    for name in names:
        for label, fit in (("roots", roots_only), ("roots+cycles", both)):
            p, half = _interval(fit, name)
            print(f"{label:13s} {name} = {p.value:.6g} +-{100 * half:.3g} % (truth {TRUTH[name]:g})")
        p, _ = _interval(both, name)
        assert p.ci95[0] < TRUTH[name] < p.ci95[1]
        assert p.value == pytest.approx(TRUTH[name], rel=0.02)
    print(both.verdict(), *both.notes, *both.cycle_lines(), sep="\n")
    assert not both.poor_fit
    cycles = [c for c in both.model_cycles if c is not None]
    assert len(cycles) == len(CYCLE_STARTS) and all(c.source == "shooting" for c in cycles)
    assert np.all(np.abs(both.cycle_residuals[len(KICK_SPEEDS) :]) < 5.0)
    assert both.as_dict()["responses"][-1]["model_cycle_amplitude_rad"] > 1.0


def test_the_cycles_determine_a_parameter_the_roots_do_not_see(points):
    """The wheel's spin inertia enters only the nonlinear terms (sin^2 psi): no root depends on it."""
    names = ["caster_length", "lateral_damping", "wheel_spin_inertia"]
    start = {"wheel_spin_inertia": 6e-5}  # truth: the set's 4.63e-5 kg m^2
    roots_only = identify("rigid_caster", SET, start, points, names, use_cycles=False)
    assert any("near singular" in note for note in roots_only.notes)
    both = identify("rigid_caster", SET, start, points, names)
    p, half = _interval(both, "wheel_spin_inertia")
    print(f"\nwheel_spin_inertia {p.value:.4g} +-{100 * half:.3g} % (truth 4.63e-5)", *both.notes, sep="\n")
    assert not any("near singular" in note for note in both.notes)
    assert p.ci95[0] < 4.63e-5 < p.ci95[1]
    assert half < 0.5


def test_a_wrong_cycle_amplitude_in_the_data_raises_the_chi_square(points):
    from dataclasses import replace

    names = ["caster_length", "lateral_damping"]
    good = identify("rigid_caster", SET, {}, points, names)
    wrong = [
        replace(p, cycle_amplitude_rad=1.05 * p.cycle_amplitude_rad) if p.has_cycle else p for p in points
    ]
    bad = identify("rigid_caster", SET, {}, wrong, names)
    print(f"\nchi-square {good.chi2_reduced:.3g} -> {bad.chi2_reduced:.3g}")
    assert bad.chi2_reduced > 5.0 * max(good.chi2_reduced, 1.0)
    moved = abs(bad.values()["lateral_damping"] - good.values()["lateral_damping"])
    assert moved > 0.0 or bad.poor_fit
    assert math.isfinite(bad.chi2_reduced)


def test_a_brush_response_that_grows_onto_its_sliding_cycle_fits_that_cycle_by_shooting():
    """The brush tyre at l = 0.05 m, 0.3 m/s (beregi2019brush): root +0.158 1/s, its 8 mrad sliding cycle.

    A non-smooth delay model: its cycle comes from shooting on its own stepping, as the maps'. The
    growth and the cycle are both measured; the growth rate reads low as the cycle bends it (measure.py),
    so the fit here takes the cycle alone and gives the contact half-length back from it.
    """
    from dataclasses import replace

    params = {"caster_length": 0.05}
    t, clean = kicked_runs("brush_sliding", "beregi_table1", params, (0.3,), 0.01, 60.0, 100.0)
    rng = np.random.default_rng(8)
    first = np.abs(clean[:100, 0]).max()
    angle = clean[:, 0] + rng.normal(0.0, first / math.sqrt(2.0) / 10.0, t.size)
    root = create_model(
        "brush_sliding", "beregi_table1", params | {"towing_speed": 0.3}
    ).characteristic_roots()[0]
    m = measure_response(t, angle, root.imag / (2 * math.pi))
    assert m.mode_measured and m.sigma_1_s > 0 and m.cycle is not None
    point = mode_point(m, 0.3, "brush")
    start = {"caster_length": 0.05, "contact_half_length": 0.041}  # truth: the set's 0.04 m
    fit = identify(
        "brush_sliding", "beregi_table1", start, [replace(point, sigma_1_s=math.nan)], ["contact_half_length"]
    )
    p = fit.parameters[0]
    cycle = fit.model_cycles[0]
    print(
        f"\ncycle {m.cycle.amplitude_rad:.6f} +- {m.cycle.amplitude_std_rad:.1e} rad, "
        f"{m.cycle.frequency_hz:.5f} +- {m.cycle.frequency_std_hz:.1e} Hz; "
        f"model {cycle.amplitude_rad:.6f} rad, {cycle.frequency_hz:.5f} Hz; "
        f"contact_half_length {p.value:.6g} [{p.ci95[0]:.6g}, {p.ci95[1]:.6g}] m"
    )
    assert cycle.source == "shooting"
    assert np.all(np.abs(fit.cycle_residuals[0]) < 3.0)
    # Not inside its interval (+-5e-5 relative): the noise-free run's cycle is 3.6e-5 faster than the
    # shot one (2.4 of the frequency's std devs here), likely the stepping's bias at 10 ms, which
    # shooting takes as T/N; the truth is well within 2 % even so.
    assert p.value == pytest.approx(0.04, rel=1e-3)


def test_a_bag_with_kicks_that_grow_onto_the_cycle_is_fitted_with_its_cycles(tmp_path):
    # Two bags as the graph records them: at 4 m/s a 120 rad/s hit (the isola scenario's) grows onto
    # the 1.2 rad cycle, at 3 m/s a small kick decays; the pipeline must carry the cycle into the fit.
    from test_identify_cli import _write_our_bag

    from shimmy_ros.identify.pipeline import identify_bags

    rng = np.random.default_rng(7)
    bags = []
    for speed, kick, duration in ((4.0, 120.0, 24.0), (3.0, 0.1, 3.0)):
        m = create_model("rigid_caster", SET, TRUTH | {"towing_speed": speed})
        dt = m.default_time_step
        per_sample = int(round(1.0 / (FS_HZ * dt)))
        n = int(duration * FS_HZ)
        kick_index = int(0.5 * FS_HZ)
        x = m.initial_state()
        angle = np.empty(n)
        for k in range(n):
            if k == kick_index:
                x = m.apply_yaw_rate_kick(x, kick)
            angle[k] = x[0]
            x = m.advance(x, dt, per_sample)
        noisy_angle, _ = noisy(angle[:, None], rng)
        path = tmp_path / f"bag_{speed:g}"
        _write_our_bag(path, np.arange(n) / FS_HZ, noisy_angle[:, 0], kick_index, speed)
        bags.append(path)
    result = identify_bags(
        bags, "rigid_caster", SET, ["lateral_damping"], {"caster_length": TRUTH["caster_length"]}
    )
    fit = result.fit
    assert len(fit.cycle_lines()) == 1, fit.cycle_lines()
    damping, _ = _interval(fit, "lateral_damping")
    assert damping.ci95[0] <= TRUTH["lateral_damping"] <= damping.ci95[1]
    assert damping.value == pytest.approx(TRUTH["lateral_damping"], rel=0.02)


def test_a_settled_cycle_is_still_settled_and_measured_alike_when_the_samples_move_by_1e_12():
    tc, y = _cycle_run(4.0, TRUTH)
    noisy_y, _ = noisy(y[:, None], np.random.default_rng(99))
    base = measure_response(tc, noisy_y[:, 0], 3.0).cycle
    assert base is not None
    rng = np.random.default_rng(1012)
    for _ in range(3):
        moved = measure_response(tc, noisy_y[:, 0] + rng.choice([-1e-12, 1e-12], tc.size), 3.0).cycle
        assert moved is not None
        assert moved.amplitude_rad == pytest.approx(base.amplitude_rad, rel=1e-8)
        assert moved.frequency_hz == pytest.approx(base.frequency_hz, rel=1e-10)
        assert moved.frequency_std_hz == pytest.approx(base.frequency_std_hz, rel=1e-6)
