"""``shimmy continue``: branches of periodic orbits over one parameter, folds and Hopf points over two."""

from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path

from shimmy_ros.cli.options import add_model_arguments, model_from_args, name_value
from shimmy_ros.errors import ParameterError


def parse_range(text: str) -> tuple[str, float, float]:
    """Parse ``NAME=LO:HI`` (SI units)."""
    name, sep, rest = text.partition("=")
    lo_text, sep2, hi_text = rest.partition(":")
    if not (sep and sep2 and name):
        raise argparse.ArgumentTypeError(f"expected NAME=LO:HI, got '{text}'")
    try:
        lo, hi = float(lo_text), float(hi_text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"LO and HI must be numbers in '{text}'") from None
    if not (math.isfinite(lo) and math.isfinite(hi)) or lo >= hi:
        raise argparse.ArgumentTypeError(f"need finite LO < HI in '{text}'")
    return name.strip(), lo, hi


def _progress_bar(quiet: bool, what: str):
    if quiet or not sys.stderr.isatty():
        return None
    try:
        from tqdm import tqdm
    except ImportError:
        return None
    return tqdm(unit="pt", desc=what, file=sys.stderr)


def _start_state(model, args):
    known = set(model.state_names()[: len(type(model).states)])
    for key, _ in args.from_state:
        if key not in known:
            raise ParameterError(f"--from-state: unknown state '{key}'; states: {', '.join(sorted(known))}")
    return model.checked_initial_state(**dict(args.from_state))


def _collocation_branch(model, args, name, lo, hi, settings):
    from shimmy_ros.analysis.collocation import CollocationMesh
    from shimmy_ros.analysis.continuation import continue_orbits, orbit_from_simulation

    start: object = "hopf"
    if args.from_state:
        mesh = CollocationMesh(args.ntst, settings.ncol)
        start = orbit_from_simulation(model, _start_state(model, args), args.settle, mesh)
    bar = _progress_bar(args.json, "orbits")
    try:
        return continue_orbits(
            model,
            name,
            lo,
            hi,
            start=start,
            hopf_near=args.near,
            direction=1 if args.direction == "up" else -1,
            settings=settings,
            parameter_set=args.params or "",
            progress=(lambda _p: bar.update(1)) if bar is not None else None,
        )
    finally:
        if bar is not None:
            bar.close()


def _shooting_branch(model, args, name, lo, hi):
    from shimmy_ros.analysis.shooting import continue_by_shooting, cycle_guess_from_run

    start: object = "hopf"
    if args.from_state:
        start = cycle_guess_from_run(model, _start_state(model, args), args.settle)
    bar = _progress_bar(args.json, "orbits")
    try:
        return continue_by_shooting(
            model,
            name,
            lo,
            hi,
            start=start,
            hopf_near=args.near,
            max_points=args.max_points,
            parameter_set=args.params or "",
            progress=(lambda _p: bar.update(1)) if bar is not None else None,
        )
    finally:
        if bar is not None:
            bar.close()


def _run(args: argparse.Namespace) -> int:
    from shimmy_ros.analysis.branch import plot_branches, write_branch, write_table
    from shimmy_ros.analysis.continuation import (
        ContinuationSettings,
        continue_folds,
        continue_hopf,
    )
    from shimmy_ros.analysis.hopf_points import locate_hopf

    model = model_from_args(args)
    name, lo, hi = args.param
    model.parameter(name)
    settings = ContinuationSettings(ntst=args.ntst, max_points=args.max_points)
    method = type(model).periodic_orbit_method
    if not method:
        raise ParameterError(f"model {model.name} has no periodic-orbit analysis (see `shimmy models`)")
    if method == "shooting" and args.folds:
        raise ParameterError(
            "--folds needs a smooth ODE model (collocation); this one is continued by shooting"
        )
    if method == "shooting":
        branch = _shooting_branch(model, args, name, lo, hi)
    else:
        branch = _collocation_branch(model, args, name, lo, hi, settings)
    written = [str(write_branch(branch, args.out))]
    out = Path(args.out)
    folds_summary = []
    if args.folds:
        p2, lo2, hi2 = args.folds
        model.parameter(p2)
        rows = []
        for k, fold in enumerate(branch.special("LP")):
            for direction in (1, -1):
                curve = continue_folds(
                    model,
                    fold,
                    name,
                    p2,
                    {name: (lo, hi), p2: (lo2, hi2)},
                    direction=direction,
                    settings=settings,
                )
                turns = [{name: float(curve.p1[i]), p2: float(curve.p2[i])} for i in curve.extrema]
                folds_summary.append(
                    {"fold": k, "direction": direction, "status": curve.status, "turning_points": turns}
                )
                for i in range(curve.p1.size):
                    rows.append(
                        {
                            "fold": k,
                            "direction": direction,
                            name: float(curve.p1[i]),
                            p2: float(curve.p2[i]),
                            "period": float(curve.period[i]),
                            f"amplitude_{type(model).oscillation_state}": float(curve.amplitude[i]),
                            "point_type": "turn" if i in curve.extrema else "",
                        }
                    )
        path = out.with_name(out.stem + "_folds.csv")
        write_table(path, {"model": model.name, "p1": name, "p2": p2, "curves": folds_summary}, rows, ["p1"])
        written.append(str(path))
    hopf_summary = []
    if args.hopf:
        p2, lo2, hi2 = args.hopf
        model.parameter(p2)
        rows = []
        for k, hopf in enumerate(locate_hopf(model, name, lo, hi)):
            for direction in (1, -1):
                curve = continue_hopf(
                    model, hopf, name, p2, {name: (lo, hi), p2: (lo2, hi2)}, direction=direction
                )
                hopf_summary.append(
                    {"hopf": k, "direction": direction, "status": curve.status, "points": int(curve.p1.size)}
                )
                rows += [
                    {
                        "hopf": k,
                        "direction": direction,
                        name: float(a),
                        p2: float(b),
                        "omega": float(w),
                        "frequency_hz": float(w / (2 * math.pi)),
                    }
                    for a, b, w in zip(curve.p1, curve.p2, curve.omega, strict=True)
                ]
        path = out.with_name(out.stem + "_hopf.csv")
        write_table(path, {"model": model.name, "p1": name, "p2": p2, "curves": hopf_summary}, rows, ["p1"])
        written.append(str(path))
    if args.plot:
        written.append(str(plot_branches([branch], args.plot)))
    summary = {
        "model": model.name,
        "param": name,
        "status": branch.status,
        "points": len(branch.points),
        "special_points": [
            {
                "type": p.point_type,
                "param": p.param,
                "amplitude_caster_angle": p.amplitudes.get("caster_angle"),
            }
            for p in branch.points
            if p.point_type
        ],
        "folds": folds_summary,
        "hopf_curves": hopf_summary,
        "notes": branch.notes,
        "written": written,
    }
    if args.json:
        print(json.dumps(summary, indent=2))
    else:
        print(
            f"{model.name}: {len(branch.points)} orbits over {name}; {branch.status}; "
            f"wrote {', '.join(written)}"
        )
        for p in summary["special_points"]:
            print(f"  {p['type']:2s} at {name} = {p['param']:.8g}")
        for note in branch.notes:
            print(f"note: {note}")
    if branch.status.startswith("interrupted"):
        print(f"shimmy continue: {branch.status} (the points computed so far are written)", file=sys.stderr)
        return 130
    if branch.failed:
        print(f"shimmy continue: {branch.status} (the points computed so far are written)", file=sys.stderr)
        return 1
    return 0


def add_parser(subparsers) -> None:
    """Register the ``continue`` subcommand."""
    parser = subparsers.add_parser(
        "continue", help="continue periodic orbits over a parameter (stable and unstable, folds, isolas)"
    )
    add_model_arguments(parser, speed_required=False)
    parser.add_argument(
        "--param", required=True, type=parse_range, metavar="NAME=LO:HI", help="continued parameter"
    )
    parser.add_argument(
        "--from",
        dest="start",
        choices=["hopf"],
        default="hopf",
        help="start at the Hopf point of straight rolling in the range (default)",
    )
    parser.add_argument(
        "--from-state",
        metavar="NAME=VALUE",
        type=name_value,
        action="append",
        default=[],
        help="start from the cycle a run from this state settles on (e.g. caster_angle=0.5); repeatable",
    )
    parser.add_argument(
        "--near",
        type=float,
        metavar="VALUE",
        help="with several Hopf points in the range: start at the nearest",
    )
    parser.add_argument("--settle", type=float, default=20.0, help="simulated time [s] for --from-state (20)")
    parser.add_argument(
        "--direction", choices=["up", "down"], default="up", help="first direction from a simulated cycle"
    )
    parser.add_argument("--out", required=True, help="BRANCH.csv or BRANCH.json")
    parser.add_argument("--plot", help="amplitude diagram as PNG")
    parser.add_argument(
        "--folds",
        type=parse_range,
        metavar="NAME=LO:HI",
        help="continue every fold in (param, NAME): OUT_folds.csv",
    )
    parser.add_argument(
        "--hopf",
        type=parse_range,
        metavar="NAME=LO:HI",
        help="continue the Hopf points in (param, NAME): OUT_hopf.csv",
    )
    parser.add_argument("--ntst", type=int, default=60, help="mesh intervals (60)")
    parser.add_argument("--max-points", type=int, default=400, help="most orbits on the branch (400)")
    parser.add_argument("--json", action="store_true", help="print a JSON summary, no progress bar")
    parser.set_defaults(func=_run)
