"""Benchmark: linear stability charts (``compute_chart``) against point-by-point scipy peers.

Cases and targets (the project's issue):

- ODE models (rigid_caster / takacs2005_trolley and creep_tyre / creep_brush_table1, axes
  caster_length x towing_speed): a 200 x 200 chart in under 5 s.
- delayed_tyre (beregi_table1, axes towing_speed x caster_length, the ranges of docs/figures' Fig 6
  chart): a 100 x 100 chart in under 60 s on 2 cores.

Each grid size (25^2 .. 200^2 for the ODE models, 25^2 .. 100^2 for delayed_tyre) is timed with
``workers`` = 1 and 2, the full ``compute_chart`` (grid roots + boundary tracing + criticality)
and the grid roots alone (``trace=False``); best of repeats, the machine's core count and load
average recorded with every measurement.

Peers, timed in the same run:

- ODE models, on every grid point: (a) the model's 3x3 Jacobian at straight rolling written out in
  numpy for each point (the formulas of the models' ``linear_matrix``, checked against it) and
  ``scipy.linalg.eigvals``; (b) ``numpy.roots`` on the characteristic polynomial (both models have
  one), per point; (c) on a subgrid, what a user of the package would write without charts:
  ``create_model`` for the point, ``model.jacobian()`` (central differences of ``rhs``) and
  ``scipy.linalg.eigvals``, reported as a per-point rate.
- delayed_tyre, on a regular subgrid of the chart (per-point rate, extrapolated to the grid): the
  same Chebyshev collocation matrix, one ``scipy.linalg.eigvals`` per point and its rightmost
  eigenvalue (DDE-BIFTOOL's approach, no ensembles, no resolution doubling, no Newton), (a) at one
  fixed resolution for all points (the largest the package needed on the subgrid: a user has to pick
  one), (b) at each point's own converged resolution (an oracle: the cheapest the peer could be).

Accuracy: the count of points where peer and package disagree on the sign of the rightmost real
part. Ratios are peer time / our time (> 1: we are faster). Run ``python bench/bench_charts.py``
(``--quick`` for a short run); results go to bench/results/bench_charts.json.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time

import numpy as np
import scipy
import scipy.linalg
from peer_compare import RESULTS, best_time, write_result

from shimmy_ros.analysis.charts import compute_chart
from shimmy_ros.analysis.sweep import GridAxis
from shimmy_ros.models import create_model
from shimmy_ros.models.delayed_tyre.characteristic import collocation_matrix

ODE_TARGET_S = 5.0  # 200 x 200, any workers
DDE_TARGET_S = 60.0  # 100 x 100 on 2 cores

ODE_CASES = {
    # name: (parameter set, x axis (name, lo, hi), y axis (name, lo, hi))
    "rigid_caster": ("takacs2005_trolley", ("caster_length", 0.01, 0.2), ("towing_speed", 0.5, 20.0)),
    "creep_tyre": ("creep_brush_table1", ("caster_length", 0.02, 0.2), ("towing_speed", 0.2, 3.0)),
}
DDE_CASE = ("delayed_tyre", "beregi_table1", ("towing_speed", 0.02, 1.0), ("caster_length", 0.001, 0.3))
MODEL_LOOP_POINTS = 400  # subgrid of the "create_model + jacobian()" peer


def machine_state() -> dict:
    """Return the core count and the 1/5/15-minute load averages now."""
    return {"cpu_count": os.cpu_count(), "load_average": [round(x, 2) for x in os.getloadavg()]}


# ----------------------------------------------------------------------------- ODE peers
def _trolley_groups(p: dict, l: float) -> tuple[float, ...]:
    """Inertia and damping groups of takacs2005thesis eq. (62), (129): J_P, M0, M1, k, s, c."""
    jp = p["caster_mass"] * (l - p["caster_cg_distance"]) ** 2
    jp += p["wheel_yaw_inertia"] + p["caster_yaw_inertia"]
    m0 = p["wheel_mass"] + p["caster_mass"]
    m1 = p["wheel_mass"] * l + p["caster_mass"] * p["caster_cg_distance"]
    c = p["yaw_damping"] + p["kingpin_friction_torque"] / p["friction_smoothing_rate"]
    return jp, m0, m1, p["lateral_damping"], p["lateral_stiffness"], c


def _trolley_jacobian(p: dict, l: float, v: float) -> np.ndarray:
    """rigid_caster: eq. (128) of takacs2005thesis with yaw damping, straight rolling (3x3)."""
    jp, m0, m1, k, s, c = _trolley_groups(p, l)
    a2 = (m0 * l - m1) * v + k * l**2 + c
    return np.array([[0.0, 1.0, 0.0], [-k * l * v / jp, -a2 / jp, -s * l / jp], [v, l, 0.0]])


def _creep_jacobian(p: dict, l: float, v: float) -> np.ndarray:
    """creep_tyre: linearised caster + first-order tyre lag at straight rolling (3x3)."""
    ja = p["cg_inertia"] + p["mass"] * l**2
    sigma = p["relaxation_length"]
    k_tyre = (l + p["pneumatic_trail"]) * p["cornering_stiffness"] / sigma
    return np.array(
        [
            [0.0, 1.0, 0.0],
            [0.0, -p["yaw_damping"] / ja, -k_tyre / ja],
            [v, l - p["contact_half_length"], -v / sigma],
        ]
    )


JACOBIANS = {"rigid_caster": _trolley_jacobian, "creep_tyre": _creep_jacobian}


def _poly(jac: np.ndarray) -> np.ndarray:
    """Characteristic polynomial of a 3x3 companion-like Jacobian (monic, highest first)."""
    tr = jac[0, 0] + jac[1, 1] + jac[2, 2]
    minors = (
        jac[0, 0] * jac[1, 1] - jac[0, 1] * jac[1, 0]
        + jac[0, 0] * jac[2, 2] - jac[0, 2] * jac[2, 0]
        + jac[1, 1] * jac[2, 2] - jac[1, 2] * jac[2, 1]
    )  # fmt: skip
    det = (
        jac[0, 0] * (jac[1, 1] * jac[2, 2] - jac[1, 2] * jac[2, 1])
        - jac[0, 1] * (jac[1, 0] * jac[2, 2] - jac[1, 2] * jac[2, 0])
        + jac[0, 2] * (jac[1, 0] * jac[2, 1] - jac[1, 1] * jac[2, 0])
    )
    return np.array([1.0, -tr, minors, -det])


def _ode_peer_poly(model_name: str, p: dict, l: float, v: float) -> np.ndarray:
    """Characteristic polynomial (highest first) at one point, as the user would write it."""
    if model_name == "rigid_caster":  # takacs2005thesis, ch. 4, eq. (129)
        jp, m0, m1, k, s, c = _trolley_groups(p, l)
        return np.array([jp, (m0 * l - m1) * v + k * l**2 + c, s * l**2 + k * l * v, s * l * v])
    ja = p["cg_inertia"] + p["mass"] * l**2
    sigma, b = p["relaxation_length"], p["yaw_damping"]
    k_tyre = (l + p["pneumatic_trail"]) * p["cornering_stiffness"] / sigma
    return np.array(
        [ja, ja * v / sigma + b, b * v / sigma + k_tyre * (l - p["contact_half_length"]), k_tyre * v]
    )


def ode_peer_eigvals(model_name: str, p: dict, ls: np.ndarray, vs: np.ndarray) -> np.ndarray:
    """Peer (a): rightmost real part per point from scipy.linalg.eigvals of the written-out Jacobian."""
    jac_fn = JACOBIANS[model_name]
    out = np.empty(ls.size)
    for i, (l, v) in enumerate(zip(ls.tolist(), vs.tolist(), strict=True)):
        out[i] = scipy.linalg.eigvals(jac_fn(p, l, v)).real.max()
    return out


def ode_peer_roots(model_name: str, p: dict, ls: np.ndarray, vs: np.ndarray) -> np.ndarray:
    """Peer (b): rightmost real part per point from numpy.roots of the characteristic polynomial."""
    out = np.empty(ls.size)
    for i, (l, v) in enumerate(zip(ls.tolist(), vs.tolist(), strict=True)):
        out[i] = np.roots(_ode_peer_poly(model_name, p, l, v)).real.max()
    return out


def ode_peer_model_loop(model_name: str, pset: str, xname: str, yname: str, xs, ys) -> np.ndarray:
    """Peer (c): create_model per point, its finite-difference jacobian() and scipy.linalg.eigvals."""
    out = np.empty(len(xs))
    for i, (x, y) in enumerate(zip(xs, ys, strict=True)):
        model = create_model(model_name, pset, {xname: float(x), yname: float(y)})
        out[i] = scipy.linalg.eigvals(model.jacobian()).real.max()
    return out


def sign_disagreements(ours: np.ndarray, peer: np.ndarray) -> dict:
    """Count points whose rightmost real parts differ in sign (stable vs unstable)."""
    ours, peer = np.ravel(ours), np.ravel(peer)
    differ = (ours < 0) != (peer < 0)
    return {
        "points": int(ours.size),
        "sign_disagreements": int(np.sum(differ)),
        # both |max real| above 1e-9 1/s: not a round-off tie on the boundary itself
        "sign_disagreements_beyond_roundoff": int(
            np.sum(differ & (np.abs(ours) > 1e-9) & (np.abs(peer) > 1e-9))
        ),
        "max_abs_ours_max_real_where_disagree": float(np.max(np.abs(ours[differ])))
        if np.any(differ)
        else None,
        "max_abs_diff_max_real": float(np.nanmax(np.abs(ours - peer))),
    }


# ----------------------------------------------------------------------------- our charts
def time_chart(model_name, pset, xa, ya, workers, repeat) -> tuple[dict, object]:
    """Best wall time of the full compute_chart and of the grid roots alone; return them and a chart."""
    holder = {}

    def full():
        holder["chart"] = compute_chart(model_name, xa, ya, pset, workers=workers, quiet=True)

    def grid():
        holder["grid"] = compute_chart(model_name, xa, ya, pset, workers=workers, quiet=True, trace=False)

    before = machine_state()
    full_s = best_time(full, repeat)
    grid_s = best_time(grid, repeat)
    chart = holder["chart"]
    assert np.array_equal(chart.max_real, holder["grid"].max_real, equal_nan=True)
    return {
        "workers": workers,
        "repeat": repeat,
        "full_chart_s": full_s,
        "grid_roots_s": grid_s,
        "tracing_s_difference": full_s - grid_s,
        "boundaries": len(chart.boundaries),
        "boundary_points": int(sum(b.x.size for b in chart.boundaries)),
        "notes": chart.notes,
        "machine_before": before,
        "machine_after": machine_state(),
    }, chart


def _axes(xspec, yspec, n):
    return GridAxis(xspec[0], xspec[1], xspec[2], n), GridAxis(yspec[0], yspec[1], yspec[2], n)


def run_ode(model_name: str, sizes, workers_list, repeat: int) -> dict:
    pset, xspec, yspec = ODE_CASES[model_name]
    base = create_model(model_name, pset)
    p = {k: float(v) for k, v in base.p.items()}
    # The written-out Jacobian is the model's own linear_matrix (checked on a few points).
    rng = np.random.default_rng(2)
    check_x = rng.uniform(xspec[1], xspec[2], 20)
    check_y = rng.uniform(yspec[1], yspec[2], 20)
    ens = create_model(model_name, pset, {xspec[0]: check_x, yspec[0]: check_y})
    ours_jac = ens.linear_matrix()
    peer_jac = np.stack([JACOBIANS[model_name](p, x, y) for x, y in zip(check_x, check_y, strict=True)])
    jac_check = float(np.max(np.abs(ours_jac - peer_jac) / np.maximum(1.0, np.abs(ours_jac))))
    assert jac_check < 1e-12, jac_check  # both axes are (caster_length, towing_speed)

    runs = []
    for n in sizes:
        xa, ya = _axes(xspec, yspec, n)
        ours = []
        chart = None
        for workers in workers_list:
            row, chart = time_chart(model_name, pset, xa, ya, workers, repeat)
            ours.append(row)
        mesh_y, mesh_x = np.meshgrid(ya.values, xa.values, indexing="ij")  # chart arrays are (ny, nx)
        ls, vs = mesh_x.ravel(), mesh_y.ravel()
        result_a, result_b = {}, {}
        peer_a_s = best_time(
            lambda out=result_a, ls=ls, vs=vs: out.update(v=ode_peer_eigvals(model_name, p, ls, vs)), repeat
        )
        peer_b_s = best_time(
            lambda out=result_b, ls=ls, vs=vs: out.update(v=ode_peer_roots(model_name, p, ls, vs)), repeat
        )
        for row in ours:
            row["ratio_peer_eigvals_over_full_chart"] = peer_a_s / row["full_chart_s"]
            row["ratio_peer_eigvals_over_grid_roots"] = peer_a_s / row["grid_roots_s"]
            row["ratio_peer_roots_over_full_chart"] = peer_b_s / row["full_chart_s"]
            row["ratio_peer_roots_over_grid_roots"] = peer_b_s / row["grid_roots_s"]
        runs.append(
            {
                "grid": [n, n],
                "points": n * n,
                "ours": ours,
                "peer_eigvals": {
                    "what": "per point: written-out 3x3 Jacobian, scipy.linalg.eigvals, max real part",
                    "wall_s": peer_a_s,
                    "per_point_s": peer_a_s / (n * n),
                    "accuracy_vs_ours": sign_disagreements(chart.max_real, result_a["v"].reshape(n, n)),
                },
                "peer_roots": {
                    "what": "per point: numpy.roots of the characteristic polynomial, max real part",
                    "wall_s": peer_b_s,
                    "per_point_s": peer_b_s / (n * n),
                    "accuracy_vs_ours": sign_disagreements(chart.max_real, result_b["v"].reshape(n, n)),
                },
            }
        )
    # Peer (c) on a subgrid of the largest chart: its per-point rate.
    n = sizes[-1]
    xa, ya = _axes(xspec, yspec, n)
    k = int(np.sqrt(MODEL_LOOP_POINTS))
    ix = np.linspace(0, n - 1, k).round().astype(int)
    jj, ii = np.meshgrid(ix, ix, indexing="ij")
    xs, ys = xa.values[ii.ravel()], ya.values[jj.ravel()]
    holder = {}
    loop_s = best_time(
        lambda: holder.update(v=ode_peer_model_loop(model_name, pset, xspec[0], yspec[0], xs, ys)), repeat
    )
    per_point = loop_s / xs.size
    last = runs[-1]
    model_loop = {
        "what": (
            "per point: create_model, model.jacobian() (central differences of rhs), scipy.linalg.eigvals"
        ),
        "subgrid_points": int(xs.size),
        "wall_s": loop_s,
        "per_point_s": per_point,
        "extrapolated_full_grid_s": per_point * n * n,
        "ratio_extrapolated_over_full_chart": {
            f"workers={r['workers']}": per_point * n * n / r["full_chart_s"] for r in last["ours"]
        },
        "accuracy_vs_ours": sign_disagreements(chart.max_real[jj, ii].ravel(), holder["v"]),
    }
    return {
        "case": model_name,
        "parameter_set": pset,
        "x_axis": list(xspec),
        "y_axis": list(yspec),
        "peer_jacobian_max_rel_diff_vs_linear_matrix": jac_check,
        "runs": runs,
        "peer_model_loop": model_loop,
        "target": {
            "what": f"{n} x {n} full chart under {ODE_TARGET_S} s",
            "grid": [n, n],
            "best_full_chart_s": min(r["full_chart_s"] for r in last["ours"]),
            "met": n >= 200 and min(r["full_chart_s"] for r in last["ours"]) < ODE_TARGET_S,
        },
    }


# ----------------------------------------------------------------------------- delayed tyre
def dde_peer_point(p: dict, l: float, v: float, n: int) -> float:
    """Rightmost real part of the n-interval Chebyshev collocation matrix at one point (scipy eigvals)."""
    ja = p["yaw_inertia"] if p["yaw_inertia"] > 0 else p["cg_inertia"] + p["mass"] * (p["cg_ratio"] * l) ** 2
    mat = collocation_matrix(
        n,
        caster_length=l,
        contact_half_length=p["contact_half_length"],
        tyre_stiffness=p["tyre_stiffness"],
        yaw_inertia=ja,
        towing_speed=v,
        yaw_damping=p["yaw_damping"],
        tyre_damping=p["tyre_damping"],
        relaxation_length=p["relaxation_length"],
    )
    ev = scipy.linalg.eigvals(mat)
    return float(np.max(ev.real[np.isfinite(ev)]))


def run_dde(sizes, workers_list, repeat_for, sub: int) -> dict:
    model_name, pset, xspec, yspec = DDE_CASE
    base = create_model(model_name, pset)
    p = {k: float(v) for k, v in base.p.items()}
    runs = []
    chart = None
    for n in sizes:
        xa, ya = _axes(xspec, yspec, n)
        ours = []
        for workers in workers_list:
            row, chart = time_chart(model_name, pset, xa, ya, workers, repeat_for(n, workers))
            ours.append(row)
        runs.append({"grid": [n, n], "points": n * n, "ours": ours})
    # Peer on a regular sub x sub subgrid of the largest chart.
    n = sizes[-1]
    xa, ya = _axes(xspec, yspec, n)
    idx = np.linspace(0, n - 1, sub).round().astype(int)
    jj, ii = np.meshgrid(idx, idx, indexing="ij")
    vs, ls = xa.values[ii.ravel()], ya.values[jj.ravel()]  # x = towing_speed, y = caster_length
    ours_sub = chart.max_real[jj, ii].ravel()
    _, used = create_model(
        model_name, pset, {"towing_speed": vs, "caster_length": ls}
    ).characteristic_roots_with_resolution()
    used = np.abs(used)
    n_fixed = int(used.max())
    peers = {}
    for label, res in (("fixed_resolution", np.full(used.shape, n_fixed)), ("per_point_resolution", used)):
        holder = {}

        def loop(res=res, holder=holder):
            holder["v"] = np.array(
                [dde_peer_point(p, l, v, int(r)) for l, v, r in zip(ls, vs, res, strict=True)]
            )

        wall = best_time(loop, repeat_for(sub, 1))
        per_point = wall / ls.size
        peers[label] = {
            "what": (
                f"per point: Chebyshev collocation matrix with N = {n_fixed} intervals for every point"
                if label == "fixed_resolution"
                else (
                    "per point: Chebyshev collocation with N = the resolution our adaptive run "
                    "converged at there"
                )
            )
            + ", one scipy.linalg.eigvals, max real part (no doubling, no Newton)",
            "resolutions": {
                str(int(k)): int(c) for k, c in zip(*np.unique(res, return_counts=True), strict=True)
            },
            "subgrid": [sub, sub],
            "subgrid_points": int(ls.size),
            "wall_s": wall,
            "per_point_s": per_point,
            "extrapolated_full_grid_s": per_point * n * n,
            "accuracy_vs_ours": sign_disagreements(ours_sub, holder["v"]),
        }
    last = runs[-1]["ours"]
    for row in last:
        for label, peer in peers.items():
            row[f"ratio_peer_{label}_extrapolated_over_full_chart"] = (
                peer["extrapolated_full_grid_s"] / row["full_chart_s"]
            )
            row[f"ratio_peer_{label}_extrapolated_over_grid_roots"] = (
                peer["extrapolated_full_grid_s"] / row["grid_roots_s"]
            )
    two = [r for r in last if r["workers"] == 2]
    return {
        "case": model_name,
        "parameter_set": pset,
        "x_axis": list(xspec),
        "y_axis": list(yspec),
        "our_resolutions_on_subgrid": {
            str(int(k)): int(c) for k, c in zip(*np.unique(used, return_counts=True), strict=True)
        },
        "runs": runs,
        "peers": peers,
        "target": {
            "what": f"{n} x {n} full chart under {DDE_TARGET_S} s on 2 cores (workers=2)",
            "grid": [n, n],
            "full_chart_s_workers_2": two[0]["full_chart_s"] if two else None,
            "met": bool(two) and n >= 100 and two[0]["full_chart_s"] < DDE_TARGET_S,
        },
    }


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="small grids and one repeat (a smoke run)")
    parser.add_argument("--only", choices=["ode", "dde"], help="run one half only")
    args = parser.parse_args()
    if args.quick:
        ode_sizes, dde_sizes, repeat, sub = (25, 50), (25,), 1, 5
        repeat_for = lambda n, w: 1  # noqa: E731
    else:
        ode_sizes, dde_sizes, repeat, sub = (25, 50, 100, 200), (25, 50, 100), 3, 10
        repeat_for = lambda n, w: 3 if n <= 25 else 2 if (n <= 50 or w > 1) else 1  # noqa: E731
    workers_list = (1, 2)
    start = machine_state()
    t0 = time.perf_counter()
    compute_chart(
        "delayed_tyre", *_axes(DDE_CASE[2], DDE_CASE[3], 5), DDE_CASE[1], quiet=True
    )  # warm imports
    result = {
        "quick": args.quick,
        "numpy_version": np.__version__,
        "scipy_version": scipy.__version__,
        "machine_at_start": start,
        "ode": [],
        "dde": None,
    }
    if args.only in (None, "ode"):
        for name in ODE_CASES:
            r = run_ode(name, ode_sizes, workers_list, repeat)
            result["ode"].append(r)
            for run in r["runs"]:
                pe, pr = run["peer_eigvals"], run["peer_roots"]
                for o in run["ours"]:
                    print(
                        f"{name:<13} {run['grid'][0]:>4}^2 w={o['workers']} full {o['full_chart_s']:7.3f} s "
                        f"grid {o['grid_roots_s']:7.3f} s | peer eigvals {pe['wall_s']:7.3f} s "
                        f"x{o['ratio_peer_eigvals_over_full_chart']:6.1f} "
                        f"(grid x{o['ratio_peer_eigvals_over_grid_roots']:6.1f}) "
                        f"| np.roots {pr['wall_s']:7.3f} s x{o['ratio_peer_roots_over_full_chart']:6.1f} "
                        f"| sign diff {pe['accuracy_vs_ours']['sign_disagreements']}"
                        f"/{pr['accuracy_vs_ours']['sign_disagreements']}"
                    )
            ml = r["peer_model_loop"]
            print(
                f"{name:<13} model-loop peer {ml['per_point_s'] * 1e6:.0f} us/point, "
                f"{ml['ratio_extrapolated_over_full_chart']}; target met: {r['target']['met']}"
            )
    if args.only in (None, "dde"):
        r = run_dde(dde_sizes, workers_list, repeat_for, sub)
        result["dde"] = r
        for run in r["runs"]:
            for o in run["ours"]:
                print(
                    f"delayed_tyre  {run['grid'][0]:>4}^2 w={o['workers']} full {o['full_chart_s']:7.2f} s "
                    f"grid {o['grid_roots_s']:7.2f} s  load {o['machine_before']['load_average']}"
                )
        for label, peer in r["peers"].items():
            print(
                f"delayed_tyre peer {label}: {peer['per_point_s'] * 1e3:.2f} ms/point -> "
                f"{peer['extrapolated_full_grid_s']:.1f} s for the grid, sign diff "
                f"{peer['accuracy_vs_ours']['sign_disagreements']}/{peer['subgrid_points']}"
            )
        for o in r["runs"][-1]["ours"]:
            print(
                f"  w={o['workers']}: fixed-N peer "
                f"x{o['ratio_peer_fixed_resolution_extrapolated_over_full_chart']:.1f}, oracle-N peer "
                f"x{o['ratio_peer_per_point_resolution_extrapolated_over_full_chart']:.1f}"
            )
        print(f"target met: {r['target']['met']}")
    if args.only:
        # Keep the other half of the previous result file, labelled with the run it came from.
        other = "dde" if args.only == "ode" else "ode"
        previous_path = RESULTS / "bench_charts.json"
        if previous_path.exists():
            previous = json.loads(previous_path.read_text())
            if previous.get(other):
                result[other] = previous[other]
                result[f"{other}_from_previous_run"] = {
                    k: previous.get(k) for k in ("quick", "git_commit", "machine_at_start", "total_wall_s")
                }
        result["only"] = args.only
    result["machine_at_end"] = machine_state()
    result["total_wall_s"] = time.perf_counter() - t0
    print(write_result("bench_charts", result))
    return 0


if __name__ == "__main__":
    sys.exit(main())
