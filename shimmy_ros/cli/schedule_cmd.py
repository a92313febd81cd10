"""``shimmy schedule``: compute a yaw-damper schedule over speed from the model's linear stability."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

from shimmy_ros.analysis.damping_schedule import build_schedule
from shimmy_ros.cli.options import add_model_arguments, model_from_args


def _speeds(text: str) -> np.ndarray:
    lo, hi, n = text.split(":")
    speeds = np.linspace(float(lo), float(hi), int(n))
    if speeds.size < 1 or np.any(speeds <= 0):
        raise argparse.ArgumentTypeError("speeds must be LOW:HIGH:COUNT with LOW > 0")
    return speeds


def _run(args: argparse.Namespace) -> int:
    model = model_from_args(args)
    table = build_schedule(
        model,
        args.speeds,
        decay_rate=args.decay_rate,
        safety_factor=args.safety_factor,
        upper=args.max_damping,
        provenance={"parameter_set": args.params, "overrides": dict(args.set), "command": "shimmy schedule"},
    )
    if args.out:
        table.to_yaml(Path(args.out))
    print(json.dumps({"speeds": table.speeds, "dampings": table.dampings, "out": args.out}, indent=2))
    return 0


def add_parser(subparsers) -> None:
    """Register the ``schedule`` subcommand."""
    parser = subparsers.add_parser("schedule", help="yaw-damper schedule over speed from linear stability")
    add_model_arguments(parser, speed_required=False)
    parser.add_argument("--speeds", type=_speeds, required=True, help="LOW:HIGH:COUNT [m/s]")
    parser.add_argument("--decay-rate", type=float, default=0.5, help="required decay rate [1/s]")
    parser.add_argument("--safety-factor", type=float, default=2.0, help="factor on the minimal damping")
    parser.add_argument("--max-damping", type=float, default=10.0, help="search bound [N m s/rad]")
    parser.add_argument("--out", help="write the table as YAML (e.g. config/damping/NAME.yaml)")
    parser.set_defaults(func=_run)
