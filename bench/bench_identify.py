"""Benchmark: identification from 20 kick responses against a time-domain least-squares fit, same data.

- Data, per model: kicked runs of the model's own stepping, 4-5 towing speeds x 4-5 kick sizes (20
  responses), white noise 20 dB below each response's amplitude (seeded), strung into one record with
  0.5 s of noise before each kick; the kicks' stamps and sizes are what a recorded ``caster/kick`` topic
  gives. This is test/identify_data.py's approach, written out here because bench/ does not import test/.
- Ours: ``shimmy_ros.identify``: ``find_responses`` (kicks at the given stamps), ``measure_responses``
  (one damped sinusoid per response) and ``identify`` (the matched characteristic roots), timed together,
  best of 3, each stage's share kept; once more with the kicks detected from the samples (no kick topic).
- Peer: ``scipy.optimize.least_squares`` on the samples themselves: for candidate parameters every
  recorded kick is replayed with the model's own stepping (``create_model(...).advance``, one call a
  sample) and the difference to the recorded response (from its kick to the quiet stretch before the
  next), weighted by the noise's deviation in the quiet stretch before the kick, is minimised; the same
  start (the parameter set's values), bounds and parameter scales as ours, best of 3 as ours; its 95 %
  intervals from its Jacobian at the solution, scaled by the reduced chi-square as ours are.
  ``--brush-max-nfev`` caps the delay model's peer. The peer is told each kick's size (ours is not).
- Models: rigid_caster / takacs2005_trolley (caster_length 0.06 m, lateral_damping 0.05 N s/m) and
  brush_sliding / beregi_table1 (contact_half_length 0.042 m, yaw_damping 0.05 N m s/rad, caster_length
  0.05 m given). Targets: ours under 30 s (ODE) and 3 min (delay model) on one core.

Run from the project venv, one thread per process: ``OPENBLAS_NUM_THREADS=1 python bench/bench_identify.py
[--quick] [--models NAME ...]``; writes bench/results/bench_identify.json.
"""

from __future__ import annotations

import argparse
import math
import os
import time
from dataclasses import dataclass

import numpy as np
from peer_compare import write_result
from scipy.optimize import least_squares
from scipy.stats import norm
from scipy.stats import t as student_t

from shimmy_ros.errors import ShimmyError
from shimmy_ros.identify import find_responses, identify, measure_responses
from shimmy_ros.identify.fit import _bounds  # the very bounds ours fits within, for the peer
from shimmy_ros.models import create_model

T0_NS = 1_700_000_000_000_000_000
QUIET_S = 0.5  # s of noise before each kick: the peer's noise estimate, the onset's context for ours
SNR_DB = 20.0


@dataclass(frozen=True)
class Case:
    """One model's identification: the truth, what is given, the runs."""

    model: str
    parameter_set: str
    truth: dict
    fixed: dict
    speeds: tuple  # m/s
    kicks: tuple  # rad/s of caster rate, one run per speed and kick
    duration_s: float
    sample_rate_hz: float
    seed: int


CASES = {
    # 2-8 m/s: stable straight rolling whose faster real root rings out within the first period;
    # 0.04-0.1 rad/s: 0.3-1.7 mrad responses; 2 mrad is linear to 1e-5 of its frequency (test_identify)
    "rigid_caster": Case(
        "rigid_caster", "takacs2005_trolley", {"caster_length": 0.06, "lateral_damping": 0.05}, {},
        (2.0, 3.0, 4.0, 6.0, 8.0), (0.04, 0.06, 0.08, 0.1), 2.5, 1000.0, 26,
    ),
    # 0.5-2 m/s: the stepping decays as its exact roots (at 0.05-0.15 m/s it does not, docs/identify.md);
    # 6-10 mrad/s: 0.3-0.5 mrad responses, no bristle slides; sampled at the model's 10 ms step
    "brush_sliding": Case(
        "brush_sliding", "beregi_table1", {"contact_half_length": 0.042, "yaw_damping": 0.05},
        {"caster_length": 0.05}, (0.5, 0.8, 1.2, 2.0), (0.006, 0.007, 0.008, 0.009, 0.01), 5.0, 100.0, 28,
    ),
}  # fmt: skip


@dataclass
class Record:
    """The strung record: angle samples and stamps, the speed series, each kick's stamp, size and noise."""

    stamps_ns: np.ndarray
    angle_rad: np.ndarray
    speed_stamps_ns: np.ndarray
    speed_m_s: np.ndarray
    kick_index: np.ndarray  # sample of each kick
    kick_rad_s: np.ndarray
    run_speed_m_s: np.ndarray
    noise_std_rad: np.ndarray  # what was added, for the report only (the peer measures its own)


def _steps_per_sample(model, sample_rate_hz: float) -> int:
    per_sample = int(round(1.0 / (sample_rate_hz * model.default_time_step)))
    assert abs(per_sample * model.default_time_step * sample_rate_hz - 1.0) < 1e-9
    return per_sample


def make_record(case: Case, speeds, kicks) -> Record:
    """Return the case's kicked runs, noisy, strung into one record (module docstring)."""
    run_speed = np.repeat(np.asarray(speeds, dtype=float), len(kicks))
    run_kick = np.tile(np.asarray(kicks, dtype=float), len(speeds))
    # all runs as one ensemble of the model's own stepping, as test/identify_data.py steps them
    m = create_model(case.model, case.parameter_set, {**case.truth, **case.fixed, "towing_speed": run_speed})
    dt = m.default_time_step
    per_sample = _steps_per_sample(m, case.sample_rate_hz)
    x = m.apply_yaw_rate_kick(m.initial_state(), run_kick)
    index = m.state_index("caster_angle")
    n = int(round(case.duration_s * case.sample_rate_hz))
    clean = np.empty((n, run_speed.size))
    for k in range(n):
        clean[k] = x[..., index]
        for _ in range(per_sample):
            x = m.step(x, dt)
    rng = np.random.default_rng(case.seed)
    noise = np.abs(clean).max(axis=0) / math.sqrt(2.0) / 10 ** (SNR_DB / 20.0)
    fs = case.sample_rate_hz
    quiet = int(round(QUIET_S * fs))
    pieces, kick_index, speed_t, speed_v = [], [], [], []
    start = 0
    for j, v in enumerate(run_speed):
        pieces.append(rng.normal(0.0, noise[j], quiet))
        pieces.append(clean[:, j] + rng.normal(0.0, noise[j], n))
        kick_index.append(start + quiet)
        times = np.arange(0.0, (quiet + n) / fs, 1.0 / 50.0)  # the speed at 50 Hz
        speed_t.append(start / fs + times)
        speed_v.append(np.full(times.size, v))
        start += quiet + n
    angle = np.concatenate(pieces)
    stamps = T0_NS + np.round(np.arange(angle.size) * 1e9 / fs).astype(np.int64)
    return Record(
        stamps,
        angle,
        T0_NS + np.round(np.concatenate(speed_t) * 1e9).astype(np.int64),
        np.concatenate(speed_v),
        np.array(kick_index),
        run_kick,
        run_speed,
        noise,
    )


def ours(case: Case, rec: Record, kicks_given: bool = True):
    """Find, measure and fit; return (identification, responses measured, wall time per stage [s]).

    ``kicks_given``: the kicks' stamps from the record (a bag with a kick topic), else detected from
    the samples by the monitor's onset rule (a bag without one).
    """
    t0 = time.perf_counter()
    responses = find_responses(
        rec.stamps_ns,
        rec.angle_rad,
        speed=(rec.speed_stamps_ns, rec.speed_m_s),
        kick_stamps_ns=rec.stamps_ns[rec.kick_index] if kicks_given else None,
        source="bench",
    )
    t1 = time.perf_counter()
    _, points = measure_responses(responses)
    t2 = time.perf_counter()
    fit = identify(case.model, case.parameter_set, case.fixed, points, list(case.truth))
    stages = {"find_s": t1 - t0, "measure_s": t2 - t1, "fit_s": time.perf_counter() - t2}
    return fit, len(points), stages


class Peer:
    """The time-domain fit: every kick replayed with the model's own stepping (module docstring)."""

    def __init__(self, case: Case, rec: Record):
        self.case = case
        self.names = list(case.truth)
        fs = case.sample_rate_hz
        quiet = int(round(QUIET_S * fs))
        ends = list(rec.kick_index[1:] - quiet) + [rec.angle_rad.size]
        # from each kick to the next one's quiet stretch: the whole response, whatever its length
        self.segments = [rec.angle_rad[k:e] for k, e in zip(rec.kick_index, ends, strict=True)]
        # the noise's deviation from the quiet stretch before each kick, as a recording shows it
        self.weights = [1.0 / np.std(rec.angle_rad[k - quiet : k], ddof=1) for k in rec.kick_index]
        self.speeds = rec.run_speed_m_s
        self.kicks = rec.kick_rad_s
        self.evaluations = 0
        self.simulated_s = 0.0

    def replay(self, params: dict, speed: float, kick: float, n: int) -> np.ndarray:
        """Return ``n`` samples of the caster angle after ``kick`` at ``speed``, the model's own stepping."""
        m = create_model(self.case.model, self.case.parameter_set, {**params, "towing_speed": speed})
        dt = m.default_time_step
        per_sample = _steps_per_sample(m, self.case.sample_rate_hz)
        index = m.state_index("caster_angle")
        x = m.apply_yaw_rate_kick(m.initial_state(), kick)
        out = np.empty(n)
        for k in range(n):
            out[k] = x[index]
            x = m.advance(x, dt, per_sample)
        return out

    def residual(self, values: np.ndarray) -> np.ndarray:
        """Return the weighted differences of every replayed response to its recorded samples."""
        self.evaluations += 1
        params = {**self.case.fixed, **dict(zip(self.names, map(float, values), strict=True))}
        parts = []
        for y, w, v, kick in zip(self.segments, self.weights, self.speeds, self.kicks, strict=True):
            parts.append((self.replay(params, float(v), float(kick), y.size) - y) * w)
            self.simulated_s += y.size / self.case.sample_rate_hz
        return np.concatenate(parts)

    def fit(self, max_nfev: int | None):
        """Run least_squares from ours' start within ours' bounds and scales; return (result, summary)."""
        base = create_model(self.case.model, self.case.parameter_set, self.case.fixed).params
        start = np.array([base[n] for n in self.names], dtype=float)
        lo, hi = _bounds(self.case.model, self.names, start)
        start = np.clip(start, lo, hi)
        scale = np.where(np.abs(start) > 0, np.abs(start), 1.0)
        res = least_squares(
            self.residual, start, bounds=(lo, hi), x_scale=scale, method="trf", max_nfev=max_nfev
        )
        J = res.jac
        m, p = J.shape
        dof = m - p
        chi2_red = float(np.sum(res.fun**2)) / dof
        cov = np.linalg.pinv(J.T @ J)
        scaled = chi2_red > 1.0
        if scaled:
            cov = cov * chi2_red
        quantile = float(student_t.ppf(0.975, dof)) if scaled else float(norm.ppf(0.975))
        stds = np.sqrt(np.maximum(np.diag(cov), 0.0))
        return res, {
            "values": dict(zip(self.names, map(float, res.x), strict=True)),
            "ci95": {
                n: [float(x - quantile * s), float(x + quantile * s)]
                for n, x, s in zip(self.names, res.x, stds, strict=True)
            },
            "chi2_reduced": chi2_red,
            "samples": int(m),
            "nfev": int(res.nfev),
            "njev": int(res.njev) if res.njev is not None else None,
            "residual_evaluations": self.evaluations,  # the Jacobian's finite differences included
            "capped": bool(res.status == 0),
            "status": int(res.status),
            "message": str(res.message),
            "max_nfev": max_nfev,
        }


def _accuracy(truth: dict, values: dict, ci95: dict) -> dict:
    return {
        name: {
            "truth": truth[name],
            "fitted": values[name],
            "relative_error": (values[name] - truth[name]) / truth[name],
            "ci95": list(ci95[name]),
            "ci95_half_width_relative": (ci95[name][1] - ci95[name][0]) / 2.0 / abs(values[name]),
            "truth_inside": bool(ci95[name][0] <= truth[name] <= ci95[name][1]),
        }
        for name in truth
    }


def _timed(fn):
    wall, cpu = time.perf_counter(), time.process_time()
    out = fn()
    return time.perf_counter() - wall, time.process_time() - cpu, out


def bench_case(case: Case, quick: bool, max_nfev: int | None, repeats: int) -> dict:
    """Identify one case both ways on the same record; the peer once, ours best of ``repeats``."""
    speeds = case.speeds[:2] if quick else case.speeds
    kicks = case.kicks[-2:] if quick else case.kicks  # the largest: found by the onset rule too
    rec = make_record(case, speeds, kicks)
    # Compiled stepping and root code are built (or loaded from numba's cache) once per process:
    # one untimed call of each first, so neither side times compiling; the first call's time is kept.
    first_s, _, _ = _timed(lambda: ours(case, rec))
    Peer(case, rec).replay({**case.truth, **case.fixed}, float(speeds[0]), float(kicks[0]), 10)

    runs = [_timed(lambda: ours(case, rec)) for _ in range(repeats)]
    best = min(runs, key=lambda r: r[0])
    wall, cpu, (fit, measured, stages) = best
    result = {
        "model": case.model,
        "parameter_set": case.parameter_set,
        "fixed": dict(case.fixed),
        "speeds_m_s": list(speeds),
        "kicks_rad_s": list(kicks),
        "responses": int(rec.kick_index.size),
        "duration_s": case.duration_s,
        "sample_rate_hz": case.sample_rate_hz,
        "snr_db": SNR_DB,
        "noise_std_rad": [float(rec.noise_std_rad.min()), float(rec.noise_std_rad.max())],
        "seed": case.seed,
    }
    values = fit.values()
    result["ours"] = {
        "what": "find_responses (kick stamps given) + measure_responses + identify (matched roots)",
        "wall_s": wall,
        "cpu_s": cpu,
        "stages_s": stages,
        "walls_s": [r[0] for r in runs],
        "first_call_s": first_s,
        "responses_measured": measured,
        "chi2_reduced": fit.chi2_reduced,
        "verdict": fit.verdict(),
        "notes": list(fit.notes),
        "accuracy": _accuracy(case.truth, values, {p.name: p.ci95 for p in fit.parameters}),
    }
    # The same chain on a record without kick stamps, at the default settings of `shimmy identify`:
    # the onset rule finds the kicks, but none whose response stays near the monitor's noise floor.
    try:
        d_wall, d_cpu, (d_fit, d_measured, d_stages) = _timed(lambda: ours(case, rec, kicks_given=False))
    except ShimmyError as exc:
        result["ours_kicks_detected"] = {"responses_measured": 0, "error": str(exc)}
    else:
        result["ours_kicks_detected"] = {
            "wall_s": d_wall,
            "cpu_s": d_cpu,
            "stages_s": d_stages,
            "responses_measured": d_measured,
            "chi2_reduced": d_fit.chi2_reduced,
            "verdict": d_fit.verdict(),
            "accuracy": _accuracy(case.truth, d_fit.values(), {p.name: p.ci95 for p in d_fit.parameters}),
        }
    # best of as many repeats as ours (the fit is deterministic: every repeat ends at the same point)
    peers = []
    for _ in range(repeats):
        peer = Peer(case, rec)
        peers.append((*_timed(lambda peer=peer: peer.fit(max_nfev)), peer))
    peer_wall, peer_cpu, (_, summary), peer = min(peers, key=lambda r: r[0])
    summary["walls_s"] = [r[0] for r in peers]
    summary["accuracy"] = _accuracy(case.truth, summary["values"], summary["ci95"])
    summary["wall_s"] = peer_wall
    summary["cpu_s"] = peer_cpu
    summary["wall_s_per_residual_evaluation"] = peer_wall / peer.evaluations
    summary["what"] = (
        "scipy.optimize.least_squares (trf, 2-point Jacobian) on the samples, each kick replayed with "
        "create_model(...).advance one sample a call, weighted by the quiet stretch's noise"
    )
    result["peer"] = summary
    result["ratio_peer_wall_over_ours"] = peer_wall / wall
    result["ratio_peer_cpu_over_ours"] = peer_cpu / cpu  # less moved by other jobs on a shared machine
    target = 30.0 if case.model == "rigid_caster" else 180.0
    result["target_ours_s"] = target
    result["target_met"] = bool(wall < target)
    return result


def _row(name: str, r: dict) -> str:
    def acc(side: dict) -> str:
        return ", ".join(
            f"{k} {a['fitted']:.5g} ({a['relative_error']:+.2%}, +-{a['ci95_half_width_relative']:.2%})"
            for k, a in side["accuracy"].items()
        )

    capped = " (capped)" if r["peer"]["capped"] else ""
    detected = r["ours_kicks_detected"]
    found = f"{detected['wall_s']:.2f} s [{acc(detected)}]" if "accuracy" in detected else detected["error"]
    return (
        f"{name}: ours {r['ours']['wall_s']:.2f} s [{acc(r['ours'])}]\n"
        f"  ours, kicks detected: {detected['responses_measured']} responses, {found}\n"
        f"  peer {r['peer']['wall_s']:.1f} s{capped}, {r['peer']['residual_evaluations']} evaluations "
        f"[{acc(r['peer'])}]\n  ratio peer / ours {r['ratio_peer_wall_over_ours']:.1f}"
    )


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument(
        "--quick", action="store_true", help="2 speeds x the 2 largest kicks, peer capped at 3, ours once"
    )
    parser.add_argument("--models", nargs="+", choices=list(CASES), help="these models only")
    parser.add_argument(
        "--brush-max-nfev", type=int, default=None, help="cap the delay model's peer at this many steps"
    )
    args = parser.parse_args()
    result = {
        "cpu_count": os.cpu_count(),
        "threads": {k: os.environ.get(k) for k in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS")},
        "load_average_start": list(os.getloadavg()),
        "quick": args.quick,
        "cases": {},
    }
    for name in args.models or list(CASES):
        cap = args.brush_max_nfev if name == "brush_sliding" else None
        if args.quick:
            cap = 3
        r = bench_case(CASES[name], args.quick, cap, 1 if args.quick else 3)
        result["cases"][name] = r
        print(_row(name, r), flush=True)
    result["load_average_end"] = list(os.getloadavg())
    print("load average", result["load_average_start"][0], "->", result["load_average_end"][0])
    print(write_result("bench_identify", result).name)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
