"""``shimmy identify`` on a vehicle's bag written by the rosbags library: truth back inside the intervals.

The trolley's kicked runs (test/identify_data.py) at four speeds, the caster one joint among three
in /joint_states and the speed on nav_msgs/Odometry, no kick topic (the kicks are detected); and a bag
as the graph records it (shimmy_ros.bag.BagWriter) with caster/kick messages and no speed topic,
identified together with it.
"""

from __future__ import annotations

import json
import math
import re

import numpy as np
import pytest
import yaml
from conftest import run_shimmy
from identify_data import kicked_runs, noisy, record

TRUTH = {"caster_length": 0.06, "lateral_damping": 0.05}
SPEEDS = (2.0, 4.0, 6.0, 8.0)
FIT = ["--model", "rigid_caster", "--params", "takacs2005_trolley", "--fit", "caster_length,lateral_damping"]


def _write_vehicle_bag(path, rec) -> None:
    from nav_msgs.msg import Odometry
    from rclpy.serialization import serialize_message
    from rosbags.rosbag2 import StoragePlugin, Writer
    from rosbags.typesys import Stores, get_typestore
    from sensor_msgs.msg import JointState

    store = get_typestore(Stores.ROS2_JAZZY)
    events = [(int(s), 0, i) for i, s in enumerate(rec.stamps_ns)]
    events += [(int(s), 1, i) for i, s in enumerate(rec.speed_stamps_ns)]
    with Writer(path, version=8, storage_plugin=StoragePlugin.MCAP) as writer:
        joints = writer.add_connection("/joint_states", "sensor_msgs/msg/JointState", typestore=store)
        odom = writer.add_connection("/odom", "nav_msgs/msg/Odometry", typestore=store)
        for stamp, kind, i in sorted(events):
            if kind == 0:
                msg = JointState()
                msg.name = ["wheel_left", "caster", "wheel_right"]
                msg.position = [0.01 * i, float(rec.angle_rad[i]), -0.01 * i]
                msg.velocity = [1.0, 0.0, -1.0]
                connection = joints
            else:
                msg = Odometry()
                msg.twist.twist.linear.x = float(rec.speed_m_s[i])
                connection = odom
            msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(stamp, 1_000_000_000)
            writer.write(connection, stamp, serialize_message(msg))


@pytest.fixture(scope="module")
def vehicle_bag(tmp_path_factory):
    t, clean = kicked_runs("rigid_caster", "takacs2005_trolley", TRUTH, SPEEDS, 0.1, 2.5)
    rng = np.random.default_rng(126)
    angles, std = noisy(clean, rng)
    path = tmp_path_factory.mktemp("identify") / "vehicle"
    _write_vehicle_bag(path, record(t, angles, std, SPEEDS, rng))
    return path


def test_identify_a_rosbags_vehicle_bag_gives_the_truth_inside_its_intervals(vehicle_bag, tmp_path):
    out = tmp_path / "my_trolley.yaml"
    proc = run_shimmy("identify", str(vehicle_bag), *FIT, "--json", "--out", str(out))
    assert proc.returncode == 0, proc.stderr
    result = json.loads(proc.stdout)
    assert result["bags"][0]["state_topic"] == "/joint_states"
    assert result["bags"][0]["speed_topic"] == "/odom"
    assert len(result["bags"][0]["sha256"]) == 64
    responses = result["responses"]
    assert len(responses) == len(SPEEDS) and all(not r["skipped"] for r in responses)
    assert [r["speed_m_s"] for r in responses] == pytest.approx(list(SPEEDS), rel=1e-9)
    fit = result["identification"]
    for name, truth in TRUTH.items():
        p = fit["parameters"][name]
        print(f"\n{name}: truth {truth}, fitted {p['value']:.6g} {p['ci95']} {p['unit']}")
        assert p["ci95"][0] <= truth <= p["ci95"][1]
        assert p["value"] == pytest.approx(truth, rel=0.02)
    assert not fit["poor_fit"] and math.isfinite(fit["chi2_reduced"])
    saved = yaml.safe_load(out.read_text())
    assert saved["name"] == "my_trolley" and saved["model"] == "rigid_caster"
    assert saved["source"]["bags"][0]["sha256"] == result["bags"][0]["sha256"]
    assert saved["parameters"]["caster_length"] == pytest.approx(fit["parameters"]["caster_length"]["value"])


def test_identify_prints_values_intervals_responses_and_the_verdict(vehicle_bag):
    proc = run_shimmy("identify", str(vehicle_bag), *FIT)
    assert proc.returncode == 0, proc.stderr
    print(proc.stdout)
    value = re.search(r"caster_length = (\S+) m  95 % interval \[(\S+), (\S+)\] m", proc.stdout)
    assert value and float(value[2]) <= TRUTH["caster_length"] <= float(value[3])
    assert float(value[1]) == pytest.approx(TRUTH["caster_length"], rel=0.02)
    assert re.search(r"vehicle#3 +8 +6\.9", proc.stdout)  # the last response: its speed and f [Hz]
    assert "correlation caster_length / lateral_damping" in proc.stdout
    assert "consistent: reduced chi-square" in proc.stdout


def test_a_bag_without_any_response_is_a_one_line_error(tmp_path):
    rng = np.random.default_rng(7)
    n = 3000
    stamps = 1_700_000_000_000_000_000 + np.arange(n, dtype=np.int64) * 1_000_000

    class Quiet:
        stamps_ns = stamps
        angle_rad = rng.normal(0.0, 1e-5, n)
        speed_stamps_ns = stamps[::20]
        speed_m_s = np.full(stamps[::20].size, 3.0)

    _write_vehicle_bag(tmp_path / "quiet", Quiet)
    proc = run_shimmy("identify", str(tmp_path / "quiet"), *FIT)
    assert proc.returncode == 2
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and "no usable kick response" in lines[0], proc.stderr


def _write_our_bag(path, t, angle, kick_index, speed, stamped=True) -> None:
    """Write a bag as the graph records it, without a speed topic: the speed is the run configuration's."""
    from rclpy.serialization import serialize_message
    from sensor_msgs.msg import JointState
    from std_msgs.msg import Float64

    from shimmy_ros.bag import BagWriter

    config = {
        "model": "rigid_caster",
        "parameter_set": "takacs2005_trolley",
        "parameters": {"towing_speed": speed},
    }
    with BagWriter(path, metadata=config) as bag:
        bag.add_topic("/caster/state", "sensor_msgs/msg/JointState")
        bag.add_topic("/caster/kick", "std_msgs/msg/Float64")
        for i, (ti, value) in enumerate(zip(t, angle, strict=True)):
            stamp = 1_700_000_000_000_000_000 + int(round(ti * 1e9))
            if i == kick_index:
                bag.write("/caster/kick", serialize_message(Float64(data=0.1)), stamp)
            msg = JointState(name=["caster"], position=[float(value)])
            if stamped:
                msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(stamp, 1_000_000_000)
            bag.write("/caster/state", serialize_message(msg), stamp)


def test_kick_messages_the_run_configurations_speed_and_two_bags_at_once(vehicle_bag, tmp_path):
    from shimmy_ros.identify import identify_bags

    t, clean = kicked_runs("rigid_caster", "takacs2005_trolley", TRUTH, (3.0,), 0.1, 2.5)
    rng = np.random.default_rng(226)
    angles, std = noisy(clean, rng)
    quiet = rng.normal(0.0, std[0], 500)
    angle = np.concatenate((quiet, angles[:, 0]))
    _write_our_bag(tmp_path / "ours", np.arange(angle.size) * 1e-3, angle, 500, 3.0)
    result = identify_bags(
        [tmp_path / "ours", vehicle_bag],
        "rigid_caster",
        "takacs2005_trolley",
        ["caster_length", "lateral_damping"],
    )
    ours = [r for r in result.responses if r.source == "ours"]
    assert len(ours) == 1 and ours[0].kick_source == "topic"
    assert ours[0].speed_note == "the run configuration's towing_speed" and ours[
        0
    ].speed_m_s == pytest.approx(3.0)
    assert ours[0].kick_ns == 1_700_000_000_000_000_000 + 499_000_000  # the last state before the kick
    assert [r.kick_source for r in result.responses if r.source == "vehicle"] == ["detected"] * len(SPEEDS)
    fit = result.fit
    assert len(fit.points) == 1 + len(SPEEDS) and not fit.poor_fit
    for p in fit.parameters:
        assert p.ci95[0] <= TRUTH[p.name] <= p.ci95[1]
    assert [s.state_topic for s in result.series] == ["/caster/state", "/joint_states"]


def test_a_driver_that_never_stamps_is_timed_as_received(tmp_path):
    from shimmy_ros.identify import read_series

    t = np.arange(1000) * 1e-3
    _write_our_bag(tmp_path / "unstamped", t, 1e-3 * np.sin(40.0 * t), 500, 2.0, stamped=False)
    series = read_series(tmp_path / "unstamped")
    assert series.stamp_source.startswith("receive")
    assert series.stamps_ns.size == 1000 and series.dropped["repeated_or_out_of_order"] == 0
    assert list(series.kick_stamps_ns) == [1_700_000_000_000_000_000 + 499_000_000]


def test_a_speed_change_during_a_response_is_averaged_when_asked_and_said_so(tmp_path):
    t, clean = kicked_runs("rigid_caster", "takacs2005_trolley", TRUTH, (4.0, 6.0), 0.1, 2.0)
    rng = np.random.default_rng(326)
    angles, std = noisy(clean, rng)
    _write_vehicle_bag(tmp_path / "ramp", record(t, angles, std, (4.0, 6.0), rng, ramp=(1, 0.05)))
    proc = run_shimmy("identify", str(tmp_path / "ramp"), *FIT, "--speed-policy", "mean")
    assert proc.returncode == 0, proc.stderr
    print(proc.stdout)
    assert re.search(r"ramp#1 .*\(speed: mean of a \d\.\d% change \(> 2%\)\)", proc.stdout)


def test_lost_samples_a_gap_and_non_finite_angles_are_dropped_and_the_truth_still_comes_back(tmp_path):
    """A lossy link: 10 % of the states lost at random, a 50 ms dropout and a few NaN angles."""
    from shimmy_ros.identify import identify_bags

    rng = np.random.default_rng(426)
    bags = []
    for speed in (3.0, 6.0):
        t, clean = kicked_runs("rigid_caster", "takacs2005_trolley", TRUTH, (speed,), 0.1, 2.5)
        angles, std = noisy(clean, rng)
        angle = np.concatenate((rng.normal(0.0, std[0], 500), angles[:, 0]))
        times = np.arange(angle.size) * 1e-3
        angle[rng.choice(np.arange(600, angle.size), 5, replace=False)] = np.nan
        keep = rng.random(angle.size) > 0.1
        keep[500] = True  # the kick's own state
        keep[1200:1250] = False
        kick_index = int(np.count_nonzero(keep[:500]))
        path = tmp_path / f"lossy_{speed:g}"
        _write_our_bag(path, times[keep], angle[keep], kick_index, speed)
        bags.append(path)
    result = identify_bags(bags, "rigid_caster", "takacs2005_trolley", ["caster_length", "lateral_damping"])
    assert all(s.dropped["nonfinite"] > 0 for s in result.series)
    fit = result.fit
    assert len(fit.points) == 2 and not fit.poor_fit
    for p in fit.parameters:
        assert p.ci95[0] <= TRUTH[p.name] <= p.ci95[1]
        assert p.value == pytest.approx(TRUTH[p.name], rel=0.02)
