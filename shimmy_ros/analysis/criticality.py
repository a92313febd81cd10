"""Criticality of Hopf points of straight rolling: first Lyapunov coefficient or non-smooth normal form.

Smooth ODE models (``Model.hopf_criticality == "lyapunov"``): the first Lyapunov coefficient l1 of the
equilibrium x = 0 at a pair of roots +-i omega, by Kuznetsov's invariant formula (Elements of Applied
Bifurcation Theory, 3rd ed., eq. (5.39)) with the multilinear forms B, C of the model's own right-hand
side taken by central differences. l1 < 0: supercritical (a small stable cycle is born); l1 > 0:
subcritical (an unstable cycle surrounds stable rolling: bistability). For the rigid caster the thesis
finds delta > 0, subcritical (takacs2005thesis, ch. 4, eqs (103)-(108)).

Brush tyre with partial sliding (``"nonsmooth_normal_form"``): the non-smooth second-order coefficient
delta of beregi2019brush, eqs (99)-(102) (:func:`shimmy_ros.analysis.hopf_boundaries.normal_form`),
same sign convention. Models with neither report "unknown".
"""

from __future__ import annotations

import math

import numpy as np

from shimmy_ros.analysis.hopf_boundaries import normal_form_at
from shimmy_ros.models import Model

__all__ = ["CriticalityResult", "criticality", "first_lyapunov_coefficient", "hopf_cycle_amplitudes"]

# Step of the finite differences for B and C: the rounding error of C grows as eps/h^3 and the
# truncation error as h^2, so h ~ eps^(1/5) ~ 1e-3 balances them for states of order 1.
_STEP = 1e-3


def _bilinear(f, u: np.ndarray, v: np.ndarray, h: float) -> np.ndarray:
    """Return B(u, v) = d^2 f(0)[u, v] for real directions (central differences)."""
    return (f(h * (u + v)) - f(h * (u - v)) - f(h * (v - u)) + f(-h * (u + v))) / (4 * h * h)


def _trilinear(f, u: np.ndarray, v: np.ndarray, w: np.ndarray, h: float) -> np.ndarray:
    """Return C(u, v, w) = d^3 f(0)[u, v, w] for real directions (central differences)."""
    total = 0.0
    for su in (1, -1):
        for sv in (1, -1):
            for sw in (1, -1):
                total = total + su * sv * sw * f(h * (su * u + sv * v + sw * w))
    return total / (8 * h**3)


def _complex_form(form, *vectors):
    """Extend a real multilinear form to complex arguments (multilinear in each, not conjugated)."""
    parts = [(np.real(z), np.imag(z)) for z in vectors]
    total = np.zeros(np.shape(vectors[0]), dtype=complex)
    for choice in np.ndindex(*(2,) * len(vectors)):
        factor = 1j ** sum(choice)
        args = [parts[i][c] for i, c in enumerate(choice)]
        if all(np.any(a) for a in args):
            total = total + factor * form(*args)
    return total


def first_lyapunov_coefficient(model: Model, omega: float | None = None, step: float = _STEP) -> float:
    """Return the first Lyapunov coefficient l1 of straight rolling at a Hopf point (one parameter point).

    Parameters
    ----------
    model : Model
        A smooth model (``rhs``) at a parameter point where straight rolling has roots +-i omega.
    omega : float, optional
        The Hopf frequency [rad/s]; default: the imaginary part of the Jacobian's eigenvalue nearest
        the imaginary axis.
    step : float
        Finite-difference step for the second and third derivatives of the right-hand side.

    Returns
    -------
    float
        l1 [1/s per unit amplitude^2, in the normalisation <q, q> = 1]: < 0 supercritical, > 0 subcritical.
    """
    a = model.jacobian()
    eigenvalues, right = np.linalg.eig(a)
    if omega is None:
        upper = eigenvalues[eigenvalues.imag > 0]
        omega = float(upper[np.argmin(np.abs(upper.real))].imag)
    k = int(np.argmin(np.abs(eigenvalues - 1j * omega)))
    q = right[:, k] / np.linalg.norm(right[:, k])
    left_vals, left = np.linalg.eig(a.T)
    p = left[:, int(np.argmin(np.abs(left_vals + 1j * omega)))]
    p = p / np.conj(np.vdot(p, q))  # <p, q> = conj(p) . q = 1
    n = a.shape[0]
    x0 = np.zeros(n)

    def f(dx):
        return model.rhs(x0 + dx)

    def b(u, v):
        return _complex_form(lambda s, t: _bilinear(f, s, t, step), u, v)

    def c(u, v, w):
        return _complex_form(lambda s, t, r: _trilinear(f, s, t, r, step), u, v, w)

    qb = np.conj(q)
    b_qq = b(q, q)
    b_qqb = b(q, qb)
    term = np.vdot(p, c(q, q, qb))
    term -= 2 * np.vdot(p, b(q, np.linalg.solve(a, b_qqb)))
    term += np.vdot(p, b(qb, np.linalg.solve(2j * omega * np.eye(n) - a, b_qq)))
    return float(term.real / (2 * omega))


def hopf_cycle_amplitudes(model: Model, name: str, value: float, omega: float) -> dict:
    """Return the normal-form amplitudes of the cycle born at a Hopf point of a smooth model.

    Near the Hopf point p_H the cycle's radius in the normal form dr/dt = alpha'(p - p_H) r +
    omega l1 r^3 is r = sqrt(-alpha' (p - p_H) / (omega l1)) (takacs2005thesis, eq. (111)), and state
    k oscillates with amplitude 2 r |q_k| (q the critical eigenvector, |q| = 1; eq. (112) maps r to
    the thesis' coordinates the same way). Returns ``{"coefficients": {state: c_k}, "side": +1 or -1,
    "l1", "alpha_prime"}``: A_k = c_k sqrt(side (p - p_H)) on the side where the cycle exists.
    """
    at = model.with_params(**{name: value})
    l1 = first_lyapunov_coefficient(at, omega)
    h = 1e-6 * max(1.0, abs(value))
    re = [
        float(np.asarray(model.with_params(**{name: v}).characteristic_roots())[0].real)
        for v in (value - h, value + h)
    ]
    alpha_prime = (re[1] - re[0]) / (2 * h)
    vals, vecs = np.linalg.eig(at.jacobian())
    q = vecs[:, int(np.argmin(np.abs(vals - 1j * omega)))]
    q = q / np.linalg.norm(q)
    side = -1.0 if alpha_prime / l1 > 0 else 1.0  # r^2 > 0 needs -alpha' (p - p_H) / l1 > 0
    scale = math.sqrt(abs(alpha_prime / (omega * l1)))
    names = model.state_names()
    coefficients = {names[k]: float(2 * abs(q[k]) * scale) for k in range(len(type(model).states))}
    return {"coefficients": coefficients, "side": side, "l1": l1, "alpha_prime": alpha_prime}


class CriticalityResult(dict):
    """``{"kind": "subcritical" | "supercritical" | "neutral" | "unknown", "value", "method"}``."""


def criticality(model: Model, omega: float) -> CriticalityResult:
    """Return the criticality of the Hopf point of ``model`` (one parameter point) at frequency ``omega``.

    Parameters
    ----------
    model : Model
        Model at a point of its linear stability boundary.
    omega : float
        Hopf frequency [rad/s] there.

    Returns
    -------
    CriticalityResult
        ``kind``, ``value`` (l1 or delta; NaN if unknown) and ``method`` (``lyapunov``,
        ``nonsmooth_normal_form`` or the reason it is unknown).
    """
    how = type(model).hopf_criticality
    if how == "lyapunov" and omega > 0:
        value = first_lyapunov_coefficient(model, omega)
    elif how == "nonsmooth_normal_form" and omega > 0 and float(model.p["tyre_damping"]) == 0.0:
        form = normal_form_at(model, omega)
        value, scale = form["delta"], form["delta_scale"]
    else:
        reason = "static (real root) crossing" if omega <= 0 else f"no criticality analysis for {model.name}"
        if how == "nonsmooth_normal_form" and omega > 0:
            reason = "the non-smooth normal form assumes no tyre damping"
        return CriticalityResult(kind="unknown", value=float("nan"), method=reason)
    if how == "nonsmooth_normal_form" and abs(value) <= 1e-9 * scale:
        # Second-order terms vanish (beregi2019brush, Fig 6: the line l = a); higher orders decide.
        return CriticalityResult(kind="neutral", value=float(value), method=how)
    kind = "subcritical" if value > 0 else "supercritical" if value < 0 else "unknown"
    return CriticalityResult(kind=kind, value=float(value), method=how)
