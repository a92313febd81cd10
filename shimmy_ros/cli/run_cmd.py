"""``shimmy run``: the main job, the whole node graph in this process for a set duration."""

from __future__ import annotations

import argparse
import json
import time

COUNTERS = ("published", "received", "commands_sent", "sim_time")


def _run(args: argparse.Namespace) -> int:
    # Imported here so the pure-core subcommands work without a ROS installation.
    from shimmy_ros.nodes.graph import run_graph

    if not args.duration > 0:
        raise ValueError(f"--duration must be > 0 s, got {args.duration}")
    started = time.monotonic()
    result = run_graph(args=["shimmy_run", *args.ros_args], duration=args.duration)
    wall = time.monotonic() - started
    summary = {"exit_status": result.status, "wall_time_s": round(wall, 3), "nodes": {}}
    for name, node in zip(result.names, result.nodes, strict=True):
        summary["nodes"][name] = {k: v for k, v in vars(node).items() if k in COUNTERS}
    print(json.dumps(summary, indent=2))
    return result.status


def add_parser(subparsers) -> None:
    """Register the ``run`` subcommand."""
    parser = subparsers.add_parser(
        "run",
        help="run the node graph in this process (the main job)",
        epilog="Arguments from --ros-args on go to the nodes: parameters (-p), remaps (-r), params files.",
    )
    parser.add_argument("--duration", type=float, default=5.0, help="wall-clock duration [s]")
    parser.set_defaults(func=_run)
