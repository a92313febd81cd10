"""The main job: the default scenario on the in-process graph shows bistable shimmy and its suppression."""

import json
import subprocess
import sys
from collections import Counter

import numpy as np
import pytest
from conftest import REPO_ROOT, node_subprocess_env
from matplotlib.image import imread
from mcap_ros2.reader import read_ros2_messages
from rosbags.rosbag2 import Reader
from rosbags.typesys import Stores, get_typestore


def test_default_scenario_tells_the_story_bistable_warn_shimmy_error_active_suppression_margin_warn(
    shared_runs,
):
    # the scenario's own 24 s (the monitor needs a few periods after each event to say what it is), the
    # run of the README's tour
    tmp_path, proc, wall = shared_runs.run(output="tour", timeout=120)
    assert proc.returncode == 0, proc.stderr
    summary = json.loads(proc.stdout)
    published = {t: n for t, n in summary["published"].items() if t != "/parameter_events"}
    phases = [(p.get("peak_abs_caster_angle_rad"), p.get("final_amplitude_rad")) for p in summary["phases"]]
    print(
        f"\nTIMING main job: {wall:.1f} s wall, sim {summary['sim_time_s']} s, published "
        f"{published.get('/caster/state')}, recorded == published: {summary['recorded'] == published}, "
        f"phases {phases}"
    )
    assert summary == json.loads((tmp_path / "summary.json").read_text())
    assert (tmp_path / "caster_angle.csv").is_file()
    assert summary["model"] == "brush_sliding" and summary["sim_time_s"] >= 24.0
    # Every message published on a recorded topic is in the bag, read by two third-party readers.
    assert published["/caster/state"] == summary["nodes"]["/shimmy_sim"]["published"] >= 5000
    assert summary["recorded"] == published and summary["recorder_error"] is None
    bag = tmp_path / "bag"
    assert tmp_path.parent / summary["bag"] == bag  # the path as given, relative to the run's directory
    typestore = get_typestore(Stores.ROS2_JAZZY)
    with Reader(bag) as reader:
        by_rosbags = Counter()
        for conn, _, raw in reader.messages():
            typestore.deserialize_cdr(raw, conn.msgtype)
            by_rosbags[conn.topic] += 1
    assert by_rosbags == published
    mcap_files = list(bag.glob("*.mcap"))
    assert len(mcap_files) == 1
    by_mcap_ros2 = Counter(
        m.channel.topic for m in read_ros2_messages(str(mcap_files[0])) if m.ros_msg is not None
    )
    assert by_mcap_ros2 == published
    # The report: every figure a non-empty image, its numbers those of the bag and of the live run.
    report = summary["report"]
    assert report["failed"] == {} and report["skipped"] == {}
    assert set(report["figures"]) == {
        "caster_state",
        "caster_spectrogram",
        "tyre_wrench",
        "damper_torque",
        "diagnostics",
        "monitor",
        "risk_map",
        "stability_chart",
    }
    for path in report["figures"].values():
        image = imread(tmp_path.parent / path)  # paths as the run printed them, relative to its directory
        assert image.shape[0] > 100 and image.shape[1] > 100 and np.ptp(image) > 0, path
    numbers = json.loads((tmp_path / "report" / "summary.json").read_text())
    assert {t: v["count"] for t, v in numbers["topics"].items()} == published
    peak = max(p["peak_abs_caster_angle_rad"] for p in summary["phases"])
    assert numbers["caster"]["peak_abs_angle_rad"] == peak
    assert numbers["run"]["model"] == "brush_sliding" and numbers["run"]["caster_length_m"] == 0.02
    assert f"{published['/caster/state']}" in (tmp_path / "report" / "summary.md").read_text()
    assert_the_story(summary, tmp_path / "caster_angle.csv", 0.05, 0.15, "main job")
    # The ramp's ERROR is the map's conservative answer: it starts where the answer at l = 0.02 m turns
    # into the linearly unstable boundary cell that holds V_cr = 0.1556 m/s (0.150-0.156 m/s).
    from shimmy_ros.maps import MapQuery, read_map

    ramp_error = next(
        t for t, level in summary["timeline"]["monitor_levels"] if level == "ERROR" and t > 14.0
    )
    speed = float(np.interp(ramp_error, [14.0, 24.0], [0.13, 0.152]))  # the scenario's speed profile
    query = MapQuery(read_map(REPO_ROOT / "config" / "maps" / "brush_sliding_beregi_table1.nc"))
    before, at = (query.at(towing_speed=v, caster_length=0.02) for v in (speed - 0.001, speed + 0.0005))
    assert before["linearly_stable"] and before["region"] == "bistable"
    assert at["boundary_cell"] and not at["linearly_stable"]
    # the report, from the bag, says the same per phase (on the same clock: the sim's from clock_origin_ns)
    for live, from_bag in zip(summary["phases"], numbers["phases"], strict=True):
        assert live["monitor_level_at_end"] == from_bag["monitor_level_at_end"]
        for level, seconds in live["monitor_time_at_level_s"].items():
            assert abs(from_bag["monitor_time_at_level_s"][level] - seconds) < 0.5, (live, from_bag)
    assert "## Phases of the scenario" in (tmp_path / "report" / "summary.md").read_text()
    # The report's damper modes, from the damper's diagnostics in the bag: the same at every phase end
    # where it has a report.
    modes = [p["damper_mode_at_end"] for p in summary["phases"]]
    from_bag = [p["damper_mode_at_end"] for p in numbers["phases"]]
    assert (
        all(b in (live, None) for b, live in zip(from_bag, modes, strict=True)) and from_bag[1:] == modes[1:]
    )
    # The risk map: both kicks at a bistable point, the small one below the map's kick threshold,
    # the large one above it.
    points = numbers["panel_values"]["risk_map"]["operating_points"]
    kicks = [p for p in points if p["what"] == "kick"]
    assert [p["region"] for p in kicks] == ["bistable", "bistable"]
    small, large = kicks
    assert small["kick_rad_s"] < small["kick_threshold_rad_s"]
    assert large["kick_rad_s"] > large["kick_threshold_rad_s"]


def assert_the_story(
    summary: dict, csv_path, small_peak_rad: float, shimmy_peak_rad: float, label: str
) -> None:
    """Assert the monitor-and-damper story of a bistable-point scenario, phase by phase (item 4)."""
    quiet, small_kick, shimmy, ramp = summary["phases"]  # split at the kicks and the speed ramp's start
    at_end = [p["monitor_level_at_end"] for p in summary["phases"]]
    spent = [p["monitor_time_at_level_s"] for p in summary["phases"]]
    modes = [p["damper_mode_at_end"] for p in summary["phases"]]
    in_mode = [p["damper_time_in_mode_s"] for p in summary["phases"]]
    rules = [p["monitor_rules"] for p in summary["phases"]]
    print(
        f"TIMING {label} levels at phase ends {at_end}, time at levels {spent}; damper modes {modes}, "
        f"time in modes {in_mode}; rules {rules}; timeline {summary['timeline']}"
    )
    # 1. Bistable point, before any kick: WARN (bistable), the damper on the map's (linear) schedule.
    assert quiet["peak_abs_caster_angle_rad"] == 0.0
    assert quiet["monitor_highest_level"] == "WARN" and "bistable" in rules[0]
    assert spent[0]["WARN"] > 0.5 * (quiet["end_s"] - quiet["start_s"]) and modes[0] == "scheduled"
    # 2. The small kick (below the map's kick threshold) decays: still WARN, the damper not active.
    assert (
        small_kick["peak_abs_caster_angle_rad"] < small_peak_rad
        and small_kick["monitor_highest_level"] == "WARN"
    )
    assert "active" not in in_mode[1] and modes[1] == "scheduled"
    # 3. The large kick starts shimmy (the linear schedule leaves a bistable point unprotected), the
    # monitor says ERROR, the active law suppresses it, the level and the damper step back.
    assert shimmy["peak_abs_caster_angle_rad"] > shimmy_peak_rad and spent[2]["ERROR"] > 1.0
    assert "committed_shimmy" in rules[2] and in_mode[2].get("active", 0.0) > 1.0
    # the fast path: ERROR within half a period of the swing passing the unstable cycle, the damper
    # active within 1 s of the kick, the angle below 0.02 rad within 2.5 s of it (measured by the run)
    assert shimmy["kick_to_error_s"] <= shimmy["kick_to_damper_active_s"] <= 1.0
    assert shimmy["settled_below_rad"] == pytest.approx(0.02) and shimmy["kick_to_settled_s"] <= 2.5
    assert small_kick["kick_to_error_s"] is None and small_kick["kick_to_damper_active_s"] is None
    assert shimmy["final_amplitude_rad"] < 0.01 and at_end[2] == "WARN" and modes[2] == "scheduled"
    kick_s = shimmy["start_s"]
    error_s = next(t for t, level in summary["timeline"]["monitor_levels"] if level == "ERROR")
    active_s = next(t for t, mode in summary["timeline"]["damper_modes"] if mode == "active")
    t, angle = np.loadtxt(csv_path, delimiter=",", skiprows=1).T
    after = t >= active_s
    # suppressed: from the damper's switch to active until the angle stays below 0.02 rad
    above = np.flatnonzero(after & (np.abs(angle) >= 0.02))
    suppressed_s = t[above[-1]] - active_s if above.size else 0.0
    print(
        f"TIMING {label} kick -> ERROR {error_s - kick_s:.2f} s, ERROR -> active "
        f"{active_s - error_s:.2f} s, active -> below 0.02 rad {suppressed_s:.2f} s"
    )
    assert error_s - kick_s == pytest.approx(shimmy["kick_to_error_s"], abs=1e-3)
    assert active_s - kick_s == pytest.approx(shimmy["kick_to_damper_active_s"], abs=1e-3)
    assert active_s - error_s < 0.5 and suppressed_s < 2.5
    # 4. The speed ramp towards a region boundary: the monitor warns of the map's margin before
    # anything grows. Where the ramp enters the map's cell that holds the boundary, the map cannot say
    # on which side the point is and answers for the cell's worst corner (linearly unstable): ERROR,
    # and the damper goes active before anything grows, never after.
    assert "near_boundary" in rules[3] and ramp["final_amplitude_rad"] < 0.01
    assert ramp["peak_abs_caster_angle_rad"] < 0.01
    ramp_errors = [t for t, level in summary["timeline"]["monitor_levels"]
                   if level == "ERROR" and t >= ramp["start_s"]]  # fmt: skip
    if ramp_errors:
        assert "linearly_unstable" in rules[3]
        assert spent[3]["WARN"] > spent[3]["ERROR"]  # the margin's WARN came first, for most of the ramp
        assert in_mode[3].get("active", 0.0) == pytest.approx(spent[3]["ERROR"], abs=0.1)
    else:
        assert ramp["monitor_highest_level"] == "WARN" and "active" not in in_mode[3]
    assert [e.get("damper", {}).get("mode") for e in summary["events"] if "damper" in e] == []


def test_trolley_isola_scenario_tells_the_same_story(tmp_path):
    """The trolley inside its isola (thesis ch. 4, Figs 40-47), played as a user plays a scenario."""
    proc = subprocess.run(
        [
            sys.executable,
            "-m",
            "shimmy_ros.cli.main",
            "run",
            "--scenario",
            "rigid_caster_isola_kick",
            "--output",
            str(tmp_path),
        ],
        env=node_subprocess_env(),
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert proc.returncode == 0, proc.stderr
    summary = json.loads(proc.stdout)
    assert summary["model"] == "rigid_caster" and summary["parameter_set"] == "takacs2005_trolley_isola"
    assert summary["report"]["failed"] == {}
    # the small hit (30 rad/s, below the map's 68 rad/s) rings to 0.28 rad and dies; the large one
    # (120 rad/s) reaches the isola's cycle of about 1.2 rad
    assert_the_story(summary, tmp_path / "caster_angle.csv", 0.5, 0.5, "trolley isola")
