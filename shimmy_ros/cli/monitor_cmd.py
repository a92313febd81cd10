"""``shimmy monitor BAG``: the monitor's estimator and rules on a recorded bag (ours or a vehicle's)."""

from __future__ import annotations

import argparse
import csv
import json
import math
import sys

from shimmy_ros.cli.options import name_value


def _number(value: float):
    return value if math.isfinite(value) else None


def _run(args: argparse.Namespace) -> int:
    from shimmy_ros.estimation.offline import monitor_bag

    result = monitor_bag(
        args.bag,
        joint=args.joint,
        state_topic=args.topic,
        speed_topic=args.speed_topic,
        map_file=args.map,
        parameters=dict(args.set),
        rate_hz=args.rate,
    )
    columns = result.estimates()
    if args.out:
        with open(args.out, "w", newline="") as f:
            writer = csv.writer(f)
            writer.writerow(list(columns))
            writer.writerows(zip(*columns.values(), strict=True))
    if args.json:
        estimates = {
            "t": columns["t"],
            "frequency_hz": [_number(v) for v in columns["frequency_hz"]],
            "amplitude_rad": [_number(v) for v in columns["amplitude_rad"]],
            "growth_rate_1_s": [_number(v) for v in columns["growth_rate_1_s"]],
        }
        print(json.dumps({"levels": result.levels, "estimates": estimates, "summary": result.summary()}))
        return 0
    for change in result.levels:
        print(f"{change['t']:10.3f} s  {change['level']:5s}  {change['message']}")
    summary = result.summary()
    spent = ", ".join(f"{k} {v:.1f} s" for k, v in summary["time_at_level_s"].items())
    print(
        f"{summary['samples']} samples of joint {args.joint} on {summary['state_topic']}; "
        f"map: {summary['map']}; time at level: {spent}",
        file=sys.stderr,
    )
    return 0


def add_parser(subparsers) -> None:
    """Register the ``monitor`` subcommand."""
    parser = subparsers.add_parser(
        "monitor",
        help="run the shimmy monitor on a recorded bag",
        description=(
            "Decode a rosbag2 MCAP bag (no ROS needed), estimate the caster joint's oscillation and judge it "
            "with the risk map as monitor_node does; print the level timeline."
        ),
    )
    parser.add_argument("bag", help="bag directory (rosbag2, MCAP storage)")
    parser.add_argument("--joint", default="caster", help="JointState joint to monitor (default caster)")
    parser.add_argument("--topic", help="JointState topic (default: the one with most messages)")
    parser.add_argument("--speed-topic", help="TwistStamped, Twist or Odometry topic of the towing speed")
    parser.add_argument("--map", help="risk map file (default: the shipped map of the bag's model and set)")
    parser.add_argument(
        "--set",
        type=name_value,
        action="append",
        default=[],
        metavar="NAME=VALUE",
        help="model parameter [SI] the bag does not record, e.g. caster_length=0.05 (a map axis); repeatable",
    )
    parser.add_argument(
        "--rate", type=float, default=20.0, help="judging rate [Hz] (the node's estimate_rate)"
    )
    parser.add_argument("--json", action="store_true", help="levels, estimates and summary as JSON")
    parser.add_argument("--out", help="write every estimate (ESTIMATE_FIELDS) to this CSV file")
    parser.set_defaults(func=_run)
