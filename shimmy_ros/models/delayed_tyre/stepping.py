"""Time stepping of the delayed tyre's method-of-lines system: RK4, SSP-RK3 and the exact linear step.

The state is split into (psi, omega, q at the patch nodes); ``rates`` gives their time
derivatives (the yaw equation and transport PDE of beregi2019brush, eqs (2), (7)-(9)) and
``project`` maps q back onto its admissible set after a step or stage (identity for
:class:`~shimmy_ros.models.delayed_tyre.DelayedTyre`, the friction limits of
:class:`~shimmy_ros.models.brush_sliding.BrushSliding`). One step of dt is split into n equal
sub-steps as the transport needs; an ensemble advances in lock-step with the sub-step count of
its most demanding member. q is updated in place where a rate array is not needed again: this
is the inner loop of every simulation of these models.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

__all__ = ["rk4_linear_propagator", "rk4_substeps", "ssprk3_substeps"]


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


def ssprk3_substeps(rates: Callable, project: Callable, psi, om, q, yaw, dt: float, n: int):
    """Advance by ``n`` three-stage SSP-RK3 (Shu-Osher) sub-steps of dt / n, projecting after every stage.

    Parameters and return value as in :func:`rk4_substeps`.
    """
    h = dt / n
    for _ in range(n):
        d1p, d1o, d1q = rates(psi, om, q, yaw)
        p1, o1 = psi + h * d1p, om + h * d1o
        d1q *= h
        q1 = project(d1q.__iadd__(q))
        d2p, d2o, d2q = rates(p1, o1, q1, yaw)
        p2 = 0.75 * psi + 0.25 * (p1 + h * d2p)
        o2 = 0.75 * om + 0.25 * (o1 + h * d2o)
        d2q *= h
        d2q += q1
        d2q *= 0.25
        q2 = project(d2q.__iadd__(0.75 * q))
        d3p, d3o, d3q = rates(p2, o2, q2, yaw)
        psi = psi / 3.0 + (2.0 / 3.0) * (p2 + h * d3p)
        om = om / 3.0 + (2.0 / 3.0) * (o2 + h * d3o)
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
