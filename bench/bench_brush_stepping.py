"""Benchmark: brush_sliding's compiled stepping against its numpy stepping, and a 40 x 40 risk-map build.

In one process, from the same states (beregi_table1, 20 patch intervals, 10 ms steps):

1. One system (l = 0.02 m at V = 0.35, 0.14, 0.108 m/s; l = 0.2 m at V = 0.6 m/s, kicked and run 2 s
   first so the bristles slide): wall time per SSP-RK3 sub-step of ``advance`` (compiled, the
   real-time node's path), of ``step`` called once per step (compiled, what shooting and scripts
   call), and of ``numpy_step`` (the numpy path, the named peer); ratio = numpy / compiled.
2. Ensembles of 512 points spread over the map's axes (towing_speed 0.05-1 m/s, caster_length
   0.01-0.3 m; also 64 and 8 of them, the sizes of the map's later rounds and of shooting), stepped with
   ``step`` as the map builder's kick runs do: wall time per member and sub-step, compiled against
   ``numpy_step``; ratio = numpy / compiled.
   Both parts also report how far the compiled run is from the numpy run after the timed steps
   (largest difference over the largest value of the state).
3. ``shimmy maps build brush_sliding --params beregi_table1 --grid towing_speed=0.05:1:40
   --grid caster_length=0.01:0.3:40 --kick-max 1 --workers 2`` (target: under 10 minutes on 2 cores),
   wall time of the command; ``--map-grid N M`` builds N x M instead (a subset on a busy machine;
   the result states the grid, so any extrapolation to 40 x 40 is explicit). The load average is
   recorded before and after each part.

Run from the project venv: ``python bench/bench_brush_stepping.py [--map-grid N M] [--no-map]``;
writes bench/results/brush_stepping.json.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(REPO))  # benchmark the working tree, not an installed copy

from peer_compare import best_time, write_result  # noqa: E402

from shimmy_ros.models import create_model  # noqa: E402

PSET = "beregi_table1"
SINGLE_POINTS = [(0.02, 0.35), (0.02, 0.14), (0.02, 0.108), (0.2, 0.6)]  # (l [m], V [m/s])
KICK = 0.5  # rad/s
WARM_UP_S = 2.0
SINGLE_COMPILED_STEPS = 20000  # 200 s of simulated time per timed compiled run
SINGLE_NUMPY_STEPS = 1000
ENSEMBLE_SIZES = (512, 64, 8)
ENSEMBLE_STEPS = 100
MAP_COMMAND = [
    "maps",
    "build",
    "brush_sliding",
    "--params",
    PSET,
    "--kick-max",
    "1",
    "--workers",
    "2",
    "--json",
]


def _load() -> list[float]:
    return [round(v, 2) for v in os.getloadavg()]


def _distance(a: np.ndarray, b: np.ndarray) -> float:
    """Largest difference over the largest value, for psi, omega and q separately (the worst)."""
    parts = (np.s_[..., 0], np.s_[..., 1], np.s_[..., 2:])
    return max(float(np.max(np.abs(a[p] - b[p])) / max(np.max(np.abs(b[p])), 1e-300)) for p in parts)


def _loop(stepper, x, dt, n):
    for _ in range(n):
        x = stepper(x, dt)
    return x


def single_case(length: float, speed: float) -> dict:
    model = create_model("brush_sliding", PSET, {"caster_length": length, "towing_speed": speed})
    dt = model.default_time_step
    sub = model.substeps(dt)
    x0 = model.advance(model.apply_yaw_rate_kick(model.initial_state(), KICK), dt, int(WARM_UP_S / dt))
    n_c, n_n = SINGLE_COMPILED_STEPS, SINGLE_NUMPY_STEPS
    advance = best_time(lambda: model.advance(x0, dt, n_c), 5) / (n_c * sub)
    step = best_time(lambda: _loop(model.step, x0, dt, n_n), 5) / (n_n * sub)
    numpy = best_time(lambda: _loop(model.numpy_step, x0, dt, n_n), 3) / (n_n * sub)
    return {
        "caster_length_m": length,
        "towing_speed_m_s": speed,
        "substeps_per_step": sub,
        "compiled_advance_us_per_substep": advance * 1e6,
        "compiled_step_call_us_per_substep": step * 1e6,
        "numpy_step_us_per_substep": numpy * 1e6,
        "ratio_numpy_over_compiled_advance": numpy / advance,
        "ratio_numpy_over_compiled_step_call": numpy / step,
        "compiled_real_time_factor": dt / (advance * sub),
        "numpy_real_time_factor": dt / (numpy * sub),
        "compiled_minus_numpy_after_steps": _distance(
            _loop(model.step, x0, dt, n_n), _loop(model.numpy_step, x0, dt, n_n)
        ),
    }


def ensemble_case(size: int) -> dict:
    rng = np.random.default_rng(7)
    points = {
        "towing_speed": rng.uniform(0.05, 1.0, size),
        "caster_length": rng.uniform(0.01, 0.3, size),
    }
    model = create_model("brush_sliding", PSET, points)
    dt = model.default_time_step
    sub = model.substeps(dt)
    x0 = model.advance(model.apply_yaw_rate_kick(model.initial_state(), KICK), dt, int(WARM_UP_S / dt))
    with np.errstate(over="ignore", invalid="ignore"):  # a few members leave the domain, as in maps
        compiled = best_time(lambda: _loop(model.step, x0, dt, ENSEMBLE_STEPS), 5)
        numpy = best_time(lambda: _loop(model.numpy_step, x0, dt, ENSEMBLE_STEPS), 3)
        fast = _loop(model.step, x0, dt, ENSEMBLE_STEPS)
        slow = _loop(model.numpy_step, x0, dt, ENSEMBLE_STEPS)
    finite = np.all(np.isfinite(slow), axis=-1)
    per = ENSEMBLE_STEPS * sub * size
    return {
        "size": size,
        "lock_step_substeps": sub,
        "steps": ENSEMBLE_STEPS,
        "compiled_us_per_member_substep": compiled / per * 1e6,
        "numpy_us_per_member_substep": numpy / per * 1e6,
        "ratio_numpy_over_compiled": numpy / compiled,
        "finite_members": int(finite.sum()),
        "compiled_minus_numpy_after_steps": _distance(fast[finite], slow[finite]),
    }


def map_build(n_speed: int, n_length: int) -> dict:
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "brush.nc"
        grid = [
            "--grid",
            f"towing_speed=0.05:1:{n_speed}",
            "--grid",
            f"caster_length=0.01:0.3:{n_length}",
        ]
        cmd = [sys.executable, "-m", "shimmy_ros.cli.main", *MAP_COMMAND, *grid, "--out", str(out)]
        env = {**os.environ, "PYTHONPATH": str(REPO)}
        load_before = _load()
        start = time.perf_counter()
        proc = subprocess.run(cmd, cwd=REPO, env=env, capture_output=True, text=True)
        wall = time.perf_counter() - start
    if proc.returncode != 0:
        raise SystemExit(f"map build failed ({proc.returncode}):\n{proc.stderr[-2000:]}")
    points = n_speed * n_length
    return {
        "command": "shimmy " + " ".join(MAP_COMMAND + grid),
        "grid": [n_speed, n_length],
        "points": points,
        "wall_s": wall,
        "s_per_point": wall / points,
        "target_40x40_s": 600.0,
        "target_met": (wall / points) * 1600 < 600.0,
        "extrapolated_40x40_s": None if points == 1600 else wall / points * 1600,
        "load_average_before": load_before,
        "load_average_after": _load(),
        "regions": json.loads(proc.stdout)["regions"],
    }


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--map-grid", nargs=2, type=int, default=(40, 40), metavar=("N_SPEED", "N_LENGTH"))
    parser.add_argument("--no-map", action="store_true", help="skip the map build")
    args = parser.parse_args()
    result: dict = {"cpu_count": os.cpu_count(), "load_average_start": _load()}
    warm = create_model("brush_sliding", PSET)
    warm.advance(warm.initial_state(), 1e-2, 1)  # compile (or load the cache)
    result["single"] = [single_case(length, speed) for length, speed in SINGLE_POINTS]
    result["load_average_after_single"] = _load()
    result["ensembles"] = [ensemble_case(size) for size in ENSEMBLE_SIZES]
    result["load_average_after_ensemble"] = _load()
    if not args.no_map:
        result["map_build"] = map_build(*args.map_grid)
    result["load_average_end"] = _load()
    path = write_result("brush_stepping", result)

    print(
        f"brush_sliding ({PSET}, 20 intervals, 10 ms), best of repeats; load {result['load_average_start']}"
    )
    head = ("l [m]", "V [m/s]", "sub", "advance", "step()", "numpy", "numpy/adv", "numpy/step", "diff")
    print("{:>6} {:>8} {:>4} {:>9} {:>9} {:>9} {:>10} {:>10} {:>9}".format(*head))
    for s in result["single"]:
        print(
            f"{s['caster_length_m']:6.3f} {s['towing_speed_m_s']:8.3f} {s['substeps_per_step']:4d} "
            f"{s['compiled_advance_us_per_substep']:9.3f} {s['compiled_step_call_us_per_substep']:9.3f} "
            f"{s['numpy_step_us_per_substep']:9.1f} {s['ratio_numpy_over_compiled_advance']:10.0f} "
            f"{s['ratio_numpy_over_compiled_step_call']:10.1f} {s['compiled_minus_numpy_after_steps']:9.1e}"
        )
    print("  (us per sub-step; diff: compiled minus numpy after 10 s, over the largest value)")
    for e in result["ensembles"]:
        print(
            f"ensemble of {e['size']} (lock-step sub-steps {e['lock_step_substeps']}): compiled "
            f"{e['compiled_us_per_member_substep']:.3f} us, numpy {e['numpy_us_per_member_substep']:.3f} us "
            f"per member and sub-step, ratio {e['ratio_numpy_over_compiled']:.1f}; diff "
            f"{e['compiled_minus_numpy_after_steps']:.1e} ({e['finite_members']} finite members)"
        )
    if "map_build" in result:
        m = result["map_build"]
        extra = (
            ""
            if m["extrapolated_40x40_s"] is None
            else f", 40 x 40 extrapolated {m['extrapolated_40x40_s']:.0f} s"
        )
        print(
            f"map build {m['grid'][0]} x {m['grid'][1]}, --workers 2: {m['wall_s']:.1f} s{extra} "
            f"(target 40 x 40 < 600 s: {'met' if m['target_met'] else 'NOT met'}); "
            f"load {m['load_average_before']} -> {m['load_average_after']}"
        )
    print(f"wrote {path}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
