"""The closed loop of the active damper: its plant, matrix, characteristic function and certain roots.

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
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from shimmy_ros.errors import ParameterError
from shimmy_ros.models.base import Model
from shimmy_ros.numerics.delay_roots import chebyshev_differentiation_matrix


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


# The loop delay is short against the patch's 2a/V: 8 nodes resolve |lambda| < 4 / tau_c.
DELAY_NODES = 8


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
