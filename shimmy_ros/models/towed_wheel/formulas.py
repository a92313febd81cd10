"""The towed wheel paper's closed-form results (antali_towed), as plain functions of the parameters.

The rolling solution (38), the straight-rolling roots (30) and (36), the thresholds psi_T (57) and
psi_P (56), the exact rolling limit behind psi_T, and the limit directions of the Coulomb field at
u = 0 (Definition 1, (41)-(42)). :class:`~shimmy_ros.models.towed_wheel.model.TowedWheel` exposes
them as methods of a parameter point; the functions broadcast over arrays of parameters.
"""

from __future__ import annotations

import math

import numpy as np

from shimmy_ros.models.base import sort_rightmost


def _plain(val):
    """Return a 0-d result as a float, an array as it is."""
    return float(val) if np.ndim(val) == 0 else val


def rolling_solution(psi0, t, towing_speed, caster_length):
    """Return the caster angle of a rolling Coulomb wheel on a rigid king pin, (38).

    Rolling gives (36) psi' = -(v/L) sin psi, solved by tan(psi/2) = tan(psi0/2) exp(-v t/L).

    Parameters
    ----------
    psi0 : float or ndarray
        Caster angle at t = 0 [rad], in (-pi, pi).
    t : float or ndarray
        Time [s].
    towing_speed, caster_length : float or ndarray
        v [m/s] and L [m].

    Returns
    -------
    float or ndarray
        psi(t) [rad].
    """
    return _plain(
        2.0
        * np.arctan(np.tan(0.5 * np.asarray(psi0, dtype=float)) * np.exp(-towing_speed * t / caster_length))
    )


def tangency_angle(friction_coefficient, normal_load, caster_length, towing_speed, equivalent_mass_y):
    """Return psi_T = mu N L/(v^2 m_y) [rad], (57): above it rolling is not sustainable (linearised).

    The exact limit (:func:`rolling_limit_angle`) lies slightly above: 0.041195 rad for Figs 9-11,
    0.1 % above psi_T, and it is where the first repelling limit direction appears.

    Parameters
    ----------
    friction_coefficient, normal_load : float or ndarray
        mu [1] and N [N].
    caster_length, towing_speed, equivalent_mass_y : float or ndarray
        L [m], v [m/s] and m_y [kg] of (13).

    Returns
    -------
    float or ndarray
        psi_T [rad]; inf at v = 0.
    """
    with np.errstate(divide="ignore"):
        val = friction_coefficient * normal_load * caster_length / (towing_speed**2 * equivalent_mass_y)
    return _plain(val)


def pitchfork_angle(
    friction_coefficient, normal_load, caster_length, towing_speed, equivalent_mass_x, equivalent_mass_y
):
    """Return psi_P = mu N L/(v^2 m_hat) [rad], (56), with 1/m_hat = 1/m_x - 1/m_y; inf if m_hat <= 0.

    In the linearised limit-direction field (45)-(47) the count of limit directions changes at psi_P.
    The exact field of (25) keeps the u_x-component (v^2/L) sin^2 psi that (45) drops, which makes the
    pitchfork imperfect: for Figs 9-11 the count falls from 4 to 2 at psi = 0.0634 rad, not at
    psi_P = 0.0788 rad (the shift Fig. 8 sketches).

    Parameters
    ----------
    friction_coefficient, normal_load : float or ndarray
        mu [1] and N [N].
    caster_length, towing_speed : float or ndarray
        L [m] and v [m/s].
    equivalent_mass_x, equivalent_mass_y : float or ndarray
        m_x and m_y [kg] of (13).

    Returns
    -------
    float or ndarray
        psi_P [rad].
    """
    inv_mhat = 1.0 / equivalent_mass_x - 1.0 / equivalent_mass_y
    with np.errstate(divide="ignore", invalid="ignore"):
        val = friction_coefficient * normal_load * caster_length * inv_mhat / towing_speed**2
    return _plain(np.where(inv_mhat > 0, val, np.inf))


def rolling_limit_angle(
    friction_coefficient, normal_load, caster_length, towing_speed, equivalent_mass_x, equivalent_mass_y
):
    """Return the smallest psi in (0, pi/2] [rad] where rolling needs |T*| = mu N (rigid pin, M = 0).

    The exact version of psi_T: (v^2 sin psi/L) sqrt(m_x^2 sin^2 psi + m_y^2 cos^2 psi) = mu N,
    located on a grid and refined by bisection.

    Parameters
    ----------
    friction_coefficient, normal_load : float or ndarray
        mu [1] and N [N].
    caster_length, towing_speed : float or ndarray
        L [m] and v [m/s].
    equivalent_mass_x, equivalent_mass_y : float or ndarray
        m_x and m_y [kg] of (13).

    Returns
    -------
    float or ndarray
        The angle [rad]; inf where rolling is admissible at every angle up to pi/2.
    """
    mu, n_load, L, v, mx, my = (
        np.asarray(a, dtype=float)[..., None]
        for a in (
            friction_coefficient,
            normal_load,
            caster_length,
            towing_speed,
            equivalent_mass_x,
            equivalent_mass_y,
        )
    )
    shape = np.broadcast_shapes(mu.shape, n_load.shape, L.shape, v.shape, mx.shape, my.shape)[:-1]
    grid = np.linspace(0.0, 0.5 * math.pi, 4001)

    def excess(psi):
        s, c = np.sin(psi), np.cos(psi)
        need = v**2 * s / L * np.hypot(mx * s, my * c)
        return need - mu * n_load

    e = excess(np.broadcast_to(grid, shape + grid.shape))
    above = e > 0
    has = above.any(-1)
    k = np.argmax(above, -1)
    lo = grid[np.maximum(k - 1, 0)][..., None]
    hi = grid[k][..., None]
    for _ in range(60):
        mid = 0.5 * (lo + hi)
        up = excess(mid) > 0
        lo, hi = np.where(up, lo, mid), np.where(up, mid, hi)
    return _plain(np.where(has, 0.5 * (lo + hi)[..., 0], np.inf))


def creep_rolling_roots(
    towing_speed, caster_length, equivalent_mass_x, equivalent_mass_y, creep_x, creep_y
) -> np.ndarray:
    """Return the roots of straight rolling with a creep law on a rigid king pin [1/s], (30).

    lambda_1 = -c_x/m_x and the roots of lambda^2 + (c_y/m_y) lambda + c_y v/(m_y L) (the linear
    creep law (18), also the linearisation of (21)). A rolling Coulomb wheel has the single root
    -v/L of (36).

    Parameters
    ----------
    towing_speed, caster_length : float
        v [m/s] and L [m].
    equivalent_mass_x, equivalent_mass_y : float
        m_x and m_y [kg] of (13).
    creep_x, creep_y : float
        c_x and c_y [N s/m].

    Returns
    -------
    ndarray of complex, shape (3,)
        The roots, rightmost first.
    """
    cy_my = creep_y / equivalent_mass_y
    quad = np.roots([1.0, cy_my, cy_my * towing_speed / caster_length])
    return sort_rightmost(np.concatenate([[-creep_x / equivalent_mass_x], quad]))


def limit_directions(ax: float, ay: float, b11: float, b12: float, b22: float, mu_n: float) -> list[dict]:
    """Return the limit directions (Definition 1) of the Coulomb field u' = a - mu N B n at u = 0.

    With n(phi) = (cos phi, sin phi) and the limit vector field f*(phi) = a - mu N B n(phi) of (35),
    R(phi) = f* . n (41) and V(phi) = f* . n_perp; the limit directions are the roots of V. For
    psi > 0, (52) and Proposition 2 make phi_1 = +pi/2 (slip with u_y > 0) the repelling direction
    above psi_T, and the model slips with u_y > 0; the text of Sect. 5.4.4 says the slip starts along
    phi_2 in the negative u_y direction, which contradicts (52) for psi > 0 (it fits psi < 0).

    Parameters
    ----------
    ax, ay : float
        a [m/s^2], the slip acceleration without friction.
    b11, b12, b22 : float
        The symmetric B [1/kg] of u' = a + B T.
    mu_n : float
        mu N [N].

    Returns
    -------
    list of dict
        Sorted by ``phi`` [rad] in (-pi, pi]: ``R`` [m/s^2] (41), ``dV`` = dV/dphi [m/s^2] (42),
        ``kind`` attracting (R < 0) / repelling, ``type`` dominant (R dV > 0) / isolated.
    """

    def rv(phi):
        cp, sp = np.cos(phi), np.sin(phi)
        fx = ax - mu_n * (b11 * cp + b12 * sp)
        fy = ay - mu_n * (b12 * cp + b22 * sp)
        return fx * cp + fy * sp, fy * cp - fx * sp

    grid = np.linspace(-math.pi, math.pi, 20001)
    _, vg = rv(grid)
    roots = []
    for k in np.nonzero(np.sign(vg[:-1]) * np.sign(vg[1:]) <= 0)[0]:
        lo, hi = grid[k], grid[k + 1]
        if rv(lo)[1] == 0:
            hi = lo
        for _ in range(60):
            mid = 0.5 * (lo + hi)
            if np.sign(rv(mid)[1]) == np.sign(rv(lo)[1]):
                lo = mid
            else:
                hi = mid
        phi = float(math.remainder(0.5 * (lo + hi), 2 * math.pi))
        if any(abs(math.remainder(phi - r["phi"], 2 * math.pi)) < 1e-9 for r in roots):
            continue
        r_val = float(rv(phi)[0])
        dv = float((rv(phi + 1e-6)[1] - rv(phi - 1e-6)[1]) / 2e-6)
        roots.append(
            {
                "phi": phi,
                "R": r_val,
                "dV": dv,
                "kind": "attracting" if r_val < 0 else "repelling",
                "type": "dominant" if r_val * dv > 0 else "isolated",
            }
        )
    return sorted(roots, key=lambda r: r["phi"])
