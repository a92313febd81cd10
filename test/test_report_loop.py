"""The report of a closed-loop run: operating points on the risk map, the damper mode over time and per phase.

Bags are built here from messages of known content (serialised with rclpy, decoded by the report
with the MCAP file's own schemas): a towing-speed ramp, the monitor's levels, two kicks, and the
damper's diagnostics switching mode at known times, with the key the ``auto`` mode reports
(``effective_mode``) or the one the fixed modes report (``mode``). Expected numbers are the ones put
in; the map's regions are read from the shipped map file itself.
"""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from matplotlib.colors import to_rgba
from test_report import BRUSH_CONFIG, LATENCY_NS, T0, assert_png_with_content, serialize, stamp

from shimmy_ros.maps.compute import REGIONS
from shimmy_ros.maps.lookup import shipped_map_path
from shimmy_ros.maps.risk_map import read_map
from shimmy_ros.report import build_report, load_run_data
from shimmy_ros.report.panels import MonitorPanel, RiskMapPanel
from shimmy_ros.report.risk_map_panel import LEVEL_COLORS
from shimmy_ros.scenario import Scenario, phase_modes, phase_summary

STATE_HZ = 100
DURATION_S = 10.0
DAMPER_STATUS = "/shimmy_damper: damper"
MONITOR_STATUS = "/shimmy_monitor: shimmy caster"
KICKS = ((3.05, 0.1), (5.05, 2.0))  # (t s, rad/s); between speed commands, so the speed holding is clear
SCENARIO = Scenario(
    name="report_loop_test",
    duration=DURATION_S,
    model="brush_sliding",
    parameter_set="beregi_table1",
    speed_profile=((0.0, 0.13), (DURATION_S, 0.15)),
    impulses=tuple((round(t), k) for t, k in KICKS),  # phases split at 3 and 5 s
    damper=((0.0, {"mode": "off"}), (6.0, {"mode": "passive"})),
)
# Damper reports (t s, key-values): 1 Hz at 0.5, 1.5, ... and at once on a mode change.
FIXED_MODES = [(t + 0.5, {"mode": "off" if t + 0.5 < 6.5 else "passive"}) for t in range(10)]
AUTO_SWITCHES = ((0.0, "floor"), (5.2, "active"), (8.2, "scheduled"))


def auto_mode(t: float) -> str:
    return [m for at, m in AUTO_SWITCHES if at <= t][-1]


AUTO_MODES = [
    (t, {"mode": "auto", "effective_mode": auto_mode(t), "damping_Nms_per_rad": "0.1"})
    for t in sorted({*(i + 0.5 for i in range(10)), 5.2, 8.2})
]


def speed_at(t: float) -> float:
    return 0.13 + 0.02 * t / DURATION_S


def monitor_level(t: float) -> float:
    return 2.0 if 5.0 <= t < 7.5 else 1.0  # WARN (bistable), ERROR after the large kick


def write_loop_bag(bag_dir, damper_reports, run_config=None) -> dict:
    """Write state, speed, kicks, monitor estimates and diagnostics; return what was written."""
    from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
    from geometry_msgs.msg import TwistStamped
    from sensor_msgs.msg import JointState
    from std_msgs.msg import Float64, Float64MultiArray, MultiArrayDimension

    from shimmy_ros.bag.writer import BagWriter
    from shimmy_ros.estimation.monitor import ESTIMATE_FIELDS

    config = run_config or {**BRUSH_CONFIG, "scenario_name": SCENARIO.name, "scenario": SCENARIO.as_dict()}
    types = {
        "/caster/state": "sensor_msgs/msg/JointState",
        "/towing/velocity": "geometry_msgs/msg/TwistStamped",
        "/caster/kick": "std_msgs/msg/Float64",
        "/diagnostics": "diagnostic_msgs/msg/DiagnosticArray",
        "/monitor/estimate": "std_msgs/msg/Float64MultiArray",
    }
    events = []  # (log time ns, topic, message)
    speeds, levels = [], []
    for i in range(int(DURATION_S * STATE_HZ)):
        t = i / STATE_HZ
        ns = T0 + i * 1_000_000_000 // STATE_HZ
        amplitude = 0.2 if 5.05 <= t < 7.0 else 0.01
        msg = JointState(name=["caster"], position=[amplitude * math.sin(2 * math.pi * t)], velocity=[0.0])
        stamp(msg, ns)
        events.append((ns + LATENCY_NS, "/caster/state", msg))
        if i % 10 == 0:  # 10 Hz speed commands
            tw = TwistStamped()
            stamp(tw, ns)
            tw.twist.linear.x = speed_at(t)
            speeds.append(speed_at(t))
            events.append((ns + LATENCY_NS, "/towing/velocity", tw))
        if i % 5 == 0:  # 20 Hz estimates
            estimate = Float64MultiArray()
            estimate.layout.dim = [
                MultiArrayDimension(label=",".join(ESTIMATE_FIELDS), size=len(ESTIMATE_FIELDS), stride=1)
            ]
            values = {"level": monitor_level(t), "amplitude_rad": amplitude, "frequency_hz": 1.0}
            estimate.data = [values.get(name, math.nan) for name in ESTIMATE_FIELDS]
            levels.append(monitor_level(t))
            events.append((ns + LATENCY_NS, "/monitor/estimate", estimate))
    for t_kick, kick in KICKS:
        events.append((T0 + round(t_kick * 1e9) + LATENCY_NS, "/caster/kick", Float64(data=kick)))
    for t, values in damper_reports:
        arr = DiagnosticArray()
        stamp(arr, T0 + round(t * 1e9))
        arr.status = [
            DiagnosticStatus(
                level=DiagnosticStatus.OK,
                name=DAMPER_STATUS,
                message=f"mode {values['mode']}",
                values=[KeyValue(key=k, value=v) for k, v in values.items()],
            ),
            # Another node's status with a `mode` key: not the damper's.
            DiagnosticStatus(
                level=DiagnosticStatus.OK,
                name=MONITOR_STATUS,
                message="ok",
                values=[KeyValue(key="mode", value="estimating")],
            ),
        ]
        events.append((T0 + round(t * 1e9) + LATENCY_NS, "/diagnostics", arr))
    events.sort(key=lambda e: e[0])
    with BagWriter(bag_dir, metadata=config) as writer:
        for topic, type_name in types.items():
            writer.add_topic(topic, type_name)
        for log_ns, topic, msg in events:
            writer.write(topic, serialize(msg), log_ns)
    return {"speeds": np.array(speeds), "levels": np.array(levels)}


@pytest.fixture(scope="module")
def auto_bag(tmp_path_factory):
    root = tmp_path_factory.mktemp("auto")
    written = write_loop_bag(root / "bag", AUTO_MODES)
    return root / "bag", written


@pytest.fixture(scope="module")
def fixed_report(tmp_path_factory):
    root = tmp_path_factory.mktemp("fixed")
    write_loop_bag(root / "bag", FIXED_MODES)
    return build_report(root / "bag", root / "report", panels=(MonitorPanel(),))


def test_diagnostic_key_values_are_kept_and_the_damper_mode_prefers_effective_mode(auto_bag, fixed_report):
    run = load_run_data(auto_bag[0])
    damper = run.diagnostics[DAMPER_STATUS]
    assert damper.values[0] == {"mode": "auto", "effective_mode": "floor", "damping_Nms_per_rad": "0.1"}
    assert damper.value("damping_Nms_per_rad") == ("0.1",) * len(damper)
    assert run.diagnostics[MONITOR_STATUS].value("mode") == ("estimating",) * len(damper)
    modes = run.damper_modes()
    assert modes.status == DAMPER_STATUS  # the monitor's `mode` key is no damper's
    assert modes.mode == tuple(v["effective_mode"] for _, v in AUTO_MODES)
    assert modes.t_s == pytest.approx([t for t, _ in AUTO_MODES], abs=1e-9)
    got = modes.transitions()
    assert [m for _, m in got] == [m for _, m in AUTO_SWITCHES]
    assert [t for t, _ in got] == pytest.approx([0.5, 5.2, 8.2], abs=1e-9)
    # Without effective_mode (the fixed modes): `mode`.
    fixed = load_run_data(fixed_report.summary["bag"]["directory"]).damper_modes()
    assert [m for _, m in fixed.transitions()] == ["off", "passive"]
    assert fixed.transitions()[1][0] == pytest.approx(6.5, abs=1e-9)


def test_phase_modes_count_the_time_each_mode_holds():
    bounds = [0.0, 1.0, 2.0, 3.0]
    got = phase_modes(bounds, np.array([0.5, 1.5, 1.7]), ["off", "passive", "active"])
    assert got[0] == {"damper_time_in_mode_s": {"off": 0.5}, "damper_mode_at_end": "off"}
    assert got[1]["damper_mode_at_end"] == "active"
    assert got[1]["damper_time_in_mode_s"] == pytest.approx({"off": 0.5, "passive": 0.2, "active": 0.3})
    assert got[2] == {"damper_time_in_mode_s": {"active": 1.0}, "damper_mode_at_end": "active"}
    # Before the first sample there is no mode.
    assert phase_modes([0.0, 0.2, 1.0], np.array([0.5]), ["off"])[0] == {
        "damper_time_in_mode_s": {},
        "damper_mode_at_end": None,
    }
    # phase_summary puts them next to the monitor's levels.
    t = np.arange(0, DURATION_S, 0.01)
    phases = phase_summary(
        SCENARIO,
        t,
        np.zeros_like(t),
        monitor=(np.array([0.0]), np.array([1.0])),
        damper=(np.array([0.0, 6.5]), ["off", "passive"]),
    )
    assert [p["damper_mode_at_end"] for p in phases] == ["off", "off", "off", "passive"]
    assert [p["monitor_level_at_end"] for p in phases] == ["WARN"] * 4
    assert phases[3]["damper_time_in_mode_s"] == pytest.approx({"off": 0.5, "passive": 3.5})


def test_report_phases_give_the_damper_mode_of_the_bag(auto_bag, fixed_report):
    # Fixed modes: off from the first report (0.5 s), passive from the report at 6.5 s.
    phases = fixed_report.summary["phases"]
    assert [(p["start_s"], p["end_s"]) for p in phases] == [(0, 3), (3, 5), (5, 6), (6, 10)]
    assert [p["damper_mode_at_end"] for p in phases] == ["off", "off", "off", "passive"]
    expected = [{"off": 2.5}, {"off": 2.0}, {"off": 1.0}, {"off": 0.5, "passive": 3.5}]
    for phase, spent in zip(phases, expected, strict=True):
        assert phase["damper_time_in_mode_s"] == pytest.approx(spent, abs=1e-6)
    # next to the monitor's levels and the amplitudes
    assert [p["monitor_level_at_end"] for p in phases] == ["WARN", "WARN", "ERROR", "WARN"]
    assert phases[2]["peak_abs_caster_angle_rad"] == pytest.approx(0.2, abs=1e-3)
    assert phases[0]["peak_abs_caster_angle_rad"] == pytest.approx(0.01, abs=1e-4)
    summary = json.loads(fixed_report.summary_json.read_text())
    assert summary["phases"] == json.loads(json.dumps(phases))
    assert [(e["mode"], e["t_s"]) for e in summary["damper_modes"]["transitions"]] == [
        ("off", pytest.approx(0.5, abs=1e-9)),
        ("passive", pytest.approx(6.5, abs=1e-9)),
    ]
    md = fixed_report.summary_md.read_text()
    assert "damper: time per mode [s]" in md
    assert "| off 0.50, passive 3.50 | passive |" in md
    assert "damper mode (/shimmy_damper: damper): off from 0.500 s, passive from 6.500 s" in md
    # auto: the effective modes, switching inside the phases
    result = build_report(auto_bag[0], auto_bag[0].parent / "report_phases", panels=())
    phases = result.summary["phases"]
    assert [p["damper_mode_at_end"] for p in phases] == ["floor", "floor", "active", "scheduled"]
    expected = [
        {"floor": 2.5},
        {"floor": 2.0},
        {"floor": 0.2, "active": 0.8},
        {"active": 2.2, "scheduled": 1.8},
    ]
    for phase, spent in zip(phases, expected, strict=True):
        assert phase["damper_time_in_mode_s"] == pytest.approx(spent, abs=1e-6)


def _axes_by_ylabel(fig):
    return {ax.get_ylabel(): ax for ax in fig.get_axes()}


def _line(ax, gid):
    return next(line for line in ax.get_lines() if line.get_gid() == gid)


def test_monitor_panel_draws_level_and_damper_mode_under_the_caster_angle(auto_bag, fixed_report):
    run = load_run_data(auto_bag[0])
    fig, values = MonitorPanel().render(run)
    axes = fig.get_axes()
    assert [ax.get_ylabel() for ax in axes] == [
        "caster angle [rad]",
        "frequency [Hz]",
        "monitor level",
        "damper mode",
    ]
    assert all(ax.get_shared_x_axes().joined(axes[0], ax) for ax in axes)  # one time axis
    level = _line(axes[2], "monitor_level")
    assert np.asarray(level.get_ydata()) == pytest.approx(auto_bag[1]["levels"])
    mode_line = _line(axes[3], "damper_mode")
    names = [t.get_text() for t in axes[3].get_yticklabels()]
    assert names == ["floor", "scheduled", "active"]  # bottom-up in the order of escalation
    drawn = [names[int(round(y))] for y in mode_line.get_ydata()[:-1]]
    assert drawn == [v["effective_mode"] for _, v in AUTO_MODES]
    assert np.asarray(mode_line.get_xdata()[:-1]) == pytest.approx([t for t, _ in AUTO_MODES], abs=1e-9)
    spent = values["damper_time_in_mode_s"]
    assert spent["floor"] == pytest.approx(4.7, abs=1e-6) and spent["active"] == pytest.approx(3.0, abs=1e-6)
    assert spent["scheduled"] == pytest.approx(run.duration_s - 8.2, abs=1e-6)
    assert "monitor" in fixed_report.figures
    assert_png_with_content(fixed_report.figures["monitor"])


def test_monitor_panel_without_damper_diagnostics_has_no_mode_row(tmp_path):
    write_loop_bag(tmp_path / "bag", [])
    run = load_run_data(tmp_path / "bag")
    assert run.damper_modes() is None
    fig, values = MonitorPanel().render(run)
    assert [ax.get_ylabel() for ax in fig.get_axes()][-1] == "monitor level"
    assert "damper_time_in_mode_s" not in values


def test_risk_map_panel_draws_the_bags_operating_points_on_the_shipped_map(auto_bag):
    bag, written = auto_bag
    result = build_report(bag, bag.parent / "report_map", panels=(RiskMapPanel(),))
    assert result.failed == {} and result.skipped == {}
    assert_png_with_content(result.figures["risk_map"])
    run = load_run_data(bag)
    panel = RiskMapPanel()
    view = panel.compute(run)
    assert view.map_path == shipped_map_path("brush_sliding", "beregi_table1")
    assert view.path_speed_mps == pytest.approx(written["speeds"], abs=1e-12)
    assert view.caster_length_m == pytest.approx(0.02)
    fig = panel.draw_view(view)
    whole, near = fig.get_axes()[:2]
    risk_map = read_map(view.map_path)
    speeds, lengths = (a.values for a in risk_map.axes)
    assert [a.name for a in risk_map.axes] == ["towing_speed", "caster_length"]
    for ax in (whole, near):
        path = _line(ax, "operating_path")
        assert np.asarray(path.get_xdata()) == pytest.approx(written["speeds"], abs=1e-12)
        assert np.asarray(path.get_ydata()) == pytest.approx(np.full(written["speeds"].size, 0.02))
        # The regions shaded are the map's, cell by cell.
        mesh = next(c for c in ax.collections if c.get_gid() == "regions")
        assert np.array_equal(np.asarray(mesh.get_array()).ravel(), risk_map.fields["region"].T.ravel())
        assert any(c.get_gid() == "kick_threshold" for c in ax.collections)
        # The monitor's verdicts, coloured by level, at the speed holding at each.
        dots = next(c for c in ax.collections if c.get_gid() == "monitor_levels")
        assert np.asarray(dots.get_offsets())[:, 0] == pytest.approx(
            written["speeds"][np.arange(written["levels"].size) // 2]
        )
        colours = [tuple(c) for c in dots.get_facecolors()]
        assert colours == [to_rgba(LEVEL_COLORS[int(v)]) for v in written["levels"]]
        kicks = _line(ax, "kicks")
        assert np.asarray(kicks.get_xdata()) == pytest.approx(
            [speed_at(math.floor(t * 10) / 10) for t, _ in KICKS]
        )
    (x0, x1), (y0, y1) = near.get_xlim(), near.get_ylim()
    assert x0 < written["speeds"].min() and x1 > written["speeds"].max() and y0 < 0.02 < y1
    # The numbers in the summary: the map's region at each point is that of its nearest grid point.
    numbers = result.summary["panel_values"]["risk_map"]
    points = numbers["operating_points"]
    assert [p["what"] for p in points] == ["start", "kick", "kick", "end"]
    j = int(np.argmin(np.abs(lengths - 0.02)))
    for p in points:
        i = int(np.argmin(np.abs(speeds - p["towing_speed_mps"])))
        assert p["region"] == REGIONS[int(risk_map.fields["region"][i, j])]
    assert [p["kick_rad_s"] for p in points[1:3]] == [k for _, k in KICKS]
    assert [p["monitor_level"] for p in points[1:3]] == ["WARN", "ERROR"]
    assert points[0]["towing_speed_mps"] == pytest.approx(0.13)
    assert points[-1]["towing_speed_mps"] == pytest.approx(written["speeds"][-1])
    assert sum(numbers["region_points"].values()) == speeds.size * lengths.size
    md = result.summary_md.read_text()
    assert "## Risk map at the operating points (`brush_sliding_beregi_table1.nc`" in md
    assert (
        f"| kick +2 rad/s | 5.050 | {points[2]['towing_speed_mps']:.4g} | 0.02 | {points[2]['region']} |"
        in md
    )


def test_risk_map_panel_uses_the_run_configurations_map_file_and_says_why_it_skips(tmp_path):
    def report(name, **config):
        run_config = {**BRUSH_CONFIG, **config}
        write_loop_bag(tmp_path / name, [], run_config=run_config)
        return build_report(tmp_path / name, tmp_path / f"{name}_report", panels=(RiskMapPanel(),))

    # A map file named in the run configuration is the one drawn.
    named = shipped_map_path("brush_sliding", "beregi_table1")
    result = report("named", map_file=str(named))
    assert result.skipped == {} and result.summary["panel_values"]["risk_map"]["map_file"] == str(named)
    skipped = {
        "no_set": report("no_set", parameter_set="no_such_set").skipped["risk_map"],
        "other": report("other", map_file=str(shipped_map_path("rigid_caster", "takacs2005_trolley"))),
        "params": report("params", parameters={**BRUSH_CONFIG["parameters"], "yaw_damping": 0.5}),
        "no_model": report("no_model", model=None).skipped["risk_map"],
        "no_length": report("no_length", parameters={"towing_speed": 0.13}).skipped["risk_map"],
    }
    skipped["other"] = skipped["other"].skipped["risk_map"]
    skipped["params"] = skipped["params"].skipped["risk_map"]
    assert "no map file at" in skipped["no_set"] and "brush_sliding_no_such_set.nc" in skipped["no_set"]
    assert "is a map of rigid_caster, not brush_sliding" in skipped["other"]
    assert "built for other parameters" in skipped["params"] and "yaw_damping" in skipped["params"]
    assert skipped["no_model"] == "the run configuration names no model"
    assert skipped["no_length"] == "the run configuration's parameters lack caster_length"
