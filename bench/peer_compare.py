"""Shared machinery of the model benchmarks: reference runs, equal-accuracy peer runs, JSON results.

Equal accuracy: both our fixed-step run and the peer (scipy.integrate.solve_ivp) are compared
with a tight DOP853 reference on the same right-hand side; the peer's tolerance is tightened
until its error is no larger than ours, and only then is it timed.
"""

from __future__ import annotations

import json
import platform
import subprocess
import time
from pathlib import Path

import numpy as np
from scipy.integrate import solve_ivp

RESULTS = Path(__file__).resolve().parent / "results"


def best_time(fn, repeat: int = 3) -> float:
    """Return the fastest of ``repeat`` wall-clock timings of ``fn()`` [s]."""
    best = float("inf")
    for _ in range(repeat):
        start = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - start)
    return best


def ivp(model, x0, t_eval, method="DOP853", rtol=1e-12, atol=1e-12):
    """Run solve_ivp on ``model.rhs`` (one system) and return states at ``t_eval`` (n, state_size)."""
    sol = solve_ivp(
        lambda t, y: model.rhs(y), (0.0, t_eval[-1]), x0, method=method, t_eval=t_eval, rtol=rtol, atol=atol
    )
    if not sol.success:
        raise RuntimeError(f"solve_ivp({method}, rtol={rtol}) failed: {sol.message}")
    return sol.y.T


def error(states, reference, index: int) -> float:
    """Return the max abs difference of state ``index`` between two sampled runs."""
    return float(np.max(np.abs(states[:, index] - reference[:, index])))


def matching_tolerance(model, x0, t_eval, reference, target_error, index, method="RK45"):
    """Return the loosest rtol (decades from 1e-3) whose ``method`` error is <= ``target_error``."""
    for exponent in np.arange(3.0, 13.5, 0.5):
        rtol = 10.0**-exponent
        err = error(ivp(model, x0, t_eval, method, rtol, rtol * 1e-3), reference, index)
        if err <= target_error:
            return rtol, err
    return rtol, err


def git_commit() -> str | None:
    """Return the commit (``git rev-parse HEAD``) of the repository holding bench/, or None without git."""
    try:
        proc = subprocess.run(
            ["git", "rev-parse", "HEAD"], cwd=RESULTS.parent, capture_output=True, text=True, timeout=10
        )
    except (OSError, subprocess.SubprocessError):
        return None
    commit = proc.stdout.strip()
    return commit if proc.returncode == 0 and commit else None


def write_result(name: str, result: dict) -> Path:
    """Write ``result`` with machine facts to bench/results/<name>.json and return the path.

    Every result records which code ran: the package version and the git commit (None outside a git
    checkout; a run from a working tree with uncommitted changes still names its HEAD), never a path
    of this machine.
    """
    import shimmy_ros  # the copy the benchmark imported (source tree or installed)

    RESULTS.mkdir(parents=True, exist_ok=True)
    result = {
        "benchmark": name,
        "machine": {"python": platform.python_version(), "processor": platform.machine()},
        "package_version": shimmy_ros.__version__,
        "git_commit": git_commit(),
        **result,
    }
    path = RESULTS / f"{name}.json"
    path.write_text(json.dumps(result, indent=2) + "\n")
    return path
