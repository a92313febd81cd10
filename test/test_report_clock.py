"""The report's clock: the scenario summary's (simulated time from the sim's ``clock_origin_ns``).

A played scenario's report gives its kicks at the times of ``shimmy run``'s summary. Bags built here
with a sim that lags the wall clock (as it does at start-up) show where each series is placed: the
sim-stamped ones at their stamps, the others at the simulated time the run had reached when they
were received; a bag without a clock origin keeps receive times from its first message and says so.
"""

from __future__ import annotations

import json
import re
import subprocess
import sys

import numpy as np
import pytest
from conftest import node_subprocess_env
from test_report import BRUSH_CONFIG, T0, serialize, stamp

from shimmy_ros.bag.writer import BagWriter
from shimmy_ros.report import build_report, load_run_data

ORIGIN_NS = T0  # the sim's simulated time 0
BAG_START_NS = ORIGIN_NS + 100_000_000  # the recorder's first message, 0.1 s later
PERIOD_NS = 2_000_000  # 500 Hz
N_STATES = 500
KICKS = ((150, 0.2), (400, 2.0))  # (state index whose step the driver saw, kick [rad/s]): 0.3 s, 0.8 s
AFTER_NS = 200_000  # a message received this long after the state before it
WATCHDOG_LOG_NS = BAG_START_NS + 1_000_000  # the damper's first command, before any state
NO_ORIGIN_LINE = "- times from the bag's first message: the bag has no clock origin"
ORIGIN_LINE = "- times from the sim's time 0 (the run configuration's clock_origin_ns)"


def lag_ns(sim_ns: int) -> int:
    """How far the received states trail simulated time: 150 ms at start-up, 20 ms from 0.5 s."""
    return 150_000_000 if sim_ns < 500_000_000 else 20_000_000


def write_lagging_bag(bag_dir, run_config, namespace="") -> dict:
    """Write states, tyre wrenches, damper commands, kicks and diagnostics; return their times [ns]."""
    from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
    from geometry_msgs.msg import WrenchStamped
    from rosgraph_msgs.msg import Clock
    from sensor_msgs.msg import JointState
    from std_msgs.msg import Float64

    topics = {
        "/clock": "rosgraph_msgs/msg/Clock",
        f"{namespace}/caster/state": "sensor_msgs/msg/JointState",
        f"{namespace}/caster/tyre_wrench": "geometry_msgs/msg/WrenchStamped",
        f"{namespace}/damper/torque_command": "geometry_msgs/msg/WrenchStamped",
        f"{namespace}/caster/kick": "std_msgs/msg/Float64",
        "/diagnostics": "diagnostic_msgs/msg/DiagnosticArray",
    }
    events = [(BAG_START_NS, "/clock", Clock())]
    # The damper's watchdog before any state: its command carries no stamp yet.
    events.append((WATCHDOG_LOG_NS, f"{namespace}/damper/torque_command", WrenchStamped()))
    state_log, diagnostics_log, log = [], [], WATCHDOG_LOG_NS
    for k in range(1, N_STATES + 1):
        stamp_ns = ORIGIN_NS + k * PERIOD_NS
        # A late sim catches up in a burst: receive times never go back.
        log = max(log + 10_000, stamp_ns + lag_ns(k * PERIOD_NS))
        state_log.append(log)
        msg = JointState(name=["caster"], position=[0.01 * np.sin(k / 20)], velocity=[0.0])
        stamp(msg, stamp_ns)
        events.append((log, f"{namespace}/caster/state", msg))
        if k % 5 == 0:
            wrench = WrenchStamped()
            stamp(wrench, stamp_ns)
            wrench.wrench.torque.z = 0.1
            events.append((log + 100_000, f"{namespace}/caster/tyre_wrench", wrench))
            command = WrenchStamped()
            stamp(command, stamp_ns)  # the damper stamps its answer with the state's stamp
            events.append((log + 150_000, f"{namespace}/damper/torque_command", command))
        if k % 100 == 0:  # stamped on the node's (wall) clock, just before it is received
            arr = DiagnosticArray()
            stamp(arr, log + AFTER_NS - 50_000)
            arr.status = [DiagnosticStatus(level=DiagnosticStatus.OK, name=f"{namespace}/sim: sim")]
            events.append((log + AFTER_NS, "/diagnostics", arr))
            diagnostics_log.append(log + AFTER_NS)
    for k, kick in KICKS:
        events.append((state_log[k - 1] + AFTER_NS, f"{namespace}/caster/kick", Float64(data=kick)))
    events.sort(key=lambda e: e[0])
    with BagWriter(bag_dir, metadata=run_config) as writer:
        for topic, type_name in topics.items():
            writer.add_topic(topic, type_name)
        for log_ns, topic, msg in events:
            writer.write(topic, serialize(msg), log_ns)
    kick_logs = [state_log[k - 1] + AFTER_NS for k, _ in KICKS]
    return {
        "state_log": np.array(state_log),
        "kick_log": np.array(kick_logs),
        "diagnostics_log": np.array(diagnostics_log),
    }


def kicks_in_markdown(md: str) -> list[tuple[float, float]]:
    """Return (kick [rad/s], t [s]) of the summary.md's kicks line."""
    line = next(line for line in md.splitlines() if line.startswith("- kicks: "))
    return [(float(k), float(t)) for k, t in re.findall(r"([-+][\d.e+-]+) rad/s at (-?[\d.]+) s", line)]


ONE_GROUP = {**BRUSH_CONFIG, "sim": {"publish_rate_hz": 500.0, "clock_origin_ns": ORIGIN_NS}}
GROUPS = {
    "scenario_name": "report_clock_groups",
    "groups": {"/front": {**BRUSH_CONFIG, "namespace": "/front", "sim": {"clock_origin_ns": ORIGIN_NS}}},
    "clock_origin_ns": ORIGIN_NS,
}


@pytest.mark.parametrize(
    ("config", "namespace"), [(ONE_GROUP, ""), (GROUPS, "/front")], ids=["sim", "groups"]
)
def test_series_are_on_the_sims_clock_from_its_origin(tmp_path, config, namespace):
    written = write_lagging_bag(tmp_path / "bag", config, namespace)
    result = build_report(tmp_path / "bag", tmp_path / "report", panels=(), namespace=namespace)
    run = load_run_data(tmp_path / "bag", namespace)
    assert run.scenario_clock and run.time_origin_ns == ORIGIN_NS
    sim_s = np.arange(1, N_STATES + 1) * PERIOD_NS * 1e-9
    # the sim's stamps, not the receive times 0.02-0.15 s later
    assert run.state.t_s == pytest.approx(sim_s, abs=1e-12)
    assert run.state.sim_t_s == pytest.approx(sim_s, abs=1e-12)
    assert run.tyre_wrench.t_s == pytest.approx(sim_s[4::5], abs=1e-12)
    # the damper's answers at the stamp of the state answered; the unstamped one by its receive time,
    # on the first state's offset between the clocks
    watchdog_s = sim_s[0] - (written["state_log"][0] - WATCHDOG_LOG_NS) * 1e-9
    assert watchdog_s == pytest.approx(-0.049, abs=1e-12)
    assert run.damper_command.t_s == pytest.approx([watchdog_s, *sim_s[4::5]], abs=1e-12)
    # kicks and diagnostics: the simulated time of the last state received before them
    assert run.kicks.t_s == pytest.approx([sim_s[k - 1] for k, _ in KICKS], abs=1e-12)
    reached = [sim_s[written["state_log"] <= log][-1] for log in written["diagnostics_log"]]
    (status,) = run.diagnostics.values()
    assert status.t_s == pytest.approx(reached, abs=1e-12)
    # received in the catch-up burst after 0.5 s (states 10 us apart): the run had reached 14 states
    # past the one it followed
    assert reached[2] == pytest.approx(0.6 + 14 * PERIOD_NS * 1e-9, abs=1e-12)
    assert result.summary["time_origin"] == {"ns": ORIGIN_NS, "source": "clock_origin_ns"}
    assert [k["t_s"] for k in result.summary["kicks"]] == pytest.approx([0.3, 0.8], abs=1e-12)
    md = result.summary_md.read_text()
    assert kicks_in_markdown(md) == [(0.2, 0.3), (2.0, 0.8)]
    assert ORIGIN_LINE in md and NO_ORIGIN_LINE not in md


def test_a_bag_without_clock_origin_keeps_receive_times_from_its_first_message(tmp_path):
    written = write_lagging_bag(tmp_path / "bag", BRUSH_CONFIG)
    result = build_report(tmp_path / "bag", tmp_path / "report", panels=())
    run = load_run_data(tmp_path / "bag")
    assert not run.scenario_clock and run.time_origin_ns == BAG_START_NS
    assert run.state.t_s == pytest.approx((written["state_log"] - BAG_START_NS) * 1e-9, abs=1e-12)
    kicks_s = (written["kick_log"] - BAG_START_NS) * 1e-9
    assert run.kicks.t_s == pytest.approx(kicks_s, abs=1e-12)
    assert result.summary["time_origin"] == {"ns": BAG_START_NS, "source": "first_message"}
    md = result.summary_md.read_text()
    assert [t for _, t in kicks_in_markdown(md)] == pytest.approx(kicks_s, abs=5e-4)  # 3 decimals
    assert NO_ORIGIN_LINE in md.splitlines() and ORIGIN_LINE not in md


KICK_TOLERANCE_S = 0.005  # two publish periods at 500 Hz, and the markdown's 3 decimals


def test_a_played_scenarios_report_gives_the_kicks_at_the_scenario_summarys_times(tmp_path):
    proc = subprocess.run(
        [sys.executable, "-m", "shimmy_ros.cli.main", "run", "--duration", "3", "--output", str(tmp_path)],
        env=node_subprocess_env(),
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert proc.returncode == 0, proc.stderr
    summary = json.loads((tmp_path / "summary.json").read_text())
    played = [(e["kick_rad_per_s"], e["t_s"]) for e in summary["events"] if "kick_rad_per_s" in e]
    md = (tmp_path / "report" / "summary.md").read_text()
    reported = kicks_in_markdown(md)
    print(f"\nTIMING kicks (rad/s, s): scenario summary {played}, report {reported}")
    assert len(played) == 2 and [k for k, _ in reported] == [k for k, _ in played]
    for (_, t_report), (_, t_played) in zip(reported, played, strict=True):
        assert abs(t_report - t_played) <= KICK_TOLERANCE_S
    assert ORIGIN_LINE in md
    numbers = json.loads((tmp_path / "report" / "summary.json").read_text())
    assert numbers["time_origin"]["source"] == "clock_origin_ns"
