"""``shimmy chart``: linear stability chart over two parameters, boundaries traced, as .nc and/or .png."""

from __future__ import annotations

import argparse
import json
import os
import sys

from shimmy_ros.cli.options import add_model_arguments


def _run(args: argparse.Namespace) -> int:
    from shimmy_ros.analysis.sweep_guard import SweepSession

    checkpoint = args.checkpoint or str(args.out[0]) + ".partial"
    session = SweepSession("chart", checkpoint, log=lambda line: print(line, file=sys.stderr, flush=True))
    with session:
        chart, written = _chart(args, checkpoint)
        if os.path.isdir(checkpoint):
            import shutil

            shutil.rmtree(checkpoint)  # finished: the chunks are in the written files now
        session.done = True
    if session.status is not None:  # stopped: the session printed what the checkpoint keeps
        return session.status
    x_axis, y_axis = chart.x_axis, chart.y_axis
    summary = {
        "model": chart.model,
        "parameter_set": chart.parameter_set,
        "x": x_axis.name,
        "y": y_axis.name,
        "grid": [y_axis.n, x_axis.n],
        "stable_fraction": float(chart.stable.mean()),
        "boundaries": [
            {
                "points": int(b.x.size),
                "frequency_hz": [float(b.frequency_hz.min()), float(b.frequency_hz.max())],
                "criticality": sorted(set(b.criticality)),
            }
            for b in chart.boundaries
        ],
        "notes": chart.notes,
        "written": written,
    }
    if args.json:
        print(json.dumps(summary, indent=2))
    else:
        print(
            f"{chart.model}: stable on {100 * summary['stable_fraction']:.1f} % of the grid; "
            f"{len(chart.boundaries)} boundary curves; wrote {', '.join(written)}"
        )
        for note in chart.notes:
            print(f"note: {note}")
    return 0


def _chart(args: argparse.Namespace, checkpoint: str):
    """Compute the chart of ``args`` and write its files; return the chart and the written paths."""
    from shimmy_ros.analysis.chart_files import write_chart
    from shimmy_ros.analysis.charts import compute_chart
    from shimmy_ros.analysis.sweep import parse_axis

    x_axis, y_axis = parse_axis(args.x), parse_axis(args.y)
    fixed = dict(args.set)
    if args.speed is not None:
        fixed["towing_speed"] = args.speed
    chart = compute_chart(
        args.model,
        x_axis,
        y_axis,
        parameter_set=args.params,
        fixed=fixed,
        options=dict(args.option),
        workers=args.workers,
        quiet=args.json,
        checkpoint_dir=checkpoint,
    )
    return chart, [str(write_chart(chart, path)) for path in args.out]


def add_parser(subparsers) -> None:
    """Register the ``chart`` subcommand."""
    parser = subparsers.add_parser("chart", help="linear stability chart over two parameters")
    add_model_arguments(parser, speed_required=False)
    parser.add_argument("--x", required=True, metavar="NAME=LO:HI:N", help="x axis: parameter, range, points")
    parser.add_argument("--y", required=True, metavar="NAME=LO:HI:N", help="y axis: parameter, range, points")
    parser.add_argument(
        "--out", required=True, action="append", help="FILE.nc (data) or FILE.png (figure); repeatable"
    )
    parser.add_argument("--workers", type=int, default=1, help="processes for the grid (default 1)")
    parser.add_argument(
        "--checkpoint", help="directory for finished chunks (default: OUT.partial); a rerun resumes from it"
    )
    parser.add_argument("--json", action="store_true", help="print a JSON summary, no progress bar")
    parser.set_defaults(func=_run)
