"""``shimmy schedule``: damper tables over speed from linear stability or a risk map, or active PD gains."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

from shimmy_ros.analysis.damping_schedule import ScheduleTable, build_schedule
from shimmy_ros.cli.options import add_model_arguments, model_from_args
from shimmy_ros.errors import ParameterError

_FIELDS = ("required_damping", "required_damping_linear")  # as shimmy_ros.control.schedules.DAMPING_FIELDS


def _speeds(text: str) -> np.ndarray:
    lo, hi, n = text.split(":")
    speeds = np.linspace(float(lo), float(hi), int(n))
    if speeds.size < 1 or np.any(speeds <= 0):
        raise argparse.ArgumentTypeError("speeds must be LOW:HIGH:COUNT with LOW > 0")
    return speeds


def _shown_path(path: Path) -> str:
    """Return ``path`` relative to the package's source tree when inside it (no machine paths in tables)."""
    from shimmy_ros.config_paths import config_dir

    try:
        return str(path.resolve().relative_to(config_dir().resolve().parent))
    except ValueError:
        return str(path)


def _provenance(args: argparse.Namespace, form: str = "") -> dict:
    command = "shimmy schedule" + (f" {form}" if form else "")
    return {"parameter_set": args.params, "overrides": dict(args.set), "command": command}


def _linear(args: argparse.Namespace, model) -> tuple[ScheduleTable, dict]:
    table = build_schedule(
        model,
        args.speeds,
        decay_rate=args.decay_rate,
        safety_factor=2.0 if args.safety_factor is None else args.safety_factor,
        upper=args.max_damping,
        provenance=_provenance(args),
    )
    return table, {"speeds": table.speeds, "dampings": table.dampings}


def _from_map(args: argparse.Namespace, model) -> tuple[ScheduleTable, dict]:
    from shimmy_ros.config_paths import file_sha256
    from shimmy_ros.control.schedules import MapDampingSchedule
    from shimmy_ros.maps.lookup import MapLookup

    lookup = MapLookup(model.name, args.params or "", model.params, args.from_map)
    factor = 1.5 if args.safety_factor is None else args.safety_factor
    schedule = MapDampingSchedule(lookup, field=args.field, safety_factor=factor)
    speeds = [float(v) for v in args.speeds]
    lo, hi = schedule.speed_range
    clamped = [v for v in speeds if not lo <= v <= hi]
    totals = [schedule.total_damping_at(v) for v in speeds]
    dampings = tuple(schedule.damping_at(v) for v in speeds)
    other_axes = {a.name: lookup.parameters.get(a.name) for a in lookup.map.axes if a.name != "towing_speed"}
    info = {
        "model": model.name,
        "method": (
            f"safety_factor * max({args.field} - own yaw_damping, 0) from the risk map, speeds outside "
            "its speed axis clamped to its ends"
        ),
        "map_file": _shown_path(lookup.path),
        "map_sha256": file_sha256(lookup.path),
        "map_parameter_hash": lookup.map.parameter_hash,
        "map_created": lookup.map.created,
        "map_kick_max_rad_s": float(lookup.map.settings.kick_max),
        "map_speed_range_m_s": [lo, hi],
        "map_axes_values": other_axes,
        "field": args.field,
        "safety_factor": factor,
        "own_yaw_damping": schedule.own_damping,
        "map_dampings": totals,
        "clamped_speeds": clamped,
        **_provenance(args, "--from-map"),
    }
    table = ScheduleTable(tuple(speeds), dampings, info)
    return table, {"speeds": table.speeds, "dampings": table.dampings, "clamped_speeds": clamped}


def _gains(args: argparse.Namespace, model):
    from shimmy_ros.analysis.active_design import design_gains

    if args.target_decay is None:
        raise ParameterError("--gains needs --target-decay S (the closed loop's decay rate [1/s])")
    delay = args.loop_delay
    if delay is None:
        from shimmy_ros.scenario import graph_parameters

        delay = 1.0 / float(graph_parameters("shimmy_sim").get("publish_rate", 500.0))
    table = design_gains(
        model,
        args.speeds,
        args.target_decay,
        loop_delay_s=delay,
        max_gain_norm=args.max_gain_norm,
        strict=not args.flag_unreached,
        provenance=_provenance(args, "--gains"),
    )
    shown = {
        "speeds": table.speeds,
        "angle_gains": table.angle_gains,
        "rate_gains": table.rate_gains,
        "rightmost_real_1_s": table.provenance["rightmost_real_1_s"],
        "unreached_speeds": table.provenance["unreached_speeds"],
    }
    return table, shown


def _run(args: argparse.Namespace) -> int:
    if args.gains and args.from_map is not None:
        raise ParameterError("--gains and --from-map are two forms of shimmy schedule: give one")
    model = model_from_args(args)
    if args.gains:
        table, shown = _gains(args, model)
    elif args.from_map is not None:
        table, shown = _from_map(args, model)
    else:
        table, shown = _linear(args, model)
    if args.out:
        table.to_yaml(Path(args.out))
    print(json.dumps(shown | {"out": args.out}, indent=2))
    return 0


def add_parser(subparsers) -> None:
    """Register the ``schedule`` subcommand."""
    parser = subparsers.add_parser(
        "schedule",
        help="damper table over speed: damping from linear stability or a risk map, or active PD gains",
        description=(
            "Three forms: the damping for a decay rate of straight rolling (default), the damping a risk "
            "map requires (--from-map), or PD gains of the active law placing the closed loop's rightmost "
            "root (--gains)."
        ),
    )
    add_model_arguments(parser, speed_required=False)
    parser.add_argument("--speeds", type=_speeds, required=True, help="LOW:HIGH:COUNT [m/s]")
    parser.add_argument(
        "--decay-rate", type=float, default=0.5, help="required decay rate [1/s] (linear form)"
    )
    parser.add_argument(
        "--safety-factor",
        type=float,
        default=None,
        help="factor on the minimal damping (default 2 for the linear form, 1.5 from a map)",
    )
    parser.add_argument(
        "--max-damping", type=float, default=10.0, help="search bound [N m s/rad] (linear form)"
    )
    parser.add_argument(
        "--from-map",
        nargs="?",
        const="",
        default=None,
        metavar="MAPFILE",
        help="schedule the damping a risk map requires (default: the shipped map of the model and set)",
    )
    parser.add_argument(
        "--field", choices=_FIELDS, default="required_damping", help="the map's damping field (--from-map)"
    )
    parser.add_argument("--gains", action="store_true", help="design the active law's PD gains instead")
    parser.add_argument("--target-decay", type=float, help="closed-loop decay rate [1/s] (--gains)")
    parser.add_argument(
        "--loop-delay",
        type=float,
        default=None,
        help="loop latency [s] (--gains; default one publish period of config/graph.yaml)",
    )
    parser.add_argument("--max-gain-norm", type=float, default=None, help="search bound [N m/rad] (--gains)")
    parser.add_argument(
        "--flag-unreached",
        action="store_true",
        help="write the best gains where the target is out of reach, listed in the provenance (--gains)",
    )
    parser.add_argument("--out", help="write the table as YAML (e.g. config/damping/NAME.yaml)")
    parser.set_defaults(func=_run)
