"""``shimmy continue``: branches of periodic orbits over one parameter, folds and Hopf points over two."""

from __future__ import annotations

import argparse
import json
import math
import sys
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from shimmy_ros.analysis.settle_run import SETTLED_CHANGE, oscillation_state, settle_outcome, settle_signal
from shimmy_ros.cli.options import add_model_arguments, model_from_args, name_value
from shimmy_ros.errors import ParameterError, ShimmyError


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


@dataclass(frozen=True)
class _SettleRun:
    """Where a ``--from-state`` run is made: the model's value of the continued parameter, and whence."""

    state: dict[str, float]
    settle: float  # s
    name: str
    value: float
    unit: str
    value_from: str
    lo: float
    hi: float

    @classmethod
    def of(cls, model, args, name: str, lo: float, hi: float) -> _SettleRun:
        """Return the run ``args`` ask for: at the model's value of ``name`` (set, --set or default)."""
        if name in dict(args.set):
            value_from = "--set"
        elif name == "towing_speed" and args.speed is not None:
            value_from = "--speed"
        elif args.params:
            value_from = "the parameter set's value"
        else:
            value_from = "the model's default"
        return cls(
            dict(args.from_state),
            float(args.settle),
            name,
            float(model.params[name]),
            model.parameter(name).unit,
            value_from,
            lo,
            hi,
        )

    @property
    def at_start(self) -> bool:
        return math.isclose(self.value, self.lo, rel_tol=1e-12, abs_tol=0.0)

    @property
    def in_range(self) -> bool:
        return self.lo <= self.value <= self.hi

    def where(self) -> str:
        """``from caster_rate=40 at caster_length = 0.05 m (the parameter set's value)``."""
        given = ", ".join(f"{k}={v:g}" for k, v in self.state.items())
        return f"from {given} at {self.name} = {self.value:.6g} {self.unit} ({self.value_from})"

    def note(self) -> str:
        """One line for the branch's notes: the value the settle run was made at, against the range."""
        if self.at_start:
            against = "the range's start"
        elif self.in_range:
            against = f"not at the range's start {self.lo:.6g} {self.unit}"
        else:
            against = f"outside the range {self.lo:.6g}:{self.hi:.6g} {self.unit}"
        return f"settle run ({self.settle:g} s) {self.where()}, {against}"

    def summary(self) -> dict:
        return {
            "from_state": self.state,
            "settle_s": self.settle,
            "param": self.name,
            "value": self.value,
            "unit": self.unit,
            "value_from": self.value_from,
            "range": [self.lo, self.hi],
            "at_range_start": self.at_start,
        }

    def refuse_outside(self) -> None:
        # A cycle found outside the range starts no branch inside it: collocation would write the start
        # point outside the range and end at once, shooting refuses with less to go on.
        if not self.in_range:
            raise ParameterError(
                f"the run {self.where()} settled on a cycle outside the range {self.lo:.6g}:{self.hi:.6g} "
                f"{self.unit}: nothing to continue in it; set {self.name} inside the range "
                f"(--set {self.name}=VALUE)"
            )


def _why_not_settled(model, run: _SettleRun, t: np.ndarray, sig: np.ndarray) -> str | None:
    """Say why a settle run gives no cycle: it decayed to straight rolling, or it still changes.

    None when the run looks settled by the analysis' own measure after all (it refused for a reason
    not read here).
    """
    outcome = settle_outcome(t, sig, run.settle)
    osc = oscillation_state(model)
    unit = next((s.unit for s in type(model).states if s.name == osc), "")
    end = outcome.end
    after = f"after {run.settle:g} s"
    if run.in_range:
        advice = f"start from a larger state or at another {run.name} (--set {run.name}=VALUE)"
    else:
        advice = (
            f"start at a {run.name} inside the range {run.lo:.6g}:{run.hi:.6g} {run.unit} "
            f"(--set {run.name}=VALUE) or from a larger state"
        )
    if outcome.kind == "settled":
        return None
    if outcome.kind == "decayed":
        return (
            f"the run {run.where()} decayed to straight rolling ({osc} amplitude {end:.2g} {unit} {after}): "
            f"no cycle to continue there; {advice}"
        )
    if outcome.kind == "decaying":
        return (
            f"the run {run.where()} decays to straight rolling ({osc} amplitude {end:.2g} {unit} "
            f"{after}, down by {100 * outcome.shrink:.2g} % per period): no cycle to continue "
            f"there; {advice}"
        )
    if outcome.kind == "too_few":
        return (
            f"the run {run.where()} shows fewer than 2 full periods of {osc} in {run.settle:g} s: no cycle "
            "to measure; settle longer (--settle) or start from another state"
        )
    few = ""
    rel = outcome.change
    if rel is None:
        change = f"amplitude still grows from round-off to {end:.2g} {unit} over its last period"
    else:
        change = (
            f"amplitude ({end:.2g} {unit}) still {'grows' if rel > 0 else 'shrinks'} by "
            f"{100 * abs(rel):.2g} % per period"
        )
        if abs(rel) <= SETTLED_CHANGE:
            full = max(outcome.late_periods - 1, 0)
            periods = f"{full} full period{'' if full == 1 else 's'}"
            few = f" (but the run's second half holds {periods}, 2 are needed)"
    return (
        f"the run {run.where()} has not settled on a cycle {after}: its {osc} {change}{few}; "
        "settle longer (--settle)"
    )


def _settled_start(model, args, name, lo, hi, find, refused: type[ShimmyError]):
    """Run ``find(state)``, the analysis' settle run and cut; explain its refusal (``refused``) by the run."""
    run = _SettleRun.of(model, args, name, lo, hi)
    state = _start_state(model, args)
    try:
        start = find(state)
    except refused as refusal:
        # The analysis' refusal can quote a relative change of round-off (a decayed run) and advise a
        # larger state either way: run again on the model's stepping and say which way the run went.
        signal = settle_signal(model, state, args.settle)
        why = None if signal is None else _why_not_settled(model, run, *signal)
        if why is None:
            raise
        raise ParameterError(why) from refusal
    run.refuse_outside()
    return start, run


def _collocation_branch(model, args, name, lo, hi, settings):
    from shimmy_ros.analysis.collocation import CollocationMesh
    from shimmy_ros.analysis.continuation import ContinuationError, continue_orbits, orbit_from_simulation

    start: object = "hopf"
    run = None
    if args.from_state:
        mesh = CollocationMesh(args.ntst, settings.ncol)
        start, run = _settled_start(
            model,
            args,
            name,
            lo,
            hi,
            lambda state: orbit_from_simulation(model, state, args.settle, mesh),
            ContinuationError,
        )
    bar = _progress_bar(args.json, "orbits")
    try:
        branch = continue_orbits(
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
    return branch, run


def _shooting_branch(model, args, name, lo, hi):
    from shimmy_ros.analysis.shooting import ConvergenceError, continue_by_shooting, cycle_guess_from_run

    start: object = "hopf"
    run = None
    if args.from_state:
        start, run = _settled_start(
            model,
            args,
            name,
            lo,
            hi,
            lambda state: cycle_guess_from_run(model, state, args.settle),
            ConvergenceError,
        )
    bar = _progress_bar(args.json, "orbits")
    try:
        branch = continue_by_shooting(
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
    return branch, run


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
        branch, settle_run = _shooting_branch(model, args, name, lo, hi)
    else:
        branch, settle_run = _collocation_branch(model, args, name, lo, hi, settings)
    if settle_run is not None:  # the branch file, the text and the JSON say where its first orbit was found
        branch.notes.insert(0, settle_run.note())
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
        "settle_run": settle_run.summary() if settle_run is not None else None,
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
