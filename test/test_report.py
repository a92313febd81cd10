"""`shimmy report`: figures and summary of a bag built here from messages of known content.

The bags hold real ROS 2 messages serialised with rclpy (the report itself decodes them with the
MCAP file's own schemas, without rclpy). Expected numbers are the ones put in: message counts,
a 2 Hz sine of amplitude 0.1 rad, a WARN at 6 s; stability classifications are checked against
single-point `characteristic_roots` and the papers' boundaries (brush tyre V_cr = 0.1556 m/s at
l = 0.02 m, Fig 7 of the brush paper; trolley l_cr = 0.04603 m, thesis eq (87)).
"""

from __future__ import annotations

import json
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from conftest import REPO_ROOT
from matplotlib.figure import Figure
from matplotlib.image import imread

from shimmy_ros import __version__
from shimmy_ros.bag.writer import BagWriter
from shimmy_ros.cli.main import main
from shimmy_ros.models import create_model
from shimmy_ros.report import DEFAULT_PANELS, build_report, load_run_data
from shimmy_ros.report.panels import (
    CasterStatePanel,
    DiagnosticsPanel,
    Panel,
    StabilityChartPanel,
    running_oscillation,
)

T0 = 1_700_000_000_000_000_000  # ns
LATENCY_NS = 300_000  # receive time after the stamp
STATE_HZ = 500
DURATION_S = 10.0
AMPLITUDE_RAD = 0.1
FREQ_HZ = 2.0
WARN_AT_S = 6.0
SIM_STATUS = "/shimmy_sim: simulation"
MONITOR_STATUS = "/shimmy_monitor: shimmy"
KICKS = ((1.0, 0.2), (4.0, 2.0))  # (t s, rad/s)
BRUSH_CONFIG = {
    "package_version": __version__,
    "scenario": None,
    "scenario_name": "report_test_brush",
    "model": "brush_sliding",
    "parameter_set": "beregi_table1",
    "model_options": {},
    "parameters": {"caster_length": 0.02, "towing_speed": 0.13, "yaw_damping": 0.0},
    "config_files": {},
    "map_file": None,
    "map_sha256": None,
    "recorder": {},
    "damper": {"mode": "off"},
}
RIGID_CONFIG = {
    **BRUSH_CONFIG,
    "scenario_name": "report_test_trolley",
    "model": "rigid_caster",
    "parameter_set": "takacs2005_trolley",
    "parameters": {"caster_length": 0.05, "towing_speed": 5.0},
}


def serialize(msg) -> bytes:
    from rclpy.serialization import serialize_message

    return serialize_message(msg)


def stamp(msg, ns: int) -> None:
    msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(ns, 1_000_000_000)


def write_brush_bag(bag_dir, run_config=BRUSH_CONFIG) -> dict[str, int]:
    """Write every topic the report reads (and /clock); return the messages written per topic."""
    from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
    from geometry_msgs.msg import TwistStamped, WrenchStamped
    from rosgraph_msgs.msg import Clock
    from sensor_msgs.msg import JointState
    from std_msgs.msg import Float64, Float64MultiArray, MultiArrayDimension

    from shimmy_ros.estimation.monitor import ESTIMATE_FIELDS

    types = {
        "/caster/state": "sensor_msgs/msg/JointState",
        "/caster/tyre_wrench": "geometry_msgs/msg/WrenchStamped",
        "/damper/torque_command": "geometry_msgs/msg/WrenchStamped",
        "/towing/velocity": "geometry_msgs/msg/TwistStamped",
        "/caster/kick": "std_msgs/msg/Float64",
        "/diagnostics": "diagnostic_msgs/msg/DiagnosticArray",
        "/clock": "rosgraph_msgs/msg/Clock",
        "/monitor/estimate": "std_msgs/msg/Float64MultiArray",
    }
    counts = dict.fromkeys(types, 0)
    events = []  # (log time ns, topic, message)
    n = int(DURATION_S * STATE_HZ)
    torque = 0.0
    for i in range(n):
        t = i / STATE_HZ
        ns = T0 + i * 1_000_000_000 // STATE_HZ
        w = 2 * math.pi * FREQ_HZ
        angle, rate = AMPLITUDE_RAD * math.sin(w * t), AMPLITUDE_RAD * w * math.cos(w * t)
        if i % 10 == 0:  # damper at 50 Hz
            torque = -0.05 * rate
            cmd = WrenchStamped()
            stamp(cmd, ns)
            cmd.wrench.torque.z = torque
            events.append((ns + LATENCY_NS, "/damper/torque_command", cmd))
        # The caster joint second: the report must look it up by name.
        msg = JointState(name=["wheel_spin", "caster"], position=[3.0 * t, angle], velocity=[3.0, rate])
        msg.effort = [0.0, torque]
        stamp(msg, ns)
        events.append((ns + LATENCY_NS, "/caster/state", msg))
        if (i + 1) % 5 == 0:
            wrench = WrenchStamped()
            stamp(wrench, ns)
            wrench.wrench.force.y = 50.0 * angle
            wrench.wrench.torque.z = -0.4 * angle
            events.append((ns + LATENCY_NS, "/caster/tyre_wrench", wrench))
        if i % 5 == 0:
            clock = Clock()
            clock.clock.sec, clock.clock.nanosec = divmod(ns, 1_000_000_000)
            events.append((ns + LATENCY_NS, "/clock", clock))
        if i % 50 == 0:  # 10 Hz speed ramp 0.13 -> 0.15 m/s
            tw = TwistStamped()
            stamp(tw, ns)
            tw.twist.linear.x = 0.13 + 0.02 * t / DURATION_S
            events.append((ns + LATENCY_NS, "/towing/velocity", tw))
        if i % 25 == 0:  # the monitor's estimate at 20 Hz: WARN for the first second, then OK
            estimate = Float64MultiArray(data=[math.nan] * len(ESTIMATE_FIELDS))
            estimate.layout.dim = [
                MultiArrayDimension(label=",".join(ESTIMATE_FIELDS), size=len(ESTIMATE_FIELDS), stride=1)
            ]
            values = {
                "level": 1.0 if t < 1.0 else 0.0,
                "frequency_hz": FREQ_HZ,
                "amplitude_rad": AMPLITUDE_RAD,
            }
            estimate.data = [values.get(name, math.nan) for name in ESTIMATE_FIELDS]
            events.append((ns + LATENCY_NS, "/monitor/estimate", estimate))
        if i % STATE_HZ == 0:  # 1 Hz diagnostics
            sim_level = DiagnosticStatus.WARN if abs(t - WARN_AT_S) < 1e-9 else DiagnosticStatus.OK
            arr = DiagnosticArray()
            stamp(arr, ns)
            arr.status = [
                DiagnosticStatus(level=sim_level, name=SIM_STATUS, message="late" if sim_level else "ok"),
                DiagnosticStatus(level=DiagnosticStatus.OK, name=MONITOR_STATUS, message="ok"),
            ]
            events.append((ns + LATENCY_NS, "/diagnostics", arr))
    for t_kick, kick in KICKS:
        events.append((T0 + int(t_kick * 1e9) + LATENCY_NS, "/caster/kick", Float64(data=kick)))
    events.sort(key=lambda e: e[0])
    with BagWriter(bag_dir, metadata=run_config) as writer:
        for topic, type_name in types.items():
            writer.add_topic(topic, type_name)
        for log_ns, topic, msg in events:
            writer.write(topic, serialize(msg), log_ns)
            counts[topic] += 1
    return counts


def write_state_only_bag(bag_dir, run_config, namespace="/trolley") -> int:
    """Only a caster state (namespaced), a decaying 7.2 Hz oscillation; returns its message count."""
    from sensor_msgs.msg import JointState

    n = 2000
    with BagWriter(bag_dir, metadata=run_config) as writer:
        writer.add_topic(f"{namespace}/caster/state", "sensor_msgs/msg/JointState")
        for i in range(n):
            t = i / STATE_HZ
            ns = T0 + i * 2_000_000
            angle = 0.05 * math.exp(-0.2 * t) * math.sin(45.0 * t)
            msg = JointState(name=["caster"], position=[angle], velocity=[45.0 * 0.05 * math.cos(45.0 * t)])
            stamp(msg, ns)
            writer.write(f"{namespace}/caster/state", serialize(msg), ns + LATENCY_NS)
    return n


def run_cli(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "shimmy_ros.cli.main", *args],
        cwd=REPO_ROOT,
        capture_output=True,
        text=True,
        timeout=120,
    )


def assert_png_with_content(path) -> None:
    assert path.is_file() and path.stat().st_size > 1000, path
    assert path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    image = imread(path)
    assert image.ndim == 3 and image.shape[0] > 100 and image.shape[1] > 100
    rgb = np.round(image[..., :3] * 255).astype(np.uint32)
    colours = np.unique((rgb[..., 0] << 16) | (rgb[..., 1] << 8) | rgb[..., 2])
    assert colours.size > 10, f"{path} is (nearly) uniform: {colours.size} colours"


@pytest.fixture(scope="module")
def brush_report(tmp_path_factory):
    root = tmp_path_factory.mktemp("brush")
    counts = write_brush_bag(root / "bag")
    result = build_report(root / "bag", root / "report")
    return counts, result


def test_every_default_panel_is_a_decodable_png(brush_report):
    _, result = brush_report
    assert result.failed == {}
    assert result.skipped == {}
    assert set(result.figures) == {p.name for p in DEFAULT_PANELS}
    for path in result.figures.values():
        assert_png_with_content(path)
    md = result.summary_md.read_text()
    for path in result.figures.values():
        assert path.name in md


def test_summary_numbers_match_what_was_written(brush_report):
    counts, result = brush_report
    summary = json.loads(result.summary_json.read_text())
    assert summary == json.loads(json.dumps(result.summary))  # the dict returned is the file written
    assert {name: t["count"] for name, t in summary["topics"].items()} == counts
    assert summary["bag"]["message_count"] == sum(counts.values())
    assert summary["topics"]["/caster/state"]["rate_hz"] == pytest.approx(STATE_HZ, rel=1e-9)
    assert summary["topics"]["/caster/tyre_wrench"]["rate_hz"] == pytest.approx(STATE_HZ / 5, rel=1e-9)
    assert summary["topics"]["/diagnostics"]["rate_hz"] == pytest.approx(1.0, rel=1e-9)
    assert summary["bag"]["duration_s"] == pytest.approx(DURATION_S - 1 / STATE_HZ, abs=1e-9)
    run = summary["run"]
    assert (run["scenario_name"], run["model"], run["parameter_set"]) == (
        "report_test_brush",
        "brush_sliding",
        "beregi_table1",
    )
    assert run["package_version"] == __version__
    caster = summary["caster"]
    assert caster["samples"] == counts["/caster/state"]
    assert caster["peak_abs_angle_rad"] == pytest.approx(AMPLITUDE_RAD, abs=1e-4)
    assert caster["final_amplitude_rad"] == pytest.approx(AMPLITUDE_RAD, abs=1e-4)
    assert caster["dominant_frequency_hz"] == pytest.approx(FREQ_HZ, abs=1e-3)
    diag = summary["diagnostics"]
    assert set(diag) == {SIM_STATUS, MONITOR_STATUS}
    assert (diag[SIM_STATUS]["max_level"], diag[SIM_STATUS]["max_level_name"]) == (1, "WARN")
    assert diag[SIM_STATUS]["first_max_t_s"] == pytest.approx(WARN_AT_S, abs=1e-6)
    assert diag[SIM_STATUS]["first_max_message"] == "late"
    assert diag[SIM_STATUS]["last_level"] == 0
    assert (diag[MONITOR_STATUS]["max_level_name"], diag[MONITOR_STATUS]["reports"]) == ("OK", 10)
    kicks = [v for k in summary["kicks"] for v in (k["t_s"], k["kick_rad_s"])]
    assert kicks == pytest.approx([v for kick in KICKS for v in kick], abs=1e-9)
    # the monitor's estimates: WARN for the first second (20 estimates of 50 ms), then OK
    spent = summary["panel_values"]["monitor"]["monitor_time_at_level_s"]
    assert spent["WARN"] == pytest.approx(1.0, abs=1e-6) and spent["ERROR"] < 1e-12
    assert spent["OK"] == pytest.approx(DURATION_S - 1.0 - 0.05, abs=1e-6)  # up to the last estimate
    assert summary["towing_speed_mps"]["min"] == pytest.approx(0.13)
    md = result.summary_md.read_text()
    for text in ("report_test_brush", "brush_sliding", "beregi_table1", "/caster/state", SIM_STATUS, "WARN"):
        assert text in md


def test_decoded_series_are_the_values_written(brush_report):
    run = load_run_data(brush_report[1].summary["bag"]["directory"])
    s = run.state
    t = np.arange(len(s)) / STATE_HZ
    assert np.allclose(s.sim_t_s - s.sim_t_s[0], t, atol=1e-9)
    assert np.allclose(s.t_s, t, atol=1e-9)  # receive times since the first message (all share the latency)
    assert np.allclose(s.angle_rad, AMPLITUDE_RAD * np.sin(2 * np.pi * FREQ_HZ * t), atol=1e-12)
    assert np.allclose(s.rate_rad_s, AMPLITUDE_RAD * 2 * np.pi * FREQ_HZ * np.cos(2 * np.pi * FREQ_HZ * t))
    w = run.tyre_wrench
    assert len(w) == len(s) // 5 and w.nonzero_fields() == ["force.y", "torque.z"]
    assert np.allclose(w.field("force.y"), 50.0 * s.angle_rad[4::5])
    cmd = run.damper_command
    assert np.allclose(cmd.torque_nm[:, 2], -0.05 * s.rate_rad_s[::10])
    assert np.allclose(s.effort_nm, np.repeat(cmd.torque_nm[:, 2], 10))
    assert np.allclose(run.kicks.value, [k for _, k in KICKS])
    assert list(run.diagnostics[SIM_STATUS].level) == [1 if i == 6 else 0 for i in range(10)]
    osc = running_oscillation(s)
    inner = (osc.amp_t_s > 1.0) & (osc.amp_t_s < DURATION_S - 1.0)
    assert np.allclose(osc.amplitude_rad[inner], AMPLITUDE_RAD, atol=2e-4)
    assert np.allclose(osc.dominant_hz, FREQ_HZ, atol=0.02)


def max_real_single(model_name, parameter_set, speed, length) -> float:
    model = create_model(model_name, parameter_set, {"towing_speed": speed, "caster_length": length})
    return float(np.nanmax(model.characteristic_roots().real))


def test_brush_chart_has_both_regions_and_classifies_the_run_as_the_model_does(brush_report):
    _, result = brush_report
    chart = result.summary["panel_values"]["stability_chart"]
    assert chart["stable_grid_points"] > 0 and chart["unstable_grid_points"] > 0
    lo, hi = chart["speed_range_mps"]
    assert 0 < lo < 0.13 and hi > 0.15  # covers the run's speeds 0.13 .. 0.15 m/s
    points = chart["operating_points"]
    assert points[0]["towing_speed_mps"] == pytest.approx(0.13)
    assert points[-1]["towing_speed_mps"] == pytest.approx(0.13 + 0.02 * (DURATION_S - 0.1) / DURATION_S)
    for p in (points[0], points[-1]):
        exact = max_real_single("brush_sliding", "beregi_table1", p["towing_speed_mps"], 0.02)
        assert p["max_real_part_1_s"] == pytest.approx(exact, abs=1e-6)
        assert p["stable"] and exact < 0  # below V_cr = 0.1556 m/s: linearly stable (bistable range)
    assert "stable" in result.summary_md.read_text()


def test_brush_chart_boundary_at_the_papers_critical_speed(brush_report):
    """A row at exactly l = 0.02 m: the sign changes between the speeds bracketing V_cr = 0.1556 m/s."""
    _, result = brush_report
    run = load_run_data(result.summary["bag"]["directory"])
    panel = StabilityChartPanel(n_speed=61, n_length=3, speed_factors=(1.0, 1.2), length_factors=(0.5, 1.5))
    chart = panel.compute(run)
    assert chart.lengths_m[1] == pytest.approx(0.02)
    row = chart.stable[1]
    v = chart.speeds_mps
    assert row[v < 0.1550].all() and not row[v > 0.1562].any()


def test_trolley_chart_boundary_at_the_critical_caster_length_and_skipped_panels(tmp_path):
    n = write_state_only_bag(tmp_path / "bag", RIGID_CONFIG)
    result = build_report(tmp_path / "bag", tmp_path / "report")
    assert result.failed == {}
    assert set(result.figures) == {"caster_state", "caster_spectrogram", "risk_map", "stability_chart"}
    for path in result.figures.values():
        assert_png_with_content(path)
    reasons = result.skipped
    assert set(reasons) == {"tyre_wrench", "damper_torque", "diagnostics", "monitor"}
    assert "caster/tyre_wrench" in reasons["tyre_wrench"]
    assert "damper/torque_command" in reasons["damper_torque"]
    assert "diagnostics" in reasons["diagnostics"]
    md = result.summary_md.read_text()
    for name, reason in reasons.items():
        assert f"{name}: {reason}" in md
    assert result.summary["topics"]["/trolley/caster/state"]["count"] == n
    chart = StabilityChartPanel().compute(load_run_data(tmp_path / "bag"))
    l_cr = 0.04603  # thesis eq (87), undamped trolley
    spacing = chart.lengths_m[1] - chart.lengths_m[0]
    below, above = chart.lengths_m < l_cr - spacing, chart.lengths_m > l_cr + spacing
    assert below.any() and above.any()
    assert not chart.stable[below].any() and chart.stable[above].all()
    exact = max_real_single("rigid_caster", "takacs2005_trolley", 5.0, 0.05)
    assert exact < 0 and chart.points_stable.all()
    assert chart.points_max_real_1_s == pytest.approx(np.full(chart.points_stable.size, exact), abs=1e-9)


def test_towing_speed_at_start_is_the_runs_first_speed_not_the_parameter_set_default(tmp_path):
    # The sim's stored parameter is the set's default; the scenario then commands 0.13 m/s at once.
    config = {**BRUSH_CONFIG, "parameters": {**BRUSH_CONFIG["parameters"], "towing_speed": 0.35}}
    write_brush_bag(tmp_path / "bag", run_config=config)
    result = build_report(tmp_path / "bag", tmp_path / "report", panels=())
    run = result.summary["run"]
    assert run["towing_speed_mps"] == pytest.approx(0.13)
    assert run["towing_speed_source"] == "first /towing/velocity message"
    assert json.loads(result.summary_json.read_text())["run"]["towing_speed_mps"] == pytest.approx(0.13)
    md = result.summary_md.read_text()
    assert "towing speed at start: 0.13 m/s (first /towing/velocity message)" in md
    assert "0.35" not in md
    # No speed topic in the bag: the parameter stored in the run configuration is the start speed.
    write_state_only_bag(tmp_path / "state_only", RIGID_CONFIG)
    result = build_report(tmp_path / "state_only", tmp_path / "report2", panels=())
    assert result.summary["run"]["towing_speed_mps"] == pytest.approx(5.0)  # RIGID_CONFIG's parameter
    assert "towing speed at start: 5 m/s (run configuration parameter)" in result.summary_md.read_text()
    # Neither: no number is made up.
    write_state_only_bag(tmp_path / "bare", {"scenario_name": "bare"})
    result = build_report(tmp_path / "bare", tmp_path / "report3", panels=())
    assert result.summary["run"]["towing_speed_mps"] is None
    assert "towing speed at start: — m/s," in result.summary_md.read_text()


class BrokenPanel(Panel):
    name = "broken"
    file_name = "broken.png"

    def draw(self, run, figure=None):
        raise RuntimeError("deliberately broken")


def test_custom_panels_chart_skipped_without_a_model_and_a_failing_panel_is_reported(tmp_path):
    write_state_only_bag(tmp_path / "bag", {"scenario_name": "bare"}, namespace="")
    panels = (BrokenPanel(), CasterStatePanel(), StabilityChartPanel())
    result = build_report(tmp_path / "bag", tmp_path / "report", panels=panels)
    assert result.skipped == {"stability_chart": "the run configuration names no model"}
    assert list(result.figures) == ["caster_state"]
    assert result.failed["broken"].startswith("RuntimeError: deliberately broken")
    md = result.summary_md.read_text()
    assert "stability_chart: the run configuration names no model" in md and "deliberately broken" in md
    assert not (tmp_path / "report" / "broken.png").exists()


def test_panels_draw_into_a_given_subfigure(brush_report):
    run = load_run_data(brush_report[1].summary["bag"]["directory"])
    page = Figure(figsize=(16, 6), layout="constrained")
    left, right = page.subfigures(1, 2)
    assert CasterStatePanel().draw(run, left) is left
    assert DiagnosticsPanel().draw(run, right) is right
    assert len(page.get_axes()) == 3


def test_cli_prints_the_paths_written_and_json(tmp_path, capsys):
    write_state_only_bag(tmp_path / "bag", RIGID_CONFIG)
    proc = run_cli("report", str(tmp_path / "bag"), "--out", str(tmp_path / "out"))
    assert proc.returncode == 0, proc.stderr
    paths = proc.stdout.splitlines()
    assert [p.rsplit("/", 1)[-1] for p in paths] == [
        "caster_state.png",
        "caster_spectrogram.png",
        "risk_map.png",
        "stability_chart.png",
        "summary.md",
        "summary.json",
    ]
    assert all(Path(p).is_file() and Path(p).parent == tmp_path / "out" for p in paths)
    assert "skipped tyre_wrench" in proc.stderr
    # --json in this process (the subprocess above already covers the executable's start-up).
    args = ["report", str(tmp_path / "bag"), "--out", str(tmp_path / "out2"), "--json", "--dpi", "50"]
    assert main(args) == 0
    out = json.loads(capsys.readouterr().out)
    assert set(out["figures"]) == {"caster_state", "caster_spectrogram", "risk_map", "stability_chart"}
    assert set(out["skipped"]) == {"tyre_wrench", "damper_torque", "diagnostics", "monitor"}
    assert out["failed"] == {}
    assert json.loads(Path(out["summary_json"]).read_text())["run"]["model"] == "rigid_caster"


def test_cli_bad_or_unfinished_bag_is_a_one_line_error(tmp_path):
    from sensor_msgs.msg import JointState

    proc = run_cli("report", str(tmp_path / "nope"), "--out", str(tmp_path / "out"))
    assert proc.returncode == 2 and "Traceback" not in proc.stderr
    assert len(proc.stderr.strip().splitlines()) == 1 and "shimmy report: error" in proc.stderr
    # A writer that never closed (killed): the MCAP file has no summary.
    writer = BagWriter(tmp_path / "crashed", metadata=RIGID_CONFIG)
    writer.add_topic("/caster/state", "sensor_msgs/msg/JointState")
    writer.write("/caster/state", serialize(JointState(name=["caster"], position=[0.0])), T0)
    writer.flush()
    proc = run_cli("report", str(tmp_path / "crashed"), "--out", str(tmp_path / "out"))
    assert proc.returncode == 2 and "Traceback" not in proc.stderr
    assert len(proc.stderr.strip().splitlines()) == 1 and "shimmy bag recover" in proc.stderr
    assert not (tmp_path / "out" / "summary.md").exists()


def test_report_modules_import_no_rclpy(tmp_path):
    n = write_state_only_bag(tmp_path / "bag", RIGID_CONFIG)
    code = (
        "import sys\n"
        "import shimmy_ros.report, shimmy_ros.report.run_data, shimmy_ros.report.panels\n"
        "import shimmy_ros.report.build, shimmy_ros.cli.report_cmd\n"
        "from shimmy_ros.report.panels import CasterStatePanel\n"
        f"run = shimmy_ros.report.load_run_data({str(tmp_path / 'bag')!r})\n"
        "CasterStatePanel().draw(run)\n"
        "top = {m.split('.')[0] for m in sys.modules}\n"
        "ros = sorted(m for m in top if m == 'rclpy' or m.endswith('_msgs'))\n"
        "print(len(run.state), ros)\n"
    )
    proc = subprocess.run(
        [sys.executable, "-c", code], cwd=REPO_ROOT, capture_output=True, text=True, timeout=120
    )
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.split(maxsplit=1) == [str(n), "[]\n"]
