"""``shimmy stability``: characteristic roots of straight rolling, rightmost first."""

from __future__ import annotations

import argparse
import json

from shimmy_ros.cli.options import add_model_arguments, model_from_args


def stability_report(model, n_roots: int) -> dict:
    """Return the JSON report: ``stable`` and the rightmost ``eigenvalues`` as [re, im] in 1/s."""
    roots = model.characteristic_roots()[:n_roots]
    return {
        "model": model.name,
        "parameters": model.params,
        "stable": bool(roots.real.max() < 0.0) if roots.size else True,
        "eigenvalues": [[float(r.real), float(r.imag)] for r in roots],
    }


def _run(args: argparse.Namespace) -> int:
    report = stability_report(model_from_args(args), args.roots)
    if args.json:
        print(json.dumps(report, indent=2))
    else:
        print(f"{report['model']}: {'stable' if report['stable'] else 'UNSTABLE'}")
        for re, im in report["eigenvalues"]:
            print(f"  {re:+.6g} {im:+.6g}j 1/s")
    return 0


def add_parser(subparsers) -> None:
    """Register the ``stability`` subcommand."""
    parser = subparsers.add_parser("stability", help="linear stability of straight rolling")
    add_model_arguments(parser, speed_required=True)
    parser.add_argument("--roots", type=int, default=8, help="how many rightmost roots to print")
    parser.add_argument("--json", action="store_true", help="print JSON")
    parser.set_defaults(func=_run)
