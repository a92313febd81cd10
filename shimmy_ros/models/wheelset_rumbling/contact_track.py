"""The wheel-rail contact and the rail under it, in closed form (ice_rumbling reduced-order model).

The linearised Hertz stiffness of the contact (2.28) and the point dynamic stiffness of a rail on a
Winkler foundation, expanded to a spring, damper and mass; the physical estimates the model's
parameters come from (config/models/ice_stiff_track.yaml).
"""

from __future__ import annotations

import math

import numpy as np


def hertz_contact_stiffness(
    load: float,
    wheel_radius: float,
    rail_head_radius: float,
    youngs_modulus: float = 210e9,
    poisson_ratio: float = 0.3,
) -> dict[str, float]:
    """Return the linearised Hertz normal stiffness of a cone-on-cylinder wheel-rail contact.

    The wheel is a cone of rolling radius ``wheel_radius`` (transverse radius infinite), the rail head
    a cylinder of transverse radius ``rail_head_radius`` (straight along the track), as the paper
    assumes. Relative curvatures A = 1/(2 R_w), B = 1/(2 R_r); the ellipse eccentricity e follows from
    B/A = (E(e)/(1-e^2) - K(e))/(K(e) - E(e)) (or its inverse); then (Johnson, Contact Mechanics
    sec. 4.2) a^3 = 3 P (K - E)/(2 pi E* e^2 A_min), approach delta = 3 P K/(2 pi a E*),
    1/E* = 2 (1 - nu^2)/E, and k_H = dP/d delta = 1.5 P/delta since delta ~ P^(2/3).
    Returns k_H [N/m], delta [m], the semi-axes a (along the smaller curvature) and b [m].
    """
    from scipy.optimize import brentq
    from scipy.special import ellipe, ellipk

    e_star = youngs_modulus / (2.0 * (1.0 - poisson_ratio**2))
    curv = sorted((0.5 / wheel_radius, 0.5 / rail_head_radius))
    ratio = curv[1] / curv[0]
    if ratio - 1.0 < 1e-9:
        m = 0.0
        k_e = k_k = 0.5 * math.pi
        a = (3.0 * load / (8.0 * e_star * curv[0])) ** (1.0 / 3.0)
    else:

        def mismatch(m: float) -> float:
            return (ellipe(m) / (1.0 - m) - ellipk(m)) / (ellipk(m) - ellipe(m)) - ratio

        m = brentq(mismatch, 1e-12, 1.0 - 1e-12, xtol=1e-15)
        k_k, k_e = ellipk(m), ellipe(m)
        a = (3.0 * load * (k_k - k_e) / (2.0 * math.pi * e_star * m * curv[0])) ** (1.0 / 3.0)
    delta = 3.0 * load * k_k / (2.0 * math.pi * a * e_star)
    return {"stiffness": 1.5 * load / delta, "approach": delta, "a": a, "b": a * math.sqrt(1.0 - m)}


def winkler_track_point(
    foundation_stiffness: np.ndarray,
    foundation_damping: np.ndarray,
    bending_stiffness: np.ndarray,
    mass_per_length: np.ndarray,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Return (k_t [N/m], c_t [N s/m], m_t [kg]) of a rail on a Winkler foundation seen at a point load.

    Low-frequency expansion of the point dynamic stiffness 8 EI beta(omega)^3 of an infinite beam,
    beta(omega)^4 = (k_rw + i omega b_rw - rho A omega^2)/(4 EI): k_t = 2 k_rw/beta,
    c_t = 1.5 b_rw/beta, m_t = 1.5 rho A/beta with beta = (k_rw/(4 EI))^(1/4).
    """
    beta = (np.asarray(foundation_stiffness) / (4.0 * np.asarray(bending_stiffness))) ** 0.25
    return (
        2.0 * foundation_stiffness / beta,
        1.5 * foundation_damping / beta,
        1.5 * mass_per_length / beta,
    )
