"""Argument helpers shared by subcommands: NAME=VALUE lists and model construction."""

from __future__ import annotations

import argparse

from shimmy_ros.models import Model, create_model


def name_value(text: str) -> tuple[str, float]:
    """Parse ``NAME=VALUE`` with a numeric value (argparse type)."""
    name, sep, value = text.partition("=")
    if not sep or not name:
        raise argparse.ArgumentTypeError(f"expected NAME=VALUE, got '{text}'")
    try:
        return name.strip(), float(value)
    except ValueError as exc:
        raise argparse.ArgumentTypeError(f"value of '{name}' must be a number, got '{value}'") from exc


def name_word(text: str) -> tuple[str, str]:
    """Parse ``NAME=WORD`` (argparse type)."""
    name, sep, value = text.partition("=")
    if not sep or not name or not value:
        raise argparse.ArgumentTypeError(f"expected NAME=VALUE, got '{text}'")
    return name.strip(), value.strip()


def add_bag_topic_arguments(parser: argparse.ArgumentParser) -> None:
    """Add --topic and --speed-topic: where a bag's caster states and towing speed are."""
    parser.add_argument("--topic", help="JointState topic (default: the one with most messages)")
    parser.add_argument("--speed-topic", help="TwistStamped, Twist or Odometry topic of the towing speed")


def add_model_arguments(parser: argparse.ArgumentParser, speed_required: bool) -> None:
    """Add MODEL, --params, --set and --speed to ``parser``."""
    parser.add_argument("model", help="model name (see `shimmy models`)")
    parser.add_argument("--params", metavar="SET", help="parameter set from config/models/")
    parser.add_argument(
        "--set",
        metavar="NAME=VALUE",
        type=name_value,
        action="append",
        default=[],
        help="override one parameter (SI units); repeatable",
    )
    parser.add_argument(
        "--option",
        metavar="NAME=VALUE",
        type=name_word,
        action="append",
        default=[],
        help="select a model variant, e.g. contact_law=linear_creep (see `shimmy models`); repeatable",
    )
    parser.add_argument(
        "--speed", type=float, required=speed_required, help="towing speed [m/s] (sets towing_speed)"
    )


def model_from_args(args: argparse.Namespace) -> Model:
    """Build the model named by ``args`` with its parameter set, overrides and speed."""
    overrides = dict(args.set)
    if args.speed is not None:
        overrides["towing_speed"] = args.speed
    return create_model(args.model, args.params, overrides, dict(args.option))
