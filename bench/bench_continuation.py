"""Benchmark: periodic-orbit continuation (``continue_orbits``, collocation) against simulation peers.

Cases (takacs2005thesis, ch. 4, rigid caster / takacs2005_trolley, axis caster_length):

- Figs 24-26: the unstable cycles of the subcritical Hopf point, lateral_damping 0, caster_length
  0.03-0.35 m from the Hopf point, towing_speed 5 and 0.1 m/s. Target: both branches in under 10 s
  together. Wall time (best of repeats) and points per second. Peer: natural-parameter single
  shooting, ``scipy.optimize.root`` (hybr, finite-difference Jacobian) on the ``scipy.integrate.solve_ivp``
  DOP853 flow (rtol 1e-10) with the phase condition caster_angle(0) = 0, at about 10 caster lengths of
  our branch, each solve started from the previous solution (only the first from our first orbit after
  the Hopf point). The cycles are saddles (multipliers about 1.2 and 0.003): a forward or backward
  simulation cannot settle on them.
- Figs 37-39: the branch at lateral_damping 0.2 N s/m, 5 m/s, caster_length 0.005-2.0 m from the Hopf
  point, with its fold near 1.9 m and the stable part below it. Peer: a brute-force sweep of
  simulations, ``solve_ivp`` (DOP853, rtol 1e-10, atol 1e-12) from caster_angle 1.2 rad, settled in
  5 s chunks until the caster-angle amplitude changes by less than 1e-6 (relative) per period (at
  most 90 s), amplitude = half peak-to-peak of caster_angle over the last period (extrema located
  where caster_rate = 0 on the dense output), period between the last two upward zero crossings; at
  about 10 caster lengths of the stable part. Accuracy: our amplitude and period (a) interpolated on
  the branch (cubic spline over the stable points) and (b) from ``continue_orbits`` started from the
  simulated cycle at that exact length with ``max_points=1`` (Newton onto the collocation orbit), both
  against the simulations; mesh convergence of the continuation: ntst 60 against 120 (the whole branch:
  fold location and interpolated amplitudes; the exact-length orbits: amplitude and period).

Amplitudes "reported" are the package's (half peak-to-peak of 12 samples per mesh interval); "fine"
ones evaluate the collocation polynomial at 20,000 times per period. Rates are orbits per second of
wall time; ratios are ours / peer (> 1: we are faster). Run ``python bench/bench_continuation.py``
(``--quick`` for a short run); results go to bench/results/bench_continuation.json.
"""

from __future__ import annotations

import argparse
import math
import os
import subprocess
import sys
import time

import numpy as np
import scipy
from peer_compare import RESULTS, write_result
from scipy.integrate import solve_ivp
from scipy.interpolate import CubicSpline
from scipy.optimize import brentq, root

from shimmy_ros.analysis.collocation import CollocationMesh
from shimmy_ros.analysis.continuation import ContinuationSettings, continue_orbits
from shimmy_ros.models import create_model

MODEL, PSET, PARAM = "rigid_caster", "takacs2005_trolley", "caster_length"
RIGID_SPEEDS = (5.0, 0.1)  # m/s, Figs 24-26
RIGID_RANGE = (0.03, 0.35)  # m
RIGID_TARGET_S = 10.0  # both rigid branches together
DAMPED = {"lateral_damping": 0.2, "towing_speed": 5.0}  # Figs 37-39
DAMPED_RANGE = (0.005, 2.0)
DAMPED_LENGTHS = (0.01, 0.02, 0.05, 0.1, 0.2, 0.4, 0.7, 1.0, 1.3, 1.6)  # m, on the stable part
QUICK_LENGTHS = (0.05, 0.5, 1.2)
RTOL, ATOL = 1e-10, 1e-12
START_ANGLES = (1.2, 1.6, 2.0)  # rad: 1.2 first, larger where 1.2 lies inside the unstable cycle


def machine_state() -> dict:
    """Return the core count and the 1/5/15-minute load averages now."""
    return {"cpu_count": os.cpu_count(), "load_average": [round(x, 2) for x in os.getloadavg()]}


def working_tree_changes() -> list[str]:
    """Return ``git diff --stat HEAD -- shimmy_ros`` of the checkout holding bench/ (empty without git)."""
    try:
        proc = subprocess.run(
            ["git", "diff", "--stat", "HEAD", "--", "shimmy_ros"],
            cwd=RESULTS.parent,
            capture_output=True,
            text=True,
            timeout=10,
        )
    except (OSError, subprocess.SubprocessError):
        return []
    return proc.stdout.strip().splitlines() if proc.returncode == 0 else []


def trolley(**overrides):
    return create_model(MODEL, parameter_set=PSET, overrides=overrides)


def timed(fn, repeat: int):
    """Return (best wall time [s], the last result) of ``repeat`` calls of ``fn()``."""
    best, out = float("inf"), None
    for _ in range(repeat):
        start = time.perf_counter()
        out = fn()
        best = min(best, time.perf_counter() - start)
    return best, out


def fine_amplitude(point, state: int = 0, samples: int = 20000) -> float:
    """Half peak-to-peak of one state of a branch point's collocation polynomial, finely sampled."""
    sol = point.solution
    mesh = CollocationMesh(len(sol["edges"]) - 1, sol["ncol"], sol["edges"])
    u = sol["z"][: mesh.n_nodes * point.state.size].reshape(mesh.n_nodes, point.state.size)
    values = mesh.evaluate(u, np.linspace(0.0, 1.0, samples + 1))[:, state]
    return float(0.5 * (values.max() - values.min()))


def rel(a, b) -> float:
    return float(abs(a - b) / abs(b))


# ----------------------------------------------------------------------------- cycle measures (peers)
def _up_crossings(fn, t0: float, t1: float, dt: float) -> list[float]:
    """Upward zero crossings of the scalar ``fn`` in [t0, t1], bracketed on a dt grid, refined by brentq."""
    t = np.arange(t0, t1, dt)
    s = np.array([fn(x) for x in t])
    idx = np.flatnonzero((s[:-1] < 0) & (s[1:] >= 0))
    return [brentq(fn, t[i], t[i + 1], xtol=1e-14, rtol=1e-14) for i in idx]


def _amplitude(sol, t0: float, t1: float, angle: int, rate: int) -> float:
    """Half peak-to-peak of state ``angle`` over [t0, t1], extrema where state ``rate`` vanishes."""
    t = np.linspace(t0, t1, 401)
    r = sol(t)[rate]
    extrema = [sol(t0)[angle], sol(t1)[angle]]
    for i in np.flatnonzero(np.sign(r[:-1]) != np.sign(r[1:])):
        tz = brentq(lambda x: sol(x)[rate], t[i], t[i + 1], xtol=1e-14, rtol=1e-14)
        extrema.append(sol(tz)[angle])
    return float(0.5 * (max(extrema) - min(extrema)))


def settle(model, x0, tol: float, max_time: float, chunk: float = 5.0) -> dict:
    """Simulate until the caster-angle amplitude changes < ``tol`` (relative) per period; measure it."""
    angle, rate = model.state_index("caster_angle"), model.state_index("caster_rate")

    def f(_t, x):
        return model.rhs(x)

    x0 = np.asarray(x0, dtype=float)
    t, x, nfev = 0.0, x0, 0
    change, amp, period, sol, ups = math.inf, math.nan, math.nan, None, []
    while t < max_time:
        run = solve_ivp(f, (t, t + chunk), x, method="DOP853", rtol=RTOL, atol=ATOL, dense_output=True)
        if not run.success:
            raise RuntimeError(f"solve_ivp failed: {run.message}")
        nfev += run.nfev
        sol = run.sol
        ups = _up_crossings(lambda s, sol=sol: sol(s)[angle], t, t + chunk, 2e-3)
        t, x = t + chunk, run.y[:, -1]
        if len(ups) >= 3:
            amp = _amplitude(sol, ups[-2], ups[-1], angle, rate)
            before = _amplitude(sol, ups[-3], ups[-2], angle, rate)
            change = abs(amp - before) / amp
            period = ups[-1] - ups[-2]
            if change < tol:
                break
            if amp < 0.5 * abs(x0[angle]) and amp < before:
                break  # decaying towards straight rolling: the start lies inside the unstable cycle
        elif t >= 2 * chunk:
            break  # no oscillation left
    # uniform samples of the last period: a start for continue_orbits at this exact length
    samples = sol(np.linspace(ups[-2], ups[-1], 401)).T if len(ups) >= 3 else None
    return {
        "settle_time_s": t,
        "rhs_evaluations": int(nfev),
        "amplitude_caster_angle": amp,
        "period_s": period,
        "last_relative_amplitude_change_per_period": change,
        "settled": bool(change < tol),
        "start_caster_angle": float(x0[angle]),
        "samples": samples,
    }


def cycle_from_state(model, x0, period: float) -> tuple[float, float, np.ndarray]:
    """One period from ``x0``: (amplitude of caster_angle, flow end point, dense solution)."""
    angle, rate = model.state_index("caster_angle"), model.state_index("caster_rate")
    run = solve_ivp(
        lambda _t, x: model.rhs(x),
        (0.0, period),
        x0,
        method="DOP853",
        rtol=RTOL,
        atol=ATOL,
        dense_output=True,
    )
    return _amplitude(run.sol, 0.0, period, angle, rate), run.y[:, -1], run.sol


def shooting_peer(speed: float, branch, count: int) -> dict:
    """Natural-parameter single shooting at ``count`` caster lengths of ``branch`` (unstable cycles)."""
    # Next to the Hopf point natural-parameter shooting collapses onto straight rolling (x = 0 solves
    # the shooting equations for any period): the peer starts where the cycle is a quarter of its peak.
    peak = max(p.amplitudes["caster_angle"] for p in branch.points)
    pts = [p for p in branch.points if p.point_type != "HB" and p.amplitudes["caster_angle"] > 0.25 * peak]
    pick = np.unique(np.linspace(0, len(pts) - 1, count).round().astype(int))
    pts = [pts[i] for i in pick]
    # seed: our first orbit after the Hopf point, shifted to the upward zero crossing of caster_angle
    prof = pts[0].profile
    k = int(np.flatnonzero((prof[:-1, 0] < 0) & (prof[1:, 0] >= 0))[0])
    y = np.array([prof[k + 1, 1], prof[k + 1, 2], pts[0].period])
    rows, fails, nfev = [], 0, 0
    start = time.perf_counter()
    for p in pts:
        model = trolley(lateral_damping=0.0, towing_speed=speed, caster_length=p.param)

        def shoot(v, model=model):
            x0 = np.array([0.0, v[0], v[1]])
            run = solve_ivp(
                lambda _t, x: model.rhs(x), (0.0, v[2]), x0, method="DOP853", rtol=RTOL, atol=ATOL
            )
            return run.y[:, -1] - x0

        sol = root(shoot, y, method="hybr", options={"xtol": 1e-11})
        nfev += sol.nfev
        if not sol.success or sol.x[2] <= 0 or np.max(np.abs(sol.x[:2])) < 1e-6:
            fails += 1
            continue
        y = sol.x
        rows.append((p, y))
    wall = time.perf_counter() - start
    amp_diff, per_diff = [], []
    for p, v in rows:  # measuring (not timed): one more period per solution
        model = trolley(lateral_damping=0.0, towing_speed=speed, caster_length=p.param)
        amp, _, _ = cycle_from_state(model, np.array([0.0, v[0], v[1]]), v[2])
        amp_diff.append(rel(fine_amplitude(p), amp))
        per_diff.append(rel(p.period, v[2]))
    return {
        "what": (
            "natural-parameter single shooting: scipy.optimize.root (hybr, finite-difference Jacobian) "
            "on the solve_ivp DOP853 flow (rtol 1e-10), phase caster_angle(0) = 0, started from the "
            "previous solution"
        ),
        "orbits": len(pts),
        "converged": len(rows),
        "failed": fails,
        "shooting_residual_calls": int(nfev),
        "wall_s": wall,
        "orbits_per_s": len(rows) / wall,
        "caster_lengths": [float(p.param) for p in pts],
        "max_rel_diff_amplitude_fine_vs_peer": max(amp_diff) if amp_diff else None,
        "max_rel_diff_period_vs_peer": max(per_diff) if per_diff else None,
    }


# ----------------------------------------------------------------------------- cases
def run_rigid(repeat: int, peer_count: int) -> dict:
    rows = []
    for speed in RIGID_SPEEDS:
        model = trolley(lateral_damping=0.0, towing_speed=speed)
        wall, branch = timed(lambda model=model: continue_orbits(model, PARAM, *RIGID_RANGE), repeat)
        angle = branch.column("amplitude_caster_angle")
        peak = int(np.argmax(angle))
        row = {
            "towing_speed": speed,
            "wall_s": wall,
            "points": len(branch.points),
            "points_per_s": len(branch.points) / wall,
            "status": branch.status,
            "special_points": [(p.point_type, p.param) for p in branch.points if p.point_type],
            "hopf_caster_length": branch.points[0].param,
            "hopf_omega": 2 * math.pi / branch.points[0].period,
            "peak_amplitude_caster_angle": float(angle[peak]),
            "peak_at_caster_length": branch.points[peak].param,
            "max_amplitude_caster_rate": float(branch.column("amplitude_caster_rate").max()),
            "stable_points_after_hopf": sum(p.stable for p in branch.points[1:]),
            "notes": branch.notes,
        }
        if peer_count:
            peer = shooting_peer(speed, branch, peer_count)
            peer["ratio_our_points_per_s_over_peer"] = row["points_per_s"] / peer["orbits_per_s"]
            row["peer_shooting"] = peer
        rows.append(row)
        print(
            f"rigid v={speed:4.1f}: {wall:6.2f} s, {len(branch.points)} points, "
            f"{row['points_per_s']:6.1f} points/s, peak {row['peak_amplitude_caster_angle']:.4f} rad at "
            f"{row['peak_at_caster_length']:.4f} m, {branch.status}"
            + (
                f" | shooting peer {row['peer_shooting']['orbits_per_s']:.2f} orbits/s "
                f"(x{row['peer_shooting']['ratio_our_points_per_s_over_peer']:.1f}), "
                f"amp diff {row['peer_shooting']['max_rel_diff_amplitude_fine_vs_peer']:.1e}, "
                f"period diff {row['peer_shooting']['max_rel_diff_period_vs_peer']:.1e}"
                if peer_count
                else ""
            )
        )
    total = sum(r["wall_s"] for r in rows)
    return {
        "branches": rows,
        "target": {
            "what": f"both branches under {RIGID_TARGET_S} s",
            "total_s": total,
            "met": total < RIGID_TARGET_S,
        },
    }


def damped_branch(ntst: int, repeat: int):
    model = trolley(**DAMPED)
    settings = ContinuationSettings(ntst=ntst, max_points=400)
    return timed(lambda: continue_orbits(model, PARAM, *DAMPED_RANGE, settings=settings), repeat)


def stable_spline(branch):
    pts = sorted(
        (p for p in branch.points if p.stable and p.point_type not in ("HB", "LP")), key=lambda p: p.param
    )
    params = np.array([p.param for p in pts])
    keep = np.concatenate([[True], np.diff(params) > 1e-12])
    pts = [p for p, k in zip(pts, keep, strict=True) if k]
    params = params[keep]
    return (
        pts,
        CubicSpline(params, [p.amplitudes["caster_angle"] for p in pts]),
        CubicSpline(params, [fine_amplitude(p) for p in pts]),
        CubicSpline(params, [p.period for p in pts]),
    )


def exact_orbit(length: float, samples: np.ndarray, period: float, ntst: int):
    model = trolley(**DAMPED, caster_length=length)
    settings = ContinuationSettings(ntst=ntst, max_points=1)
    return continue_orbits(model, PARAM, *DAMPED_RANGE, start=(samples, period), settings=settings).points[0]


def run_damped(lengths, repeat: int, tol: float, max_time: float, fine_ntst: int) -> dict:
    wall60, b60 = damped_branch(60, min(repeat, 2))
    wall120, b120 = damped_branch(fine_ntst, 1)
    folds = {n: [p.param for p in b.special("LP")] for n, b in ((60, b60), (fine_ntst, b120))}
    pts60, amp60, fine60, per60 = stable_spline(b60)
    _, amp120, fine120, per120 = stable_spline(b120)
    ours = {
        "ntst": 60,
        "wall_s": wall60,
        "points": len(b60.points),
        "stable_points": len(pts60),
        "points_per_s": len(b60.points) / wall60,
        "stable_points_per_s": len(pts60) / wall60,
        "status": b60.status,
        "fold_caster_length": folds[60],
        "fold_amplitude_kingpin_displacement": [
            p.amplitudes["kingpin_displacement"] for p in b60.special("LP")
        ],
        "stable_range": [pts60[0].param, pts60[-1].param],
    }
    print(
        f"damped ntst=60: {wall60:.2f} s, {len(b60.points)} points ({len(pts60)} stable), "
        f"{ours['points_per_s']:.1f} points/s, fold at {folds[60]}; ntst={fine_ntst}: {wall120:.2f} s, "
        f"{len(b120.points)} points, fold at {folds[fine_ntst]}"
    )
    sims, t_sim, t_exact, t_exact_fine = [], 0.0, 0.0, 0.0
    for length in lengths:
        model = trolley(**DAMPED, caster_length=length)
        start = time.perf_counter()
        tries = []
        for angle0 in START_ANGLES:
            sim = settle(model, model.initial_state(caster_angle=angle0), tol, max_time)
            if sim["settled"]:
                break
            tries.append({k: v for k, v in sim.items() if k != "samples"})
        t_sim += time.perf_counter() - start
        sim["failed_starts"] = tries
        samples = sim.pop("samples")
        start = time.perf_counter()
        exact = exact_orbit(length, samples, sim["period_s"], 60)
        t_exact += time.perf_counter() - start
        start = time.perf_counter()
        exact_fine = exact_orbit(length, samples, sim["period_s"], fine_ntst)
        t_exact_fine += time.perf_counter() - start
        mu = float(np.sort(np.abs(exact.multipliers))[-2])  # slowest nontrivial multiplier
        a_sim, t_per = sim["amplitude_caster_angle"], sim["period_s"]
        # The start's mesh adaptation re-corrects on the tangent hyperplane: the orbit lands at a
        # slightly different caster length. Carried back to ``length`` along the branch's slope.
        slope_a, slope_t = float(fine60.derivative()(length)), float(per60.derivative()(length))

        def back(point, length=length, slope_a=slope_a, slope_t=slope_t):
            d = point.param - length
            return fine_amplitude(point) - slope_a * d, point.period - slope_t * d

        row = {
            "caster_length": length,
            "simulation": sim,
            "slowest_multiplier": mu,
            # the settling error left: amplitude change per period times mu / (1 - mu)
            "simulation_estimated_remaining_rel_error": sim["last_relative_amplitude_change_per_period"]
            * mu
            / (1 - mu),
            "exact_stable": bool(exact.stable),
            "exact_caster_length_landed": {"ntst60": exact.param, "fine": exact_fine.param},
            "rel_diff_amplitude": {
                "branch_interpolated_reported": rel(float(amp60(length)), a_sim),
                "branch_interpolated_fine": rel(float(fine60(length)), a_sim),
                "exact_length_reported": rel(exact.amplitudes["caster_angle"], a_sim),
                "exact_length_fine": rel(fine_amplitude(exact), a_sim),
                "exact_length_fine_carried_back": rel(back(exact)[0], a_sim),
                "exact_fine_mesh_carried_back": rel(back(exact_fine)[0], a_sim),
            },
            "rel_diff_period": {
                "branch_interpolated": rel(float(per60(length)), t_per),
                "exact_length": rel(exact.period, t_per),
                "exact_length_carried_back": rel(back(exact)[1], t_per),
                "exact_fine_mesh_carried_back": rel(back(exact_fine)[1], t_per),
            },
            "mesh_ntst60_vs_fine": {
                "branch_interpolated_amplitude_fine": rel(float(fine60(length)), float(fine120(length))),
                "branch_interpolated_amplitude_reported": rel(float(amp60(length)), float(amp120(length))),
                "branch_interpolated_period": rel(float(per60(length)), float(per120(length))),
                "exact_length_amplitude_fine_carried_back": rel(back(exact)[0], back(exact_fine)[0]),
                "exact_length_period_carried_back": rel(back(exact)[1], back(exact_fine)[1]),
            },
        }
        sims.append(row)
        print(
            f"  l={length:5.3f}: sim {sim['settle_time_s']:4.0f} s simulated, amp {a_sim:.7f}, "
            f"T {t_per:.7f} (change {sim['last_relative_amplitude_change_per_period']:.1e}, mu {mu:.3f}) | "
            f"diff amp interp {row['rel_diff_amplitude']['branch_interpolated_fine']:.1e} exact "
            f"{row['rel_diff_amplitude']['exact_length_fine_carried_back']:.1e} "
            f"(landed {exact.param - length:+.1e} m), "
            f"T exact {row['rel_diff_period']['exact_length_carried_back']:.1e}"
        )

    def worst(group, key):
        return max(r[group][key] for r in sims)

    peer = {
        "what": (
            "brute-force sweep: solve_ivp DOP853 (rtol 1e-10, atol 1e-12) from caster_angle 1.2 rad, "
            f"settled in 5 s chunks until the amplitude changes < {tol:g} per period "
            f"(at most {max_time:g} s), "
            "half peak-to-peak of caster_angle over the last period"
        ),
        "orbits": len(sims),
        "wall_s": t_sim,
        "orbits_per_s": len(sims) / t_sim,
        "all_settled": all(r["simulation"]["settled"] for r in sims),
        "simulated_time_s": [r["simulation"]["settle_time_s"] for r in sims],
    }
    accuracy = {
        "max_rel_diff_amplitude": {k: worst("rel_diff_amplitude", k) for k in sims[0]["rel_diff_amplitude"]},
        "max_rel_diff_period": {k: worst("rel_diff_period", k) for k in sims[0]["rel_diff_period"]},
        "max_simulation_estimated_remaining_rel_error": max(
            r["simulation_estimated_remaining_rel_error"] for r in sims
        ),
    }
    mesh = {
        "fine_ntst": fine_ntst,
        "fine_branch_wall_s": wall120,
        "fine_branch_points": len(b120.points),
        "fold_caster_length": {str(k): v for k, v in folds.items()},
        "fold_rel_diff": rel(folds[60][0], folds[fine_ntst][0]) if folds[60] and folds[fine_ntst] else None,
        "max_rel_diff": {k: worst("mesh_ntst60_vs_fine", k) for k in sims[0]["mesh_ntst60_vs_fine"]},
    }
    return {
        "parameters": DAMPED,
        "range": list(DAMPED_RANGE),
        "ours": ours,
        "peer_simulation": peer,
        "exact_length_newton": {
            "what": (
                "continue_orbits(start=(simulated last period, period), max_points=1): Newton from the cycle"
            ),
            "wall_s_ntst60": t_exact,
            "wall_s_fine": t_exact_fine,
            "orbits_per_s_ntst60": len(sims) / t_exact,
        },
        "ratio_our_points_per_s_over_peer": ours["points_per_s"] / peer["orbits_per_s"],
        "ratio_our_stable_points_per_s_over_peer": ours["stable_points_per_s"] / peer["orbits_per_s"],
        "accuracy_vs_peer": accuracy,
        "mesh_convergence": mesh,
        "per_length": sims,
    }


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="3 simulations, looser settling, one repeat")
    args = parser.parse_args()
    if args.quick:
        repeat, peer_count, lengths, tol, max_time = 1, 4, QUICK_LENGTHS, 1e-4, 30.0
    else:
        repeat, peer_count, lengths, tol, max_time = 3, 10, DAMPED_LENGTHS, 1e-6, 90.0
    t0 = time.perf_counter()
    result = {
        "quick": args.quick,
        "numpy_version": np.__version__,
        "scipy_version": scipy.__version__,
        "machine_at_start": machine_state(),
        # uncommitted changes of the package's sources that this run imported (git_commit names HEAD only)
        "package_changes_since_commit": working_tree_changes(),
    }
    continue_orbits(
        trolley(lateral_damping=0.0), PARAM, *RIGID_RANGE, settings=ContinuationSettings(max_points=3)
    )
    result["rigid"] = run_rigid(repeat, peer_count)
    result["rigid"]["machine_after"] = machine_state()
    print(
        f"rigid target met: {result['rigid']['target']['met']} ({result['rigid']['target']['total_s']:.2f} s)"
    )
    result["damped"] = run_damped(lengths, repeat, tol, max_time, 120)
    result["damped"]["machine_after"] = machine_state()
    d = result["damped"]
    print(
        f"damped: ours {d['ours']['points_per_s']:.1f} points/s "
        f"({d['ours']['stable_points_per_s']:.1f} stable), peer {d['peer_simulation']['orbits_per_s']:.3f} "
        f"orbits/s, ratio x{d['ratio_our_points_per_s_over_peer']:.0f}"
        f" (stable x{d['ratio_our_stable_points_per_s_over_peer']:.0f}); accuracy {d['accuracy_vs_peer']}; "
        f"mesh {d['mesh_convergence']['max_rel_diff']}, fold diff {d['mesh_convergence']['fold_rel_diff']}"
    )
    result["machine_at_end"] = machine_state()
    result["total_wall_s"] = time.perf_counter() - t0
    print(write_result("bench_continuation", result))
    return 0


if __name__ == "__main__":
    sys.exit(main())
