"""Time stepping of the delayed tyre's method-of-lines system: RK4, SSP-RK3 and the exact linear step.

The state is split into (psi, omega, q at the patch nodes); ``rates`` gives their time
derivatives (the yaw equation and transport PDE of beregi2019brush, eqs (2), (7)-(9)) and
``project`` maps q back onto its admissible set after a step or stage (identity for
:class:`~shimmy_ros.models.delayed_tyre.DelayedTyre`, the friction limits of
:class:`~shimmy_ros.models.brush_sliding.BrushSliding`). One step of dt is split into n equal
sub-steps as the transport needs; an ensemble advances in lock-step with the sub-step count of
its most demanding member. q is updated in place where a rate array is not needed again: this
is the inner loop of every simulation of these models. The SSP-RK3 stage arithmetic is written once
(:func:`ssprk3_first`, :func:`ssprk3_second`, :func:`ssprk3_final`): elementwise, it serves this numpy
loop and the compiled stepper of :mod:`~shimmy_ros.models.brush_sliding.compiled` alike.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from shimmy_ros.integrate.compiled import jitable

__all__ = [
    "rk4_linear_propagator",
    "rk4_substeps",
    "ssprk3_final",
    "ssprk3_first",
    "ssprk3_second",
    "ssprk3_substeps",
]


def rk4_substeps(rates: Callable, project: Callable, psi, om, q, yaw, dt: float, n: int):
    """Advance the split state by ``n`` classical RK4 sub-steps of dt / n, projecting q after each.

    Parameters
    ----------
    rates : callable
        ``rates(psi, om, q, yaw)`` returns (dpsi/dt, domega/dt, dq/dt).
    project : callable
        ``project(q)`` returns the admissible deformation nearest to ``q``.
    psi, om : float or numpy.ndarray
        Caster angle [rad] and rate [rad/s] (floats for one system, ensemble arrays else).
    q : numpy.ndarray
        Deformation at the patch nodes [m], shape ensemble + (nodes,).
    yaw : float or numpy.ndarray
        Yaw torque [N m], held over the step.
    dt : float
        Step [s].
    n : int
        Number of equal sub-steps.

    Returns
    -------
    tuple
        (psi, om, q) after the step.
    """
    h = dt / n
    hh = 0.5 * h
    h6 = h / 6.0
    for _ in range(n):
        d1p, d1o, d1q = rates(psi, om, q, yaw)
        d2p, d2o, d2q = rates(psi + hh * d1p, om + hh * d1o, q + hh * d1q, yaw)
        d3p, d3o, d3q = rates(psi + hh * d2p, om + hh * d2o, q + hh * d2q, yaw)
        d4p, d4o, d4q = rates(psi + h * d3p, om + h * d3o, q + h * d3q, yaw)
        psi = psi + h6 * (d1p + 2.0 * (d2p + d3p) + d4p)
        om = om + h6 * (d1o + 2.0 * (d2o + d3o) + d4o)
        d2q += d3q
        d2q *= 2.0
        d2q += d1q
        d2q += d4q
        d2q *= h6
        q = project(q + d2q)
    return psi, om, q


@jitable
def ssprk3_first(x0, h, k):
    """Return the first SSP-RK3 (Shu-Osher) stage x1 = x0 + h k(x0), before projection.

    Parameters
    ----------
    x0 : float or numpy.ndarray
        State (entry) at the start of the sub-step.
    h : float
        Sub-step [s].
    k : float or numpy.ndarray
        Rate at ``x0``.

    Returns
    -------
    float or numpy.ndarray
        The stage.
    """
    return x0 + h * k


@jitable
def ssprk3_second(x0, x1, h, k):
    """Return the second SSP-RK3 stage x2 = 3/4 x0 + 1/4 (x1 + h k(x1)), before projection.

    Parameters as in :func:`ssprk3_first`; ``x1`` the first stage, ``k`` the rate there.
    """
    return 0.75 * x0 + 0.25 * (x1 + h * k)


@jitable
def ssprk3_final(x0, x2, h, k):
    """Return the end of an SSP-RK3 sub-step x0 / 3 + 2/3 (x2 + h k(x2)), before projection.

    Parameters as in :func:`ssprk3_first`; ``x2`` the second stage, ``k`` the rate there.
    """
    return x0 / 3.0 + (2.0 / 3.0) * (x2 + h * k)


def ssprk3_substeps(rates: Callable, project: Callable, psi, om, q, yaw, dt: float, n: int):
    """Advance by ``n`` three-stage SSP-RK3 (Shu-Osher) sub-steps of dt / n, projecting after every stage.

    Parameters and return value as in :func:`rk4_substeps`. q is combined in place, with the sums of
    the stage functions in the same order (floating-point addition and multiplication commute).
    """
    h = dt / n
    for _ in range(n):
        d1p, d1o, d1q = rates(psi, om, q, yaw)
        p1, o1 = ssprk3_first(psi, h, d1p), ssprk3_first(om, h, d1o)
        d1q *= h
        q1 = project(d1q.__iadd__(q))
        d2p, d2o, d2q = rates(p1, o1, q1, yaw)
        p2, o2 = ssprk3_second(psi, p1, h, d2p), ssprk3_second(om, o1, h, d2o)
        d2q *= h
        d2q += q1
        d2q *= 0.25
        q2 = project(d2q.__iadd__(0.75 * q))
        d3p, d3o, d3q = rates(p2, o2, q2, yaw)
        psi, om = ssprk3_final(psi, p2, h, d3p), ssprk3_final(om, o2, h, d3o)
        d3q *= h
        d3q += q2
        d3q *= 2.0 / 3.0
        q = project(d3q.__iadd__(q / 3.0))
    return psi, om, q


def rk4_linear_propagator(M: np.ndarray, b: np.ndarray, dt: float, n: int) -> tuple[np.ndarray, np.ndarray]:
    """Return (P, G) such that ``n`` RK4 sub-steps of dt / n on x' = M x + b u are x <- P x + G u.

    One sub-step of h is x <- R(hM) x + h S(hM) b u with R(z) = sum_{k<=4} z^k/k! and
    S(z) = sum_{k<=3} z^k/(k+1)!; the sub-steps compose to one matrix.

    Parameters
    ----------
    M : numpy.ndarray
        System matrix, shape (m, m).
    b : numpy.ndarray
        Input vector, shape (m,).
    dt : float
        Step [s].
    n : int
        Number of equal sub-steps.

    Returns
    -------
    P : numpy.ndarray
        Shape (m, m).
    G : numpy.ndarray
        Shape (m,).
    """
    size = M.shape[0]
    hM = (dt / n) * M
    eye = np.eye(size)
    powers = [eye]
    for k in range(1, 5):
        powers.append(powers[-1] @ hM / k)  # (hM)^k / k!
    R = sum(powers)
    S = sum(powers[k] / (k + 1) for k in range(4))
    g = (dt / n) * (S @ b)
    P, G = eye, np.zeros(size)
    for _ in range(n):
        P, G = R @ P, R @ G + g
    return P, G
