"""``shimmy run``: the main job, a scenario played on the whole node graph in this process."""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np

COUNTERS = ("published", "received", "commands_sent")
DEFAULT_SCENARIO = "brush_bistable_kick"


def _run(args: argparse.Namespace) -> int:
    # Imported here so the pure-core subcommands work without a ROS installation.
    from shimmy_ros.nodes.scenario_driver import run_scenario
    from shimmy_ros.scenario import load_scenario, phase_summary

    scenario = load_scenario(args.scenario)
    if args.duration is not None:
        scenario = scenario.scaled(args.duration)
    started = time.monotonic()
    result, nodes = run_scenario(scenario, args.ros_args)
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
        summary["nodes"][name] = {k: v for k, v in vars(node).items() if k in COUNTERS}
    if result.status == 0 and "driver" in nodes:
        driver, sim = nodes["driver"], nodes["sim"]
        t, angle = driver.recorded()
        summary["sim_time_s"] = round(sim.stepper.sim_time, 6)
        summary["late_callbacks"] = sim.stepper.health.late_calls
        summary["stopped_reason"] = sim.stepper.stopped_reason
        summary["events"] = driver.applied
        summary["phases"] = phase_summary(scenario, t, angle)
        if args.output:
            out = Path(args.output)
            out.mkdir(parents=True, exist_ok=True)
            summary["output"] = str(out)
            np.savetxt(
                out / "caster_angle.csv",
                np.column_stack([t, angle]),
                delimiter=",",
                header="t_s,caster_angle_rad",
                comments="",
            )
            (out / "summary.json").write_text(json.dumps(summary, indent=2) + "\n")
    print(json.dumps(summary, indent=2))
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
    parser.add_argument("--output", help="directory for the run's summary and recorded caster angle")
    parser.set_defaults(func=_run)
