"""Benchmark: single-system stepping speed of every model, the working tree against a git revision.

For every model, each of its parameter sets and each combination of its options (the towed wheel's
contact laws), ``Model.advance`` runs one system over DURATION_S of simulated time (shorter for a
model whose run would take more than RUN_WALL_S, so that it too gets several repeats) after a
warm-up that compiles it; the best wall time of the repeats counts. Two worker processes import the
package, one from the working tree and one from the revision (checked out by ``git worktree add``
into a temporary directory, found through PYTHONPATH); they are timed alternately, case by case and
round by round, so that a change in the machine's load hits both alike, and the pair is started
afresh for several sessions. The ratio is new speed over old speed (> 1: the working tree is faster).

Run: ``python bench/bench_stepping_vs_revision.py [--rev HEAD]``; results go to
bench/results/stepping_vs_revision.json.
"""

from __future__ import annotations

import argparse
import itertools
import json
import os
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

BENCH = Path(__file__).resolve().parent
REPO = BENCH.parent
DURATION_S = 2.0  # simulated time per timed run
RUN_WALL_S = 0.25  # ... unless a run would take longer than this; then fewer steps (same for both trees)
SESSIONS = 4  # fresh pairs of worker processes
ROUNDS = 3  # alternations of the two trees per case and session
MAX_REPEATS = 20  # timed runs per case and round (fewer for slow cases, see BUDGET_S)
BUDGET_S = 1.0  # wall time per case and round after which no further repeat starts
INITIAL_CASTER_ANGLE = 0.05  # rad; above the towed wheel's psi_T, so its Coulomb runs slip and re-stick


# ----------------------------------------------------------------------------- worker (one tree)


def _case_list() -> list[dict]:
    from shimmy_ros.models import model_class, model_names, parameter_sets

    cases = []
    for name in model_names():
        options = model_class(name).options
        for pset in sorted(parameter_sets(name)):
            for combo in itertools.product(*options.values()):
                chosen = dict(zip(options, combo, strict=True))
                label = "/".join([name, pset, *(f"{k}={v}" for k, v in chosen.items())])
                cases.append({"case": label, "model": name, "parameter_set": pset, "options": chosen})
    return cases


class _Worker:
    """Builds and times the cases in this process (the package of one tree)."""

    def __init__(self):
        self.prepared: dict[str, tuple] = {}

    def prepare(self, case: dict) -> tuple:
        if case["case"] not in self.prepared:
            from shimmy_ros.models import create_model

            model = create_model(case["model"], case["parameter_set"], options=case["options"])
            initial = {"caster_angle": INITIAL_CASTER_ANGLE} if "caster_angle" in model.state_names() else {}
            x0 = model.initial_state(**initial)
            model.advance(x0, model.default_time_step, 10)  # warm-up: numba compiles (or loads its cache)
            self.prepared[case["case"]] = (model, x0, model.default_time_step)
        return self.prepared[case["case"]]

    def plan(self, case: dict) -> dict:
        """Return the step count of the timed runs: DURATION_S, or what fits into RUN_WALL_S."""
        model, x0, dt = self.prepare(case)
        n = int(round(DURATION_S / dt))
        probe = max(10, n // 20)
        t0 = time.perf_counter()
        model.advance(x0, dt, probe)
        per_step = max(time.perf_counter() - t0, 1e-9) / probe
        return {"n_steps": max(probe, min(n, int(RUN_WALL_S / per_step))), "time_step_s": dt}

    def time(self, case: dict, n: int) -> dict:
        model, x0, dt = self.prepare(case)
        best = float("inf")
        start = time.perf_counter()
        for _ in range(MAX_REPEATS):
            t0 = time.perf_counter()
            model.advance(x0, dt, n)
            best = min(best, time.perf_counter() - t0)
            if time.perf_counter() - start > BUDGET_S:
                break
        return {"wall_s": best}


def worker_main() -> None:
    """Answer JSON requests, one a line on stdin, with one JSON line each on stdout."""
    import shimmy_ros

    worker = _Worker()
    for line in sys.stdin:
        request = json.loads(line)
        try:
            if request["cmd"] == "hello":
                reply = {"package_dir": str(Path(shimmy_ros.__file__).resolve().parent)}
            elif request["cmd"] == "cases":
                reply = {"cases": _case_list()}
            elif request["cmd"] == "plan":
                reply = worker.plan(request["case"])
            else:
                reply = worker.time(request["case"], request["n_steps"])
        except Exception as exc:  # a case the other tree does not have, or a model that fails
            reply = {"error": f"{type(exc).__name__}: {exc}"}
        print(json.dumps(reply), flush=True)


# ----------------------------------------------------------------------------- driver


class _Tree:
    """A worker process that imports shimmy_ros from ``root``."""

    def __init__(self, root: Path, numba_cache: Path):
        # PYTHONPATH only in the worker's environment: this process and later ones never see it. A
        # numba cache of its own per run: nothing is written into the trees, both compile afresh.
        env = {**os.environ, "PYTHONPATH": str(root), "NUMBA_CACHE_DIR": str(numba_cache)}
        self.proc = subprocess.Popen(
            [sys.executable, str(Path(__file__).resolve()), "--worker"],
            stdin=subprocess.PIPE,
            stdout=subprocess.PIPE,
            text=True,
            env=env,
            cwd=root,
        )
        if hasattr(os, "sched_setaffinity"):
            # Both workers on one CPU: they never run at once, and a CPU busy with other work then
            # slows both alike instead of whichever the scheduler happened to place there.
            os.sched_setaffinity(self.proc.pid, {max(os.sched_getaffinity(0))})
        package_dir = Path(self.ask({"cmd": "hello"})["package_dir"])
        if not package_dir.is_relative_to(root.resolve()):
            self.close()
            raise RuntimeError(f"the worker for {root} imported shimmy_ros from elsewhere")

    def ask(self, request: dict) -> dict:
        self.proc.stdin.write(json.dumps(request) + "\n")
        self.proc.stdin.flush()
        line = self.proc.stdout.readline()
        if not line:
            raise RuntimeError("benchmark worker ended unexpectedly")
        return json.loads(line)

    def close(self) -> None:
        self.proc.stdin.close()
        self.proc.wait(timeout=60)


def _git(*args: str) -> str:
    return subprocess.run(["git", *args], cwd=REPO, check=True, capture_output=True, text=True).stdout.strip()


def _session(roots: dict[str, tuple[Path, Path]], cases, plans, best, errors, rounds: int):
    """Start one worker per tree, warm them up, and time ``rounds`` alternations of every case.

    Fills ``plans`` (if empty: the working tree's step counts, used by both), ``best`` (side -> case ->
    best wall time) and ``errors``; returns the case list (from the working tree if not given).
    """
    trees: dict[str, _Tree] = {}
    try:
        for side, (root, numba_cache) in roots.items():
            trees[side] = _Tree(root, numba_cache)
        if cases is None:
            cases = trees["new"].ask({"cmd": "cases"})["cases"]
        for case in cases:  # warm-up; the first session's working-tree timing sets the step counts
            for side in ("old", "new"):
                reply = trees[side].ask({"cmd": "plan", "case": case})
                if "error" in reply:
                    errors[f"{side}:{case['case']}"] = reply["error"]
                elif side == "new":
                    plans.setdefault(case["case"], reply)
        for rnd in range(rounds):
            for i, case in enumerate(cases):
                label = case["case"]
                if label not in plans:
                    continue
                order = ("new", "old") if (rnd + i) % 2 == 0 else ("old", "new")
                for side in order:
                    if f"{side}:{label}" in errors:
                        continue
                    reply = trees[side].ask({"cmd": "time", "case": case, "n_steps": plans[label]["n_steps"]})
                    if "error" in reply:
                        errors[f"{side}:{label}"] = reply["error"]
                    else:
                        best[side][label] = min(best[side].get(label, float("inf")), reply["wall_s"])
    finally:
        for tree in trees.values():
            tree.close()
    return cases


def compare(rev: str) -> dict:
    """Time every case in the working tree and at ``rev``; return the result entries."""
    commit = _git("rev-parse", "--verify", f"{rev}^{{commit}}")
    tmp = Path(tempfile.mkdtemp(prefix="shimmy-bench-"))
    checkout = tmp / "rev"
    _git("worktree", "add", "--detach", str(checkout), commit)
    roots = {"new": (REPO, tmp / "numba-new"), "old": (checkout, tmp / "numba-old")}
    cases = None
    plans: dict[str, dict] = {}
    best: dict[str, dict[str, float]] = {"new": {}, "old": {}}
    errors: dict[str, str] = {}
    try:
        # Fresh processes per session: where machine code and arrays land differs from process to
        # process and can shift one process's speed by 10 % or more for its whole life.
        for session in range(SESSIONS):
            cases = _session(roots, cases, plans, best, errors, ROUNDS)
            print(f"session {session + 1}/{SESSIONS} done", file=sys.stderr, flush=True)
    finally:
        subprocess.run(["git", "worktree", "remove", "--force", str(checkout)], cwd=REPO, check=False)
        subprocess.run(["git", "worktree", "prune"], cwd=REPO, check=False)
        shutil.rmtree(tmp, ignore_errors=True)
    rows = []
    for case in cases:
        label = case["case"]
        new, old = best["new"].get(label), best["old"].get(label)
        row = {key: case[key] for key in ("case", "model", "parameter_set", "options")}
        simulated = None
        if label in plans:
            plan = plans[label]
            simulated = plan["n_steps"] * plan["time_step_s"]
            row.update(time_step_s=plan["time_step_s"], n_steps=plan["n_steps"], simulated_s=simulated)
        row.update(
            new_wall_s=new,
            old_wall_s=old,
            new_real_time_factor=simulated / new if simulated and new else None,
            old_real_time_factor=simulated / old if simulated and old else None,
            speed_ratio_new_over_old=old / new if new and old else None,
        )
        rows.append(row)
    ratios = [r["speed_ratio_new_over_old"] for r in rows if r["speed_ratio_new_over_old"] is not None]
    return {
        "revision": rev,
        "revision_commit": commit,
        "working_tree_has_changes": bool(_git("status", "--porcelain", "--untracked-files=no")),
        "duration_s": DURATION_S,
        "run_wall_s": RUN_WALL_S,
        "sessions": SESSIONS,
        "rounds_per_session": ROUNDS,
        "max_repeats_per_round": MAX_REPEATS,
        "min_speed_ratio": min(ratios) if ratios else None,
        "cases": rows,
        "errors": errors,
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--rev", default="HEAD", help="git revision to compare with (default HEAD)")
    parser.add_argument("--worker", action="store_true", help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.worker:
        worker_main()
        return
    from peer_compare import write_result

    result = compare(args.rev)
    print(f"{'case':58s} {'old x RT':>10s} {'new x RT':>10s} {'new/old':>8s}")
    for row in result["cases"]:
        values = (row["old_real_time_factor"], row["new_real_time_factor"], row["speed_ratio_new_over_old"])
        cells = [f"{v:10.4g}" if v is not None else f"{'-':>10s}" for v in values[:2]]
        ratio = f"{values[2]:8.3f}" if values[2] is not None else f"{'-':>8s}"
        print(f"{row['case']:58s} {cells[0]} {cells[1]} {ratio}")
    for key, message in result["errors"].items():
        print(f"error {key}: {message}")
    print(f"results: {write_result('stepping_vs_revision', result).relative_to(REPO)}")


if __name__ == "__main__":
    main()
