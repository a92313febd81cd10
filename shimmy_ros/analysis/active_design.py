"""Active king-pin damper design: PD gains over speed that place the closed loop's rightmost root.

Closed loop
-----------
The damper law T(t) = -k_p psi(t - tau_c) - k_d psi'(t - tau_c) acts on the model's linearisation
about straight rolling, x' = A x + b T, with tau_c the loop's own latency (the damper answers each
published state, so one publish period: conservative against the half period a zero-order hold
alone costs, and it covers the message latency of the graph). The linearisation is each model's own:

- delayed tyre and brush tyre (``collocation_matrix``): the linearised transport PDE of the contact
  patch on a Chebyshev grid, i.e. the tyre's distributed delay 2a/V in its discretised state; the
  brush tyre's is that of its sticking (linear) brush, as sliding enters at second order only
  (beregi2019brush, section 4.3). Exact characteristic function
  D_cl(lambda) = D(lambda) + (k_p + k_d lambda) e^(-lambda tau_c), D = J_A times beregi2019brush,
  eq. (52) with the model's own yaw damping b_t;
- smooth ODE models (``linear_matrix`` or the numerical ``jacobian``, e.g. takacs2005thesis, ch. 4,
  eq. (128)): D_cl(lambda) = det(lambda I - A + b K e^(-lambda tau_c)), K = (k_p, k_d) on (psi, psi').

The input delay is one more transport equation, w_t = w_theta on theta in [-tau_c, 0] with
w(0, t) = K x(t) and T = -w(-tau_c, t), collocated on Chebyshev nodes: the pseudospectral
discretisation of the infinitesimal generator (D. Breda, S. Maset, R. Vermiglio, "Pseudospectral
differencing methods for characteristic roots of delay differential equations", SIAM J. Sci.
Comput. 27(2), 2005, pp. 482-495), the method :mod:`shimmy_ros.numerics.delay_roots` already uses
for the tyre's delay. A collocation resolves only roots with |lambda| delay < n / 2, and feedback
(stiffness k_p above all) can destabilise a mode far up the tyre's chain of roots, so the
resolution is chosen from a bound Omega on |lambda| of every root right of -sigma (Rouche's theorem
for the tyre's D_cl, Bauer-Fike for ODE models; :func:`_root_radius`), and every eigenvalue in that
disc is refined by Newton on the exact D_cl: a root found this way is certain, not just converged.

Design
------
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
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import yaml

from shimmy_ros.errors import ParameterError
from shimmy_ros.models.base import Model
from shimmy_ros.numerics.delay_roots import chebyshev_differentiation_matrix

__all__ = [
    "GainTable",
    "closed_loop_matrix",
    "closed_loop_roots",
    "design_gains",
    "linear_plant",
]

_GOLDEN = (math.sqrt(5.0) - 1.0) / 2.0


@dataclass(frozen=True)
class GainTable:
    """PD gains of the active damper over towing speed, with their provenance.

    Linearly interpolated in |speed|, held constant beyond the table's ends (like
    :class:`~shimmy_ros.control.damper.TableSchedule`).
    """

    speeds: tuple[float, ...]  # m/s, strictly increasing
    angle_gains: tuple[float, ...]  # N m/rad
    rate_gains: tuple[float, ...]  # N m s/rad
    provenance: dict = field(default_factory=dict)

    def __post_init__(self):
        """Check the table is usable (ParameterError naming what is wrong)."""
        s, kp, kd = (np.asarray(v, dtype=float) for v in (self.speeds, self.angle_gains, self.rate_gains))
        if s.ndim != 1 or s.size < 1 or s.size != kp.size or s.size != kd.size:
            raise ParameterError("a gain table needs equally long, non-empty speed and gain lists")
        if not (np.all(np.isfinite(s)) and np.all(np.isfinite(kp)) and np.all(np.isfinite(kd))):
            raise ParameterError("gain table speeds and gains must be finite")
        if np.any(np.diff(s) <= 0):
            raise ParameterError("gain table speeds must be strictly increasing")
        if np.any(kd < 0):
            raise ParameterError("gain table rate gains must be >= 0 N m s/rad")

    def gains_at(self, speed: float) -> tuple[float, float]:
        """Return (angle gain [N m/rad], rate gain [N m s/rad]) at ``speed`` [m/s]."""
        v = abs(float(speed))
        return (
            float(np.interp(v, self.speeds, self.angle_gains)),
            float(np.interp(v, self.speeds, self.rate_gains)),
        )

    def to_yaml(self, path: str | Path) -> None:
        """Write the table and its provenance to ``path``."""
        data = {
            "provenance": self.provenance,
            "speeds": [float(v) for v in self.speeds],
            "angle_gains": [float(k) for k in self.angle_gains],
            "rate_gains": [float(k) for k in self.rate_gains],
        }
        Path(path).write_text(yaml.safe_dump(data, sort_keys=False))

    @classmethod
    def from_yaml(cls, path: str | Path) -> GainTable:
        """Read a table written by :meth:`to_yaml` (ParameterError if it is not one)."""
        try:
            data = yaml.safe_load(Path(path).read_text())
            return cls(
                tuple(float(v) for v in data["speeds"]),
                tuple(float(k) for k in data["angle_gains"]),
                tuple(float(k) for k in data["rate_gains"]),
                dict(data.get("provenance") or {}),
            )
        except (OSError, yaml.YAMLError, KeyError, TypeError, ValueError) as exc:
            if isinstance(exc, ParameterError):
                raise
            raise ParameterError(f"{path} is not a gain table: {exc}") from exc


# ----------------------------------------------------------------- the plant
@dataclass(frozen=True)
class _Plant:
    """A model's linearisation about straight rolling with the king-pin torque as input.

    ``delay_family``: the matrix comes from ``collocation_matrix(n)`` and D(lambda) is the model's
    ``characteristic_function``; otherwise one fixed matrix ``a``.
    """

    model: Model
    delay_family: bool
    a: np.ndarray | None  # ODE models: A
    b: np.ndarray | None  # ODE models: dx'/dT
    inv_inertia: float  # delay family: 1/J_A
    patch_delay_s: float  # delay family: 2a/V, else 0
    n_start: int

    def matrices(self, n: int) -> tuple[np.ndarray, np.ndarray]:
        """Return (A, b) at patch resolution ``n`` (ignored by ODE models)."""
        if not self.delay_family:
            return self.a, self.b
        a = self.model.collocation_matrix(n)
        b = np.zeros(a.shape[0])
        b[1] = self.inv_inertia
        return a, b


def linear_plant(model: Model) -> _Plant:
    """Return the linearisation of ``model`` (one parameter point) about straight rolling.

    Refused (ParameterError) for an ensemble and for a model without caster angle and rate as its
    first two states (the damper law needs both).
    """
    if model.ensemble_shape != ():
        raise ParameterError("the active-damper design needs a single parameter point, not an ensemble")
    names = model.state_names()
    if names[:2] != ["caster_angle", "caster_rate"]:
        raise ParameterError(
            f"model '{model.name}' has no caster angle and rate as its first states (it has "
            f"{', '.join(names)}): the damper law T = -k_p psi - k_d psi' does not apply"
        )
    if hasattr(model, "collocation_matrix") and hasattr(model, "characteristic_function"):
        p = model.p
        a = float(p["contact_half_length"])
        v = float(p["towing_speed"])
        ja = float(model.yaw_inertia_value())
        g0 = 2 * a**3 / 3 + 2 * a * float(p["caster_length"]) ** 2
        phase = 2 * a * math.sqrt(float(p["tyre_stiffness"]) * g0 / ja) / v
        return _Plant(model, True, None, None, 1.0 / ja, 2 * a / v, max(12, int(0.6 * phase)))
    x0 = model.initial_state()
    try:
        a = model.linear_matrix() if hasattr(model, "linear_matrix") else model.jacobian()
        # rhs is affine in the torque: the difference is the input vector exactly.
        b = np.asarray(model.rhs(x0, 1.0) - model.rhs(x0, 0.0), dtype=float)
    except NotImplementedError as exc:
        raise ParameterError(f"model '{model.name}' has no smooth linearisation to design on: {exc}") from exc
    a = np.asarray(a, dtype=float)
    if a.shape != (x0.size, x0.size):
        raise ParameterError(f"model '{model.name}': its linear matrix does not act on its whole state")
    return _Plant(model, False, a, b, 0.0, 0.0, 8)


def _gain_row(size: int, angle_gain: float, rate_gain: float) -> np.ndarray:
    k = np.zeros(size)
    k[0], k[1] = angle_gain, rate_gain
    return k


def closed_loop_matrix(
    a: np.ndarray, b: np.ndarray, angle_gain: float, rate_gain: float, loop_delay_s: float, nodes: int
) -> np.ndarray:
    """Return the closed loop's matrix: x' = A x + b T, T = -K x(t - tau_c) with a collocated delay line.

    States (x, w_1..w_N): w_j is K x at theta_j = tau_c (cos(j pi / N) - 1) / 2 of the Chebyshev
    delay line (w_0 = K x is algebraic), so T = -w_N. Without delay (tau_c = 0): A - b K.
    """
    n = a.shape[0]
    k = _gain_row(n, angle_gain, rate_gain)
    if loop_delay_s <= 0:
        return a - np.outer(b, k)
    d = chebyshev_differentiation_matrix(nodes) * (2.0 / loop_delay_s)  # x in [-1, 1] -> theta
    m = np.zeros((n + nodes, n + nodes))
    m[:n, :n] = a
    m[:n, n + nodes - 1] = -b
    m[n:, :n] = np.outer(d[1:, 0], k)
    m[n:, n:] = d[1:, 1:]
    return m


def _delay_nodes(n: int) -> int:
    # The loop delay is short against the patch's 2a/V: 8 nodes resolve |lambda| < 4 / tau_c.
    return 8


def _char_fn(plant: _Plant, angle_gain: float, rate_gain: float, loop_delay_s: float):
    """Return D_cl(lambda) of the closed loop (exact, for Newton refinement)."""
    if plant.delay_family:
        open_loop = plant.model.characteristic_function

        def fn(lam):
            lam = np.asarray(lam, dtype=complex)
            return open_loop(lam) + (angle_gain + rate_gain * lam) * np.exp(-lam * loop_delay_s)

        return fn
    a, b = plant.a, plant.b
    bk = np.outer(b, _gain_row(a.shape[0], angle_gain, rate_gain))
    eye = np.eye(a.shape[0])

    def fn(lam):
        lam = np.asarray(lam, dtype=complex)
        with np.errstate(over="ignore", invalid="ignore"):
            delayed = np.exp(-lam * loop_delay_s)[..., None, None]
            return np.linalg.det(lam[..., None, None] * eye - a + bk * delayed)

    return fn


def _root_radius(plant: _Plant, kp: float, kd: float, tau: float, sigma: float) -> float:
    """Return Omega [1/s]: every closed-loop root with Re(lambda) >= -sigma has |lambda| < Omega.

    Delay family (Rouche): on Re(lambda) >= -sigma, |e^(-lambda tau_c)| <= e^(sigma tau_c) and the
    patch integral G(lambda) = int (l - x) Q(x) dx obeys |G| <= G_0 + |C| e^(2 a sigma / V) int |l - x| dx,
    so D_cl = J_A lambda^2 + R(lambda) with |R| <= B |lambda| + C_0 has no root where
    J_A |lambda|^2 > B |lambda| + C_0. ODE models (Bauer-Fike): a root is an eigenvalue of
    A - b K e^(-lambda tau_c), within |V^-1 b| |K V| e^(sigma tau_c) of an eigenvalue of A = V diag V^-1.
    """
    delayed = math.exp(sigma * tau)
    if not plant.delay_family:
        a, b = plant.a, plant.b
        lam, vec = np.linalg.eig(a)
        k = _gain_row(a.shape[0], kp, kd)
        spread = np.linalg.norm(np.linalg.solve(vec, b)) * np.linalg.norm(k @ vec)
        return float(np.max(np.abs(lam)) + spread * delayed) * 1.001 + 1.0
    p = plant.model.p
    a, l, v = float(p["contact_half_length"]), float(p["caster_length"]), float(p["towing_speed"])
    k, cd, bt = float(p["tyre_stiffness"]), float(p["tyre_damping"]), float(p["yaw_damping"])
    relax = float(plant.model._sigma())
    if relax > 0:
        if v <= relax * sigma:
            return math.inf  # C(lambda) has its pole in the half-plane: no bound
        c = v * abs(relax - l + a) / (v - relax * sigma)
    else:
        c = abs(a - l)
    l1 = 2 * a * abs(l) if abs(l) >= a else a * a + l * l
    g = 2 * a**3 / 3 + 2 * a * l * l + c * math.exp(2 * a * sigma / v) * l1
    ja = 1.0 / plant.inv_inertia
    big_b = abs(bt) + cd * g + abs(kd) * delayed
    big_c = k * g + abs(kp) * delayed
    return (big_b + math.sqrt(big_b * big_b + 4 * ja * big_c)) / (2 * ja) * 1.001 + 1.0


def _certified_roots(
    plant: _Plant, kp: float, kd: float, tau: float, sigma: float, count: int
) -> tuple[np.ndarray, bool]:
    """Return the ``count`` rightmost closed-loop roots, and whether every root right of -sigma is among them.

    The collocation resolves the disc |lambda| < Omega of :func:`_root_radius` with 20 % to spare
    (|lambda| delay < n / 2 for n nodes over a delay), so it holds every root with Re >= -sigma;
    each eigenvalue in the disc is refined by Newton on the exact D_cl. Certain means every such
    eigenvalue right of -sigma converged to a root (else the resolution is doubled, up to 1024).
    """
    from shimmy_ros.numerics.delay_roots import newton_refine, sort_rightmost_last_axis

    omega = _root_radius(plant, kp, kd, tau, sigma)
    char = _char_fn(plant, kp, kd, tau)
    if plant.delay_family:
        n = max(16, math.ceil(2.4 * omega * plant.patch_delay_s)) if math.isfinite(omega) else 1024
    else:
        n = 0
    nodes = max(8, math.ceil(2.4 * omega * tau)) if tau > 0 and math.isfinite(omega) else 8
    for _ in range(4):
        n, nodes = min(n, 1024), min(nodes, 1024)
        a, b = plant.matrices(n)
        ev = np.linalg.eigvals(closed_loop_matrix(a, b, kp, kd, tau, nodes))
        limits = [omega if math.isfinite(omega) else math.inf]
        if plant.delay_family:
            limits.append(0.5 * n / plant.patch_delay_s)
        if tau > 0:
            limits.append(0.5 * nodes / tau)
        radius = min(limits)
        inside = sort_rightmost_last_axis(ev[np.isfinite(ev) & (np.abs(ev) < radius)])
        band = inside[: max(count + 2, int(np.sum(inside.real >= -sigma)))]
        if tau <= 0 and not plant.delay_family:
            roots, ok = band, np.ones(band.shape, dtype=bool)
        else:
            roots, ok = newton_refine(char, band)
        certain = bool(np.all(ok | (band.real < -sigma))) and radius >= omega
        if certain or (n >= 1024 and nodes >= 1024):
            break
        n, nodes = 2 * n, (2 * nodes if tau > 0 else nodes)
    found = np.unique(np.round(roots[ok], 9))
    out = np.full(count, np.nan + 0j)
    found = sort_rightmost_last_axis(found)[:count]
    out[: found.size] = found
    return out, certain


def closed_loop_roots(
    model: Model,
    angle_gain: float,
    rate_gain: float,
    loop_delay_s: float = 0.0,
    count: int = 6,
    decay_1_s: float = 0.0,
) -> np.ndarray:
    """Return the closed loop's rightmost roots [1/s], rightmost first (NaN where fewer lie near).

    ``angle_gain`` k_p [N m/rad], ``rate_gain`` k_d [N m s/rad], ``loop_delay_s`` tau_c [s]; the
    model's own ``yaw_damping`` stays in its linearisation (the damper adds to it). Every root with
    Re(lambda) >= -``decay_1_s`` is among them (a bound on where such roots lie sets the resolution;
    module docstring); ParameterError when that cannot be made certain at the highest resolution.
    """
    roots, certain = _certified_roots(
        linear_plant(model), angle_gain, rate_gain, loop_delay_s, decay_1_s, count
    )
    if not certain:
        raise ParameterError(
            f"{model.name}: the closed loop's roots right of {-decay_1_s} 1/s could not be resolved with "
            "certainty (gains too large for the patch resolution)"
        )
    return roots


def _closed_loop_roots(plant: _Plant, kp: float, kd: float, tau: float, count: int, sigma: float = 0.0):
    return _certified_roots(plant, kp, kd, tau, sigma, count)[0]


# ----------------------------------------------------------------- the fast search
class _FastLoop:
    """Rightmost real part of the closed loop at one resolution: M0 + k_p Mp + k_d Md, eigenvalues only."""

    def __init__(self, plant: _Plant, tau: float, n: int):
        a, b = plant.matrices(n)
        nodes = _delay_nodes(n) if plant.delay_family else n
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
