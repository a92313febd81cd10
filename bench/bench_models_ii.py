"""Benchmark: the delayed tyre models (delayed_tyre, brush_sliding) in real time and against peers.

1. ``brush_sliding`` (beregi_table1, l = 0.02 m, default 20 nodes, 10 ms) at V = 0.2, 0.35, 0.5 m/s:
   real-time factor of one system stepped as the real-time node does (a RealTimeStepper calling
   ``model.advance`` once per publish period, then the finiteness and validity checks), best of 3,
   at the default step (100 Hz periods) and at the node's default publish rate (500 Hz, so 2 ms
   steps); the bare ``advance`` over the whole run; a profile; per-system throughput of a
   1,000-point ensemble spread over caster_length and towing_speed, with OpenBLAS's default threads
   and, in a child process, with one thread (the shared machine makes threaded BLAS slow).
2. ``delayed_tyre`` with linear kinematics (beregi_table1: l = 0.02 m, V = 0.35 m/s, growing mode)
   against peers at equal accuracy. Test run: 10 s from a state on the rightmost (growing) mode with
   caster amplitude 1e-8 rad. Reference: the exact solution A Re(exp(lambda t)) of the continuous
   model (the mode's eigenfunction solves the PDE exactly), lambda the Newton-refined root of D;
   cross-checked by our model at 64 nodes and 0.25 ms and by JiTCDDE at 16 Gauss nodes and rtol 1e-11.
   Peers: JiTCDDE on the exact delay form of the same model, and solve_ivp on a hand-built
   Chebyshev method-of-lines matrix of the same linear PDE. Each peer's resolution and tolerance
   are searched (for each resolution the loosest rtol, in half decades, whose max caster-angle
   error is no larger than ours; then the fastest resolution), and only that setting is timed
   (best of 3). Speed ratio ours/peer = peer wall time / our wall time (> 1: ours is faster).

Delay form used by JiTCDDE: along characteristics the linear PDE with q(a) = 0 integrates to
q(x, t) = (l - x) psi(t) - (l - a) psi(t - (a - x)/V) (exact, no quadrature), so the tyre torque
k int (x - l) q dx = -k (2a^3/3 + 2 a l^2) psi(t) - k (l - a) V int_0^T (a - l - V tau) psi(t - tau) dtau,
T = 2a/V. The distributed delay is an N-point Gauss-Legendre quadrature on [0, T] (discrete delays
tau_i in (0, T); exact for polynomials of degree 2N - 1). The mode's history psi(s) = A Re(exp(lambda s)),
s in [-T, 0], is given as Hermite anchors; it is consistent with the initial patch state.

Run: ``python bench/bench_models_ii.py`` (under a minute); results go to bench/results/models_ii.json.
"""

from __future__ import annotations

import cProfile
import json
import os
import pstats
import subprocess
import sys
import time
import warnings
from pathlib import Path

import numpy as np

# Benchmark the working tree, not an installed copy of the package.
sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from peer_compare import best_time, ivp, matching_tolerance, write_result  # noqa: E402

from shimmy_ros.integrate.realtime import RealTimeStepper  # noqa: E402
from shimmy_ros.models import create_model  # noqa: E402
from shimmy_ros.numerics.delay_roots import (  # noqa: E402
    chebyshev_differentiation_matrix,
    chebyshev_points,
    clenshaw_curtis_weights,
)

try:
    from jitcdde import jitcdde, t, y
except ImportError:  # the JiTCDDE peer is skipped (reported) without it
    jitcdde = None

PSET = "beregi_table1"
DURATION_S = 10.0
SAMPLE_S = 0.01
BRUSH_SPEEDS = (0.2, 0.35, 0.5)  # m/s
BRUSH_LENGTH = 0.02  # m
BRUSH_INITIAL = {"caster_angle": 0.05}  # rad
NODE_DEFAULT_RATE = 500.0  # Hz, sim_node's default publish_rate
ENSEMBLE_SIZE = 1000
ENSEMBLE_DURATION_S = 2.0
ENSEMBLE_SPREADS = {"caster_length": (0.0, 0.1), "towing_speed": (0.1, 0.5)}
MODE_AMPLITUDE = 1e-8  # rad; the mode grows by exp(10 Re lambda) ~ 3e7 over the run
JITCDDE_NODES = (4, 6, 8, 12, 16)
MOL_NODES = (12, 16, 24)
MOL_METHODS = ("RK45", "DOP853")
RTF_TARGET_BRUSH = 50.0
SPEEDUP_TARGET_LINEAR = 10.0


# --------------------------------------------------------------------------- helpers
def node_time_step(model, publish_rate: float) -> tuple[float, int]:
    """Return (dt, steps per period) by sim_node's rule: the default step rounded to whole periods."""
    period = 1.0 / publish_rate
    steps = max(1, round(period / model.default_time_step))
    return period / steps, steps


def node_rtf(model, publish_rate: float) -> dict:
    """Real-time factor of a RealTimeStepper run of DURATION_S, one catch_up per period (best of 3)."""
    dt, steps = node_time_step(model, publish_rate)
    speed, a = model.p["towing_speed"].item(), model.p["contact_half_length"].item()
    period = dt * steps
    n_periods = int(round(DURATION_S / period))
    final = {}

    def run():
        stepper = RealTimeStepper(model, dt, steps, BRUSH_INITIAL)
        for i in range(1, n_periods + 1):
            stepper.catch_up(i * period)
        final["angle"] = float(stepper.state[0])
        final["stopped"] = stepper.stopped_reason

    wall = best_time(run)
    return {
        "publish_rate_hz": publish_rate,
        "time_step_s": dt,
        "steps_per_period": steps,
        "substeps_per_step": model.substeps(dt),
        "courant_number": speed * dt / (2.0 * a / model.patch.n),
        "wall_s": wall,
        "real_time_factor": DURATION_S / wall,
        "final_caster_angle_rad": final["angle"],
        "stopped_reason": final["stopped"],
    }


def profile_summary(fn, top: int = 8) -> dict:
    """Run ``fn`` under cProfile; return total time and the top functions by own time (fractions)."""
    prof = cProfile.Profile()
    prof.enable()
    fn()
    prof.disable()
    stats = pstats.Stats(prof)
    total = stats.total_tt
    rows = sorted(stats.stats.items(), key=lambda kv: -kv[1][2])[:top]
    return {
        "profiled_total_s": total,
        "top_own_time": [
            {
                "function": f"{Path(file).name}:{line}({name})",
                "calls": int(cc),
                "own_s": tt,
                "own_fraction": tt / total,
                "cumulative_s": ct,
            }
            for (file, line, name), (cc, _nc, tt, ct, _callers) in rows
        ],
    }


# --------------------------------------------------------------------------- part 1: brush_sliding
def brush_case(speed: float) -> dict:
    model = create_model("brush_sliding", PSET, {"caster_length": BRUSH_LENGTH, "towing_speed": speed})
    dt = model.default_time_step
    x0 = model.initial_state(**BRUSH_INITIAL)
    n_steps = int(round(DURATION_S / dt))
    model.advance(x0, dt, 1)
    default = node_rtf(model, 1.0 / dt)
    node_default = node_rtf(model, NODE_DEFAULT_RATE)
    bare = best_time(lambda: model.advance(x0, dt, n_steps))
    substeps = model.substeps(dt)
    prof = profile_summary(lambda: model.advance(x0, dt, n_steps // 2))
    return {
        "towing_speed_m_s": speed,
        "caster_length_m": BRUSH_LENGTH,
        "patch_nodes": model.patch.n,
        "scheme": model.scheme,
        "default_time_step_s": dt,
        "substeps_per_default_step": substeps,
        "stepper_at_default_step": default,
        "stepper_at_node_default_rate": node_default,
        "bare_advance_wall_s": bare,
        "bare_advance_real_time_factor": DURATION_S / bare,
        "wall_per_substep_us": bare / (n_steps * substeps) * 1e6,
        "target_real_time_factor": RTF_TARGET_BRUSH,
        "target_met_at_default_step": default["real_time_factor"] >= RTF_TARGET_BRUSH,
        "profile_bare_advance": prof,
    }


def brush_ensemble() -> dict:
    rng = np.random.default_rng(1)
    points = {k: rng.uniform(lo, hi, ENSEMBLE_SIZE) for k, (lo, hi) in ENSEMBLE_SPREADS.items()}
    ens = create_model("brush_sliding", PSET, points)
    dt = ens.default_time_step
    x0 = ens.initial_state(**BRUSH_INITIAL)
    n = int(round(ENSEMBLE_DURATION_S / dt))
    start = time.perf_counter()
    x = ens.advance(x0, dt, n)
    wall = time.perf_counter() - start
    per_system = wall / ENSEMBLE_SIZE
    return {
        "openblas_num_threads": os.environ.get("OPENBLAS_NUM_THREADS", "default"),
        "size": ENSEMBLE_SIZE,
        "spreads": {k: list(v) for k, v in ENSEMBLE_SPREADS.items()},
        "duration_s": ENSEMBLE_DURATION_S,
        "time_step_s": dt,
        "lock_step_substeps": ens.substeps(dt),
        "wall_s": wall,
        "per_system_s": per_system,
        "per_system_real_time_factor": ENSEMBLE_DURATION_S / per_system,
        "all_finite": bool(np.all(np.isfinite(x))),
    }


def brush_ensemble_single_thread() -> dict:
    """Run :func:`brush_ensemble` in a child process with OpenBLAS limited to one thread."""
    env = {**os.environ, "OPENBLAS_NUM_THREADS": "1", "OMP_NUM_THREADS": "1"}
    out = subprocess.run(
        [sys.executable, __file__, "--ensemble-only"], env=env, capture_output=True, text=True, check=True
    )
    return json.loads(out.stdout.strip().splitlines()[-1])


# --------------------------------------------------------------------------- part 2: linear delayed tyre
class LinearMOL:
    """Chebyshev method of lines of the linear delayed-tyre PDE as one matrix, dx/dt = A x.

    States [psi, dpsi/dt, q_1..q_n] (q_0 = q(a) = 0 is the boundary condition, not a state):
    dq_j/dt = V psi + (l - x_j) dpsi/dt + (V/a) sum_k D_jk q_k, J_A psi'' = k int (x - l) q dx - b_t psi'
    with Clenshaw-Curtis weights. Built here from the equations, independently of the model's rhs.
    """

    def __init__(self, p: dict, yaw_inertia: float, n: int):
        """Assemble A for parameters ``p`` (single system) on n Chebyshev intervals."""
        a, l, v, k = p["contact_half_length"], p["caster_length"], p["towing_speed"], p["tyre_stiffness"]
        xi = chebyshev_points(n)
        d = chebyshev_differentiation_matrix(n)
        w = clenshaw_curtis_weights(n)
        mat = np.zeros((n + 2, n + 2))
        mat[0, 1] = 1.0
        mat[1, 1] = -p["yaw_damping"] / yaw_inertia
        mat[1, 2:] = k * a * w[1:] * (a * xi[1:] - l) / yaw_inertia
        mat[2:, 0] = v
        mat[2:, 1] = l - a * xi[1:]
        mat[2:, 2:] = (v / a) * d[1:, 1:]
        self.A = mat
        self.n = n

    def rhs(self, x):
        """Return A x."""
        return self.A @ x


def mode_setup():
    model = create_model("delayed_tyre", PSET, {"nonlinear_kinematics": 0.0})
    roots = model.characteristic_roots(2)
    lam = complex(roots[0] if roots[0].imag >= 0 else roots[1])
    t_eval = np.arange(0.0, DURATION_S + 1e-12, SAMPLE_S)
    exact = MODE_AMPLITUDE * np.real(np.exp(lam * t_eval))
    return model, lam, t_eval, exact


def ours_run(n: int, dt: float, lam: complex, t_eval) -> np.ndarray:
    m = create_model("delayed_tyre", PSET, {"nonlinear_kinematics": 0.0, "patch_nodes": float(n)})
    tr = m.simulate_run(
        m.mode_state(MODE_AMPLITUDE, lam), DURATION_S, dt=dt, record_every=round(SAMPLE_S / dt)
    )
    if tr[0].x.shape[0] != t_eval.size:
        raise RuntimeError(f"our run stopped early: {tr[0].stopped_reason}")
    return tr[0].x


class JitPeer:
    """JiTCDDE on the delay form with an N-point Gauss-Legendre quadrature of the distributed delay."""

    def __init__(self, model, lam: complex, nodes: int):
        """Compile the DDE (about half a second with gcc) and prepare the mode's history anchors."""
        p = model.params
        a, l, v, k = p["contact_half_length"], p["caster_length"], p["towing_speed"], p["tyre_stiffness"]
        ja = float(model.yaw_inertia_value())
        span = 2.0 * a / v
        g0 = 2.0 * a**3 / 3.0 + 2.0 * a * l * l
        xg, wg = np.polynomial.legendre.leggauss(nodes)
        tau, wt = 0.5 * span * (1.0 + xg), 0.5 * span * wg
        delayed = sum(
            float(wi * (a - l - v * ti)) * y(0, t - float(ti)) for wi, ti in zip(wt, tau, strict=True)
        )
        f = [y(1), (-k * g0 * y(0) - k * (l - a) * v * delayed - p["yaw_damping"] * y(1)) / ja]
        self.dde = jitcdde(f, verbose=False, max_delay=float(tau.max()))
        start = time.perf_counter()
        self.dde.compile_C(simplify=False)
        self.compile_s = time.perf_counter() - start
        self.nodes = nodes
        s = np.linspace(-1.01 * span, 0.0, 400)
        e = np.exp(lam * s)
        self.anchors = [
            (
                float(si),
                MODE_AMPLITUDE * np.real(ei * np.array([1.0, lam])),
                MODE_AMPLITUDE * np.real(ei * np.array([lam, lam * lam])),
            )
            for si, ei in zip(s, e, strict=True)
        ]

    def run(self, t_eval, rtol: float) -> np.ndarray:
        """Integrate from the mode's history; return psi at ``t_eval``."""
        dde = self.dde
        dde.purge_past()
        dde.add_past_points(self.anchors)
        # The history is the exact mode: its last anchor's derivative complies with the DDE.
        dde.initial_discontinuities_handled = True
        dde.set_integration_parameters(rtol=rtol, atol=rtol * 1e-3 * MODE_AMPLITUDE, first_step=1e-3)
        out = np.empty(t_eval.size)
        out[0] = MODE_AMPLITUDE
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # sampling steps shorter than the solver's step are fine
            for i, ti in enumerate(t_eval[1:], start=1):
                out[i] = dde.integrate(float(ti))[0]
        return out


def jit_matching(peer: JitPeer, t_eval, exact, target):
    """Loosest rtol (half decades from 1e-3) with error <= target, or None if even 1e-11 misses."""
    tight = float(np.max(np.abs(peer.run(t_eval, 1e-11) - exact)))
    if tight > target:
        return None, tight
    for exponent in np.arange(3.0, 11.5, 0.5):
        rtol = 10.0**-exponent
        err = float(np.max(np.abs(peer.run(t_eval, rtol) - exact)))
        if err <= target:
            return rtol, err
    return 1e-11, tight


def linear_case() -> dict:
    model, lam, t_eval, exact = mode_setup()
    scale = float(np.max(np.abs(exact)))
    d_residual = abs(complex(model.characteristic_function(lam))) / abs(
        float(model.yaw_inertia_value()) * lam**2
    )
    dt = model.default_time_step
    n_steps = int(round(DURATION_S / dt))
    ours = ours_run(model.patch.n, dt, lam, t_eval)
    ours_err = float(np.max(np.abs(ours[:, 0] - exact)))
    x0 = model.mode_state(MODE_AMPLITUDE, lam)
    ours_wall = best_time(lambda: model.advance(x0, dt, n_steps))
    prof = profile_summary(lambda: model.advance(x0, dt, n_steps // 4))

    fine = ours_run(64, 2.5e-4, lam, t_eval)
    cross = {"ours_64_nodes_0p25ms_max_error_rad": float(np.max(np.abs(fine[:, 0] - exact)))}

    result = {
        "model": "delayed_tyre",
        "parameter_set": PSET,
        "overrides": {"nonlinear_kinematics": 0},
        "rightmost_root_1_per_s": [lam.real, lam.imag],
        "root_residual_abs_D_over_J_lambda2": d_residual,
        "mode_amplitude_rad": MODE_AMPLITUDE,
        "max_abs_caster_angle_rad": scale,
        "reference": "exact mode solution A Re(exp(lambda t)) of the continuous linear model",
        "ours": {
            "patch_nodes": model.patch.n,
            "time_step_s": dt,
            "substeps_per_step": model.substeps(dt),
            "max_angle_error_rad": ours_err,
            "relative_error": ours_err / scale,
            "wall_s": ours_wall,
            "real_time_factor": DURATION_S / ours_wall,
            "wall_per_rk4_step_us": ours_wall / (n_steps * model.substeps(dt)) * 1e6,
            "profile_advance": prof,
        },
        "peers": [],
    }

    if jitcdde is None:
        result["peers"].append({"peer": "JiTCDDE", "skipped": "jitcdde not installed"})
        jit_note = None
    else:
        candidates = []
        tight16 = None
        for nodes in JITCDDE_NODES:
            peer = JitPeer(model, lam, nodes)
            rtol, err = jit_matching(peer, t_eval, exact, ours_err)
            entry = {
                "gauss_nodes": nodes,
                "compile_s": peer.compile_s,
                "rtol": rtol,
                "max_angle_error_rad": err,
            }
            if nodes == 16:
                tight16 = float(np.max(np.abs(peer.run(t_eval, 1e-11) - exact)))
            if rtol is not None:
                entry["wall_s"] = best_time(lambda p=peer, r=rtol: p.run(t_eval, r))
            candidates.append(entry)
        cross["jitcdde_16_gauss_rtol_1e-11_max_error_rad"] = tight16
        met = [c for c in candidates if "wall_s" in c]
        best = min(met, key=lambda c: c["wall_s"]) if met else None
        jit_note = {
            "peer": "JiTCDDE (Bogacki-Shampine 3(2), Hermite past) on the exact delay form",
            "quadrature": "Gauss-Legendre on [0, 2a/V], N nodes, exact to polynomial degree 2N-1",
            "atol": "rtol * 1e-3 * mode amplitude",
            "search": candidates,
            "chosen": best,
        }
        if best is not None:
            jit_note["speed_ratio_ours_over_peer"] = best["wall_s"] / ours_wall  # peer wall / our wall
            jit_note["target_met"] = best["wall_s"] / ours_wall >= SPEEDUP_TARGET_LINEAR
        result["peers"].append(jit_note)

    # solve_ivp on the method of lines, in states scaled by the mode amplitude (so atol = rtol 1e-3
    # of peer_compare is a relative tolerance here, not larger than the early states).
    candidates = []
    ref = np.zeros((t_eval.size, 1))
    ref[:, 0] = exact / MODE_AMPLITUDE
    for n in MOL_NODES:
        mol = LinearMOL(model.params, float(model.yaw_inertia_value()), n)
        m_n = create_model("delayed_tyre", PSET, {"nonlinear_kinematics": 0.0, "patch_nodes": float(n)})
        s0 = m_n.mode_state(1.0, lam)
        x0_mol = np.concatenate([s0[:2], s0[3:]])
        for method in MOL_METHODS:
            rtol, err = matching_tolerance(mol, x0_mol, t_eval, ref, ours_err / MODE_AMPLITUDE, 0, method)
            entry = {"nodes": n, "method": method, "rtol": rtol, "max_angle_error_rad": err * MODE_AMPLITUDE}
            if err * MODE_AMPLITUDE <= ours_err:
                entry["wall_s"] = best_time(
                    lambda m=mol, x=x0_mol, me=method, r=rtol: ivp(m, x, t_eval, me, r, r * 1e-3)
                )
            candidates.append(entry)
    met = [c for c in candidates if "wall_s" in c]
    best = min(met, key=lambda c: c["wall_s"]) if met else None
    mol_note = {
        "peer": "scipy.integrate.solve_ivp on a Chebyshev method-of-lines matrix (A x)",
        "atol": "rtol * 1e-3 in states scaled by the mode amplitude",
        "search": candidates,
        "chosen": best,
    }
    if best is not None:
        mol_note["speed_ratio_ours_over_peer"] = best["wall_s"] / ours_wall
        mol_note["target_met"] = best["wall_s"] / ours_wall >= SPEEDUP_TARGET_LINEAR
    result["peers"].append(mol_note)
    result["reference_cross_checks"] = cross
    result["target_speedup"] = SPEEDUP_TARGET_LINEAR
    return result


# --------------------------------------------------------------------------- main
def main() -> int:
    if sys.argv[1:] == ["--ensemble-only"]:
        print(json.dumps(brush_ensemble()))
        return 0
    start = time.perf_counter()
    load_start = os.getloadavg()
    brush = [brush_case(v) for v in BRUSH_SPEEDS]
    ensembles = [brush_ensemble(), brush_ensemble_single_thread()]
    linear = linear_case()
    total = time.perf_counter() - start

    print("brush_sliding (beregi_table1, l = 0.02 m, 20 nodes): real-time factor of one system, best of 3")
    head = ("V [m/s]", "substeps", "stepper 10 ms", "bare advance", "node 500 Hz", ">= 50x")
    print("{:>8} {:>8} {:>14} {:>13} {:>12} {:>7}".format(*head))
    for b in brush:
        d, nd = b["stepper_at_default_step"], b["stepper_at_node_default_rate"]
        print(
            f"{b['towing_speed_m_s']:8.2f} {b['substeps_per_default_step']:8d} {d['real_time_factor']:14.1f} "
            f"{b['bare_advance_real_time_factor']:13.1f} {nd['real_time_factor']:12.1f} "
            f"{'yes' if b['target_met_at_default_step'] else 'NO':>7}"
        )
    for e in ensembles:
        print(
            f"ensemble of {e['size']} points over {e['duration_s']} s (lock-step substeps "
            f"{e['lock_step_substeps']}, OpenBLAS threads {e['openblas_num_threads']}): "
            f"{e['per_system_s'] * 1e3:.2f} ms per system, "
            f"{e['per_system_real_time_factor']:.0f}x real time per system"
        )
    o = linear["ours"]
    lam = linear["rightmost_root_1_per_s"]
    print(
        f"\ndelayed_tyre, linear kinematics, growing mode {lam[0]:.5f} + {lam[1]:.5f}i 1/s, "
        f"max |psi| {linear['max_abs_caster_angle_rad']:.3g} rad over {DURATION_S:g} s"
    )
    for key, value in linear["reference_cross_checks"].items():
        print(f"  reference cross-check {key}: {value:.2e}")
    print("{:<44} {:>11} {:>10} {:>8} {:>12}".format("solver", "max error", "wall [s]", "RTF", "ours/peer"))
    print(
        f"{'ours: ' + str(o['patch_nodes']) + ' Chebyshev intervals, RK4 2 ms':<44} "
        f"{o['max_angle_error_rad']:11.2e} {o['wall_s']:10.4f} {o['real_time_factor']:8.1f}"
    )
    for peer in linear["peers"]:
        c = peer.get("chosen")
        if c is None:
            print(f"{peer['peer']}: {peer.get('skipped', 'no setting reached our accuracy')}")
            continue
        if "gauss_nodes" in c:
            label = f"JiTCDDE: {c['gauss_nodes']} Gauss nodes, rtol {c['rtol']:.1e}"
        else:
            label = f"solve_ivp MOL: {c['nodes']} intervals {c['method']}, rtol {c['rtol']:.1e}"
        verdict = "met" if peer["target_met"] else "NOT met"
        print(
            f"{label:<44} {c['max_angle_error_rad']:11.2e} {c['wall_s']:10.4f} "
            f"{DURATION_S / c['wall_s']:8.1f} {peer['speed_ratio_ours_over_peer']:12.3f}  "
            f"(target {SPEEDUP_TARGET_LINEAR:g}: {verdict})"
        )
    load_end = os.getloadavg()
    print(f"benchmark wall time {total:.0f} s; 1-min load average {load_start[0]:.2f} -> {load_end[0]:.2f}")
    path = write_result(
        "models_ii",
        {
            "benchmark_wall_s": total,
            "cpu_count": os.cpu_count(),
            "load_average_1min_start_end": [load_start[0], load_end[0]],
            "brush_sliding": {"single": brush, "ensembles": ensembles},
            "delayed_tyre_linear": linear,
        },
    )
    print(path)
    return 0


if __name__ == "__main__":
    sys.exit(main())
