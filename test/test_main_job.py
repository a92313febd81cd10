"""The main job: the default scenario on the in-process graph shows bistable shimmy and its suppression."""

import json
import subprocess
import sys

from conftest import node_subprocess_env


def test_default_scenario_kicks_into_shimmy_and_the_damper_suppresses_it(tmp_path):
    proc = subprocess.run(
        [sys.executable, "-m", "shimmy_ros.cli.main", "run", "--duration", "10", "--output", str(tmp_path)],
        env=node_subprocess_env(),
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert proc.returncode == 0, proc.stderr
    summary = json.loads(proc.stdout)
    assert summary == json.loads((tmp_path / "summary.json").read_text())
    assert (tmp_path / "caster_angle.csv").is_file()
    assert summary["model"] == "brush_sliding" and summary["sim_time_s"] >= 10.0
    # Every state reached the recorder: the graph keeps up at 500 Hz.
    nodes = summary["nodes"]
    assert nodes["/shimmy_recorder"]["received"] >= 0.99 * nodes["/shimmy_sim"]["published"]
    quiet, small_kick, shimmy, damped = summary["phases"]  # split at the kicks and the damper switch
    assert quiet["peak_abs_caster_angle_rad"] == 0.0
    assert small_kick["peak_abs_caster_angle_rad"] < 0.05  # the small kick stays small: stable rolling
    assert shimmy["final_amplitude_rad"] > 0.15  # the large kick ends on the shimmy cycle, damper off
    assert damped["final_amplitude_rad"] < 0.1 * shimmy["final_amplitude_rad"]  # suppressed
    assert [e.get("damper", {}).get("mode") for e in summary["events"] if "damper" in e] == ["passive"]
