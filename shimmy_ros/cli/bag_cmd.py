"""``shimmy bag recover DIR`` and ``shimmy bag info DIR``: repair a crashed bag, describe a finished one.

Pure core: neither command imports rclpy.
"""

from __future__ import annotations

import argparse
import json
from datetime import UTC, datetime
from typing import Any


def _iso(ns: int | None) -> str:
    if ns is None:
        return "-"
    stamp = datetime.fromtimestamp(ns // 1_000_000_000, tz=UTC).strftime("%Y-%m-%dT%H:%M:%S")
    return f"{stamp}.{ns % 1_000_000_000:09d}Z"


def _recover(args: argparse.Namespace) -> int:
    from shimmy_ros.bag.recover import recover_bag

    report = recover_bag(args.directory, keep_original=args.keep_original)
    summary = {
        "directory": str(report.directory),
        "file": str(report.mcap_path),
        "was_complete": report.was_complete,
        "message_count": report.message_count,
        "message_counts": report.message_counts,
        "chunks": report.chunks,
        "damaged_chunks_skipped": report.damaged_chunks,
        "bytes_discarded": report.bytes_discarded,
        "stop_reason": report.stop_reason,
    }
    if args.json:
        print(json.dumps(summary, indent=2))
        return 0
    if report.was_complete:
        print(f"{report.mcap_path}: complete file, kept; metadata.yaml rewritten from its summary")
    else:
        print(f"recovered {report.mcap_path} (stopped at: {report.stop_reason})")
    print(f"messages: {report.message_count} in {report.chunks} chunks")
    width = max((len(t) for t in report.message_counts), default=0)
    for topic, count in sorted(report.message_counts.items()):
        print(f"  {topic:<{width}}  {count}")
    print(f"damaged chunks skipped: {report.damaged_chunks}")
    print(f"bytes discarded: {report.bytes_discarded}")
    return 0


def _info_dict(bag) -> dict[str, Any]:
    return {
        "directory": str(bag.directory),
        "file": str(bag.mcap_path),
        "size_bytes": bag.mcap_path.stat().st_size,
        "message_count": bag.message_count,
        "start_ns": bag.start_ns,
        "end_ns": bag.end_ns,
        "start": _iso(bag.start_ns),
        "end": _iso(bag.end_ns),
        "duration_s": bag.duration_s,
        "topics": {
            name: {
                "type": t.type_name,
                "message_count": t.message_count,
                "offered_qos_profiles": t.offered_qos_profiles,
            }
            for name, t in sorted(bag.topics.items())
        },
        "run_config": bag.run_config,
    }


def _info(args: argparse.Namespace) -> int:
    from shimmy_ros.bag.reader import read_bag

    info = _info_dict(read_bag(args.directory))
    if args.json:
        print(json.dumps(info, indent=2))
        return 0
    print(f"bag:       {info['directory']} ({info['file']}, {info['size_bytes']} bytes)")
    print(f"start:     {info['start']} ({info['start_ns']} ns)")
    print(f"end:       {info['end']} ({info['end_ns']} ns)")
    print(f"duration:  {info['duration_s']:.9f} s")
    print(f"messages:  {info['message_count']}")
    print("topics:")
    topics = info["topics"]
    name_w = max((len(n) for n in topics), default=0)
    type_w = max((len(t["type"]) for t in topics.values()), default=0)
    for name, t in topics.items():
        print(f"  {name:<{name_w}}  {t['type']:<{type_w}}  {t['message_count']}")
    print("run configuration:")
    text = json.dumps(info["run_config"], indent=2) if info["run_config"] else "(none stored)"
    print("\n".join(f"  {line}" for line in text.splitlines()))
    return 0


def add_parser(subparsers) -> None:
    """Register the ``bag`` subcommand with ``recover`` and ``info``."""
    parser = subparsers.add_parser("bag", help="recover a crashed bag or describe a bag")
    commands = parser.add_subparsers(dest="bag_command", metavar="BAG_COMMAND", required=True)
    recover = commands.add_parser(
        "recover",
        help="make a bag whose writer died readable again (in place)",
        description=(
            "Copy every complete chunk of a crashed bag into a new MCAP file with summary and indexes "
            "(replacing the original once complete) and rewrite metadata.yaml. A complete bag keeps its "
            "file; only metadata.yaml is rewritten."
        ),
    )
    recover.add_argument("directory", help="bag directory")
    recover.add_argument("--keep-original", action="store_true", help="keep the damaged file as *.mcap.orig")
    recover.add_argument("--json", action="store_true", help="print the recovery report as JSON")
    recover.set_defaults(func=_recover)
    info = commands.add_parser("info", help="topics, types, counts, time range and run configuration")
    info.add_argument("directory", help="bag directory")
    info.add_argument("--json", action="store_true", help="print as JSON")
    info.set_defaults(func=_info)
