"""Benchmark: risk-map queries and builds against named peers in the same run.

- Query: ``MapQuery.at`` (the monitor calls it at its input rate; target p99 < 50 us in-process) on a
  40 x 40 map over (towing_speed, caster_length), against ``scipy.interpolate.RegularGridInterpolator``
  (linear) asked the same points one at a time, as a user without this package would; both answer the
  same interpolated kick threshold (checked).
- Build: grid points per second per core of ``build_map`` for each caster model on a small grid, with 1
  and 2 local workers; peer: the same build with one grid point per chunk (no ensemble), the way a
  sweep of per-point simulations does it.

- Speed-up: a 16 x 8 brush_sliding map with 1 and 2 local workers and on a 2-worker Dask LocalCluster on
  loopback; ``--map40`` also times the 40 x 40 brush_sliding map (target: under 10 minutes on 2 cores).

Run from the project venv: ``python bench/bench_maps.py [--quick] [--map40]``; writes
bench/results/bench_maps.json.
"""

from __future__ import annotations

import argparse
import os
import time

import numpy as np
from peer_compare import write_result

from shimmy_ros.analysis.sweep import GridAxis
from shimmy_ros.maps import MapQuery, MapSettings, RiskMap, build_map
from shimmy_ros.maps.risk_map import FIELDS

CASES = {
    "rigid_caster": ("takacs2005_trolley", GridAxis("caster_length", 0.03, 0.07, 8), 10.0),
    "creep_tyre": ("creep_brush_table1", GridAxis("caster_length", 0.06, 0.12, 8), 1.0),
    "delayed_tyre": ("beregi_table1", GridAxis("towing_speed", 0.1, 0.5, 8), 1.0),
    "brush_sliding": ("beregi_table1", GridAxis("towing_speed", 0.08, 0.3, 8), 1.0),
}


def synthetic_map(n: int = 40) -> RiskMap:
    """Return a 40 x 40 map with smooth fields (the query cost does not depend on what they hold)."""
    axes = (GridAxis("towing_speed", 0.05, 0.5, n), GridAxis("caster_length", 0.005, 0.3, n))
    v, length = np.meshgrid(axes[0].values, axes[1].values, indexing="ij")
    smooth = 0.1 + np.sin(10 * v) * np.cos(20 * length) ** 2
    fields = {k: smooth.copy() for k in FIELDS}
    fields["region"] = (smooth > 0.5).astype(np.int8)
    fields["linearly_stable"] = (smooth < 0.5).astype(np.int8)
    return RiskMap("brush_sliding", "beregi_table1", {}, {}, axes, fields, MapSettings())


def bench_query(samples: int) -> dict:
    from scipy.interpolate import RegularGridInterpolator

    risk_map = synthetic_map()
    query = MapQuery(risk_map)
    peer = RegularGridInterpolator(
        (risk_map.axes[0].values, risk_map.axes[1].values), risk_map.fields["kick_threshold"], method="linear"
    )
    rng = np.random.default_rng(1)
    points = np.column_stack([rng.uniform(0.05, 0.5, samples), rng.uniform(0.005, 0.3, samples)])
    # Each timed in its own loop: interleaved, the peer's allocations set off garbage collections
    # that land in our timings.
    ours, theirs, answers, values = [], [], [], []
    for v, length in points:
        t0 = time.perf_counter_ns()
        answers.append(query.at(towing_speed=v, caster_length=length))
        ours.append(time.perf_counter_ns() - t0)
    for v, length in points:
        t0 = time.perf_counter_ns()
        values.append(float(peer([[v, length]])[0]))
        theirs.append(time.perf_counter_ns() - t0)
    worst = max(abs(a["kick_threshold"] - b) for a, b in zip(answers, values, strict=True))
    ours_us, theirs_us = np.array(ours) / 1e3, np.array(theirs) / 1e3
    return {
        "samples": samples,
        "ours_us": {"p50": float(np.percentile(ours_us, 50)), "p99": float(np.percentile(ours_us, 99))},
        "peer": "scipy.interpolate.RegularGridInterpolator (linear), one point per call",
        "peer_us": {"p50": float(np.percentile(theirs_us, 50)), "p99": float(np.percentile(theirs_us, 99))},
        "ratio_p99_peer_over_ours": float(np.percentile(theirs_us, 99) / np.percentile(ours_us, 99)),
        "max_abs_difference_kick_threshold": worst,
        "target_p99_us": 50.0,
        "target_met": bool(np.percentile(ours_us, 99) < 50.0),
    }


def bench_build(model_name: str, workers_list, quick: bool) -> dict:
    parameter_set, axis, kick = CASES[model_name]
    settings = MapSettings(kick_max=kick)
    out = {"grid": [axis.name, axis.lo, axis.hi, axis.n], "kick_max": kick}
    # compiled code is built (and cached) once per process: not part of either timing
    warm = GridAxis(axis.name, axis.lo, axis.hi, 2)
    build_map(model_name, [warm], parameter_set=parameter_set, settings=settings, quiet=True, refine_depth=1)
    maps = {}
    for workers in workers_list:
        t0 = time.perf_counter()
        maps[workers] = build_map(
            model_name, [axis], parameter_set=parameter_set, settings=settings, workers=workers, quiet=True
        )
        wall = time.perf_counter() - t0
        points = axis.n + maps[workers].refinement.size
        out[f"workers_{workers}"] = {
            "wall_s": wall,
            "points": points,
            "points_per_s_per_core": points / wall / workers,
        }
    # Peer: the same map one grid point at a time (chunks of one point: no ensemble), as a sweep of
    # per-point simulations does it; same settings, same fields (checked bit for bit).
    t0 = time.perf_counter()
    peer = build_map(
        model_name, [axis], parameter_set=parameter_set, settings=settings, chunk_points=1, quiet=True
    )
    peer_wall = time.perf_counter() - t0
    ours = maps[workers_list[0]]
    out["fields_equal_bit_for_bit"] = all(
        np.array_equal(ours.fields[k], peer.fields[k], equal_nan=True) for k in FIELDS
    ) and all(
        np.array_equal(ours.refinement.fields[k], peer.refinement.fields[k], equal_nan=True) for k in FIELDS
    )
    out["peer"] = "the same build one grid point per chunk (no ensemble), 1 worker"
    out["peer_points_per_s"] = (axis.n + peer.refinement.size) / peer_wall
    out["ratio_ours_w1_over_peer"] = out["workers_1"]["points_per_s_per_core"] / out["peer_points_per_s"]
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
    args = parser.parse_args()
    result = {"cpu_count": os.cpu_count(), "load_average_start": list(os.getloadavg())}
    result["query"] = bench_query(2000 if args.quick else 20000)
    q = result["query"]
    ours, peer = q["ours_us"], q["peer_us"]
    print(
        f"query p50/p99 {ours['p50']:.1f}/{ours['p99']:.1f} us; peer {peer['p50']:.1f}/{peer['p99']:.1f} us"
    )
    models = ["rigid_caster", "brush_sliding"] if args.quick else list(CASES)
    result["build"] = {}
    for name in models:
        r = bench_build(name, (1,) if args.quick else (1, 2), args.quick)
        result["build"][name] = r
        print(name, {k: v for k, v in r.items() if k.startswith("workers") or k.startswith("ratio")})
    if not args.quick:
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
