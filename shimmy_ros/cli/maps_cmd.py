"""``shimmy maps``: build, query, show and describe risk maps."""

from __future__ import annotations

import argparse
import json
import math
import shlex
import sys

import numpy as np

from shimmy_ros.cli.options import add_model_arguments, name_value
from shimmy_ros.errors import ParameterError, ShimmyError, did_you_mean
from shimmy_ros.maps.refine import DEFAULT_DEPTH, DEFAULT_TOLERANCE, MAX_DEPTH


def _build(args: argparse.Namespace) -> int:
    from shimmy_ros.analysis.sweep_guard import SweepSession

    checkpoint = args.checkpoint or args.out + ".partial"
    session = SweepSession("maps build", checkpoint, log=_stderr)
    with session:
        from shimmy_ros.analysis.sweep import parse_axis
        from shimmy_ros.maps.build import build_map
        from shimmy_ros.maps.compute import MapSettings
        from shimmy_ros.maps.risk_map import write_map

        fixed = dict(args.set)
        if args.speed is not None:
            fixed["towing_speed"] = args.speed
        axes = [parse_axis(text) for text in args.grid]
        settings = MapSettings(kick_max=args.kick_max, kick_tolerance=args.kick_tolerance)
        risk_map = _build_map(args, build_map, axes, fixed, settings, checkpoint)
        write_map(risk_map, args.out)
        import shutil

        shutil.rmtree(checkpoint, ignore_errors=True)  # finished: the map file holds every chunk
        session.done = True
    if session.status is not None:  # stopped or lost: the session printed why and what is kept
        return session.status
    counts = {
        name: int((risk_map.region_names().ravel() == name).sum())
        for name in sorted(set(risk_map.region_names().ravel()))
    }
    added = risk_map.refinement.size
    summary = {
        "written": args.out,
        "model": risk_map.model,
        "grid": list(risk_map.shape),
        "refined_points": added,
        "regions": counts,
    }
    text = f"wrote {args.out}: regions {counts} (grid points), {added} points added by refinement"
    print(json.dumps(summary, indent=2) if args.json else text)
    return 0


def _stderr(line: str) -> None:
    print(line, file=sys.stderr, flush=True)


def _build_map(args, build_map, axes, fixed, settings, checkpoint):
    return build_map(
        args.model,
        axes,
        parameter_set=args.params,
        fixed=fixed,
        options=dict(args.option),
        settings=settings,
        workers=args.workers,
        scheduler=args.scheduler,
        checkpoint_dir=checkpoint,
        chunk_points=args.chunk_points,
        quiet=args.json,
        command="shimmy " + " ".join(shlex.quote(a) for a in sys.argv[1:]),
        log=_stderr,
        refine_depth=args.refine_depth,
        refine_tolerance=args.refine_tolerance,
    )


def _query(args: argparse.Namespace) -> int:
    from shimmy_ros.maps.query import MapQuery
    from shimmy_ros.maps.risk_map import read_map

    values = dict(args.set)
    if args.speed is not None:
        values["towing_speed"] = args.speed
    for name, value in values.items():  # NaN would read as "outside the grid", inf as a real speed
        if not math.isfinite(value):
            given = "--speed" if name == "towing_speed" and args.speed is not None else f"--set {name}"
            raise ParameterError(f"{given} must be a finite number, got {value}")
    risk_map = read_map(args.file)
    axes = {a.name for a in risk_map.axes}
    _check_names(risk_map, [k for k in values if k not in axes])
    risk_map.check_parameters({k: v for k, v in values.items() if k not in axes})
    point = {k: v for k, v in values.items() if k in axes}
    for axis in risk_map.axes:  # a one-point axis needs no value
        if axis.n == 1 and axis.name not in point:
            point[axis.name] = axis.lo
    answer = MapQuery(risk_map).at(**point)
    answer["grid_range"] = {
        a.name: {"lo": a.lo, "hi": a.hi, "unit": risk_map.units.get(a.name, "")} for a in risk_map.axes
    }
    if args.json:
        print(json.dumps(answer, indent=2))
    else:
        print("\n".join(_query_text(risk_map, point, answer)))
    return 0


def _check_names(risk_map, names: list[str]) -> None:
    """Raise ParameterError for a name that is neither an axis nor a parameter of the map's model."""
    from shimmy_ros.models import model_class

    known = set(risk_map.parameters) | {a.name for a in risk_map.axes}
    try:
        known |= {p.name for p in model_class(risk_map.model).parameters}
    except ShimmyError:  # a map of a model this version does not have: its own names only
        pass
    unknown = [n for n in names if n not in known]
    if unknown:
        hints = [did_you_mean(n, known) for n in unknown]
        named = ", ".join(f"'{n}'{hint}" for n, hint in zip(unknown, hints, strict=True))
        listed = "" if all(hints) else f"; known: {', '.join(sorted(known))}"
        raise ParameterError(f"unknown parameter {named} for the map's model '{risk_map.model}'{listed}")


# A value this small against its field's largest magnitude in the map prints as 0: the answer is a
# weighted sum or difference of map values of that size (interpolation, speed margin), whose roundoff
# is a few 1e-16 of it (-2.8e-17 m/s for a margin at a boundary half-way between points), while the map
# resolves nothing finer than its 1e-9 grid-line snap. Relative, not an absolute 1e-12 SI: the fields
# differ by orders of magnitude in their units (rad, Hz, N m s/rad).
_ZERO_TO_ROUNDING = 1e-12
_SPEED_UNIT = "m/s"


def _query_text(risk_map, point: dict[str, float], answer: dict) -> list[str]:
    """Return the lines of a query's answer for a reader: every number with its unit."""
    from shimmy_ros.maps.risk_map import FIELDS

    ranges = [
        f"{a.name} {a.lo:g} to {a.hi:g} {risk_map.units.get(a.name, '')}".rstrip() for a in risk_map.axes
    ]
    lines = []
    for key, value in answer.items():
        if key == "grid_range":
            lines.append(f"grid_range: {', '.join(ranges)}")
        elif key == "inside_grid" and not value:
            off = [
                f"{a.name} = {point[a.name]:g} {risk_map.units.get(a.name, '')}".rstrip()
                for a in risk_map.axes
                if not a.lo <= point[a.name] <= a.hi
            ]
            lines.append(
                f"inside_grid: False ({', '.join(off)} outside the grid of {', '.join(ranges)}: "
                "a map does not extrapolate)"
            )
        elif key == "corner_regions" and value is not None:
            lines.append(f"{key}: {', '.join(value)}")
        elif isinstance(value, float):
            unit = _SPEED_UNIT if key == "speed_margin" else FIELDS[key][0]
            shown = 0.0 if abs(value) < _ZERO_TO_ROUNDING * _scale(risk_map, key) else value
            lines.append(f"{key}: {shown:.6g} {unit}")
        else:
            lines.append(f"{key}: {value}")
    return lines


def _scale(risk_map, key: str) -> float:
    """Return the largest finite magnitude of ``key`` in the map: a field's values, a margin's speeds."""
    if key == "speed_margin":
        speed = next(a for a in risk_map.axes if a.name == "towing_speed")
        return max(abs(speed.lo), abs(speed.hi))
    values = [np.asarray(risk_map.fields[key], dtype=float).ravel()]
    if risk_map.refinement.size:
        values.append(np.asarray(risk_map.refinement.fields[key], dtype=float).ravel())
    data = np.abs(np.concatenate(values))
    data = data[np.isfinite(data)]
    return float(data.max()) if data.size else 0.0


def _info(args: argparse.Namespace) -> int:
    from shimmy_ros.maps.risk_map import read_map

    risk_map = read_map(args.file)
    names = risk_map.region_names().ravel()
    info = {
        "model": risk_map.model,
        "parameter_set": risk_map.parameter_set,
        "axes": [
            {"name": a.name, "lo": a.lo, "hi": a.hi, "n": a.n, "unit": risk_map.units.get(a.name, "")}
            for a in risk_map.axes
        ],
        "regions": {n: int((names == n).sum()) for n in sorted(set(names))},
        "refinement": {
            "depth": risk_map.refinement.depth,
            "tolerance": risk_map.refinement.tolerance,
            "points_added": risk_map.refinement.size,
        },
        "settings": risk_map.settings.as_dict(),
        "parameter_hash": risk_map.parameter_hash,
        "package_version": risk_map.package_version,
        "command": risk_map.command,
        "created": risk_map.created,
    }
    if risk_map.provenance:
        info["provenance"] = risk_map.provenance
    print(json.dumps(info, indent=2) if args.json else "\n".join(f"{k}: {v}" for k, v in info.items()))
    return 0


def _show(args: argparse.Namespace) -> int:
    from shimmy_ros.maps.plot import plot_map
    from shimmy_ros.maps.risk_map import read_map

    print(f"wrote {plot_map(read_map(args.file), args.out)}")
    return 0


def _positive(text: str) -> float:
    value = float(text)
    if not (math.isfinite(value) and value > 0):
        raise argparse.ArgumentTypeError(f"must be a positive number, got {text}")
    return value


def _depth(text: str) -> int:
    value = int(text)
    if not 0 <= value <= MAX_DEPTH:
        raise argparse.ArgumentTypeError(f"must be 0 to {MAX_DEPTH}, got {text}")
    return value


def add_parser(subparsers) -> None:
    """Register ``maps build | query | info | show``."""
    parser = subparsers.add_parser("maps", help="risk maps: where shimmy can start and from how large a kick")
    sub = parser.add_subparsers(dest="maps_command", metavar="ACTION", required=True)
    build = sub.add_parser("build", help="compute a map over 1-3 grid axes")
    add_model_arguments(build, speed_required=False)
    build.add_argument(
        "--grid", required=True, action="append", metavar="NAME=LO:HI:N", help="grid axis; repeatable"
    )
    build.add_argument(
        "--kick-max", type=_positive, default=1.0, help="largest caster-rate kick [rad/s] (1.0)"
    )
    build.add_argument(
        "--kick-tolerance", type=_positive, default=0.05, help="relative threshold width (0.05)"
    )
    build.add_argument(
        "--workers", type=int, help="local processes (1), or with --scheduler the workers to chunk for"
    )
    build.add_argument("--scheduler", metavar="ADDRESS", help="Dask scheduler, e.g. tcp://127.0.0.1:8786")
    build.add_argument(
        "--checkpoint", help="directory of finished chunks (default OUT.partial); rerun resumes"
    )
    build.add_argument(
        "--chunk-points",
        type=int,
        metavar="N",
        help="grid points per chunk: one ensemble, one task, one checkpoint file, one step of the "
        "progress bar (default: at least 4 chunks per worker or cluster thread, at most 4 points)",
    )
    build.add_argument(
        "--refine-depth",
        type=_depth,
        default=DEFAULT_DEPTH,
        metavar="D",
        help="split cells that hold a region change, a fold of cycles or a threshold jump up to D times "
        f"(each halves the cell along every axis; 0: the grid only; default {DEFAULT_DEPTH})",
    )
    build.add_argument(
        "--refine-tolerance",
        type=_positive,
        default=DEFAULT_TOLERANCE,
        metavar="REL",
        help="relative change of a threshold or cycle amplitude across a cell that splits it "
        f"(default {DEFAULT_TOLERANCE})",
    )
    build.add_argument("--out", required=True, help="map file (.nc)")
    build.add_argument("--json", action="store_true", help="JSON summary, no progress bar")
    build.set_defaults(func=_build)
    query = sub.add_parser("query", help="what the map says at an operating point")
    query.add_argument("file")
    query.add_argument("--speed", type=float, help="towing speed [m/s]")
    query.add_argument(
        "--set", metavar="NAME=VALUE", type=name_value, action="append", default=[],
        help="another axis value, or a model parameter to check against the map; repeatable",
    )  # fmt: skip
    query.add_argument("--json", action="store_true", help="print JSON")
    query.set_defaults(func=_query)
    info = sub.add_parser("info", help="axes, regions and provenance of a map")
    info.add_argument("file")
    info.add_argument("--json", action="store_true", help="print JSON")
    info.set_defaults(func=_info)
    show = sub.add_parser("show", help="draw the map's regions with cycle amplitude contours")
    show.add_argument("file")
    show.add_argument("--out", required=True, help="PNG file")
    show.set_defaults(func=_show)
