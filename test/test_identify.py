"""Identification with known truth: kicked runs of a model, 20 dB of noise, its parameters fitted back.

The runs are the model's own stepping (test/identify_data.py); the truths differ from the parameter
set's values the fit starts from. Each truth must lie inside its 95 % interval and within 2 % of the
fitted value; another model's responses must be flagged as a poor fit.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
import yaml
from identify_data import kicked_runs, noisy, record

from shimmy_ros.identify import (
    ModePoint,
    ResponseSettings,
    find_responses,
    identify,
    measure_response,
    measure_responses,
    parameter_set_yaml,
)
from shimmy_ros.models.parameter_sets import _load

TROLLEY = {"caster_length": 0.06, "lateral_damping": 0.05}  # set: 0.05 m, 0 N s/m
TROLLEY_SPEEDS = (2.0, 3.0, 4.0, 6.0, 8.0)  # m/s: stable straight rolling, faster modes quick to ring out
CREEP = {"relaxation_length": 0.045}  # set: 0.04 m
CREEP_SPEEDS = (1.0, 2.0, 3.0, 4.0)
BRUSH = {"contact_half_length": 0.042, "yaw_damping": 0.05}  # set: 0.04 m, 0 N m s/rad
BRUSH_FIXED = {"caster_length": 0.05}  # m: straight rolling stable at these speeds
# m/s: at 0.05-0.15 m/s the model's stepping (20 patch nodes) decays 8-35 % off its exact roots
BRUSH_SPEEDS = (0.5, 0.8, 1.2, 2.0)


@pytest.fixture(scope="module")
def trolley_record():
    # 0.1 rad/s: a 2 mrad response, linear to 1e-5 of its frequency
    t, clean = kicked_runs("rigid_caster", "takacs2005_trolley", TROLLEY, TROLLEY_SPEEDS, 0.1, 2.5)
    rng = np.random.default_rng(26)
    angles, std = noisy(clean, rng)
    return record(t, angles, std, TROLLEY_SPEEDS, rng)


@pytest.fixture(scope="module")
def creep_record():
    # 0.02 rad/s: 1 mrad; at 10 mrad the trail's saturation (B_t alpha ~ 0.6) shifts the frequency 0.5 %
    t, clean = kicked_runs("creep_tyre", "creep_brush_table1", CREEP, CREEP_SPEEDS, 0.02, 3.0)
    rng = np.random.default_rng(27)
    angles, std = noisy(clean, rng)
    return record(t, angles, std, CREEP_SPEEDS, rng)


@pytest.fixture(scope="module")
def brush_record():
    # 10 mrad/s: 0.5 mrad, no bristle slides; sampled at the model's 10 ms step
    truth = BRUSH | BRUSH_FIXED
    t, clean = kicked_runs("brush_sliding", "beregi_table1", truth, BRUSH_SPEEDS, 0.01, 5.0, 100.0)
    rng = np.random.default_rng(28)
    angles, std = noisy(clean, rng)
    return record(t, angles, std, BRUSH_SPEEDS, rng)


def _responses(rec, **kwargs):
    return find_responses(
        rec.stamps_ns, rec.angle_rad, speed=(rec.speed_stamps_ns, rec.speed_m_s), source="test", **kwargs
    )


def _fit(rec, model, parameter_set, names, overrides=None, **kwargs):
    responses = _responses(rec, **kwargs)
    _, points = measure_responses(responses)
    return responses, identify(model, parameter_set, overrides or {}, points, names)


def _assert_truth(fit, truth, undetermined=()):
    """Assert each truth inside its interval, within 2 % but for ``undetermined`` (intervals wider)."""
    for p in fit.parameters:
        lo, hi = p.ci95
        print(
            f"\n{p.name}: truth {truth[p.name]:.6g}, fitted {p.value:.6g} [{lo:.6g}, {hi:.6g}] {p.unit} "
            f"(+-{(hi - lo) / 2 / p.value:.2%})"
        )
        assert lo <= truth[p.name] <= hi
        if p.name in undetermined:
            assert (hi - lo) / 2 > 0.02 * truth[p.name]
        else:
            assert p.value == pytest.approx(truth[p.name], rel=0.02)
    print(fit.verdict())
    assert not fit.poor_fit


def test_detected_kicks_split_the_record_into_one_response_per_speed(trolley_record):
    responses = _responses(trolley_record)
    assert [r.kick_source for r in responses] == ["detected"] * len(TROLLEY_SPEEDS)
    for r, kick, v in zip(responses, trolley_record.kick_stamps_ns, TROLLEY_SPEEDS, strict=True):
        # the onset rule fires at a quarter of the first peak: within a tenth of a 7 Hz period
        assert 0 <= r.kick_ns - kick < 0.1 / 7.0 * 1e9
        assert r.speed_m_s == pytest.approx(v, rel=1e-9)
        assert r.end_reason == "decayed into the noise"
        assert r.periods_above_noise > 3 and not r.skipped
        assert r.frequency_hz == pytest.approx(7.0, rel=0.05)
    given = _responses(trolley_record, kick_stamps_ns=trolley_record.kick_stamps_ns)
    assert [r.kick_source for r in given] == ["topic"] * len(TROLLEY_SPEEDS)
    assert [r.kick_ns for r in given] == [int(k) for k in trolley_record.kick_stamps_ns]


def test_rigid_caster_caster_length_and_lateral_damping_come_back(trolley_record):
    _, fit = _fit(trolley_record, "rigid_caster", "takacs2005_trolley", ["caster_length", "lateral_damping"])
    _assert_truth(fit, TROLLEY)
    assert abs(fit.correlation[0, 1]) < 0.99
    assert all("scaled by the reduced chi-square" in n for n in fit.notes)  # no identifiability note
    assert fit.residuals.shape == (len(TROLLEY_SPEEDS), 2)
    assert np.all(np.abs(fit.residuals) < 5.0)  # normalised: a few std devs at most


def test_creep_tyre_relaxation_length_comes_back(creep_record):
    _, fit = _fit(creep_record, "creep_tyre", "creep_brush_table1", ["relaxation_length"])
    _assert_truth(fit, CREEP)


def test_brush_sliding_contact_half_length_and_yaw_damping_come_back(brush_record):
    """The half-length to 2 %, the yaw damping within its interval only.

    At 100 Hz and 20 dB the damping's share of the decay (-b / (2 J_A), -0.14 1/s of -0.8 to -1.3 1/s)
    is known to about +-30 %.
    """
    _, fit = _fit(
        brush_record, "brush_sliding", "beregi_table1", ["contact_half_length", "yaw_damping"], BRUSH_FIXED
    )
    _assert_truth(fit, BRUSH, undetermined=("yaw_damping",))


def test_another_models_responses_are_a_poor_fit(creep_record):
    _, fit = _fit(creep_record, "rigid_caster", "takacs2005_trolley", ["caster_length", "lateral_damping"])
    print(f"\n{fit.verdict()}")
    assert fit.poor_fit and fit.chi2_reduced > 10
    assert "poor fit" in fit.verdict()


def test_parameters_the_data_cannot_tell_apart_are_named():
    """The creep tyre's linear roots see C_alpha and t0 only in K = (l + t0) C_alpha / sigma."""
    from shimmy_ros.models import create_model

    speeds = np.array([1.0, 2.0, 3.0])
    roots = create_model("creep_tyre", "creep_brush_table1", {"towing_speed": speeds}).characteristic_roots()[
        :, 0
    ]
    points = [ModePoint(v, r.real, 0.01, r.imag, 0.01) for v, r in zip(speeds, roots, strict=True)]
    fit = identify("creep_tyre", "creep_brush_table1", {}, points, ["cornering_stiffness", "pneumatic_trail"])
    print("\n" + "\n".join(fit.notes))
    assert any("not separately identifiable" in n or "near singular" in n for n in fit.notes)


def test_a_speed_change_during_a_response_is_skipped_or_averaged_as_asked(trolley_record):
    t, clean = kicked_runs("rigid_caster", "takacs2005_trolley", TROLLEY, (4.0, 6.0), 0.1, 2.0)
    rng = np.random.default_rng(3)
    angles, std = noisy(clean, rng)
    rec = record(t, angles, std, (4.0, 6.0), rng, ramp=(1, 0.05))
    skipped = _responses(rec)
    assert not skipped[0].skipped and "constant" in skipped[0].speed_note
    assert "towing speed changed" in skipped[1].skipped
    averaged = _responses(rec, settings=ResponseSettings(speed_policy="mean"))
    assert not averaged[1].skipped and "mean of a" in averaged[1].speed_note
    assert 6.0 < averaged[1].speed_m_s < 6.3


def test_a_response_that_dies_within_three_periods_is_skipped():
    # 2 N s/m of lateral damping: sigma about -15 1/s at 7 Hz, gone into the noise in two periods
    t, clean = kicked_runs("rigid_caster", "takacs2005_trolley", {"lateral_damping": 2.0}, (4.0,), 0.1, 1.0)
    rng = np.random.default_rng(4)
    angles, std = noisy(clean, rng)
    rec = record(t, angles, std, (4.0,), rng)
    responses = _responses(rec)
    assert len(responses) == 1
    assert "periods above the noise" in responses[0].skipped
    measured, points = measure_responses(responses)
    assert not measured and not points


def test_a_response_that_grows_onto_a_cycle_gives_its_growth_and_the_cycle():
    """The brush tyre at l = 0.05 m, 0.3 m/s: root +0.158 1/s, an 8 mrad sliding cycle.

    The growth is fitted before the cycle bends it much (module docstring of measure.py: +0.135 1/s
    without noise); the sensor's noise is 20 dB below the kick's first swing.
    """
    from shimmy_ros.models import create_model

    params = {"caster_length": 0.05}
    t, clean = kicked_runs("brush_sliding", "beregi_table1", params, (0.3,), 0.01, 40.0, 100.0)
    root = create_model(
        "brush_sliding", "beregi_table1", params | {"towing_speed": 0.3}
    ).characteristic_roots()[0]
    rng = np.random.default_rng(8)
    first = np.abs(clean[:100, 0]).max()
    angle = clean[:, 0] + rng.normal(0.0, first / math.sqrt(2.0) / 10.0, t.size)
    m = measure_response(t, angle, root.imag / (2 * math.pi))
    cycle = 0.5 * np.ptp(clean[-70:, 0])  # the last two periods
    print(
        f"\nsigma {m.sigma_1_s:.4f} 1/s (root {root.real:.4f}), "
        f"cycle {m.cycle_amplitude_rad:.5f} rad ({cycle:.5f})"
    )
    assert 0.7 * root.real < m.sigma_1_s < root.real
    assert m.omega_rad_s == pytest.approx(root.imag, rel=0.01)
    assert m.cycle_amplitude_rad == pytest.approx(cycle, rel=0.1)
    assert m.fit_end_s < 0.5 * t[-1]


def test_noise_alone_holds_no_response():
    rng = np.random.default_rng(5)
    stamps = 10**18 + np.arange(3000, dtype=np.int64) * 1_000_000
    assert find_responses(stamps, rng.normal(0, 1e-5, 3000), constant_speed=1.0) == []


def test_measurement_std_devs_match_the_scatter_over_noise_draws():
    """The Jacobian's std devs are those of the estimates over repeated noise (white noise)."""
    t, clean = kicked_runs("rigid_caster", "takacs2005_trolley", TROLLEY, (4.0,), 0.1, 2.0)
    rng = np.random.default_rng(6)
    sigmas, stds = [], []
    for _ in range(12):
        y, _ = noisy(clean, rng)
        m = measure_response(t, y[:, 0], 7.0)
        sigmas.append(m.sigma_1_s)
        stds.append(m.sigma_std_1_s)
    ratio = np.std(sigmas, ddof=1) / np.mean(stds)
    print(f"\nscatter / std dev: {ratio:.2f}")
    assert 0.5 < ratio < 1.6  # 12 draws: the sample std is within about 30 % of the truth


def test_the_fitted_set_is_a_loadable_parameter_set_file(trolley_record, tmp_path):
    _, fit = _fit(trolley_record, "rigid_caster", "takacs2005_trolley", ["caster_length", "lateral_damping"])
    path = Path(tmp_path) / "my_trolley.yaml"
    text = parameter_set_yaml(
        fit, "my_trolley", bags=[("run/bag", "ab" * 32)], command="shimmy identify run/bag"
    )
    path.write_text(text)
    loaded = _load(path)
    assert loaded.models == ("rigid_caster",)
    assert loaded.parameters["caster_length"] == pytest.approx(fit.values()["caster_length"], rel=1e-5)
    assert loaded.parameters["lateral_stiffness"] == pytest.approx(100.0, rel=1e-12)
    assert loaded.source["bags"] == [{"path": "run/bag", "sha256": "ab" * 32}]
    assert loaded.source["command"] == "shimmy identify run/bag"
    ci = loaded.source["fit"]["lateral_damping"]["ci95"]
    assert ci[0] < loaded.parameters["lateral_damping"] < ci[1]
    assert "# m  fitted, 95 % interval" in text
    assert yaml.safe_load(text)["name"] == "my_trolley"
    assert math.isfinite(loaded.source["fit"]["chi2_reduced"])


def test_responses_and_the_fit_stay_put_when_the_samples_move_by_1e_12(trolley_record):
    """Responses, their ends and skips, the fitted values and their intervals: the same under +-1e-12 rad."""
    import dataclasses

    names = ["caster_length", "lateral_damping"]
    responses, fit = _fit(trolley_record, "rigid_caster", "takacs2005_trolley", names)
    rng = np.random.default_rng(1012)
    for _ in range(3):
        moved = dataclasses.replace(
            trolley_record,
            angle_rad=trolley_record.angle_rad + rng.choice([-1e-12, 1e-12], trolley_record.angle_rad.size),
        )
        moved_responses, moved_fit = _fit(moved, "rigid_caster", "takacs2005_trolley", names)
        assert [(r.kick_ns, r.end_ns, r.end_reason, r.skipped) for r in moved_responses] == [
            (r.kick_ns, r.end_ns, r.end_reason, r.skipped) for r in responses
        ]
        assert moved_fit.poor_fit == fit.poor_fit and len(moved_fit.notes) == len(fit.notes)
        for p, q in zip(fit.parameters, moved_fit.parameters, strict=True):
            assert q.value == pytest.approx(p.value, rel=1e-6)
            assert q.ci95 == pytest.approx(p.ci95, rel=1e-6)
