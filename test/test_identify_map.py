"""``shimmy identify --build-map``: the fitted set's risk map, its provenance the identification.

A bag as the graph records it (caster/state, towing/velocity, caster/kick) of the trolley's kicked
runs at three speeds with 20 dB of noise (test/identify_data.py); the map is a 1 x 2 grid without
refinement, so it builds in seconds. Also the angle resolution that keeps noise-free records' intervals
sane (pipeline.ANGLE_RESOLUTION_RAD).
"""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from conftest import run_shimmy
from identify_data import kicked_runs, noisy, record

from shimmy_ros.identify import find_responses, identify, measure_responses
from shimmy_ros.identify.output import fitted_values
from shimmy_ros.maps.compute import REGIONS
from shimmy_ros.maps.risk_map import read_map

TRUTH = {"caster_length": 0.06, "lateral_damping": 0.05}
SPEEDS = (3.0, 5.0, 7.0)  # m/s
FIT = ["--model", "rigid_caster", "--params", "takacs2005_trolley", "--fit", "caster_length,lateral_damping"]
GRID = ["--grid", "towing_speed=5:5:1", "--grid", "caster_length=0.055:0.065:2", "--refine-depth", "0"]


def _write_graph_bag(path, rec) -> None:
    from geometry_msgs.msg import TwistStamped
    from rclpy.serialization import serialize_message
    from sensor_msgs.msg import JointState
    from std_msgs.msg import Float64

    from shimmy_ros.bag import BagWriter

    events = [(int(s), 0, i) for i, s in enumerate(rec.stamps_ns)]
    events += [(int(s), 1, i) for i, s in enumerate(rec.speed_stamps_ns)]
    events += [(int(s), 2, i) for i, s in enumerate(rec.kick_stamps_ns)]
    with BagWriter(path) as bag:
        bag.add_topic("/caster/state", "sensor_msgs/msg/JointState")
        bag.add_topic("/towing/velocity", "geometry_msgs/msg/TwistStamped")
        bag.add_topic("/caster/kick", "std_msgs/msg/Float64")
        for stamp, kind, i in sorted(events):
            if kind == 2:
                bag.write("/caster/kick", serialize_message(Float64(data=0.1)), stamp)
                continue
            if kind == 0:
                msg, topic = JointState(name=["caster"], position=[float(rec.angle_rad[i])]), "/caster/state"
            else:
                msg, topic = TwistStamped(), "/towing/velocity"
                msg.twist.linear.x = float(rec.speed_m_s[i])
            msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(stamp, 1_000_000_000)
            bag.write(topic, serialize_message(msg), stamp)


@pytest.fixture(scope="module")
def runs():
    return kicked_runs("rigid_caster", "takacs2005_trolley", TRUTH, SPEEDS, 0.1, 2.5)


@pytest.fixture(scope="module")
def graph_bag(runs, tmp_path_factory):
    t, clean = runs
    rng = np.random.default_rng(426)
    angles, std = noisy(clean, rng)
    path = tmp_path_factory.mktemp("identify_map") / "treadmill"
    _write_graph_bag(path, record(t, angles, std, SPEEDS, rng))
    return path


def test_build_map_writes_the_fitted_sets_map_named_by_the_identification(graph_bag, tmp_path):
    proc = run_shimmy(
        "identify",
        str(graph_bag),
        *FIT,
        "--out",
        "my_trolley.yaml",
        "--json",
        "--build-map",
        *GRID,
        cwd=tmp_path,
    )
    assert proc.returncode == 0, proc.stderr
    result = json.loads(proc.stdout)
    map_file = tmp_path / "my_trolley.nc"  # beside --out, its name
    assert map_file.is_file() and result["risk_map"]["written"] == "my_trolley.nc"
    assert result["risk_map"]["grid"] == [1, 2]
    risk_map = read_map(map_file)
    fitted = result["identification"]["parameters"]
    assert risk_map.model == "rigid_caster" and risk_map.parameter_set == "my_trolley"
    assert risk_map.parameters["lateral_damping"] == pytest.approx(
        fitted["lateral_damping"]["value"], rel=1e-12
    )
    assert "caster_length" not in risk_map.parameters  # an axis of this map
    fixed = result["identification"]["fixed"]
    for name, value in risk_map.parameters.items():
        expected = fitted[name]["value"] if name in fitted else fixed[name]
        assert value == pytest.approx(expected, rel=1e-12), name
    provenance = risk_map.provenance
    assert provenance["bags"] == [{"path": str(graph_bag), "sha256": result["bags"][0]["sha256"]}]
    assert len(provenance["bags"][0]["sha256"]) == 64
    assert provenance["command"].startswith("shimmy identify ") and "--build-map" in provenance["command"]
    assert risk_map.command == provenance["command"]
    for name, p in fitted.items():
        assert provenance["fit"][name]["value"] == pytest.approx(p["value"], rel=1e-12)
        assert provenance["fit"][name]["ci95"] == pytest.approx(p["ci95"], rel=1e-12)
        assert p["ci95"][0] <= TRUTH[name] <= p["ci95"][1]
    assert provenance["fit"]["verdict"].startswith("consistent")

    proc = run_shimmy(
        "maps",
        "query",
        "my_trolley.nc",
        "--speed",
        "5",
        "--set",
        "caster_length=0.065",
        "--json",
        cwd=tmp_path,
    )
    assert proc.returncode == 0, proc.stderr
    answer = json.loads(proc.stdout)
    assert answer["inside_grid"] and answer["region"] in REGIONS
    assert answer["linearly_stable"] is True  # the identified wheel at 5 m/s (root -1.0 +- 43.5j 1/s)
    info = run_shimmy("maps", "info", "my_trolley.nc", "--json", cwd=tmp_path)
    assert json.loads(info.stdout)["provenance"]["bags"][0]["sha256"] == result["bags"][0]["sha256"]


def test_a_map_built_otherwise_has_no_provenance():
    from shimmy_ros.maps.lookup import shipped_map_path

    assert read_map(shipped_map_path("rigid_caster", "takacs2005_trolley")).provenance == {}


@pytest.mark.parametrize(
    "extra, said",
    [
        (["--build-map", "--grid", "towing_speed=5:5"], "a grid axis is NAME=LO:HI:N"),
        (["--build-map", "--grid", "towing_speed=5:x:1"], "with numbers"),
        (["--build-map", "--grid", "castor_length=0.05:0.06:2"], "has no parameter castor_length"),
        (["--build-map"], "--build-map needs the map's grid"),
        (["--grid", "towing_speed=5:5:1"], "go with --build-map"),
    ],
)
def test_a_bad_map_request_is_a_one_line_error_before_the_identification(graph_bag, tmp_path, extra, said):
    proc = run_shimmy("identify", str(graph_bag), *FIT, "--out", "my_trolley.yaml", *extra, cwd=tmp_path)
    assert proc.returncode == 2
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and said in lines[0], proc.stderr
    assert not list(tmp_path.iterdir())  # nothing fitted, nothing written


def test_noise_free_responses_give_intervals_of_the_angle_resolution(runs):
    t, clean = runs
    rng = np.random.default_rng(0)
    rec = record(t, clean, np.zeros(len(SPEEDS)), SPEEDS, rng)
    responses = find_responses(
        rec.stamps_ns,
        rec.angle_rad,
        speed=(rec.speed_stamps_ns, rec.speed_m_s),
        kick_stamps_ns=rec.kick_stamps_ns,
    )
    measured, points = measure_responses(responses)
    assert len(points) == len(SPEEDS)
    assert all(m.residual_rms_rad < 1e-6 for m in measured.values())  # noise-free: the floor applies
    fit = identify("rigid_caster", "takacs2005_trolley", None, points, list(TRUTH))
    assert not fit.poor_fit and math.isfinite(fit.chi2_reduced)
    for p in fit.parameters:
        half = 0.5 * (p.ci95[1] - p.ci95[0])
        print(f"\n{p.name}: truth {TRUTH[p.name]}, fitted {p.value:.8g} +- {half / p.value:.2e} (relative)")
        assert math.isfinite(half) and 1e-6 < half / p.value < 0.02
        assert p.ci95[0] <= TRUTH[p.name] <= p.ci95[1]
    assert fitted_values(fit)["caster_length"] == pytest.approx(TRUTH["caster_length"], rel=1e-3)
