"""Benchmark: risk-map queries and builds against named peers in the same run.

- Query: ``MapQuery.at`` (the monitor asks it at every estimate tick; target p99 < 50 us in-process) on a
  synthetic 40 x 40 map over (towing_speed, caster_length) without boundary cells and on the shipped
  brush_sliding map (refined, boundary cells and pockets), against
  ``scipy.interpolate.RegularGridInterpolator`` (linear, on the base grid) asked the same points one at a
  time, as a user without this package would; on the synthetic map both answer the same interpolated
  kick threshold (checked).
- Build: grid points per second per core of ``build_map`` for each caster model on a small grid, with 1
  and 2 local workers; peers: the same build with one grid point per chunk (no ensemble over points),
  the way a sweep of per-point simulations does it, and the same build with every run marched one
  system at a time; all three timed alternately, best of three, fields checked equal bit for bit.

- Speed-up: a 16 x 8 brush_sliding map with 1 and 2 local workers and on a 2-worker Dask LocalCluster on
  loopback; ``--map40`` also times the 40 x 40 brush_sliding map (target: under 10 minutes on 2 cores).

Run from the project venv: ``python bench/bench_maps.py [--quick] [--map40] [--models NAME ...]``; writes
bench/results/bench_maps.json.
"""

from __future__ import annotations

import argparse
import contextlib
import os
import time

import numpy as np
from peer_compare import write_result

from shimmy_ros.analysis.sweep import GridAxis
from shimmy_ros.config_paths import config_dir
from shimmy_ros.maps import MapQuery, MapSettings, RiskMap, build_map, read_map
from shimmy_ros.maps.risk_map import FIELDS

CASES = {
    "rigid_caster": ("takacs2005_trolley", GridAxis("caster_length", 0.03, 0.07, 8), 10.0),
    "creep_tyre": ("creep_brush_table1", GridAxis("caster_length", 0.06, 0.12, 8), 1.0),
    "delayed_tyre": ("beregi_table1", GridAxis("towing_speed", 0.1, 0.5, 8), 1.0),
    "brush_sliding": ("beregi_table1", GridAxis("towing_speed", 0.08, 0.3, 8), 1.0),
}


def synthetic_map(n: int = 40) -> RiskMap:
    """Return a 40 x 40 bistable map whose fields change by a few per cent a cell (no boundary cells)."""
    axes = (GridAxis("towing_speed", 0.05, 0.5, n), GridAxis("caster_length", 0.005, 0.3, n))
    v, length = np.meshgrid(axes[0].values, axes[1].values, indexing="ij")
    smooth = 1.0 + 0.5 * np.sin(2 * v) * np.cos(3 * length) ** 2
    fields = {k: smooth.copy() for k in FIELDS}
    fields["region"] = np.full(smooth.shape, 1, dtype=np.int8)  # bistable
    fields["linearly_stable"] = np.ones(smooth.shape, dtype=np.int8)
    return RiskMap("brush_sliding", "beregi_table1", {}, {}, axes, fields, MapSettings())


def bench_query(samples: int, risk_map: RiskMap) -> dict:
    """Time ``MapQuery.at`` at random points of ``risk_map`` against a linear interpolator on its grid."""
    from scipy.interpolate import RegularGridInterpolator

    query = MapQuery(risk_map)
    a0, a1 = risk_map.axes
    peer = RegularGridInterpolator((a0.values, a1.values), risk_map.fields["kick_threshold"], method="linear")
    rng = np.random.default_rng(1)
    points = np.column_stack([rng.uniform(a0.lo, a0.hi, samples), rng.uniform(a1.lo, a1.hi, samples)])
    # Each timed in its own loop: interleaved, the peer's allocations set off garbage collections
    # that land in our timings.
    ours, theirs, answers, values = [], [], [], []
    for v, length in points:
        t0 = time.perf_counter_ns()
        answers.append(query.at(**{a0.name: v, a1.name: length}))
        ours.append(time.perf_counter_ns() - t0)
    for v, length in points:
        t0 = time.perf_counter_ns()
        values.append(float(peer([[v, length]])[0]))
        theirs.append(time.perf_counter_ns() - t0)
    # Where a cell's corners disagree (or it is refined) the answer is the conservative one of its
    # smallest cell, not the grid's interpolation: compared in unrefined cells whose corners agree.
    plain = risk_map.refinement.size == 0
    inside = [(a, b) for a, b in zip(answers, values, strict=True) if plain and not a["boundary_cell"]]
    worst = max((abs(a["kick_threshold"] - b) for a, b in inside), default=float("nan"))
    ours_us, theirs_us = np.array(ours) / 1e3, np.array(theirs) / 1e3
    return {
        "map": f"{risk_map.model} {a0.name} x {a1.name} {a0.n} x {a1.n} + {risk_map.refinement.size} refined",
        "samples": samples,
        "boundary_cell_answers": int(sum(a["boundary_cell"] for a in answers)),
        "ours_us": {"p50": float(np.percentile(ours_us, 50)), "p99": float(np.percentile(ours_us, 99))},
        "peer": "scipy.interpolate.RegularGridInterpolator (linear) on the base grid, one point per call",
        "peer_us": {"p50": float(np.percentile(theirs_us, 50)), "p99": float(np.percentile(theirs_us, 99))},
        "ratio_p99_peer_over_ours": float(np.percentile(theirs_us, 99) / np.percentile(ours_us, 99)),
        "max_abs_difference_kick_threshold": worst,
        "compared": len(inside),
        "target_p99_us": 50.0,
        "target_met": bool(np.percentile(ours_us, 99) < 50.0),
    }


@contextlib.contextmanager
def _one_system_at_a_time():
    """Make every run of a build march one system at a time (the same compiled code, no ensemble)."""
    from shimmy_ros.maps import runs

    ensemble = runs.march

    def alone(model, x, n, *args, **kwargs):
        parts = [
            ensemble(runs.subset(model, np.array([i])), x[i : i + 1], 1, *args, **kwargs) for i in range(n)
        ]
        return {k: None if parts[0][k] is None else np.concatenate([p[k] for p in parts]) for k in parts[0]}

    runs.march = alone
    try:
        yield
    finally:
        runs.march = ensemble


def _same_fields(a: RiskMap, b: RiskMap) -> bool:
    return all(np.array_equal(a.fields[k], b.fields[k], equal_nan=True) for k in FIELDS) and all(
        np.array_equal(a.refinement.fields[k], b.refinement.fields[k], equal_nan=True) for k in FIELDS
    )


def bench_build(model_name: str, workers_list, quick: bool, repeats: int = 5) -> dict:
    """Points per second of one build, against the same build per point and one system at a time.

    The three are timed alternately, best of ``repeats`` each (a shared machine's load moves single
    runs by 20-50 %); every build's fields are checked equal bit for bit to ours.
    """
    parameter_set, axis, kick = CASES[model_name]
    settings = MapSettings(kick_max=kick)
    out = {"grid": [axis.name, axis.lo, axis.hi, axis.n], "kick_max": kick, "repeats": repeats}
    # Compiled code is built (and cached) once per process, per argument types: the same build once,
    # untimed, reaches every specialisation (a smaller warm-up missed some and timed their compiling).
    build_map(model_name, [axis], parameter_set=parameter_set, settings=settings, quiet=True)

    def timed(**how) -> tuple[float, RiskMap]:
        t0 = time.perf_counter()
        risk_map = build_map(
            model_name, [axis], parameter_set=parameter_set, settings=settings, quiet=True, **how
        )
        return time.perf_counter() - t0, risk_map

    walls = {"ours": [], "per_point": [], "one_system": []}
    maps = {}
    for _ in range(repeats):
        wall, maps["ours"] = timed(workers=1)
        walls["ours"].append(wall)
        # Peer 1: one grid point per chunk (no ensemble over points), as a sweep of per-point runs.
        wall, maps["per_point"] = timed(chunk_points=1)
        walls["per_point"].append(wall)
        # Peer 2: every run one system at a time (the kicks of a point not run together either).
        with _one_system_at_a_time():
            wall, maps["one_system"] = timed(chunk_points=1)
        walls["one_system"].append(wall)
    points = axis.n + maps["ours"].refinement.size
    best = {k: min(v) for k, v in walls.items()}
    out["workers_1"] = {
        "wall_s": best["ours"],
        "points": points,
        "points_per_s_per_core": points / best["ours"],
    }
    for workers in workers_list:
        if workers > 1:
            wall, _ = timed(workers=workers)
            out[f"workers_{workers}"] = {
                "wall_s": wall,
                "points": points,
                "points_per_s_per_core": points / wall / workers,
            }
    out["walls_s"] = walls
    out["fields_equal_bit_for_bit"] = _same_fields(maps["ours"], maps["per_point"]) and _same_fields(
        maps["ours"], maps["one_system"]
    )
    out["peer"] = "the same build one grid point per chunk (no ensemble over points), 1 worker"
    out["peer_points_per_s"] = points / best["per_point"]
    out["ratio_ours_w1_over_peer"] = best["per_point"] / best["ours"]
    out["peer_one_system"] = "the same build with every run marched one system at a time, 1 worker"
    out["peer_one_system_points_per_s"] = points / best["one_system"]
    out["ratio_ours_w1_over_peer_one_system"] = best["one_system"] / best["ours"]
    medians = {k: float(np.median(v)) for k, v in walls.items()}
    out["ratio_medians_over_peer_one_system"] = medians["one_system"] / medians["ours"]
    # the builds' target: at least 1.5x the points per second of the same kicks run one system at a time
    out["target_ratio_over_peer_one_system"] = 1.5
    out["target_met"] = bool(out["ratio_ours_w1_over_peer_one_system"] >= 1.5)
    return out


def bench_speedup(model_name: str = "brush_sliding", n_speed: int = 16, n_length: int = 8) -> dict:
    """Wall time of one build with 1 and 2 local workers and on a 2-worker Dask LocalCluster (loopback)."""
    from dask.distributed import LocalCluster

    parameter_set = CASES[model_name][0]
    axes = [GridAxis("towing_speed", 0.05, 1.0, n_speed), GridAxis("caster_length", 0.01, 0.3, n_length)]
    settings = MapSettings(kick_max=1.0)
    out = {"model": model_name, "grid": [n_speed, n_length]}

    def timed(**where) -> float:
        t0 = time.perf_counter()
        build_map(model_name, axes, parameter_set=parameter_set, settings=settings, quiet=True, **where)
        return time.perf_counter() - t0

    out["workers_1_s"] = timed(workers=1)
    out["workers_2_s"] = timed(workers=2)
    with LocalCluster(n_workers=2, threads_per_worker=1, host="127.0.0.1", dashboard_address=None) as cluster:
        out["local_cluster_2_s"] = timed(scheduler=cluster.scheduler_address, workers=2)
    out["speedup_2_workers"] = out["workers_1_s"] / out["workers_2_s"]
    out["speedup_local_cluster"] = out["workers_1_s"] / out["local_cluster_2_s"]
    return out


def bench_map_40(workers: int = 2) -> dict:
    """Time a 40 x 40 brush_sliding map (kicks to 5 %); the target is under 10 minutes on 2 cores."""
    axes = [GridAxis("towing_speed", 0.05, 1.0, 40), GridAxis("caster_length", 0.01, 0.3, 40)]
    t0 = time.perf_counter()
    risk_map = build_map(
        "brush_sliding", axes, parameter_set="beregi_table1", settings=MapSettings(kick_max=1.0),
        workers=workers, quiet=True,
    )  # fmt: skip
    wall = time.perf_counter() - t0
    names = risk_map.region_names().ravel()
    return {
        "wall_s": wall,
        "workers": workers,
        "points_per_s_per_core": 1600 / wall / workers,
        "target_s": 600.0,
        "target_met": wall < 600.0,
        "regions": {n: int((names == n).sum()) for n in sorted(set(names))},
    }


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="fewer samples and models")
    parser.add_argument("--map40", action="store_true", help="also time the 40 x 40 brush_sliding build")
    parser.add_argument("--models", nargs="+", choices=list(CASES), help="build benches of these models only")
    parser.add_argument("--no-speedup", action="store_true", help="skip the 16 x 8 speed-up builds")
    args = parser.parse_args()
    result = {"cpu_count": os.cpu_count(), "load_average_start": list(os.getloadavg())}
    shipped = read_map(config_dir() / "maps" / "brush_sliding_beregi_table1.nc")
    for key, risk_map in (("query", synthetic_map()), ("query_shipped_brush_map", shipped)):
        result[key] = q = bench_query(2000 if args.quick else 20000, risk_map)
        ours, peer = q["ours_us"], q["peer_us"]
        print(
            f"{key}: p50/p99 {ours['p50']:.1f}/{ours['p99']:.1f} us;"
            f" peer {peer['p50']:.1f}/{peer['p99']:.1f} us"
        )
    models = args.models or (["rigid_caster", "brush_sliding"] if args.quick else list(CASES))
    result["build"] = {}
    for name in models:
        r = bench_build(name, (1,) if args.quick else (1, 2), args.quick)
        result["build"][name] = r
        print(name, {k: v for k, v in r.items() if k.startswith("workers") or k.startswith("ratio")})
    if not (args.quick or args.no_speedup):
        result["speedup"] = bench_speedup()
        print("speed-up", result["speedup"])
    if args.map40:
        result["map_40x40"] = bench_map_40()
        print("40 x 40", result["map_40x40"])
    result["load_average_end"] = list(os.getloadavg())
    print(write_result("bench_maps", result))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
