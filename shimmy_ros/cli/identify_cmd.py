"""``shimmy identify BAG...``: fit model parameters to a recording's kick responses, with 95 % intervals."""

from __future__ import annotations

import argparse
import json
import math
import shlex
import sys
from pathlib import Path

from shimmy_ros.cli.maps_cmd import _depth, _positive
from shimmy_ros.cli.options import add_bag_topic_arguments, name_value
from shimmy_ros.errors import ParameterError
from shimmy_ros.maps.refine import DEFAULT_DEPTH, DEFAULT_TOLERANCE


def _names(text: str) -> list[str]:
    names = [n.strip() for n in text.split(",") if n.strip()]
    if not names:
        raise argparse.ArgumentTypeError(f"expected NAME[,NAME...], got '{text}'")
    return names


def _text_report(result) -> None:
    fit = result.fit
    print(f"{fit.model} from {len(fit.points)} responses ({fit.parameter_set or 'defaults'} otherwise):")
    for p in fit.parameters:
        print(
            f"  {p.name} = {p.value:.6g} {p.unit}  95 % interval [{p.ci95[0]:.6g}, {p.ci95[1]:.6g}] {p.unit}"
        )
    print("  response                 speed_m_s  f_hz       sigma_1_s   residual_sigma  residual_omega")
    residuals = {pt.label: res for pt, res in zip(fit.points, fit.residuals, strict=True)}
    for i, response in enumerate(result.responses):
        label = f"{response.source}#{response.index}" if response.source else str(response.index)
        measured = result.measurements.get(i)
        if measured is None:
            print(f"  {label:24s} {response.speed_m_s:9.4g}  skipped: {response.skipped}")
            continue
        res = residuals[label]
        if not math.isfinite(measured.sigma_1_s):  # it sat on its cycle: the cycle line below has it
            print(f"  {label:24s} {response.speed_m_s:9.4g}  cycle only")
            continue
        print(
            f"  {label:24s} {response.speed_m_s:9.4g}  {measured.frequency_hz:9.5g}"
            f"  {measured.sigma_1_s:+10.4g}  {res[0]:+14.2f}  {res[1]:+14.2f}"
            + (f"  (speed: {response.speed_note})" if response.speed_note.startswith("mean") else "")
        )
    for line in fit.cycle_lines():
        print(f"  {line}")
    names = [p.name for p in fit.parameters]
    for i, a in enumerate(names):
        for j in range(i + 1, len(names)):
            print(f"  correlation {a} / {names[j]}: {fit.correlation[i, j]:+.3f}")
    print(f"  {fit.verdict()}")
    for note in fit.notes + result.notes:
        print(f"  note: {note}")


def _command_line() -> str:
    return shlex.join(["shimmy", "identify", *sys.argv[2:]]) if sys.argv[1:2] == ["identify"] else ""


def _map_request(args: argparse.Namespace):
    """Return (grid axes, map file) of ``--build-map``, or None; checked before the identification."""
    texts = list(args.build_map or []) + list(args.grid)
    if args.build_map is None:
        if args.grid or args.map_out:
            raise ParameterError("--grid and --map-out go with --build-map")
        return None
    from shimmy_ros.analysis.sweep import SweepSpec, parse_axis

    if not texts:
        raise ParameterError("--build-map needs the map's grid: --grid NAME=LO:HI:N (repeatable)")
    axes = [parse_axis(text) for text in texts]
    if not 1 <= len(axes) <= 3:
        raise ParameterError(f"a map has 1 to 3 grid axes, got {len(axes)}")
    # the names and the grid's corners, with the set's values for now: a typo fails before the fit
    SweepSpec(args.model, args.params, dict(args.set), {}, tuple(axes)).check()
    if args.map_out:
        out = Path(args.map_out)
    elif args.out:
        out = Path(args.out).with_suffix(".nc")
    else:
        raise ParameterError("--build-map needs --map-out FILE.nc (or --out FILE.yaml: the map beside it)")
    return axes, out


def _build_fitted_map(args: argparse.Namespace, result, axes, out: Path, command: str):
    """Build and write the fitted set's map; return (summary dict, exit status or None)."""
    import shutil

    from shimmy_ros.analysis.sweep_guard import SweepSession
    from shimmy_ros.identify.fitted_map import build_fitted_map
    from shimmy_ros.maps.compute import MapSettings
    from shimmy_ros.maps.risk_map import write_map

    checkpoint = args.checkpoint or str(out) + ".partial"
    session = SweepSession("identify --build-map", checkpoint, log=_stderr)
    with session:
        risk_map = build_fitted_map(
            result.fit,
            axes,
            name=Path(args.out).stem if args.out else out.stem,
            bags=[(s.directory, s.sha256) for s in result.series],
            command=command,
            settings=MapSettings(kick_max=args.kick_max, kick_tolerance=args.kick_tolerance),
            workers=args.workers,
            checkpoint_dir=checkpoint,
            quiet=args.json,
            log=_stderr,
            refine_depth=args.refine_depth,
            refine_tolerance=args.refine_tolerance,
        )
        write_map(risk_map, out)
        shutil.rmtree(checkpoint, ignore_errors=True)  # finished: the map file holds every chunk
        session.done = True
    if session.status is not None:  # stopped or lost: the session printed why and what is kept
        return None, session.status
    names = risk_map.region_names().ravel()
    regions = {name: int((names == name).sum()) for name in sorted(set(names))}
    return {"written": str(out), "grid": list(risk_map.shape), "regions": regions}, None


def _stderr(line: str) -> None:
    print(line, file=sys.stderr, flush=True)


def _run(args: argparse.Namespace) -> int:
    from shimmy_ros.identify.output import parameter_set_yaml
    from shimmy_ros.identify.pipeline import identify_bags
    from shimmy_ros.identify.responses import ResponseSettings

    wanted_map = _map_request(args)
    result = identify_bags(
        args.bag,
        args.model,
        args.params,
        args.fit,
        dict(args.set),
        joint=args.joint,
        state_topic=args.topic,
        speed_topic=args.speed_topic,
        settings=ResponseSettings(speed_tolerance=args.speed_tolerance, speed_policy=args.speed_policy),
        skip_periods=args.skip_periods,
    )
    command = _command_line()
    if args.out:
        out = Path(args.out)
        bags = [(s.directory, s.sha256) for s in result.series]
        out.write_text(parameter_set_yaml(result.fit, out.stem, bags=bags, command=command))
    if not args.json:
        _text_report(result)
        if args.out:
            print(f"parameter set: {args.out}", flush=True)
    summary = None
    if wanted_map is not None:
        summary, status = _build_fitted_map(args, result, *wanted_map, command)
        if status is not None:
            return status
    if args.json:
        print(json.dumps(result.as_dict() | ({"risk_map": summary} if summary else {})))
    elif summary:
        print(f"risk map: {summary['written']} (regions {summary['regions']} of the grid points)")
    return 0


def add_parser(subparsers) -> None:
    """Register the ``identify`` subcommand."""
    parser = subparsers.add_parser(
        "identify",
        help="fit model parameters to the kick responses of recorded bags",
        description=(
            "Find the kick responses in rosbag2 MCAP bags (caster/kick messages, else the estimator's kick "
            "rule), measure each one's frequency and decay or growth rate at its towing speed, and fit the "
            "named parameters so that the model's matching characteristic root equals them (weighted least "
            "squares); print each value with its 95 % interval, the residual per response, the correlations "
            "and the goodness of fit; --build-map builds the fitted set's risk map."
        ),
    )
    parser.add_argument("bag", nargs="+", help="bag directories (rosbag2, MCAP storage)")
    parser.add_argument("--model", required=True, help="model name (see `shimmy models`)")
    parser.add_argument("--params", metavar="SET", help="parameter set of the parameters not fitted")
    parser.add_argument(
        "--fit", required=True, type=_names, metavar="NAME[,NAME...]", help="the parameters to fit"
    )
    parser.add_argument(
        "--set",
        type=name_value,
        action="append",
        default=[],
        metavar="NAME=VALUE",
        help="a parameter [SI] not fitted, or a fitted one's start; repeatable",
    )
    parser.add_argument("--joint", default="caster", help="JointState joint of the caster (default caster)")
    add_bag_topic_arguments(parser)
    parser.add_argument(
        "--speed-tolerance",
        type=float,
        default=0.02,
        help="relative speed change allowed over a response (0.02)",
    )
    parser.add_argument(
        "--speed-policy",
        choices=("skip", "mean"),
        default="skip",
        help="a response whose speed changed more: skip it (default) or use its mean speed",
    )
    parser.add_argument(
        "--skip-periods", type=float, default=1.0, help="periods after each kick left out of its fit (1)"
    )
    parser.add_argument("--json", action="store_true", help="bags, responses and the fit as JSON")
    parser.add_argument(
        "--out", metavar="FILE.yaml", help="write the fitted parameter set (config/models format)"
    )
    mapping = parser.add_argument_group(
        "risk map of the fitted set (as `shimmy maps build`; its provenance names the identification)"
    )
    mapping.add_argument(
        "--build-map",
        nargs="*",
        metavar="NAME=LO:HI:N",
        help="build the fitted set's risk map over the grid given here or by --grid",
    )
    mapping.add_argument(
        "--grid", action="append", default=[], metavar="NAME=LO:HI:N", help="grid axis; repeatable"
    )
    mapping.add_argument(
        "--map-out", metavar="FILE.nc", help="map file (default: --out's name with .nc, beside it)"
    )
    mapping.add_argument(
        "--kick-max", type=_positive, default=1.0, help="largest caster-rate kick [rad/s] (1.0)"
    )
    mapping.add_argument(
        "--kick-tolerance", type=_positive, default=0.05, help="relative threshold width (0.05)"
    )
    mapping.add_argument("--workers", type=int, help="local processes for the map (1)")
    mapping.add_argument(
        "--checkpoint", help="directory of the map's finished chunks (default MAP.partial); rerun resumes"
    )
    mapping.add_argument(
        "--refine-depth",
        type=_depth,
        default=DEFAULT_DEPTH,
        metavar="D",
        help=f"split cells that hold a change up to D times (0: the grid only; default {DEFAULT_DEPTH})",
    )
    mapping.add_argument(
        "--refine-tolerance",
        type=_positive,
        default=DEFAULT_TOLERANCE,
        metavar="REL",
        help=f"relative change across a cell that splits it (default {DEFAULT_TOLERANCE})",
    )
    parser.set_defaults(func=_run)
