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
    from shimmy_ros.scenario import load_scenario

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
    grouped = scenario.groups and len(nodes.get("groups", {})) == len(scenario.groups)
    if result.status == 0 and ("driver" in nodes or grouped):
        if grouped:  # several casters: one summary and angle file per group, by namespace
            summary["groups"] = {}
            for ns, roles in nodes["groups"].items():
                part, (t, angle) = _played(roles["scenario"], roles["driver"], roles["sim"])
                summary["groups"][ns] = {"namespace": ns, "model": roles["scenario"].model} | part
                _save_angle(out / f"caster_angle{ns.replace('/', '_')}.csv", t, angle)
        else:
            part, (t, angle) = _played(scenario, nodes["driver"], nodes["sim"])
            summary |= part
            _save_angle(out / "caster_angle.csv", t, angle)
        recorder = nodes["recorder"]
        summary["published"] = dict(sorted(nodes["published"].counts.items()))
        summary["recorded"] = dict(sorted(recorder.message_counts.items()))
        summary["recorder_error"] = recorder.error
        summary["output"] = str(out)
        summary["bag"] = str(bag_dir)
        if recorder.error is None:
            from shimmy_ros.report import build_report

            # several casters: one report per group in report/<namespace>/
            where = {ns: out / "report" / ns.strip("/") for ns in summary["groups"]} if grouped else None
            for ns, report_dir in (where or {"": out / "report"}).items():
                report = build_report(bag_dir, report_dir, namespace=ns)
                entry = {
                    "summary_md": str(report.summary_md),
                    "figures": {name: str(path) for name, path in report.figures.items()},
                    "skipped": report.skipped,
                    "failed": report.failed,
                }
                if grouped:
                    summary["groups"][ns]["report"] = entry
                else:
                    summary["report"] = entry
        (out / "summary.json").write_text(json.dumps(summary, indent=2) + "\n")
    print(json.dumps(summary, indent=2))
    reports = [summary["report"]] if "report" in summary else []
    reports += [g["report"] for g in summary.get("groups", {}).values() if "report" in g]
    for report in reports:
        print(f"bag: {summary['bag']}\nreport: {report['summary_md']}", file=sys.stderr)
    if any(report["failed"] for report in reports):
        return 1
    return result.status


def _level_name(level: float) -> str:
    """Return the name of a monitor level: the rules' OK, WARN, ERROR, or STALE (3: no caster state)."""
    from shimmy_ros.scenario import LEVEL_NAMES

    return ([*LEVEL_NAMES, "STALE"])[int(level)] if 0 <= level <= len(LEVEL_NAMES) else str(level)


def _played(scenario, driver, sim) -> tuple[dict, tuple[np.ndarray, np.ndarray]]:
    """Return one caster's part of the summary (phases, timeline, events) and its (t, angle) samples."""
    from shimmy_ros.scenario import phase_summary

    t, angle = driver.recorded()
    part = {
        "sim_time_s": round(sim.stepper.sim_time, 6),
        "late_callbacks": sim.stepper.health.late_calls,
        "stopped_reason": sim.stepper.stopped_reason,
        "events": driver.applied,
        "phases": phase_summary(
            scenario,
            t,
            angle,
            monitor=driver.monitor_levels(),
            damper=driver.damper_modes(),
            rules=driver.monitor_rules(),
        ),
    }
    level_t, levels = driver.monitor_levels()
    changed = [i for i in range(len(levels)) if i == 0 or levels[i] != levels[i - 1]]
    mode_t, modes = driver.damper_modes()
    # simulated time [s] of each change: when the driver saw the level or mode
    part["timeline"] = {
        "monitor_levels": [[round(float(level_t[i]), 4), _level_name(levels[i])] for i in changed],
        "damper_modes": [[round(float(t_), 4), m] for t_, m in zip(mode_t, modes, strict=True)],
    }
    return part, (t, angle)


def _save_angle(path: Path, t: np.ndarray, angle: np.ndarray) -> None:
    np.savetxt(path, np.column_stack([t, angle]), delimiter=",", header="t_s,caster_angle_rad", comments="")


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
