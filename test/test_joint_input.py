"""The caster joint's input: reading a JointState, the rate by differencing, input checks, counters by reason.

The pure core (:mod:`shimmy_ros.estimation.joint_input`) and ``shimmy monitor BAG`` on a vehicle's bag
with every kind of bad sample; the nodes on the wire are in test_monitor_input.py.
"""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from shimmy_ros.estimation.estimator import EstimatorStats
from shimmy_ros.estimation.joint_input import (
    INPUT_COUNT_KEYS,
    MALFORMED,
    OTHER_JOINT,
    BackwardDifference,
    InputWatch,
    StampCheck,
    default_input_timeout,
    input_counts,
    read_joint,
)

NS = 1_000_000_000
T0 = 1_700_000_000 * NS  # ns


def test_read_joint_names_what_it_cannot_read_and_leaves_an_absent_velocity_to_the_caller():
    names = ["wheel", "caster"]
    assert read_joint(names, [1.0, 0.25], [2.0, -0.5], "caster") == ("", 0.25, -0.5)
    assert read_joint(names, [1.0, 0.25], [], "caster") == ("", 0.25, None)  # velocity=[] is allowed
    assert read_joint(names, [1.0, 0.25], [2.0], "caster") == ("", 0.25, None)  # shorter than names
    assert read_joint(["wheel"], [1.0], [2.0], "caster")[0] == OTHER_JOINT
    assert read_joint(names, [0.25], [2.0, -0.5], "caster")[0] == MALFORMED  # position shorter
    assert read_joint(names, [], [], "caster")[0] == MALFORMED
    # a NaN is a value as sent: the estimator drops and counts it
    problem, position, velocity = read_joint(["caster"], [math.nan], [1.0], "caster")
    assert problem == "" and math.isnan(position) and math.isclose(velocity, 1.0)


def test_backward_difference_is_the_rate_of_a_sinusoid_half_a_sample_late():
    f, amplitude, rate_hz = 2.5, 0.16, 100.0
    stamps = T0 + np.round(np.arange(200) * NS / rate_hz).astype(np.int64)
    t = (stamps - T0) / NS
    x = amplitude * np.sin(2 * math.pi * f * t)
    diff = BackwardDifference(0.05)
    rates = np.array([diff.rate(int(s), float(v)) for s, v in zip(stamps, x, strict=True)])
    assert math.isnan(rates[0]) and np.all(np.isfinite(rates[1:]))
    # each is exactly the chord of the last two samples ...
    chords = np.diff(x) / np.diff(t)
    assert np.allclose(rates[1:], chords, rtol=1e-9, atol=1e-12)
    # ... which is the derivative half a sample earlier, times sinc(omega dt / 2): 0.1 % low here
    omega, dt = 2 * math.pi * f, 1 / rate_hz
    mid = t[1:] - dt / 2
    exact = amplitude * omega * np.cos(omega * mid) * math.sin(omega * dt / 2) / (omega * dt / 2)
    assert np.allclose(rates[1:], exact, rtol=1e-6, atol=1e-9)
    assert np.max(np.abs(rates[1:])) == pytest.approx(amplitude * omega, rel=0.01)


def test_backward_difference_skips_what_it_cannot_use_and_starts_afresh_after_a_gap():
    diff = BackwardDifference(0.05)
    ms = 1_000_000
    assert math.isnan(diff.rate(T0, 0.0))  # the first sample: no rate yet
    assert diff.rate(T0 + 10 * ms, 0.01) == pytest.approx(1.0)
    assert math.isnan(diff.rate(T0 + 10 * ms, 0.5))  # repeated stamp: not accepted
    assert math.isnan(diff.rate(T0 + 5 * ms, 0.5))  # out of order: not accepted
    assert math.isnan(diff.rate(T0 + 15 * ms, math.nan))  # non-finite: not accepted
    # the reference is still the last accepted sample
    assert diff.rate(T0 + 20 * ms, 0.03) == pytest.approx(2.0)
    assert math.isnan(diff.rate(T0 + 100 * ms, 0.04))  # 80 ms > 50 ms: a gap, a fresh start
    assert diff.rate(T0 + 110 * ms, 0.05) == pytest.approx(1.0)
    diff.reset()
    assert math.isnan(diff.rate(T0 + 120 * ms, 0.06))
    with pytest.raises(ValueError, match="max_gap_s"):
        BackwardDifference(0.0)


def test_input_watch_stops_only_after_samples_came_and_then_none_for_the_timeout():
    watch = InputWatch(0.5)
    assert not watch.stopped(100.0)  # nothing heard yet: not stopped (no caster state received)
    watch.heard(10.0)
    assert not watch.stopped(10.5)
    assert watch.stopped(10.51) and watch.silent_s(10.75) == pytest.approx(0.75)
    watch.heard(11.0)
    assert not watch.stopped(11.2)
    assert default_input_timeout(20.0) == pytest.approx(0.5)  # 3 periods = 0.15 s: 0.5 s is longer
    assert default_input_timeout(2.0) == pytest.approx(1.5)
    with pytest.raises(ValueError):
        InputWatch(0.0)


def test_stamp_check_names_zero_and_repeating_stamps_and_is_quiet_on_good_ones():
    zero, repeat, good = StampCheck(), StampCheck(), StampCheck()
    for k in range(100):
        zero.add(0)
        repeat.add(T0 + (k // 10) * NS)  # a driver stamping once a second
        good.add(T0 + k * 10_000_000)
        if k == 10:
            assert zero.problem() == ""  # too few to tell
    assert "stamps are zero: set stamp_source to receive" in zero.problem()
    assert "stamps repeat" in repeat.problem() and "stamp_source to receive" in repeat.problem()
    assert good.problem() == ""
    for k in range(60):  # the driver fixed: once most of the window is good, the warning goes
        zero.add(T0 + k * 10_000_000)
    assert zero.problem() == ""


def test_input_counts_name_every_reason_and_sum_the_drops():
    stats = EstimatorStats(
        accepted=100, dropped_nonfinite=3, dropped_repeated=4, dropped_out_of_order=5, gaps=2
    )
    counts = input_counts(stats, other_joint=7, malformed=6)
    assert tuple(counts) == INPUT_COUNT_KEYS
    assert counts == {
        "dropped_nonfinite": 3,
        "dropped_repeated_stamp": 4,
        "dropped_out_of_order": 5,
        "dropped_malformed": 6,
        "samples_dropped": 18,
        "gap_restarts": 2,
        "other_joint": 7,
    }


# -- shimmy monitor BAG ---------------------------------------------------------------------------


def bad_input_messages(seconds=12.0, gap_at_s=6.0, f_hz=2.0, amplitude=0.05, rate_hz=100.0):
    """Return a caster stream with bad messages, as (stamp [ns], names, positions), and the counts by reason.

    A sinusoid at ``rate_hz``; between the good states: NaN positions, repeated and out-of-order
    stamps, messages of another joint only, messages whose positions are fewer than their names, and
    one stamp gap of 0.5 s at ``gap_at_s``.
    """
    sent = dict.fromkeys(INPUT_COUNT_KEYS, 0)
    period_ns = int(round(NS / rate_hz))
    messages = []
    shift = 0
    for k in range(int(seconds * rate_hz)):
        if k == int(gap_at_s * rate_hz):
            shift, sent["gap_restarts"] = NS // 2, 1
        stamp = T0 + k * period_ns + shift
        angle = amplitude * math.sin(2 * math.pi * f_hz * (stamp - T0) / NS)
        messages.append((stamp, ["wheel", "caster"], [0.0, angle]))
        if k % 97 == 50:
            messages.append((stamp + period_ns // 2, ["wheel", "caster"], [0.0, math.nan]))
            sent["dropped_nonfinite"] += 1
        if k % 89 == 40:
            messages.append((stamp, ["wheel", "caster"], [0.0, angle]))
            sent["dropped_repeated_stamp"] += 1
        if k % 83 == 30:
            messages.append((stamp - 3 * period_ns, ["wheel", "caster"], [0.0, angle]))
            sent["dropped_out_of_order"] += 1
        if k % 71 == 20:
            messages.append((stamp + 1, ["wheel"], [0.0]))
            sent["other_joint"] += 1
        if k % 101 == 10:
            messages.append((stamp + 1, ["wheel", "caster"], [angle]))
            sent["dropped_malformed"] += 1
    sent["samples_dropped"] = sum(v for k, v in sent.items() if k.startswith("dropped_"))
    return messages, sent


def _bad_input_bag(path, f_hz, amplitude):
    """Write :func:`bad_input_messages` into a vehicle's bag (rosbags library) with ``velocity=[]``."""
    from rclpy.serialization import serialize_message
    from rosbags.rosbag2 import StoragePlugin, Writer
    from rosbags.typesys import Stores, get_typestore
    from sensor_msgs.msg import JointState

    messages, sent = bad_input_messages(f_hz=f_hz, amplitude=amplitude)
    store = get_typestore(Stores.ROS2_JAZZY)
    with Writer(path, version=8, storage_plugin=StoragePlugin.MCAP) as writer:
        joints = writer.add_connection("/joint_states", "sensor_msgs/msg/JointState", typestore=store)
        for n, (stamp_ns, names, positions) in enumerate(messages):
            msg = JointState(name=names, position=positions)  # velocity=[], effort=[]
            msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(stamp_ns, NS)
            # the receive time increases, whatever the header stamps do
            writer.write(joints, T0 + n * 2_500_000, serialize_message(msg))
    return sent


def test_shimmy_monitor_counts_each_reason_and_differences_an_empty_velocity(tmp_path):
    from conftest import run_shimmy

    f_hz, amplitude = 2.0, 0.05
    sent = _bad_input_bag(tmp_path / "vehicle", f_hz, amplitude)
    assert all(sent[k] > 0 for k in INPUT_COUNT_KEYS)
    proc = run_shimmy("monitor", str(tmp_path / "vehicle"), "--joint", "caster", "--json")
    assert proc.returncode == 0, proc.stderr
    out = json.loads(proc.stdout)
    summary = out["summary"]
    counted = {k: summary[k] for k in INPUT_COUNT_KEYS}
    print(f"\nsent {sent}\nsummary {counted}")
    assert counted == sent
    frequencies = [v for v, t in zip(out["estimates"]["frequency_hz"], out["estimates"]["t"], strict=True)
                   if t > 9.0 and v is not None]  # fmt: skip
    assert frequencies and all(v == pytest.approx(f_hz, rel=0.02) for v in frequencies)

    text = run_shimmy("monitor", str(tmp_path / "vehicle"), "--joint", "caster")
    assert text.returncode == 0, text.stderr
    line = next(s for s in text.stderr.splitlines() if s.startswith("input: "))
    for key, value in sent.items():
        assert f"{key} {value}" in line, line

    # the rate amplitude from the differenced positions, in the CSV of every estimate field
    csv_path = tmp_path / "estimates.csv"
    assert run_shimmy("monitor", str(tmp_path / "vehicle"), "--out", str(csv_path)).returncode == 0
    rows = np.genfromtxt(csv_path, delimiter=",", names=True)
    late = rows["rate_amplitude_rad_s"][(rows["t"] > 9.0) & np.isfinite(rows["rate_amplitude_rad_s"])]
    assert late.size and np.all(np.abs(late / (amplitude * 2 * math.pi * f_hz) - 1) < 0.03), late
