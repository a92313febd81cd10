"""The main job: the default scenario on the in-process graph shows bistable shimmy and its suppression."""

import json
import subprocess
import sys
import time
from collections import Counter

import numpy as np
from conftest import node_subprocess_env
from matplotlib.image import imread
from mcap_ros2.reader import read_ros2_messages
from rosbags.rosbag2 import Reader
from rosbags.typesys import Stores, get_typestore


def test_default_scenario_kicks_into_shimmy_and_the_damper_suppresses_it(tmp_path):
    wall = time.monotonic()
    proc = subprocess.run(
        # the scenario's own 20 s: the monitor needs a few periods after each event to say what it is
        [sys.executable, "-m", "shimmy_ros.cli.main", "run", "--output", str(tmp_path)],
        env=node_subprocess_env(),
        capture_output=True,
        text=True,
        timeout=120,
    )
    wall = time.monotonic() - wall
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
    assert summary["model"] == "brush_sliding" and summary["sim_time_s"] >= 20.0
    # Every message published on a recorded topic is in the bag, read by two third-party readers.
    assert published["/caster/state"] == summary["nodes"]["/shimmy_sim"]["published"] >= 5000
    assert summary["recorded"] == published and summary["recorder_error"] is None
    bag = tmp_path / "bag"
    assert summary["bag"] == str(bag)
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
        image = imread(path)
        assert image.shape[0] > 100 and image.shape[1] > 100 and np.ptp(image) > 0, path
    numbers = json.loads((tmp_path / "report" / "summary.json").read_text())
    assert {t: v["count"] for t, v in numbers["topics"].items()} == published
    peak = max(p["peak_abs_caster_angle_rad"] for p in summary["phases"])
    assert numbers["caster"]["peak_abs_angle_rad"] == peak
    assert numbers["run"]["model"] == "brush_sliding" and numbers["run"]["caster_length_m"] == 0.02
    assert f"{published['/caster/state']}" in (tmp_path / "report" / "summary.md").read_text()
    quiet, small_kick, shimmy, damped = summary["phases"]  # split at the kicks and the damper switch
    assert quiet["peak_abs_caster_angle_rad"] == 0.0
    assert small_kick["peak_abs_caster_angle_rad"] < 0.05  # the small kick stays small: stable rolling
    assert shimmy["final_amplitude_rad"] > 0.15  # the large kick ends on the shimmy cycle, damper off
    assert damped["final_amplitude_rad"] < 0.1 * shimmy["final_amplitude_rad"]  # suppressed
    assert [e.get("damper", {}).get("mode") for e in summary["events"] if "damper" in e] == ["passive"]
    # The monitor's story, phase by phase (levels of monitor/estimate as the driver received them).
    at_end = [p["monitor_level_at_end"] for p in summary["phases"]]
    spent = [p["monitor_time_at_level_s"] for p in summary["phases"]]
    print(f"TIMING main job monitor levels at phase ends {at_end}, time at levels {spent}")
    # bistable point: WARN from the start, and the small kick (below the map's threshold) is no shimmy
    assert quiet["monitor_highest_level"] == "WARN" and small_kick["monitor_highest_level"] == "WARN"
    assert spent[0]["WARN"] > 0.5 * (quiet["end_s"] - quiet["start_s"]) and spent[1]["ERROR"] == 0.0
    # the large kick: ERROR within the phase, still at its end (the cycle persists, damper off)
    assert shimmy["monitor_level_at_end"] == "ERROR" and spent[2]["ERROR"] > 1.0
    # the damper suppresses it: back to WARN (still a bistable point) before the run ends
    assert damped["monitor_level_at_end"] == "WARN" and spent[3]["WARN"] > 1.0
    # the report, from the bag, says the same per phase (its clock: the states' receive times)
    for live, from_bag in zip(summary["phases"], numbers["phases"], strict=True):
        assert live["monitor_level_at_end"] == from_bag["monitor_level_at_end"]
        for level, seconds in live["monitor_time_at_level_s"].items():
            assert abs(from_bag["monitor_time_at_level_s"][level] - seconds) < 0.5, (live, from_bag)
    assert "## Phases of the scenario" in (tmp_path / "report" / "summary.md").read_text()
    # The damper's mode per phase (sampled by the driver): off until the switch, then passive.
    modes = [p["damper_mode_at_end"] for p in summary["phases"]]
    in_mode = [p["damper_time_in_mode_s"] for p in summary["phases"]]
    print(f"TIMING main job damper modes at phase ends {modes}, time in modes {in_mode}")
    assert modes == ["off", "off", "off", "passive"]
    assert set(in_mode[2]) == {"off"} and in_mode[3]["passive"] > 0.9 * (damped["end_s"] - damped["start_s"])
    # The report's, from the damper's 1 Hz diagnostics in the bag: the same wherever it has a report.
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
