"""The published cycle amplitude: half the peak-to-peak of a band-limited fit, not of the noisy samples."""

from __future__ import annotations

import math

import numpy as np
import pytest

from shimmy_ros.estimation.cycle_shape import band_limited_half_range
from shimmy_ros.models import create_model


@pytest.mark.parametrize("rate_hz", [1000.0, 500.0])
def test_sinusoid_at_20_db_reads_within_3_percent_where_the_raw_samples_read_high(rate_hz):
    """0.05 rad, 2.7 Hz, white noise 20 dB below it; the frequency known to 0.2 % (the estimator's)."""
    rng = np.random.default_rng(7)
    amplitude, f = 0.05, 2.7
    sigma = amplitude / math.sqrt(2.0) / 10.0  # signal power / noise power = 100
    ours, raw = [], []
    for _ in range(40):
        t = rng.uniform(0.0, 10.0) + np.arange(0.0, 1.0 / f, 1.0 / rate_hz)
        x = amplitude * np.sin(2 * math.pi * f * t + rng.uniform(0, 2 * math.pi)) + rng.normal(
            0, sigma, t.size
        )
        ours.append(band_limited_half_range(t, x, f * (1 + rng.normal(0, 0.002))) / amplitude - 1)
        raw.append(0.5 * np.ptp(x) / amplitude - 1)
    assert max(abs(e) for e in ours) < 0.03
    assert np.mean(raw) > 0.08  # what the raw half peak-to-peak reads: noise peaks add to it


@pytest.fixture(scope="module")
def trolley_cycle():
    """Return the trolley's large stable cycle (thesis ch. 4: near 90 degrees, nearly a square wave)."""
    model = create_model("rigid_caster", "takacs2005_trolley", {"towing_speed": 3.2, "caster_length": 0.047})
    dt = model.default_time_step
    x = model.advance(model.apply_yaw_rate_kick(model.initial_state(), 5.0), dt, 200000)
    samples = [x]
    for _ in range(3000):
        x = model.advance(x, dt, 1)
        samples.append(x)
    angle = np.array(samples)[:, model.state_index("caster_angle")]
    t = np.arange(angle.size) * dt
    ups = np.flatnonzero((angle[:-1] < 0) & (angle[1:] >= 0))
    period = float(np.mean(np.diff(ups))) * dt
    return t, angle, period, 0.5 * float(np.ptp(angle[ups[-2] : ups[-1] + 1]))


@pytest.mark.parametrize("rate_hz", [1000.0, 500.0])
@pytest.mark.parametrize("snr_db", [math.inf, 40.0])
def test_the_trolleys_near_square_cycle_reads_within_5_percent(trolley_cycle, rate_hz, snr_db):
    t, angle, period, truth = trolley_cycle
    assert truth > 1.4  # the cycle near 90 degrees
    every = int(round(1.0 / (rate_hz * (t[1] - t[0]))))
    t, angle = t[::every], angle[::every]
    last = t >= t[-1] - period
    noise = 0.0 if math.isinf(snr_db) else truth / math.sqrt(2.0) * 10 ** (-snr_db / 20)
    x = angle[last] + np.random.default_rng(3).normal(0, noise, last.sum())
    assert band_limited_half_range(t[last], x, 1.0 / period) == pytest.approx(truth, rel=0.05)


def test_too_few_samples_or_no_frequency_give_nan():
    t = np.arange(5) * 0.01
    assert math.isnan(band_limited_half_range(t, np.sin(t), 2.0))
    assert math.isnan(band_limited_half_range(np.arange(50) * 0.01, np.ones(50), math.nan))


def test_shimmy_monitor_on_a_noisy_bag_of_another_writer_publishes_the_denoised_amplitude(tmp_path):
    """A vehicle's bag (rosbags library): 0.05 rad at 2.7 Hz, 20 dB SNR, 500 Hz; no map, no speed."""
    import json

    from conftest import run_shimmy
    from rclpy.serialization import serialize_message
    from rosbags.rosbag2 import StoragePlugin, Writer
    from rosbags.typesys import Stores, get_typestore
    from sensor_msgs.msg import JointState

    rng = np.random.default_rng(11)
    amplitude, f, rate = 0.05, 2.7, 500.0
    sigma = amplitude / math.sqrt(2.0) / 10.0
    t0_ns = 1_700_000_000_000_000_000
    store = get_typestore(Stores.ROS2_JAZZY)
    with Writer(tmp_path / "vehicle", version=8, storage_plugin=StoragePlugin.MCAP) as writer:
        joints = writer.add_connection("/joint_states", "sensor_msgs/msg/JointState", typestore=store)
        for k in range(int(20 * rate)):
            stamp = t0_ns + int(round(k * 1e9 / rate))
            t = k / rate
            msg = JointState()
            msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(stamp, 1_000_000_000)
            msg.name = ["wheel_left", "caster"]
            angle = amplitude * math.sin(2 * math.pi * f * t) + rng.normal(0, sigma)
            rate_value = amplitude * 2 * math.pi * f * math.cos(2 * math.pi * f * t) + rng.normal(
                0, 10 * sigma
            )
            msg.position = [0.1 * k, angle]
            msg.velocity = [1.0, rate_value]
            writer.write(joints, stamp, serialize_message(msg))
    proc = run_shimmy("monitor", str(tmp_path / "vehicle"), "--joint", "caster", "--json")
    assert proc.returncode == 0, proc.stderr
    estimates = json.loads(proc.stdout)["estimates"]
    tail = [a for a, t in zip(estimates["amplitude_rad"], estimates["t"], strict=True) if t > 10.0]
    print(f"\namplitude_rad after 10 s: {min(tail):.5f} to {max(tail):.5f} rad ({len(tail)} estimates)")
    assert tail and all(a == pytest.approx(amplitude, rel=0.03) for a in tail)


def test_the_amplitude_moves_smoothly_with_its_inputs(trolley_cycle):
    """Inputs moved by 1e-12 (another CPU's roundoff) move the answer by as little, harmonics kept alike."""
    t, angle, period, _truth = trolley_cycle
    last = t >= t[-1] - period
    rng = np.random.default_rng(5)
    noisy = 0.05 * np.sin(2 * math.pi * 2.7 * t[last]) + rng.normal(0, 0.05 / math.sqrt(2) / 10, last.sum())
    for x, f in ((angle[last], 1.0 / period), (noisy, 2.7)):
        base = band_limited_half_range(t[last], x, f)
        for _ in range(5):
            moved = band_limited_half_range(
                t[last] + rng.normal(0, 1e-12, x.size),
                x * (1 + rng.normal(0, 1e-12, x.size)),
                f * (1 + 1e-12),
            )
            assert moved == pytest.approx(base, rel=1e-8)
