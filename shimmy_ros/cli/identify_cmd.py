"""``shimmy identify BAG...``: fit model parameters to a recording's kick responses, with 95 % intervals."""

from __future__ import annotations

import argparse
import json
import shlex
import sys
from pathlib import Path

from shimmy_ros.cli.options import name_value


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
        print(
            f"  {label:24s} {response.speed_m_s:9.4g}  {measured.frequency_hz:9.5g}"
            f"  {measured.sigma_1_s:+10.4g}  {res[0]:+14.2f}  {res[1]:+14.2f}"
            + (f"  (speed: {response.speed_note})" if response.speed_note.startswith("mean") else "")
        )
    names = [p.name for p in fit.parameters]
    for i, a in enumerate(names):
        for j in range(i + 1, len(names)):
            print(f"  correlation {a} / {names[j]}: {fit.correlation[i, j]:+.3f}")
    print(f"  {fit.verdict()}")
    for note in fit.notes:
        print(f"  note: {note}")


def _run(args: argparse.Namespace) -> int:
    from shimmy_ros.identify.output import parameter_set_yaml
    from shimmy_ros.identify.pipeline import identify_bags
    from shimmy_ros.identify.responses import ResponseSettings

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
    if args.out:
        out = Path(args.out)
        command = shlex.join(["shimmy", "identify", *sys.argv[2:]]) if sys.argv[1:2] == ["identify"] else ""
        bags = [(s.directory, s.sha256) for s in result.series]
        out.write_text(parameter_set_yaml(result.fit, out.stem, bags=bags, command=command))
    if args.json:
        print(json.dumps(result.as_dict()))
    else:
        _text_report(result)
        if args.out:
            print(f"parameter set: {args.out}")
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
            "and the goodness of fit."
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
    parser.add_argument("--topic", help="JointState topic (default: the one with most messages)")
    parser.add_argument("--speed-topic", help="TwistStamped, Twist or Odometry topic of the towing speed")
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
    parser.set_defaults(func=_run)
