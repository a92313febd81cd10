"""Gain placement: the least PD gains per speed that put the closed loop's rightmost root at a target.

Per speed the gains with the least norm ||(k_p, omega_0 k_d)|| (the torque amplitude per radian of
a harmonic caster motion at omega_0, the frequency of the open loop's rightmost oscillatory root,
so both gains count in N m/rad) are searched with k_p, k_d >= 0 such that the rightmost root has
real part <= -target_decay: along rays of fixed direction in the (k_p, omega_0 k_d) quadrant the
least sufficient radius is bracketed on a logarithmic grid and bisected; the best of a grid of
directions is refined by golden-section search over the direction. The search evaluates the
eigenvalues of the closed-loop matrix at one resolution (affine in the gains, so each evaluation is
one eigenvalue problem); the chosen gains are then verified with the converged, Newton-refined roots.
Like damping (see :func:`~shimmy_ros.analysis.damping_schedule.minimal_damping`) the gains are not
monotone in their effect, so where no gain up to ``max_gain_norm`` reaches the target the speed is
refused or, with ``strict=False``, flagged with the best decay found.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from shimmy_ros.analysis.active_design.closed_loop import (
    DELAY_NODES,
    _certified_roots,
    _Plant,
    closed_loop_matrix,
    linear_plant,
)
from shimmy_ros.analysis.active_design.tables import GainTable
from shimmy_ros.errors import ParameterError
from shimmy_ros.models.base import Model

_GOLDEN = (math.sqrt(5.0) - 1.0) / 2.0


class _FastLoop:
    """Rightmost real part of the closed loop at one resolution: M0 + k_p Mp + k_d Md, eigenvalues only."""

    def __init__(self, plant: _Plant, tau: float, n: int):
        a, b = plant.matrices(n)
        nodes = DELAY_NODES if plant.delay_family else n
        self.m0 = closed_loop_matrix(a, b, 0.0, 0.0, tau, nodes)
        self.mp = closed_loop_matrix(a, b, 1.0, 0.0, tau, nodes) - self.m0
        self.md = closed_loop_matrix(a, b, 0.0, 1.0, tau, nodes) - self.m0
        # Eigenvalues a collocation resolves (|lambda| delay < n/2); spurious ones lie beyond.
        limits = [math.inf]
        if plant.delay_family:
            limits.append(0.5 * n / plant.patch_delay_s)
        if tau > 0:
            limits.append(0.5 * nodes / tau)
        self.radius = min(limits)
        self.evaluations = 0
        self.open_loop = self.rightmost(0.0, 0.0)

    def rightmost(self, kp: float, kd: float) -> float:
        """Return max Re(lambda) [1/s] of the resolved eigenvalues at gains (k_p, k_d)."""
        self.evaluations += 1
        ev = np.linalg.eigvals(self.m0 + kp * self.mp + kd * self.md)
        ev = ev[np.isfinite(ev) & (np.abs(ev) < self.radius)]
        return float(np.max(ev.real)) if ev.size else math.inf


def _open_loop_frequency(roots: np.ndarray) -> float:
    """Return omega_0 [rad/s]: |Im| of the rightmost oscillatory root (else |lambda_1|, else 1)."""
    finite = roots[np.isfinite(roots)]
    for r in finite:
        if abs(r.imag) > 1e-9 * max(1.0, abs(r)):
            return float(abs(r.imag))
    return float(abs(finite[0])) if finite.size and abs(finite[0]) > 0 else 1.0


def _crossing(alpha, lo: float, f_lo: float, hi: float, f_hi: float, rtol: float = 1e-4) -> float:
    """Return r in (lo, hi] with alpha(r) <= 0 (Illinois regula falsi; f_lo > 0 >= f_hi)."""
    side = 0
    for _ in range(40):
        if hi - lo <= rtol * hi:
            break
        r = (lo * f_hi - hi * f_lo) / (f_hi - f_lo)
        if not lo < r < hi:
            r = 0.5 * (lo + hi)
        f = alpha(r)
        if f <= 0:
            hi, f_hi = r, f
            if side == -1:
                f_lo *= 0.5
            side = -1
        else:
            lo, f_lo = r, f
            if side == 1:
                f_hi *= 0.5
            side = 1
    return hi


def _ray(loop: _FastLoop, omega0: float, theta: float, goal: float, radii: np.ndarray, bound: float):
    """Return (least radius reaching ``goal``, best (radius, rightmost) seen) along direction ``theta``.

    The radius is inf where no grid radius up to ``bound`` reaches it (a ray beyond the best one
    found so far need not be followed to the end).
    """
    c, s = math.cos(theta), math.sin(theta) / omega0

    def alpha(r):
        return loop.rightmost(r * c, r * s) - goal

    best = (0.0, math.inf)
    previous, f_previous = 0.0, loop.open_loop - goal
    for r in radii:
        if r > bound:
            break
        f = alpha(r)
        if f + goal < best[1]:
            best = (r, f + goal)
        if f <= 0:
            return _crossing(alpha, previous, f_previous, r, f), best
        previous, f_previous = r, f
    return math.inf, best


def _search(loop: _FastLoop, omega0: float, goal: float, max_norm: float, directions: int):
    """Return (radius, direction, reached) of the least-norm gains reaching ``goal`` on ``loop``.

    Unreached, the radius and direction are those of the smallest rightmost real part seen.
    """
    radii = np.geomspace(max_norm * 1e-6, max_norm, 19)
    thetas = np.linspace(0.0, 0.5 * math.pi, directions)
    best_r, best_th = math.inf, 0.0
    found = []
    for th in thetas:
        r, seen = _ray(loop, omega0, th, goal, radii, math.inf if math.isinf(best_r) else 2.0 * best_r)
        found.append((r, seen, th))
        if r < best_r:
            best_r, best_th = r, th
    if math.isinf(best_r):
        (r, _), th = min(((f[1], f[2]) for f in found), key=lambda e: e[0][1])
        return r, th, False
    i = int(np.argmin([f[0] for f in found]))
    lo, hi = thetas[max(i - 1, 0)], thetas[min(i + 1, directions - 1)]

    def ray(th):
        return _ray(loop, omega0, th, goal, radii, 2.0 * best_r)[0]

    a, b = hi - _GOLDEN * (hi - lo), lo + _GOLDEN * (hi - lo)
    ra, rb = ray(a), ray(b)
    for _ in range(8):
        for r, th in ((ra, a), (rb, b)):
            if r < best_r:
                best_r, best_th = r, th
        if ra <= rb:
            hi, b, rb = b, a, ra
            a = hi - _GOLDEN * (hi - lo)
            ra = ray(a)
        else:
            lo, a, ra = a, b, rb
            b = lo + _GOLDEN * (hi - lo)
            rb = ray(b)
    for r, th in ((ra, a), (rb, b)):
        if r < best_r:
            best_r, best_th = r, th
    return best_r, best_th, True


def _verified(plant: _Plant, kp: float, kd: float, tau: float, target: float) -> float:
    """Return the certain rightmost real part [1/s] of the closed loop (inf where not certain)."""
    roots, certain = _certified_roots(plant, kp, kd, tau, target, 6)
    if not certain:
        return math.inf
    real = roots.real[np.isfinite(roots.real)]
    return float(real.max()) if real.size else -math.inf


def _design_one(plant: _Plant, target: float, tau: float, max_norm: float | None, directions: int) -> dict:
    """Return the least-norm gains at one parameter point, verified on the certain roots."""
    open_roots, _ = _certified_roots(plant, 0.0, 0.0, tau, target, 6)
    open_real = _verified(plant, 0.0, 0.0, tau, target)
    omega0 = _open_loop_frequency(open_roots)
    result = {"open_loop_rightmost_real_1_s": open_real, "frequency_rad_s": omega0}
    goal = -target
    tol = 1e-6 * max(1.0, target)
    if open_real <= goal:
        return result | {
            "angle_gain": 0.0,
            "rate_gain": 0.0,
            "rightmost_real_1_s": open_real,
            "reached": True,
        }
    inertia = 1.0 / plant.inv_inertia if plant.delay_family else 1.0 / abs(plant.b[1])
    if max_norm is None:
        # a rate gain of 100 J omega_0: two orders beyond critical damping of the open-loop mode
        max_norm = 100.0 * inertia * max(omega0, target) ** 2
    # Fast-path resolution: the patch resolves |lambda| < n / (2 * 2a/V); ask for 1.5 omega_0 at least.
    n = 16
    if plant.delay_family:
        n = max(16, plant.n_start, int(3 * max(omega0, target) * plant.patch_delay_s) + 1)
        n = 1 << (n - 1).bit_length()
    for _ in range(3):
        loop = _FastLoop(plant, tau, n)
        # aim a hair beyond the goal: the fast path's roots are converged to about 1e-5 only
        r, th, reached = _search(loop, omega0, goal - 1e-3 * max(1.0, target), max_norm, directions)
        # Verify on the certain roots; a hair more gain covers the fast path's resolution error.
        for factor in (1.0, 1.01, 1.03) if reached else (1.0,):
            kp, kd = r * factor * math.cos(th), r * factor * math.sin(th) / omega0
            verified = _verified(plant, kp, kd, tau, target)
            if verified <= goal + tol:
                break
        if verified <= goal + tol or not reached or not plant.delay_family or n >= 512:
            break
        n *= 2  # a root the fast path did not resolve: search again at twice the resolution
    return result | {
        "angle_gain": kp,
        "rate_gain": kd,
        "rightmost_real_1_s": verified,
        "reached": bool(verified <= goal + tol),
        "resolution": n,
    }


def design_gains(
    model: Model,
    speeds: Sequence[float],
    target_decay_1_s: float,
    loop_delay_s: float = 0.002,
    max_gain_norm: float | None = None,
    directions: int = 9,
    strict: bool = True,
    provenance: dict | None = None,
) -> GainTable:
    """Return PD gains over ``speeds`` [m/s] putting the closed loop's rightmost root at <= -target_decay.

    ``loop_delay_s`` is the loop's latency tau_c (one publish period: 2 ms at the graph's 500 Hz);
    ``max_gain_norm`` [N m/rad] bounds the search (default 100 J omega_0^2, J the yaw inertia);
    ``directions`` is the number of gain directions tried before the golden-section refinement.
    Where no gains reach the target: ParameterError naming the speeds and the best decay found, or,
    with ``strict=False``, the best gains found, listed under ``unreached_speeds`` in the provenance.
    The model's own ``yaw_damping`` stays in the plant: the gains are the damper's, on top of it.
    """
    if not (math.isfinite(target_decay_1_s) and target_decay_1_s >= 0):
        raise ParameterError(f"target decay rate must be a finite number >= 0 1/s, got {target_decay_1_s}")
    if not (math.isfinite(loop_delay_s) and loop_delay_s >= 0):
        raise ParameterError(f"loop delay must be a finite number >= 0 s, got {loop_delay_s}")
    if max_gain_norm is not None and not (math.isfinite(max_gain_norm) and max_gain_norm > 0):
        raise ParameterError(f"max_gain_norm must be a finite number > 0 N m/rad, got {max_gain_norm}")
    if directions < 3:
        raise ParameterError(f"directions must be >= 3, got {directions}")
    linear_plant(model)  # refuses a model the law does not apply to, before any speed
    speeds = [float(v) for v in speeds]
    if not speeds or any(not (math.isfinite(v) and v > 0) for v in speeds):
        raise ParameterError(f"speeds must be finite and > 0 m/s, got {speeds}")
    rows = []
    for v in speeds:
        plant = linear_plant(model.with_params(towing_speed=v))
        rows.append(_design_one(plant, target_decay_1_s, loop_delay_s, max_gain_norm, directions))
    unreached = [v for v, row in zip(speeds, rows, strict=True) if not row["reached"]]
    if unreached and strict:
        best = {
            v: round(-row["rightmost_real_1_s"], 6)
            for v, row in zip(speeds, rows, strict=True)
            if not row["reached"]
        }
        raise ParameterError(
            f"no PD gains up to the search bound give a decay rate of {target_decay_1_s} 1/s at the speeds "
            f"{unreached} m/s (best decay rates found [1/s]: {best})"
        )
    info = {
        "model": model.name,
        "method": (
            "least ||(k_p, omega_0 k_d)|| with k_p, k_d >= 0 and max Re(lambda) <= -target_decay of the "
            "closed loop T = -k_p psi(t - tau_c) - k_d psi'(t - tau_c) on the model's linearisation "
            "(delay lines by Chebyshev collocation, Breda, Maset and Vermiglio 2005; Newton on D_cl)"
        ),
        "target_decay_1_s": float(target_decay_1_s),
        "loop_delay_s": float(loop_delay_s),
        "own_yaw_damping": float(model.p["yaw_damping"]) if "yaw_damping" in model.p else 0.0,
        "rightmost_real_1_s": [row["rightmost_real_1_s"] for row in rows],
        "open_loop_rightmost_real_1_s": [row["open_loop_rightmost_real_1_s"] for row in rows],
        "frequency_rad_s": [row["frequency_rad_s"] for row in rows],
        "unreached_speeds": unreached,
        **(provenance or {}),
    }
    return GainTable(
        tuple(speeds),
        tuple(float(row["angle_gain"]) for row in rows),
        tuple(float(row["rate_gain"]) for row in rows),
        info,
    )
