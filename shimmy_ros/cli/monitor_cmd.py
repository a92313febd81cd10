"""``shimmy monitor BAG``: the monitor's estimator and rules on a recorded bag (ours or a vehicle's).

``--harmonics`` instead reports the harmonic orders of the wheel's rotation in one channel and whether
one sits in a resonance band of the wheelset modes (:mod:`shimmy_ros.estimation.harmonics`).
"""

from __future__ import annotations

import argparse
import csv
import json
import math
import sys

from shimmy_ros.cli.options import add_bag_topic_arguments, name_value


def _number(value: float):
    return value if math.isfinite(value) else None


def _mode(text: str):
    """Parse ``NAME=FREQ_HZ:ZETA`` (argparse type) into a WheelsetMode."""
    from shimmy_ros.errors import ShimmyError
    from shimmy_ros.estimation.harmonics import WheelsetMode

    name, sep, rest = text.partition("=")
    frequency, colon, zeta = rest.partition(":")
    try:
        if not (sep and colon and name):
            raise ValueError
        return WheelsetMode.from_frequency(name.strip(), float(frequency), float(zeta))
    except (ValueError, ShimmyError) as exc:
        detail = f": {exc}" if str(exc) else ""
        raise argparse.ArgumentTypeError(f"expected NAME=FREQ_HZ:ZETA, got '{text}'{detail}") from None


def _harmonics(args: argparse.Namespace) -> int:
    from shimmy_ros.estimation.harmonics import HarmonicSettings, harmonics_of_bag

    result = harmonics_of_bag(
        args.bag,
        joint=args.joint,
        channel=args.channel,
        state_topic=args.topic,
        wrench_topic=args.wrench_topic,
        speed_topic=args.speed_topic,
        rotation_hz=args.rotation_hz,
        wheel_radius_m=args.wheel_radius,
        modes=args.mode or None,
        parameters=dict(args.set),
        settings=HarmonicSettings(
            max_order=args.max_order,
            window_revolutions=args.window_revolutions,
            min_significance_db=args.min_significance_db,
        ),
    )
    if args.json:
        print(json.dumps({"harmonics": result.as_dict()}))
        return 0
    analysis = result.analysis
    print(
        f"{result.channel} on {result.topic}; rotation: {result.rotation_source}; "
        f"modes: {result.modes_source}"
    )
    for mode in analysis.modes:
        lo, hi = mode.band_hz
        print(
            f"  mode {mode.name}: f_n {mode.natural_frequency_hz:.2f} Hz, zeta {mode.damping_ratio:.4f}, "
            f"band {lo:.2f}-{hi:.2f} Hz"
        )
    print(" order  frequency_hz     amplitude         floor  significance_db  present  resonant")
    for o in analysis.orders:
        where = f"{o.mode} ({o.band_fraction:.0%} of windows)" if o.resonant else "no"
        if o.nearest_mode is not None:
            where += f"; nearest {o.nearest_mode}, detuning {o.detuning:+.2f} half-bandwidths"
        print(
            f"{o.order:6d}  {o.frequency_hz:12.2f}  {o.amplitude:12.5g}  {o.floor:12.5g}  "
            f"{o.significance_db:15.1f}  {'yes' if o.present else 'no':7s}  {where}"
        )
    print(analysis.verdict())
    return 0


def _run(args: argparse.Namespace) -> int:
    from shimmy_ros.estimation.offline import monitor_bag

    if args.harmonics:
        return _harmonics(args)
    result = monitor_bag(
        args.bag,
        joint=args.joint or "caster",
        state_topic=args.topic,
        speed_topic=args.speed_topic,
        map_file=args.map,
        parameters=dict(args.set),
        rate_hz=args.rate,
    )
    columns = result.estimates()
    if args.out:
        with open(args.out, "w", newline="") as f:
            writer = csv.writer(f)
            writer.writerow(list(columns))
            writer.writerows(zip(*columns.values(), strict=True))
    if args.json:
        estimates = {
            "t": columns["t"],
            "frequency_hz": [_number(v) for v in columns["frequency_hz"]],
            "amplitude_rad": [_number(v) for v in columns["amplitude_rad"]],
            "growth_rate_1_s": [_number(v) for v in columns["growth_rate_1_s"]],
        }
        print(json.dumps({"levels": result.levels, "estimates": estimates, "summary": result.summary()}))
        return 0
    for change in result.levels:
        print(f"{change['t']:10.3f} s  {change['level']:5s}  {change['message']}")
    summary = result.summary()
    spent = ", ".join(f"{k} {v:.1f} s" for k, v in summary["time_at_level_s"].items())
    print(
        f"{summary['samples']} samples of joint {result.joint} on {summary['state_topic']}; "
        f"map: {summary['map']}; time at level: {spent}",
        file=sys.stderr,
    )
    counts = ", ".join(f"{k} {v}" for k, v in result.input_counts.items())
    print(f"input: {counts}", file=sys.stderr)
    return 0


def add_parser(subparsers) -> None:
    """Register the ``monitor`` subcommand."""
    parser = subparsers.add_parser(
        "monitor",
        help="run the shimmy monitor on a recorded bag",
        description=(
            "Decode a rosbag2 MCAP bag (no ROS needed), estimate the caster joint's oscillation and judge it "
            "with the risk map as monitor_node does; print the level timeline. With --harmonics: the "
            "harmonic orders of the wheel's rotation in one channel and whether one sits in a wheelset "
            "mode's band."
        ),
    )
    parser.add_argument("bag", help="bag directory (rosbag2, MCAP storage)")
    parser.add_argument(
        "--joint",
        help="JointState joint to monitor (default caster; with --harmonics the bag model's first joint)",
    )
    add_bag_topic_arguments(parser)
    parser.add_argument("--map", help="risk map file (default: the shipped map of the bag's model and set)")
    parser.add_argument(
        "--set",
        type=name_value,
        action="append",
        default=[],
        metavar="NAME=VALUE",
        help="model parameter [SI] the bag does not record, e.g. caster_length=0.05 (a map axis); repeatable",
    )
    parser.add_argument(
        "--rate", type=float, default=20.0, help="judging rate [Hz] (the node's estimate_rate)"
    )
    parser.add_argument("--json", action="store_true", help="levels, estimates and summary as JSON")
    parser.add_argument("--out", help="write every estimate (ESTIMATE_FIELDS) to this CSV file")
    group = parser.add_argument_group(
        "harmonics",
        "orders of the wheel's rotation frequency in one channel and their resonance with the wheelset modes",
    )
    group.add_argument("--harmonics", action="store_true", help="report the harmonic orders instead")
    group.add_argument(
        "--channel",
        default="position",
        help="JointState field of --joint (position, velocity, effort) or WrenchStamped field (force.z, ...)",
    )
    group.add_argument(
        "--wrench-topic", help="WrenchStamped topic of a force channel (default: the only one)"
    )
    group.add_argument(
        "--rotation-hz", type=float, help="constant wheel rotation frequency [Hz] (default: speed / (2 pi R))"
    )
    group.add_argument("--wheel-radius", type=float, help="rolling radius R [m] (default: the bag's model)")
    group.add_argument(
        "--mode",
        type=_mode,
        action="append",
        default=[],
        metavar="NAME=FREQ_HZ:ZETA",
        help="wheelset mode: natural frequency [Hz] and damping ratio (default: the bag's model); repeatable",
    )
    group.add_argument("--max-order", type=int, default=10, help="highest order looked for (default 10)")
    group.add_argument(
        "--window-revolutions", type=int, default=16, help="revolutions per window (order resolution 1/N)"
    )
    group.add_argument(
        "--min-significance-db", type=float, default=10.0, help="least amplitude over floor [dB] (default 10)"
    )
    parser.set_defaults(func=_run)
