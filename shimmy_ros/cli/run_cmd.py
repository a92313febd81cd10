"""``shimmy run``: the main job, a scenario played on the whole node graph in this process."""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

COUNTERS = ("published", "received", "commands_sent", "dropped")
DEFAULT_SCENARIO = "brush_bistable_kick"


def default_output_dir(scenario_name: str) -> Path:
    """Return ``runs/<scenario>-<local date-time>`` under the working directory."""
    return Path("runs") / f"{scenario_name}-{time.strftime('%Y%m%d-%H%M%S')}"


def _run(args: argparse.Namespace) -> int:
    # Imported here so the pure-core subcommands work without a ROS installation.
    from shimmy_ros.nodes.scenario_driver import run_scenario
    from shimmy_ros.scenario import LEVEL_NAMES, load_scenario, phase_summary

    scenario = load_scenario(args.scenario)
    if args.duration is not None:
        scenario = scenario.scaled(args.duration)
    out = Path(args.output or default_output_dir(scenario.name))
    bag_dir = out / "bag"
    if bag_dir.exists():
        raise ValueError(f"{bag_dir} already exists; choose a new --output directory")
    out.mkdir(parents=True, exist_ok=True)
    started = time.monotonic()
    result, nodes = run_scenario(scenario, args.ros_args, bag_dir=bag_dir)
    wall = time.monotonic() - started
    summary = {
        "scenario": scenario.name,
        "model": scenario.model,
        "parameter_set": scenario.parameter_set,
        "duration_s": scenario.duration,
        "exit_status": result.status,
        "wall_time_s": round(wall, 3),
        "nodes": {},
    }
    for name, node in zip(result.names, result.nodes, strict=True):
        summary["nodes"][name] = {k: getattr(node, k) for k in COUNTERS if hasattr(node, k)}
    if result.status == 0 and "driver" in nodes:
        driver, sim = nodes["driver"], nodes["sim"]
        t, angle = driver.recorded()
        summary["sim_time_s"] = round(sim.stepper.sim_time, 6)
        summary["late_callbacks"] = sim.stepper.health.late_calls
        summary["stopped_reason"] = sim.stepper.stopped_reason
        summary["events"] = driver.applied
        summary["phases"] = phase_summary(
            scenario,
            t,
            angle,
            monitor=driver.monitor_levels(),
            damper=driver.damper_modes(),
            rules=driver.monitor_rules(),
        )
        level_t, levels = driver.monitor_levels()
        changed = [i for i in range(len(levels)) if i == 0 or levels[i] != levels[i - 1]]
        mode_t, modes = driver.damper_modes()
        # simulated time [s] of each change: when the driver saw the level or mode
        summary["timeline"] = {
            "monitor_levels": [[round(float(level_t[i]), 4), LEVEL_NAMES[int(levels[i])]] for i in changed],
            "damper_modes": [[round(float(t_), 4), m] for t_, m in zip(mode_t, modes, strict=True)],
        }
        recorder = nodes["recorder"]
        summary["published"] = dict(sorted(nodes["published"].counts.items()))
        summary["recorded"] = dict(sorted(recorder.message_counts.items()))
        summary["recorder_error"] = recorder.error
        summary["output"] = str(out)
        summary["bag"] = str(bag_dir)
        np.savetxt(
            out / "caster_angle.csv",
            np.column_stack([t, angle]),
            delimiter=",",
            header="t_s,caster_angle_rad",
            comments="",
        )
        if recorder.error is None:
            from shimmy_ros.report import build_report

            report = build_report(bag_dir, out / "report")
            summary["report"] = {
                "summary_md": str(report.summary_md),
                "figures": {name: str(path) for name, path in report.figures.items()},
                "skipped": report.skipped,
                "failed": report.failed,
            }
        (out / "summary.json").write_text(json.dumps(summary, indent=2) + "\n")
    print(json.dumps(summary, indent=2))
    if "report" in summary:
        print(f"bag: {summary['bag']}\nreport: {summary['report']['summary_md']}", file=sys.stderr)
        if summary["report"]["failed"]:
            return 1
    return result.status


def add_parser(subparsers) -> None:
    """Register the ``run`` subcommand."""
    parser = subparsers.add_parser(
        "run",
        help="play a scenario on the node graph in this process (the main job)",
        epilog="Arguments from --ros-args on go to the nodes: parameters (-p), remaps (-r), params files.",
    )
    parser.add_argument(
        "--scenario", default=DEFAULT_SCENARIO, help="scenario file or name in config/scenarios/"
    )
    parser.add_argument("--duration", type=float, help="stretch the scenario to this many seconds")
    parser.add_argument(
        "--output",
        help="directory for the run's bag, report and summary (default runs/<scenario>-<date-time>)",
    )
    parser.set_defaults(func=_run)
