"""``shimmy models``: list models, their parameters (unit, default, range) and parameter sets."""

from __future__ import annotations

import argparse
import json

from shimmy_ros.models import model_class, model_names, parameter_sets


def describe_models() -> list[dict]:
    """Return a JSON-friendly description of every model and its parameter sets."""
    out = []
    for name in model_names():
        cls = model_class(name)
        out.append(
            {
                "name": name,
                "summary": cls.summary,
                "source": cls.source,
                "parameters": [p.as_dict() for p in cls.parameters],
                "states": [s.as_dict() for s in cls.states],
                "outputs": [s.as_dict() for s in cls.outputs],
                "options": {k: list(v) for k, v in cls.options.items()},
                "parameter_sets": sorted(parameter_sets(name)),
                "default_time_step": cls.default_time_step,
            }
        )
    return out


def _run(args: argparse.Namespace) -> int:
    models = describe_models()
    if args.json:
        print(json.dumps({"models": models}, indent=2))
        return 0
    for m in models:
        print(f"{m['name']}: {m['summary']}")
        print(f"  source: {m['source']}")
        print(f"  parameter sets: {', '.join(m['parameter_sets']) or '(none)'}")
        for p in m["parameters"]:
            print(f"    {p['name']:<28} [{p['unit']}] default {p['default']:g}, range {p['range']}")
    return 0


def add_parser(subparsers) -> None:
    """Register the ``models`` subcommand."""
    parser = subparsers.add_parser("models", help="list models, parameters and parameter sets")
    parser.add_argument("--json", action="store_true", help="print JSON")
    parser.set_defaults(func=_run)
