"""``shimmy simulate``: a headless fixed-step run with a JSON summary and optional CSV/NPZ output."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

from shimmy_ros.analysis.oscillation import NOISE_FLOOR_ABSOLUTE, NOISE_FLOOR_RELATIVE, steady_oscillation
from shimmy_ros.cli.options import add_model_arguments, model_from_args, name_value
from shimmy_ros.integrate.fixed_step import Trajectory
from shimmy_ros.models import Model


def simulation_summary(model: Model, traj: Trajectory, extras: dict | None = None) -> dict:
    """Return the run summary: final public state, steady amplitude [state unit], frequency [Hz].

    The frequency is None where the motion has none (``frequency_note`` says why, else None).
    """
    public = model.public_state(traj.x)
    index = model.state_index(model.oscillation_state)
    signal = public[:, index]
    steady = steady_oscillation(traj.t, signal)
    summary = {
        "model": model.name,
        "parameters": model.params,
        "duration": float(traj.t[-1]),
        "final_state": {name: float(public[-1, i]) for i, name in enumerate(model.state_names())},
        "oscillation_state": model.oscillation_state,
        "amplitude": steady.amplitude,
        "frequency_hz": None if steady.no_frequency else steady.frequency_hz,
        "frequency_note": _frequency_note(steady, model.oscillation_state, model.states[index].unit),
        "stopped_reason": traj.stopped_reason,
    }
    summary.update(extras or {})
    return summary


def _frequency_note(steady, state: str, unit: str) -> str | None:
    """Return why the run has no frequency, in words with units, or None if it has one."""
    if steady.no_frequency == "below_noise_floor":
        return (
            f"no oscillation: amplitude {steady.amplitude:.3g} {unit} is below the noise floor "
            f"{steady.noise_floor:.3g} {unit} ({NOISE_FLOOR_RELATIVE:g} of the run's largest |{state}|, "
            f"at least {NOISE_FLOOR_ABSOLUTE:g} {unit})"
        )
    if steady.no_frequency == "no_cycle":
        return "no oscillation: the second half of the run holds no cycle (a decay or drift)"
    return None


def write_trajectory(model: Model, traj: Trajectory, path: Path) -> None:
    """Write time [s] and the public states to ``path`` (.csv with a header, or .npz)."""
    public = model.public_state(traj.x)
    names = model.state_names()
    if path.suffix == ".csv":
        header = ",".join(["t_s"] + [f"{s.name}_{s.unit.replace(' ', '')}" for s in model.states])
        np.savetxt(path, np.column_stack([traj.t, public]), delimiter=",", header=header, comments="")
    elif path.suffix == ".npz":
        np.savez(path, t=traj.t, **{n: public[:, i] for i, n in enumerate(names)})
    else:
        raise ValueError(f"--out must end in .csv or .npz, got '{path}'")


def _run(args: argparse.Namespace) -> int:
    model = model_from_args(args)
    if not args.duration > 0:
        raise ValueError(f"--duration must be > 0 s, got {args.duration}")
    x0 = model.checked_initial_state(**dict(args.initial))
    dt = args.dt if args.dt is not None else model.default_time_step
    record_every = max(1, int(round(args.record_interval / dt))) if args.record_interval else 1
    traj, extras = model.simulate_run(x0, args.duration, dt=dt, record_every=record_every)
    summary = simulation_summary(model, traj, extras)
    if args.out:
        write_trajectory(model, traj, Path(args.out))
        summary["out"] = str(args.out)
    if args.json:
        print(json.dumps(summary, indent=2))
    else:
        for key in ("final_state", "amplitude", "frequency_hz", "frequency_note", "stopped_reason"):
            if key != "frequency_note" or summary[key]:
                print(f"{key}: {summary[key]}")
    return 0


def add_parser(subparsers) -> None:
    """Register the ``simulate`` subcommand."""
    parser = subparsers.add_parser("simulate", help="headless fixed-step simulation")
    add_model_arguments(parser, speed_required=True)
    parser.add_argument("--duration", type=float, required=True, help="simulated time [s]")
    parser.add_argument(
        "--initial",
        metavar="NAME=VALUE",
        type=name_value,
        action="append",
        default=[],
        help="initial value of a public state (SI), e.g. caster_angle=0.1; repeatable",
    )
    parser.add_argument("--dt", type=float, help="fixed integration step [s] (default: the model's)")
    parser.add_argument("--record-interval", type=float, help="sampling interval of the output [s]")
    parser.add_argument("--out", help="write the trajectory to FILE.csv or FILE.npz")
    parser.add_argument("--json", action="store_true", help="print the summary as JSON")
    parser.set_defaults(func=_run)
