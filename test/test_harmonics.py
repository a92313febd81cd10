"""Harmonic orders of the wheel rotation and their resonance with the wheelset modes (order tracking).

Synthetic records of known orders (speed ramp, white noise, jitter, dropped samples) check the orders
found and their amplitudes; the wheelset model (ice_stiff_track: 20 um fifth harmonic on the left
wheel, the paper's Fig 10 example) run at speeds where 5 f_rot sits in the in-phase or the anti-phase
band, and well below both, checks the resonance verdict and the amplitude against the model's own
steady forced response; a bag of that run checks ``shimmy monitor --harmonics``.
"""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from shimmy_ros.errors import ParameterError
from shimmy_ros.estimation import (
    HarmonicSettings,
    WheelsetMode,
    analyse_harmonics,
    modes_of_model,
    rotation_frequency_hz,
)
from shimmy_ros.integrate.fixed_step import simulate
from shimmy_ros.models import create_model

T0_NS = 1_700_000_000_000_000_000
LAMBDA_4 = complex(-44.7, 630.5)  # 1/s, ice_rumbling Fig 7 (in phase)
LAMBDA_5 = complex(-62.8, 719.0)  # 1/s, Fig 8 (anti-phase)
PAPER_MODES = (WheelsetMode("in_phase", LAMBDA_4), WheelsetMode("anti_phase", LAMBDA_5))
ORDER = 5  # the paper's example: h = 20 um cos(5 phi) on wheel 1
SAMPLE_HZ = 2000  # the estimator's suggested rate for rumbling
SETTLE_S, DURATION_S = 0.15, 1.8


def synthetic(amplitudes, *, rate_hz=2000.0, duration_s=6.0, f0_hz=15.0, ramp_hz_s=2.0, noise=0.1, seed=0):
    """Return (stamps ns, values, rotation Hz) of orders ``{n: amplitude}`` over a speed ramp, jittered."""
    rng = np.random.default_rng(seed)
    n = int(duration_s * rate_hz)
    t = np.sort((np.arange(n) + rng.uniform(-0.1, 0.1, n)) / rate_hz)  # 10 % jitter
    t = t[rng.random(n) > 0.01]  # 1 % dropped
    rotation = f0_hz + ramp_hz_s * t
    rev = np.concatenate(([0.0], np.cumsum(0.5 * (rotation[1:] + rotation[:-1]) * np.diff(t))))
    x = sum(a * np.cos(2 * np.pi * k * rev + 0.4 * k) for k, a in amplitudes.items())
    return T0_NS + np.round(t * 1e9).astype(np.int64), x + rng.normal(0.0, noise, t.size), rotation


# ------------------------------------------------------------------ synthetic
@pytest.mark.parametrize("seed", [0, 1])
def test_known_orders_over_a_speed_ramp_are_found_with_their_amplitudes(seed):
    """Orders 1, 3, 5 over a 15-27 Hz ramp (45-135 Hz for order 5) in noise: found to 3 %, no others."""
    amplitudes = {1: 1.0, 3: 0.5, 5: 0.2}
    stamps, x, rotation = synthetic(amplitudes, seed=seed)
    analysis = analyse_harmonics(stamps, x, rotation)
    assert sorted(o.order for o in analysis.present()) == [1, 3, 5]
    for o in analysis.orders:
        if o.order in amplitudes:
            assert o.amplitude == pytest.approx(amplitudes[o.order], rel=0.03), o
            assert o.significance_db > 20.0
        else:
            assert o.significance_db < analysis.settings.min_significance_db
    fifth = next(o for o in analysis.orders if o.order == 5)
    assert fifth.frequency_min_hz < 5 * 17.0 and fifth.frequency_max_hz > 5 * 25.0  # window means
    assert fifth.frequency_hz == pytest.approx(5 * rotation.mean(), rel=0.02)
    # the track follows the ramp: each window's rotation is the true mean over it
    assert np.all(np.diff(analysis.track_rotation_hz) > 0)
    true_rotation = np.interp(analysis.track_t_s, (stamps - stamps[0]) / 1e9, rotation)
    np.testing.assert_allclose(analysis.track_rotation_hz, true_rotation, rtol=2e-3)


def test_without_order_tracking_the_ramp_would_smear_the_order():
    """The same ramp at a constant (mean) rotation frequency loses the fifth order: tracking matters."""
    stamps, x, rotation = synthetic({5: 0.2})
    tracked = analyse_harmonics(stamps, x, rotation)
    frozen = analyse_harmonics(stamps, x, float(rotation.mean()))
    assert [o.order for o in tracked.present()] == [5]
    assert 5 not in [o.order for o in frozen.present()]


def test_noise_alone_has_no_order_and_a_floor_at_the_noise_level():
    stamps, x, rotation = synthetic({}, noise=0.1, seed=3)
    analysis = analyse_harmonics(stamps, x, rotation, PAPER_MODES)
    assert analysis.present() == [] and analysis.resonant() == []
    assert "no harmonic" in analysis.verdict()
    # a tone with the power of a Hann-windowed noise bin: 2 sigma sqrt(sum w^2) / sum w = 2 sigma sqrt(1.5/N),
    # N = 16 revolutions x 80 points (one angle point per sample or so, the noise passes through the spline)
    expected = 2 * 0.1 * math.sqrt(1.5 / (16 * 80))
    floors = np.array([o.floor for o in analysis.orders])
    np.testing.assert_allclose(floors, expected, rtol=0.25)


def test_lines_far_below_the_strongest_order_are_not_present_in_a_clean_record():
    """Without noise the floor is round-off: a line 80 dB under the strongest is beyond the dynamic range."""
    stamps, x, rotation = synthetic({5: 1.0, 2: 1e-4, 3: 1e-2}, noise=0.0)
    analysis = analyse_harmonics(stamps, x, rotation)
    assert sorted(o.order for o in analysis.present()) == [3, 5]
    second = next(o for o in analysis.orders if o.order == 2)
    assert second.significance_db > 20.0 and not second.present
    wide = analyse_harmonics(stamps, x, rotation, settings=HarmonicSettings(dynamic_range_db=100.0))
    assert sorted(o.order for o in wide.present()) == [2, 3, 5]


def test_out_of_order_repeated_and_non_finite_samples_are_dropped_and_counted():
    stamps, x, rotation = synthetic({2: 0.3}, noise=0.02)
    rng = np.random.default_rng(5)
    shuffled = rng.permutation(stamps.size)
    s2, x2, r2 = stamps[shuffled].copy(), x[shuffled].copy(), rotation[shuffled].copy()
    s2 = np.r_[s2, s2[:10]]
    x2, r2 = np.r_[x2, x2[:10]], np.r_[r2, r2[:10]]
    x2[20:25] = np.nan
    analysis = analyse_harmonics(s2, x2, r2)
    assert analysis.dropped == 15
    assert [o.order for o in analysis.present()] == [2]
    assert analysis.present()[0].amplitude == pytest.approx(0.3, rel=0.03)


def test_a_gap_splits_the_record_and_windows_never_cross_it():
    stamps, x, rotation = synthetic({3: 0.5}, noise=0.05, ramp_hz_s=0.0)
    keep = (stamps - stamps[0] < 2.5e9) | (stamps - stamps[0] > 3.0e9)
    analysis = analyse_harmonics(stamps[keep], x[keep], rotation[keep])
    assert [o.order for o in analysis.present()] == [3]
    assert analysis.present()[0].amplitude == pytest.approx(0.5, rel=0.03)
    half_window_s = 0.5 * 16 / 15.0  # 16 revolutions at 15 Hz
    starts, ends = analysis.track_t_s - half_window_s, analysis.track_t_s + half_window_s
    assert analysis.track_t_s.size >= 6 and not np.any((starts < 3.0 - 0.01) & (ends > 2.5 + 0.01))


def test_orders_above_a_quarter_of_the_sample_rate_are_left_out():
    """At 400 Hz and 20 Hz rotation, orders 6-10 (120-200 Hz) have fewer than 4 samples per period."""
    stamps, x, rotation = synthetic({2: 0.3, 5: 0.2}, rate_hz=400.0, f0_hz=20.0, ramp_hz_s=0.0, noise=0.02)
    analysis = analyse_harmonics(stamps, x, rotation)
    assert analysis.left_out() == [6, 7, 8, 9, 10] and [o.order for o in analysis.orders] == [1, 2, 3, 4, 5]
    assert sorted(o.order for o in analysis.present()) == [2, 5]
    assert analysis.as_dict()["left_out"] == [6, 7, 8, 9, 10]


def test_a_record_shorter_than_a_window_says_so():
    stamps, x, rotation = synthetic({1: 1.0}, duration_s=0.5)  # 7.5 revolutions
    analysis = analyse_harmonics(stamps, x, rotation)
    assert analysis.orders == [] and analysis.left_out() == list(range(1, 11))
    assert "no window of 16 revolutions" in analysis.verdict()


def test_float_stamps_and_bad_settings_are_refused():
    stamps, x, rotation = synthetic({1: 1.0}, duration_s=1.0)
    with pytest.raises(ParameterError, match="integer nanoseconds"):
        analyse_harmonics(stamps / 1e9, x, rotation)
    with pytest.raises(ParameterError, match="one entry per sample"):
        analyse_harmonics(stamps, x, rotation[:-1])
    with pytest.raises(ParameterError, match="window_revolutions"):
        HarmonicSettings(window_revolutions=2)
    with pytest.raises(ParameterError, match="max_order"):
        HarmonicSettings(max_order=2.5)


def test_mode_band_is_the_half_power_band_of_its_root():
    """f_d +- sigma/(2 pi); equal to f_n (1 +- zeta) to first order; the paper's stiff-track values."""
    in_phase, anti_phase = PAPER_MODES
    assert in_phase.band_hz == pytest.approx((100.35 - 7.114, 100.35 + 7.114), abs=0.01)
    assert anti_phase.band_hz == pytest.approx((114.43 - 9.995, 114.43 + 9.995), abs=0.01)
    for mode in PAPER_MODES:
        f_n, zeta = mode.natural_frequency_hz, mode.damping_ratio
        assert mode.band_hz == pytest.approx((f_n * (1 - zeta), f_n * (1 + zeta)), rel=zeta**2)
        again = WheelsetMode.from_frequency("x", f_n, zeta)
        assert again.root == pytest.approx(mode.root, rel=1e-12)
        # the pole term 1/(j omega - lambda) is at half power at the band's edges
        peak = abs(1 / (1j * mode.root.imag - mode.root))
        for edge in mode.band_hz:
            assert abs(1 / (2j * math.pi * edge - mode.root)) == pytest.approx(peak / math.sqrt(2), rel=1e-12)
    with pytest.raises(ParameterError):
        WheelsetMode.from_frequency("bad", 100.0, 1.5)


def test_a_synthetic_order_inside_a_band_is_resonant_with_that_mode():
    """Order 4 at 25 Hz rotation (100 Hz: in-phase band), order 2 at 50 Hz (not in a band)."""
    stamps, x, rotation = synthetic({2: 0.2, 4: 0.1}, f0_hz=25.0, ramp_hz_s=0.0, noise=0.05)
    analysis = analyse_harmonics(stamps, x, rotation, PAPER_MODES)
    by_order = {o.order: o for o in analysis.orders}
    assert by_order[4].resonant and by_order[4].mode == "in_phase" and by_order[4].band_fraction > 0.9
    assert abs(by_order[4].detuning) < 1.0
    assert by_order[2].present and not by_order[2].resonant and by_order[2].mode is None
    assert [r.order for r in analysis.resonant()] == [4]
    assert "order 4 in the in_phase band" in analysis.verdict()


# ------------------------------------------------------------------ on the wheelset model
def _band_speeds(model) -> dict[str, float]:
    """Speeds [m/s] putting ORDER x f_rot at each mode's band centre, and 3.5 half-bandwidths below both."""
    in_phase, anti_phase = modes_of_model(model)
    frequencies = {
        "in_phase": in_phase.damped_frequency_hz,
        "anti_phase": anti_phase.damped_frequency_hz,
        "away": in_phase.damped_frequency_hz - 3.5 * in_phase.half_bandwidth_hz,
    }
    radius = float(model.p["wheel_radius"])
    return {case: f / ORDER * 2 * math.pi * radius for case, f in frequencies.items()}


@pytest.fixture(scope="module")
def wheelset_run():
    """One ensemble run of ice_stiff_track at the three speeds, sampled at 2 kHz, with 1 % sensor noise."""
    single = create_model("wheelset_rumbling", "ice_stiff_track")
    speeds = _band_speeds(single)
    cases = ("in_phase", "anti_phase", "away")
    model = create_model(
        "wheelset_rumbling", "ice_stiff_track", {"towing_speed": np.array([speeds[c] for c in cases])}
    )
    every = round(1 / (SAMPLE_HZ * model.default_time_step))
    traj = simulate(model, model.initial_state(), DURATION_S, record_every=every)
    assert traj.stopped_reason == ""
    keep = traj.t >= SETTLE_S
    out = model.output_values(traj.x[keep])
    stamps = T0_NS + np.round(traj.t[keep] * 1e9).astype(np.int64)
    rng = np.random.default_rng(7)
    runs = {}
    for i, case in enumerate(cases):
        member = create_model("wheelset_rumbling", "ice_stiff_track", {"towing_speed": speeds[case]})
        steady = member.forced_response(float(ORDER))
        signals = {}
        for name in ("wheel_displacement_left", "wheel_displacement_right", "bogie_force_total"):
            clean = out[name][:, i]
            signals[name] = clean + rng.normal(0.0, 0.01 * abs(steady[name]), clean.size)
        velocity = traj.x[keep][:, i, model.state_index("wheel_velocity_left")]
        runs[case] = {
            "speed": speeds[case],
            "model": member,
            "steady": steady,
            "signals": signals,
            "velocity": velocity,
            "state": traj.x[keep][:, i],
        }
    return stamps, runs


@pytest.mark.parametrize("case", ["in_phase", "anti_phase"])
def test_fifth_order_in_a_mode_band_is_flagged_resonant_with_that_mode(wheelset_run, case):
    stamps, runs = wheelset_run
    run = runs[case]
    model = run["model"]
    f_rot = float(rotation_frequency_hz(run["speed"], model.p["wheel_radius"]))
    assert f_rot == pytest.approx(float(model.excitation_frequencies()["wheel_rotation"]), rel=1e-12)
    modes = modes_of_model(model)
    assert [m.root for m in modes] == pytest.approx([LAMBDA_4, LAMBDA_5], abs=1e-3)
    analysis = analyse_harmonics(stamps, run["signals"]["wheel_displacement_left"], f_rot, modes)
    assert [o.order for o in analysis.present()] == [ORDER]
    fifth = analysis.present()[0]
    mode = next(m for m in modes if m.name == case)
    assert fifth.frequency_hz == pytest.approx(mode.damped_frequency_hz, rel=1e-6)
    assert fifth.resonant and fifth.mode == case and fifth.band_fraction > 0.9
    assert fifth.nearest_mode == case and abs(fifth.detuning) < 1e-3
    expected = abs(run["steady"]["wheel_displacement_left"])
    print(f"\n{case}: {fifth.amplitude * 1e6:.4f} um found, {expected * 1e6:.4f} um steady response")
    assert fifth.amplitude == pytest.approx(expected, rel=0.03)


def test_fifth_order_well_away_from_the_bands_is_found_but_not_resonant(wheelset_run):
    stamps, runs = wheelset_run
    run = runs["away"]
    model = run["model"]
    modes = modes_of_model(model)
    f_rot = float(rotation_frequency_hz(run["speed"], model.p["wheel_radius"]))
    for channel in ("wheel_displacement_left", "bogie_force_total"):
        analysis = analyse_harmonics(stamps, run["signals"][channel], f_rot, modes)
        assert [o.order for o in analysis.present()] == [ORDER], channel
        fifth = analysis.present()[0]
        assert not fifth.resonant and fifth.mode is None and fifth.band_fraction < 0.1
        assert fifth.nearest_mode == "in_phase" and fifth.detuning == pytest.approx(-3.5, abs=1e-3)
        assert fifth.amplitude == pytest.approx(abs(run["steady"][channel]), rel=0.03)
        assert "none in a mode's resonance band" in analysis.verdict()


# ------------------------------------------------------------------ shimmy monitor --harmonics
def _write_bag(path, stamps, run, *, config: bool, speed_messages: bool = True) -> None:
    """Write the run as the sim publishes it (JointState of the model's joints, the wheelset's wrench)."""
    from rosbags.typesys import Stores, get_typestore

    from shimmy_ros.bag.writer import BagWriter

    store = get_typestore(Stores.ROS2_JAZZY)
    types = store.types
    model, state = run["model"], run["state"]
    joints = model.joints
    metadata = (
        {
            "model": "wheelset_rumbling",
            "parameter_set": "ice_stiff_track",
            "model_options": {},
            "parameters": {"towing_speed": run["speed"]},
        }
        if config
        else None
    )

    def header(ns: int):
        sec, nanosec = divmod(int(ns), 1_000_000_000)
        return types["std_msgs/msg/Header"](
            stamp=types["builtin_interfaces/msg/Time"](sec=sec, nanosec=nanosec), frame_id="contact"
        )

    force = run["signals"]["bogie_force_total"]
    vector = types["geometry_msgs/msg/Vector3"]
    with BagWriter(path, metadata=metadata) as writer:
        writer.add_topic("/caster/state", "sensor_msgs/msg/JointState")
        writer.add_topic("/caster/tyre_wrench", "geometry_msgs/msg/WrenchStamped")
        writer.add_topic("/towing/velocity", "geometry_msgs/msg/TwistStamped")
        for k, ns in enumerate(stamps):
            if speed_messages and k % 200 == 0:
                twist = types["geometry_msgs/msg/Twist"](
                    linear=vector(x=run["speed"], y=0.0, z=0.0), angular=vector(x=0.0, y=0.0, z=0.0)
                )
                msg = types["geometry_msgs/msg/TwistStamped"](header=header(ns), twist=twist)
                writer.write("/towing/velocity", store.serialize_cdr(msg, msg.__msgtype__), int(ns))
            msg = types["sensor_msgs/msg/JointState"](
                header=header(ns),
                name=[j[0] for j in joints],
                position=np.array([state[k, model.state_index(j[1])] for j in joints]),
                velocity=np.array([state[k, model.state_index(j[2])] for j in joints]),
                effort=np.zeros(len(joints)),
            )
            writer.write("/caster/state", store.serialize_cdr(msg, msg.__msgtype__), int(ns) + 200_000)
            if k % 2 == 0:
                wrench = types["geometry_msgs/msg/Wrench"](
                    force=vector(x=0.0, y=0.0, z=float(force[k])), torque=vector(x=0.0, y=0.0, z=0.0)
                )
                msg = types["geometry_msgs/msg/WrenchStamped"](header=header(ns), wrench=wrench)
                writer.write("/caster/tyre_wrench", store.serialize_cdr(msg, msg.__msgtype__), int(ns))


def _shimmy_json(capsys, *args: str) -> dict:
    from shimmy_ros.cli.main import main

    assert main(["monitor", *args, "--harmonics", "--json"]) == 0
    return json.loads(capsys.readouterr().out)["harmonics"]


def test_shimmy_monitor_harmonics_on_a_wheelset_bag(wheelset_run, tmp_path, capsys):
    """The bag names the model: wheel radius and modes come from it; joint, wrench and options choosable."""
    stamps, runs = wheelset_run
    run = runs["in_phase"]
    bag = tmp_path / "wheelset"
    _write_bag(bag, stamps, run, config=True)  # the sim's states as they are, the force with noise

    out = _shimmy_json(capsys, str(bag))
    assert out["channel"] == "wheel_left.position" and out["topic"] == "/caster/state"
    assert out["rotation_source"].startswith("/towing/velocity") and "0.46" in out["rotation_source"]
    assert "vertical_mode_roots" in out["modes_source"]
    assert [m["name"] for m in out["modes"]] == ["in_phase", "anti_phase"]
    assert out["present"] == [ORDER] and out["resonant"] == [{"order": ORDER, "mode": "in_phase"}]
    fifth = next(o for o in out["orders"] if o["order"] == ORDER)
    assert fifth["amplitude"] == pytest.approx(abs(run["steady"]["wheel_displacement_left"]), rel=0.03)
    assert out["samples"] == stamps.size and "order 5 in the in_phase band" in out["verdict"]

    # the wheel's rate and the total bogie force (the wrench's force.z at half the state rate)
    rate = _shimmy_json(capsys, str(bag), "--joint", "wheel_left", "--channel", "velocity")
    assert rate["channel"] == "wheel_left.velocity" and rate["resonant"] == [
        {"order": ORDER, "mode": "in_phase"}
    ]
    expected_rate = abs(run["steady"]["wheel_displacement_left"]) * 2 * math.pi * fifth["frequency_hz"]
    assert next(o for o in rate["orders"] if o["order"] == ORDER)["amplitude"] == pytest.approx(
        expected_rate, rel=0.03
    )
    force = _shimmy_json(capsys, str(bag), "--channel", "force.z")
    assert force["topic"] == "/caster/tyre_wrench" and force["present"] == [ORDER]
    assert force["left_out"] == []  # order 10 (200 Hz) below 0.25 of the 1 kHz rate
    # a mode given by hand replaces the model's: 5 f_rot is far from it
    given = _shimmy_json(capsys, str(bag), "--mode", "far=300:0.05")
    assert given["modes_source"] == "given" and given["present"] == [ORDER] and given["resonant"] == []

    from shimmy_ros.cli.main import main

    assert main(["monitor", str(bag), "--harmonics"]) == 0
    text = capsys.readouterr().out
    assert "mode in_phase" in text and "order 5 in the in_phase band" in text


def test_shimmy_monitor_harmonics_on_a_bag_without_run_configuration(wheelset_run, tmp_path, capsys):
    """A vehicle's bag: the rotation frequency and the modes are options; without them, a clear error."""
    stamps, runs = wheelset_run
    run = runs["anti_phase"]
    bag = tmp_path / "vehicle"
    _write_bag(bag, stamps, run, config=False, speed_messages=False)
    f_rot = float(rotation_frequency_hz(run["speed"], run["model"].p["wheel_radius"]))
    modes = [f"{m.name}={m.natural_frequency_hz!r}:{m.damping_ratio!r}" for m in modes_of_model(run["model"])]
    out = _shimmy_json(
        capsys, str(bag), "--joint", "wheel_left", "--rotation-hz", repr(f_rot),
        "--mode", modes[0], "--mode", modes[1],
    )  # fmt: skip
    assert out["rotation_source"].startswith("given") and out["modes_source"] == "given"
    assert out["present"] == [ORDER] and out["resonant"] == [{"order": ORDER, "mode": "anti_phase"}]

    from shimmy_ros.cli.main import main

    assert main(["monitor", str(bag), "--harmonics", "--joint", "wheel_left"]) == 2
    assert "rotation frequency or the wheel radius" in capsys.readouterr().err
