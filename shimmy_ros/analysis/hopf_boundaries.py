"""Analytic Hopf boundaries and the non-smooth Hopf normal form of the delayed brush tyre.

Undamped caster (b_t = 0, no tyre damping, brush leading edge) with characteristic function
(brush paper (52) times J_A; checked form in seed-notes)

    D(lambda) = J_A lambda^2 + k (2a^3/3 + 2 a l^2)
                - k V (l - a) lambda^-2 [V + (l - a) lambda - e^(-2 a lambda / V) (V + (a + l) lambda)].

Hopf boundaries, parametrised by the dimensionless frequency alpha = 2 a omega / V:

* Im D(i omega) = 0 gives the caster length (brush paper (56), correct as printed)
  l(alpha) = a [alpha (1 + cos alpha) - 2 sin alpha] / [alpha (1 - cos alpha)].
* Re D(i omega) = 0 with omega = alpha V / (2a) is linear in V^2 (derived here; the printed (55)
  does not satisfy D(i omega) = 0, see seed-notes):
  V^2 = 4 a^2 k / (J_A alpha^2) [2a^3/3 + 2 a l^2 + (l - a)(4 a^2 (1 - cos alpha)/alpha^2
        - 2 a (a + l) sin(alpha)/alpha)],
  with J_A evaluated at l(alpha) (J_A = J_C + m (r l)^2 in the paper). Where the bracket is
  negative no boundary exists for that alpha.
* l = a: the delay term vanishes, D = J_A lambda^2 + 8 k a^3 / 3, so every speed is on a Hopf line
  with omega = 2 a sqrt(2 k a / (3 J_A)).
* l -> infinity (alpha -> 2 n pi, J_A ~ m r^2 l^2): V_n = a/(n pi) sqrt(2 a k / (m r^2)) (103).

Non-smooth normal form (brush paper section 6, re-derived on the PDE form): only the rear edge
slides for small oscillations, and the sliding zone removes the torque
k (a + l) H |H| / (4 a N) from the linear sticking torque, H = (a + l) psi(t) + (a - l) psi(t - 2a/V)
(the rear-edge deformation if it stuck; brush (30)-(35), sum I12 + I22). Projected on the critical
mode psi = r cos(omega t) this gives dr/dt = mu r + delta r^2 with

    delta = (8 / (3 pi)) (k (a + l) / (4 a N)) |v_R| Re(v_R / D'(i omega)),
    v_R = (a + l) + (a - l) e^(-i alpha),

the amplitude r0 = -mu / delta of (100) and, with mu'(V_cr) = Re(d lambda / d V) from implicit
differentiation of D, the cone r0(V) = -mu'(V_cr) / delta (V - V_cr) of (102). The paper's own
chain (76)-(99) is evaluated too (:func:`paper_poincare_lyapunov`) for comparison. Findings:

* (42) prints A_tau with a minus sign; (29) and (52) need +k V (a - l)(a - l + V theta) / J_A.
* kappa11 + i kappa12 of the bilinear form equals D'(i omega) / (2 J_A): (76) agrees to round-off,
  (77) as extracted does not (0.2-6 % off for Table 1; probably garbled).
* (99) is the closed form of the half-period integral (98) except that its cos(phi0) coefficient
  reads 9 d11 + 3 d22 + 3 c12 where the integral gives 3 d11 + 9 d22 + 3 c12.
  With both fixed the chain reproduces ``delta`` of :func:`normal_form` to round-off; as printed it
  is 7-26 % larger in magnitude for Table 1 (e.g. -31.6 instead of -25.1 at l = 0.02 m, V = 0.110).
  Simulations of the full model follow :func:`normal_form` (test_brush_sliding).
"""

from __future__ import annotations

import math

import numpy as np

from shimmy_ros.models.delayed_tyre import characteristic_function

__all__ = [
    "asymptotic_speed",
    "caster_length_on_boundary",
    "critical_speed",
    "equal_length_frequency",
    "friction_parameter",
    "hopf_curve",
    "kappa_exact",
    "kappa_printed",
    "normal_form",
    "paper_poincare_lyapunov",
    "printed_critical_speed_55",
]


def caster_length_on_boundary(alpha, contact_half_length):
    """Return l_cr(alpha) [m] of brush paper (56) for dimensionless frequency alpha = 2 a omega / V."""
    alpha = np.asarray(alpha, dtype=float)
    a = contact_half_length
    return a * (alpha * (1 + np.cos(alpha)) - 2 * np.sin(alpha)) / (alpha * (1 - np.cos(alpha)))


def critical_speed(alpha, caster_length, contact_half_length, tyre_stiffness, yaw_inertia):
    """Return V_cr [m/s] from Re D(i omega) = 0 with omega = alpha V / (2a) (NaN where none exists)."""
    alpha = np.asarray(alpha, dtype=float)
    l, a = caster_length, contact_half_length
    bracket = (
        2 * a**3 / 3
        + 2 * a * l**2
        + (l - a) * (4 * a**2 * (1 - np.cos(alpha)) / alpha**2 - 2 * a * (a + l) * np.sin(alpha) / alpha)
    )
    v2 = 4 * a**2 * tyre_stiffness * bracket / (yaw_inertia * alpha**2)
    with np.errstate(invalid="ignore"):
        return np.where(v2 > 0, np.sqrt(np.abs(v2)), np.nan)


def hopf_curve(
    alpha, contact_half_length, tyre_stiffness, *, yaw_inertia=0.0, mass=0.0, cg_inertia=0.0, cg_ratio=1.0
):
    """Return (l, V, omega) along the undamped Hopf boundary for each alpha.

    J_A is ``yaw_inertia`` if > 0, else cg_inertia + mass (cg_ratio l)^2 at l = l_cr(alpha).
    """
    a = contact_half_length
    l = caster_length_on_boundary(alpha, a)
    ja = yaw_inertia if yaw_inertia > 0 else cg_inertia + mass * (cg_ratio * l) ** 2
    v = critical_speed(alpha, l, a, tyre_stiffness, ja)
    return l, v, np.asarray(alpha) * v / (2 * a)


def printed_critical_speed_55(alpha, contact_half_length, tyre_stiffness, yaw_inertia):
    """Return V_cr as printed in brush paper (55) (kept to document that it does not solve D = 0)."""
    alpha = np.asarray(alpha, dtype=float)
    a = contact_half_length
    num = (
        2 * alpha**2
        + 2 * alpha * (alpha**2 + 6) * np.cos(alpha)
        + alpha * (alpha**2 - 12) * np.cos(2 * alpha)
        - 6 * (alpha**2 + 2) * np.sin(alpha)
        + 6 * (alpha**2 - 1) * np.sin(2 * alpha)
    )
    den = alpha**5 * (1 - np.cos(alpha)) ** 2
    with np.errstate(invalid="ignore"):
        return 4 * a**2 * np.sqrt(a * tyre_stiffness / (3 * yaw_inertia)) * np.sqrt(num / den)


def equal_length_frequency(contact_half_length, tyre_stiffness, yaw_inertia):
    """Return omega [rad/s] of the l = a Hopf line: 2 a sqrt(2 k a / (3 J_A))."""
    a = contact_half_length
    return 2 * a * math.sqrt(2 * tyre_stiffness * a / (3 * yaw_inertia))


def asymptotic_speed(n, contact_half_length, tyre_stiffness, mass, cg_ratio=1.0):
    """Return V_n [m/s] that the unstable speed ranges approach for l -> infinity (brush (103))."""
    a = contact_half_length
    return a / (n * math.pi) * math.sqrt(2 * a * tyre_stiffness / (mass * cg_ratio**2))


def friction_parameter(normal_load, friction_coefficient, contact_half_length, tyre_stiffness):
    """Return N = 3 F_z mu / (4 a^3 k) [1/m] of the limiting parabolae N (a^2 - x^2) (brush (6))."""
    a = contact_half_length
    return 3 * normal_load * friction_coefficient / (4 * a**3 * tyre_stiffness)


def _d_and_derivatives(lam, v, l, a, k, ja, bt):
    def d(lm, vv):
        return characteristic_function(
            lm,
            caster_length=l,
            contact_half_length=a,
            tyre_stiffness=k,
            yaw_inertia=ja,
            towing_speed=vv,
            yaw_damping=bt,
        )

    h = 1e-6 * max(1.0, abs(lam))
    d_lam = (d(lam + h, v) - d(lam - h, v)) / (2 * h)
    hv = 1e-6 * v
    d_v = (d(lam, v + hv) - d(lam, v - hv)) / (2 * hv)
    return complex(d_lam), complex(d_v)


def normal_form(
    omega,
    towing_speed,
    caster_length,
    contact_half_length,
    tyre_stiffness,
    yaw_inertia,
    normal_load,
    friction_coefficient,
    yaw_damping=0.0,
):
    """Return the non-smooth Hopf data at a boundary point (lambda = i omega at V = towing_speed).

    Returns a dict: ``delta`` [1/(rad s)] (Poincare-Lyapunov constant, < 0 supercritical),
    ``mu_prime`` [1/m] = d Re(lambda)/dV, ``slope`` [rad s/m] = -mu'/delta of (102) (amplitude of
    psi per unit V - V_cr; inf or NaN where delta = 0), ``dlambda_dv``, ``v_rear`` (H per unit psi amplitude).
    """
    l, a, k, ja = caster_length, contact_half_length, tyre_stiffness, yaw_inertia
    v = towing_speed
    lam = 1j * omega
    alpha = 2 * a * omega / v
    d_lam, d_v = _d_and_derivatives(lam, v, l, a, k, ja, yaw_damping)
    nfric = friction_parameter(normal_load, friction_coefficient, a, k)
    v_rear = (a + l) + (a - l) * np.exp(-1j * alpha)
    c = k * (a + l) / (4 * a * nfric)
    # psi = z + conj(z) with dz/dt = lambda z + g / D'(lambda) for a torque g on the caster; the
    # rear sliding zone adds g = +c H |H| (it removes the over-deformed rear bristles, whose
    # lever (x - l) < 0 makes their torque oppose H). Averaging over one period gives delta.
    delta = (8 / (3 * math.pi)) * c * abs(v_rear) * (v_rear / d_lam).real
    # |delta| at most this: delta below round-off of it is 'neutral' (the line l = a, Fig 6)
    delta_scale = (8 / (3 * math.pi)) * abs(c) * abs(v_rear) * abs(v_rear / d_lam)
    dlam_dv = -d_v / d_lam
    mu_prime = dlam_dv.real
    # delta vanishes on the line l = a (Fig 6): there is no second-order cone, the slope is inf or NaN.
    with np.errstate(divide="ignore", invalid="ignore"):
        slope = float(-mu_prime / np.float64(delta))
    return {
        "delta": float(delta),
        "delta_scale": float(delta_scale),
        "mu_prime": float(mu_prime),
        "slope": slope,
        "dlambda_dv": complex(dlam_dv),
        "v_rear": complex(v_rear),
        "alpha": float(alpha),
    }


def normal_form_at(model, omega: float) -> dict:
    """Return :func:`normal_form` for a brush-tyre model (one point) at a Hopf point of frequency ``omega``.

    ``model`` is a ``brush_sliding`` instance at the boundary (its towing speed the critical one); the
    non-smooth normal form assumes no tyre damping (checked by the callers).
    """
    p = model.params
    return normal_form(
        omega,
        p["towing_speed"],
        p["caster_length"],
        p["contact_half_length"],
        p["tyre_stiffness"],
        float(model.yaw_inertia_value()),
        p["normal_load"],
        p["friction_coefficient"],
        p["yaw_damping"],
    )


def kappa_exact(
    omega, towing_speed, caster_length, contact_half_length, tyre_stiffness, yaw_inertia, yaw_damping=0.0
):
    """Return (kappa11, kappa12) of the bilinear form (75) as D'(i omega) / (2 J_A) (real, imaginary part)."""
    d_lam, _ = _d_and_derivatives(
        1j * omega, towing_speed, caster_length, contact_half_length, tyre_stiffness, yaw_inertia, yaw_damping
    )
    return d_lam.real / (2 * yaw_inertia), d_lam.imag / (2 * yaw_inertia)


def kappa_printed(
    omega, towing_speed, caster_length, contact_half_length, tyre_stiffness, yaw_inertia, yaw_damping=0.0
):
    """Return (kappa11, kappa12) of brush paper (76)-(77) as extracted."""
    l, a, k, ja = caster_length, contact_half_length, tyre_stiffness, yaw_inertia
    v, w = towing_speed, omega
    ca, sa = math.cos(2 * a * w / v), math.sin(2 * a * w / v)
    pre = k * (a - l) / (2 * ja * w**3)
    kap11 = yaw_damping / ja - pre * (2 * a * v * w * ca + (2 * a * (a + l) * w**2 - v**2) * sa)
    kap12 = w - pre * ((2 * a * (a + l) * w**2 - v**2) * ca + 2 * v**2 - (3 * a + l) * w * v * sa)
    return kap11, kap12


def paper_poincare_lyapunov(
    omega,
    towing_speed,
    caster_length,
    contact_half_length,
    tyre_stiffness,
    yaw_inertia,
    normal_load,
    friction_coefficient,
    yaw_damping=0.0,
    kappa=None,
    printed=False,
):
    """Return delta of the brush paper's chain (76)-(77), (81), (87)-(89), (92)-(93), (97), (99).

    ``kappa`` = (kappa11, kappa12) overrides the printed (76)-(77); ``"exact"`` uses
    kappa11 + i kappa12 = D'(i omega) / (2 J_A), which is what the bilinear form (72) evaluates to
    ((76) agrees with it, (77) as extracted does not). ``printed=True`` uses (99) exactly as printed,
    whose cos(phi0) coefficient does not match the integral (98).
    """
    l, a, k, ja = caster_length, contact_half_length, tyre_stiffness, yaw_inertia
    v, w, bt = towing_speed, omega, yaw_damping
    nfric = friction_parameter(normal_load, friction_coefficient, a, k)
    ca, sa = math.cos(2 * a * w / v), math.sin(2 * a * w / v)
    if isinstance(kappa, str) and kappa == "exact":
        kap11, kap12 = kappa_exact(w, v, l, a, k, ja, bt)
    elif kappa is not None:
        kap11, kap12 = kappa
    else:
        kap11, kap12 = kappa_printed(w, v, l, a, k, ja, bt)
    big_a, big_b = kap11, kap12
    den = big_a**2 + big_b**2
    base = k * (a + l) / (4 * ja * a * nfric)
    f11 = base * (a + l + (a - l) * ca) ** 2
    f12 = 2 * base * (l - a) * (a + l + (a - l) * ca) * sa
    f22 = base * (a - l) ** 2 * sa**2
    c11, c12, c22 = (big_a / den * f for f in (f11, f12, f22))
    d11, d12, d22 = (big_b / den * f for f in (f11, f12, f22))
    phi0 = math.atan2(a + l + (a - l) * ca, (a - l) * sa)
    # The half-period integral (98) of (96): the cos(phi0) coefficient is 3 c12 + 3 d11 + 9 d22;
    # (99) as printed has 9 d11 + 3 d22 + 3 c12 (d11 and d22 swapped), kept with printed=True.
    cos_coef = (9 * d11 + 3 * d22 + 3 * c12) if printed else (3 * d11 + 9 * d22 + 3 * c12)
    return (
        (9 * c11 + 3 * c22 + 3 * d12) * math.sin(phi0)
        - cos_coef * math.cos(phi0)
        + (c11 - c22 - d12) * math.sin(3 * phi0)
        + (d22 - d11 - c12) * math.cos(3 * phi0)
    ) / (6 * math.pi)
