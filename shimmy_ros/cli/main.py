"""The ``shimmy`` command: one subcommand per module in this package.

Subcommand modules define ``add_parser(subparsers)`` which registers the subcommand and sets
``func`` (taking the parsed namespace, returning an exit status).
"""

from __future__ import annotations

import argparse
import os
import sys
from collections.abc import Sequence

from shimmy_ros import __version__
from shimmy_ros.cli import (
    bag_cmd,
    chart_cmd,
    continue_cmd,
    identify_cmd,
    maps_cmd,
    models_cmd,
    monitor_cmd,
    replay_cmd,
    report_cmd,
    run_cmd,
    schedule_cmd,
    simulate_cmd,
    stability_cmd,
)
from shimmy_ros.errors import ShimmyError

# Exit status when stdout's reader goes away (``shimmy models | head``): 141 = 128 + SIGPIPE (13), the
# status a shell reports for a Unix tool that SIGPIPE ended, so ``set -o pipefail`` scripts see the
# same for ``shimmy`` as for ``cat``. Nothing is printed: the reader asked for no more output.
EXIT_BROKEN_PIPE = 141

SUBCOMMANDS = (
    models_cmd,
    simulate_cmd,
    stability_cmd,
    chart_cmd,
    continue_cmd,
    maps_cmd,
    schedule_cmd,
    run_cmd,
    replay_cmd,
    monitor_cmd,
    identify_cmd,
    bag_cmd,
    report_cmd,
)


def build_parser() -> argparse.ArgumentParser:
    """Return the argument parser of the ``shimmy`` command with every subcommand."""
    parser = argparse.ArgumentParser(
        prog="shimmy",
        description="Wheel shimmy simulation, stability analysis and the ROS 2 graph runner.",
    )
    parser.add_argument("--version", action="version", version=f"shimmy_ros {__version__}")
    subparsers = parser.add_subparsers(dest="command", metavar="COMMAND")
    for module in SUBCOMMANDS:
        module.add_parser(subparsers)
    return parser


def _dispatch(argv: Sequence[str] | None) -> int:
    """Parse ``argv`` and run the subcommand; bad input gives a one-line error and status 2."""
    argv = list(sys.argv[1:] if argv is None else argv)
    # ROS arguments (--ros-args ... ) go to rclpy untouched, as for any ROS executable.
    split = argv.index("--ros-args") if "--ros-args" in argv else len(argv)
    parser = build_parser()
    args = parser.parse_args(argv[:split])
    args.ros_args = argv[split:]
    if not getattr(args, "func", None):
        parser.print_help()
        return 0
    try:
        return int(args.func(args) or 0)
    except BrokenPipeError:
        raise  # the reader went away: main() ends quietly
    except (ShimmyError, ValueError, OSError) as exc:
        # One place for every subcommand: the package's errors, bad values argparse let through, files.
        actions = ("bag_command", "maps_command")  # subcommands with actions name both: "maps build"
        command = " ".join(filter(None, [args.command, *(getattr(args, a, None) for a in actions)]))
        print(f"shimmy {command}: error: {exc}", file=sys.stderr)
        return 2


def _stdout_to_devnull() -> None:
    """Point stdout's file descriptor at os.devnull: the interpreter's final flush then cannot raise."""
    try:
        fd = sys.stdout.fileno()
    except (AttributeError, OSError, ValueError):  # not a real file (replaced in-process, e.g. by pytest)
        return
    devnull = os.open(os.devnull, os.O_WRONLY)
    try:
        os.dup2(devnull, fd)
    finally:
        os.close(devnull)


def main(argv: Sequence[str] | None = None) -> int:
    """Parse ``argv`` and run the subcommand; bad input gives a one-line error and status 2.

    If the reader of stdout goes away (a closed pipe), the command ends quietly with
    :data:`EXIT_BROKEN_PIPE` (the recipe of the Python docs, "Note on SIGPIPE" in the signal module).
    """
    try:
        try:
            status = _dispatch(argv)
        except SystemExit:  # argparse's --help, --version and usage errors: flush what they printed
            sys.stdout.flush()
            raise
        # What is still buffered goes out here, where a closed pipe is caught, not at interpreter exit.
        sys.stdout.flush()
    except BrokenPipeError:
        _stdout_to_devnull()
        return EXIT_BROKEN_PIPE
    return status


if __name__ == "__main__":
    sys.exit(main())
