"""``shimmy report``: figures and a summary of a recorded run (a rosbag2 MCAP bag directory)."""

from __future__ import annotations

import argparse
import json
import sys

from shimmy_ros.bag.reader import read_bag


def _run(args: argparse.Namespace) -> int:
    bag = read_bag(args.bag)
    from shimmy_ros.report import build_report  # matplotlib and scipy load only once the bag is good

    result = build_report(bag, args.out, dpi=args.dpi, namespace=args.namespace)
    if args.json:
        print(
            json.dumps(
                {
                    "figures": {name: str(p) for name, p in result.figures.items()},
                    "summary_md": str(result.summary_md),
                    "summary_json": str(result.summary_json),
                    "skipped": result.skipped,
                    "failed": result.failed,
                },
                indent=2,
            )
        )
    else:
        for path in result.paths:
            print(path)
        for name, reason in result.skipped.items():
            print(f"skipped {name}: {reason}", file=sys.stderr)
    for name, error in result.failed.items():
        print(f"shimmy report: panel {name} failed: {error}", file=sys.stderr)
    return 1 if result.failed else 0


def add_parser(subparsers) -> None:
    """Register the ``report`` subcommand."""
    parser = subparsers.add_parser(
        "report",
        help="PNG figures and a markdown summary of a recorded run (bag directory)",
        epilog="An unfinished bag (writer killed) must first be repaired with `shimmy bag recover BAG`.",
    )
    parser.add_argument("bag", metavar="BAG", help="rosbag2 MCAP bag directory written by the recorder")
    parser.add_argument("--out", required=True, metavar="DIR", help="output directory (created)")
    parser.add_argument("--dpi", type=int, default=100, help="figure resolution [dots per inch]")
    parser.add_argument("--json", action="store_true", help="print the written paths as JSON")
    parser.add_argument(
        "--namespace", default="", help="one caster of a bag of several: its namespace (e.g. /front_left)"
    )
    parser.set_defaults(func=_run)
