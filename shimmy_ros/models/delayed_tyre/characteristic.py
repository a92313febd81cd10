"""Linearisation of the delayed tyre about straight rolling: D(lambda) and its collocation matrix.

For q = Q(x) e^(lambda t) the linearised transport PDE of the contact-line deformation gives
Q = l - x + C exp(-lambda (a - x)/V) with C = V (sigma - l + a)/(sigma lambda + V) (C = a - l for
a brush leading edge, sigma = 0), hence

    D(lambda) = J_A lambda^2 + b_t lambda + (k + c_d lambda) [2a^3/3 + 2 a l^2 + C E(lambda)],
    E(lambda) = (l - a)(1 - e^-z)/s + (1 - e^-z (1 + z))/s^2,  s = lambda/V, z = 2 a s,

which for c_d = sigma = 0 is J_A times beregi2019brush, eq. (52) (checked form in seed-notes) and
for b_t = sigma = 0 takacs2005thesis, ch. 3, eq. (35) with D = c_d alpha/(2k). Its rightmost roots
are the eigenvalues of :func:`collocation_matrix` (the linearised PDE collocated on a Chebyshev
patch) that survive the resolution doubling and Newton refinement of
:func:`shimmy_ros.numerics.delay_roots.rightmost_roots`.
"""

from __future__ import annotations

import numpy as np

from shimmy_ros.models.delayed_tyre.patch import contact_patch

__all__ = ["characteristic_function", "collocation_matrix"]


def _g1(z: np.ndarray) -> np.ndarray:
    """(1 - exp(-z)) / z, with its series near z = 0."""
    small = np.abs(z) < 1e-3
    zs = np.where(small, 1.0, z)
    exact = -np.expm1(-zs) / zs
    series = 1.0 - z / 2.0 + z * z / 6.0 - z**3 / 24.0
    return np.where(small, series, exact)


def _g2(z: np.ndarray) -> np.ndarray:
    """(1 - exp(-z)(1 + z)) / z^2, with its series near z = 0."""
    small = np.abs(z) < 1e-2
    zs = np.where(small, 1.0, z)
    exact = (-np.expm1(-zs) - zs * np.exp(-zs)) / (zs * zs)
    series = 0.5 - z / 3.0 + z * z / 8.0 - z**3 / 30.0 + z**4 / 144.0
    return np.where(small, series, exact)


def characteristic_function(
    lam,
    *,
    caster_length,
    contact_half_length,
    tyre_stiffness,
    yaw_inertia,
    towing_speed,
    yaw_damping=0.0,
    tyre_damping=0.0,
    relaxation_length=0.0,
):
    """Return D(lambda) of straight rolling (J_A times brush paper (52); thesis (35) with damping).

    D(lambda) = J_A lambda^2 + b_t lambda + (k + c_d lambda)[2a^3/3 + 2 a l^2 + C E(lambda)] with
    C = V (sigma - l + a)/(sigma lambda + V) and E = (l - a) 2a g1(z) + 4 a^2 g2(z), z = 2 a lambda / V,
    g1 = (1 - e^-z)/z, g2 = (1 - e^-z (1 + z))/z^2.

    Parameters
    ----------
    lam : array_like
        lambda [1/s], complex.
    caster_length, contact_half_length : array_like
        l and a [m].
    tyre_stiffness : array_like
        k [N/m^2], per unit contact length.
    yaw_inertia : array_like
        J_A [kg m^2] about the king pin.
    towing_speed : array_like
        V [m/s], > 0.
    yaw_damping : array_like
        b_t [N m s/rad].
    tyre_damping : array_like
        c_d [N s/m^2], per unit contact length.
    relaxation_length : array_like
        sigma [m]; 0 is the brush leading edge q(a) = 0.

    Returns
    -------
    numpy.ndarray
        D(lambda) [N m], complex, the broadcast shape of all arguments.
    """
    lam = np.asarray(lam, dtype=complex)
    l, a, k = caster_length, contact_half_length, tyre_stiffness
    v, sigma = towing_speed, relaxation_length
    with np.errstate(invalid="ignore", divide="ignore", over="ignore"):
        z = 2.0 * a * lam / v
        e = (l - a) * 2.0 * a * _g1(z) + 4.0 * a * a * _g2(z)
        c = v * (sigma - l + a) / (sigma * lam + v)
        g = 2.0 * a**3 / 3.0 + 2.0 * a * l * l + c * e
        return yaw_inertia * lam * lam + yaw_damping * lam + (k + tyre_damping * lam) * g


def collocation_matrix(
    n: int,
    *,
    caster_length,
    contact_half_length,
    tyre_stiffness,
    yaw_inertia,
    towing_speed,
    yaw_damping=0.0,
    tyre_damping=0.0,
    relaxation_length=0.0,
) -> np.ndarray:
    """Return the system matrix of the linearised model with an n-interval Chebyshev patch.

    States [psi, omega, q_0..q_n] (q_0 at the leading edge). The q rows are the linearised
    transport PDE dq/dt = V psi + (l - x) omega + V dq/dx, the omega row the yaw equation with the
    Clenshaw-Curtis force integrals. For a brush leading edge (sigma = 0) q_0 is pinned to 0 by a
    far-left decoupled eigenvalue so that it cannot enter the rightmost roots; for sigma > 0 the
    q_0 row is the stretched-string edge dq(a)/dt = V psi + (l - a) omega - (V/sigma) q(a).

    Parameters
    ----------
    n : int
        Number of patch intervals (n >= 2).
    caster_length, contact_half_length, tyre_stiffness, yaw_inertia, towing_speed : array_like
        As in :func:`characteristic_function`; all parameters broadcast to the ensemble shape E.
    yaw_damping, tyre_damping, relaxation_length : array_like
        As in :func:`characteristic_function` (default 0).

    Returns
    -------
    numpy.ndarray
        Shape E + (n + 3, n + 3).
    """
    patch = contact_patch("chebyshev", n)
    l, a, k, ja, v, bt, cd, sigma = np.broadcast_arrays(
        *(
            np.asarray(x, dtype=float)
            for x in (
                caster_length,
                contact_half_length,
                tyre_stiffness,
                yaw_inertia,
                towing_speed,
                yaw_damping,
                tyre_damping,
                relaxation_length,
            )
        )
    )
    e = (...,) + (None,)
    m = n + 3
    mat = np.zeros(l.shape + (m, m))
    lever = l[e] - a[e] * patch.xi
    # q rows: dq/dt = V psi + (l - x) omega + (V/a) D q
    mat[..., 2:, 0] = v[e]
    mat[..., 2:, 1] = lever
    mat[..., 2:, 2:] = (v / a)[e + (None,)] * patch.diff
    lead = sigma > 0
    inv_sigma = np.where(lead, 1.0 / np.where(lead, sigma, 1.0), 0.0)
    mat[..., 2, :] = 0.0
    mat[..., 2, 0] = np.where(lead, v, 0.0)
    mat[..., 2, 1] = np.where(lead, l - a, 0.0)
    far = -1e3 * (v / a) * patch.rho - 1e3
    mat[..., 2, 2] = np.where(lead, -v * inv_sigma, far)
    # omega row: (k int (x - l) q + c_d int (x - l) dq/dt - b_t omega) / J_A
    wl = -(patch.weights * lever) * a[e]  # int (x - l) f dx = sum wl f
    mat[..., 0, 1] = 1.0
    mat[..., 1, 2:] = (k[e] * wl) / ja[e]
    mat[..., 1, 1] = -bt / ja
    damp = (cd[e] * wl) / ja[e]
    qrows = mat[..., 2:, :].copy()
    qrows[..., 0, 2] = np.where(lead, qrows[..., 0, 2], 0.0)  # q_0 rate is 0 for the brush edge
    mat[..., 1, :] += np.einsum("...j,...jk->...k", damp, qrows)
    return mat
