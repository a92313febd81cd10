"""Benchmark: headless stepping of the first models against scipy.integrate.solve_ivp.

For each case: real-time factor of one system (our fixed-step RK4, compiled when numba is there,
and the plain numpy path) and per-system throughput of a 10,000-point ensemble, each against
solve_ivp(RK45) on the same right-hand side at equal accuracy (its tolerance tightened until its
error against a DOP853 reference is no larger than ours). Run: ``python bench/bench_models_i.py``;
results go to bench/results/models_i.json.
"""

from __future__ import annotations

import sys
import time

import numpy as np
from peer_compare import best_time, error, ivp, matching_tolerance, write_result
from scipy.integrate import solve_ivp

from shimmy_ros.models import create_model

DURATION_S = 10.0  # simulated time of the single-system runs
ENSEMBLE_DURATION_S = 2.0
ENSEMBLE_SIZE = 10_000
PEER_LOOP_SIZE = 50  # solve_ivp runs actually looped to measure its per-system cost
SAMPLE_S = 0.01

CASES = [
    # (label, model, parameter set, overrides, options, initial state, ensemble spreads)
    (
        "rigid_caster",
        "rigid_caster",
        "takacs2005_trolley",
        {"caster_length": 0.05, "towing_speed": 1.0, "lateral_damping": 0.1},
        {},
        {"caster_angle": 0.1},
        {"caster_length": (0.047, 0.08), "towing_speed": (0.5, 5.0)},
    ),
    (
        "creep_tyre",
        "creep_tyre",
        "creep_brush_table1",
        {"towing_speed": 1.0},
        {},
        {"caster_angle": 0.05},
        {"caster_length": (0.03, 0.15), "towing_speed": (0.3, 3.0)},
    ),
    (
        "towed_wheel_nonlinear_creep",
        "towed_wheel",
        "towed_wheel_figs9_11",
        {},
        {"contact_law": "nonlinear_creep"},
        {"caster_angle": 0.096},
        {"caster_length": (0.3, 0.5), "towing_speed": (5.0, 12.0)},
    ),
]


def run_case(label, model_name, pset, overrides, options, initial, spreads) -> dict:
    model = create_model(model_name, pset, overrides, options)
    x0 = model.initial_state(**initial)
    dt = model.default_time_step
    t_eval = np.arange(0.0, DURATION_S + 1e-12, SAMPLE_S)
    record_every = int(round(SAMPLE_S / dt))
    angle = model.state_index("caster_angle")

    reference = ivp(model, x0, t_eval)
    ours_states = model.simulate_run(x0, DURATION_S, dt=dt, record_every=record_every)[0].x
    ours_error = error(ours_states, reference, angle)

    model.advance(x0, dt, 10)  # compile (numba) before timing
    n_steps = int(round(DURATION_S / dt))
    ours_wall = best_time(lambda: model.advance(x0, dt, n_steps))
    numpy_steps = min(n_steps, 2000)

    def numpy_path():
        x = x0
        for _ in range(numpy_steps):
            x = model.step(x, dt)

    numpy_wall = best_time(numpy_path, repeat=1) * n_steps / numpy_steps

    # Equal accuracy: the loosest RK45 tolerance that is at least as accurate as our run.
    rtol, peer_error = matching_tolerance(model, x0, t_eval, reference, ours_error, angle)
    peer_wall = best_time(lambda: ivp(model, x0, t_eval, "RK45", rtol, rtol * 1e-3))

    # Ensemble: parameter points spread uniformly over the given ranges.
    rng = np.random.default_rng(1)
    points = {k: rng.uniform(lo, hi, ENSEMBLE_SIZE) for k, (lo, hi) in spreads.items()}
    ens = create_model(model_name, pset, {**overrides, **points}, options)
    ens_x0 = ens.initial_state(**initial)
    n_ens = int(round(ENSEMBLE_DURATION_S / dt))
    start = time.perf_counter()
    ens.advance(ens_x0, dt, n_ens)
    ens_wall = time.perf_counter() - start
    ens_per_system = ens_wall / ENSEMBLE_SIZE

    start = time.perf_counter()
    for i in range(PEER_LOOP_SIZE):
        member = create_model(
            model_name, pset, {**overrides, **{k: v[i] for k, v in points.items()}}, options
        )
        solve_ivp(
            lambda t, y, m=member: m.rhs(y),
            (0.0, ENSEMBLE_DURATION_S),
            member.initial_state(**initial),
            method="RK45",
            rtol=rtol,
            atol=rtol * 1e-3,
        )
    peer_per_system = (time.perf_counter() - start) / PEER_LOOP_SIZE

    return {
        "case": label,
        "time_step_s": dt,
        "duration_s": DURATION_S,
        "ours_max_angle_error_rad": ours_error,
        "peer": "scipy.integrate.solve_ivp RK45",
        "peer_rtol": rtol,
        "peer_max_angle_error_rad": peer_error,
        "single": {
            "ours_wall_s": ours_wall,
            "ours_real_time_factor": DURATION_S / ours_wall,
            "ours_numpy_path_real_time_factor": DURATION_S / numpy_wall,
            "peer_wall_s": peer_wall,
            "peer_real_time_factor": DURATION_S / peer_wall,
            "speedup_vs_peer": peer_wall / ours_wall,
        },
        "ensemble": {
            "size": ENSEMBLE_SIZE,
            "duration_s": ENSEMBLE_DURATION_S,
            "ours_wall_s": ens_wall,
            "ours_per_system_s": ens_per_system,
            "peer_looped_systems": PEER_LOOP_SIZE,
            "peer_per_system_s": peer_per_system,
            "speedup_per_system_vs_peer": peer_per_system / ens_per_system,
        },
    }


def main() -> int:
    wanted = set(sys.argv[1:])
    results = [run_case(*case) for case in CASES if not wanted or case[0] in wanted]
    for r in results:
        s, e = r["single"], r["ensemble"]
        print(
            f"{r['case']:<30} RTF ours {s['ours_real_time_factor']:9.0f} (numpy path "
            f"{s['ours_numpy_path_real_time_factor']:6.1f})  peer {s['peer_real_time_factor']:7.1f}  "
            f"x{s['speedup_vs_peer']:7.1f} | ensemble x{e['speedup_per_system_vs_peer']:6.1f} per system "
            f"(error ours {r['ours_max_angle_error_rad']:.1e}, peer {r['peer_max_angle_error_rad']:.1e})"
        )
    print(write_result("models_i", {"cases": results}))
    return 0


if __name__ == "__main__":
    sys.exit(main())
