"""Physics of the towed wheel, written once as elementwise functions (antali_towed).

System (25) with the equivalent masses (13); friction from the Coulomb law (15)-(17) (rolling: the
constraint force T* keeping u' = 0, slipping: -mu N u/|u|), the linear creep law (18) or the
nonlinear one (21); the repelling limit direction a slip starts along (Sect. 5.3, (41)); the elastic
king pin of :class:`~shimmy_ros.models.towed_wheel.model.TowedWheel` (Lagrange equations derived
here, not in the paper). Each function is arithmetic on state rows ``x[i]``, kernel parameter rows
``p[j]`` and the torque ``u``: numpy rows serve ensembles, numba compiles them for one system.
"""

from __future__ import annotations

import numpy as np

from shimmy_ros.integrate.compiled import anywhere, jitable, select

# State indices.
_PSI, _RATE, _UX, _UY, _Q, _QD, _MODE = range(7)
_N_STATE = 7
ROLLING, SLIPPING = 1.0, 0.0
_MODE_NAMES = {ROLLING: "rolling", SLIPPING: "slipping"}

# Kernel parameter rows (TowedWheel.kernel_parameters): parameters, derived groups, 0/1 flags.
_KERNEL_ROWS = (
    "caster_length",
    "towing_speed",
    "equivalent_mass_x",
    "equivalent_mass_y",
    "mu_n",  # mu N, the friction limit
    "creep_coefficient_x",
    "creep_coefficient_y",
    "kingpin_lateral_stiffness",
    "kingpin_lateral_damping",
    "lateral_mass",
    "caster_first_moment",
    "yaw_inertia",  # J_Az = m_y L^2
    "elastic",  # 1 if kingpin_lateral_stiffness > 0
    "nonlinear",  # creep law: 0 linear (18), 1 nonlinear (21)
)
_L, _V, _MX, _MY, _MUN, _CX, _CY, _K, _B, _M, _S, _J, _ELASTIC, _NONLINEAR = range(len(_KERNEL_ROWS))

# Entries of the tuple returned by _mech.
_SIN, _COS, _YAW_RATE, _KP_Q, _KP_QD, _KP_FORCE, _QDD0, _PDD0 = range(8)
_G11, _G12, _G21, _G22, _AX, _AY, _B11, _B12, _B22, _WITH_SPRING = range(8, 18)


# ----------------------------------------------------------------------------- physics, elementwise
# Each function below is elementwise arithmetic on x[i] (state rows), p[j] (kernel parameter rows) and
# u (king-pin torque): called with numpy rows it serves ensembles, compiled by numba it serves one
# system (floats). anywhere() skips terms absent from a whole ensemble (no spring, linear creep law).


@jitable
def _tanhc(y):
    """Return tanh(y)/y, smooth at y = 0."""
    small = np.abs(y) < 1e-4
    safe = select(small, 1.0, y)
    return select(small, 1.0 - y * y / 3.0, np.tanh(safe) / safe)


@jitable
def _mech(x, p, u):
    """Return kinematics and the affine dynamics u' = a + B T, q'' = qdd0 + G1 T, psi'' = pdd0 + G2 T.

    Tuple indexed by _SIN ... _B22, then _WITH_SPRING (False: no member has a king-pin spring, the zero
    terms are skipped downstream). From the Lagrange equations of the elastic king pin (TowedWheel's
    docstring); the rigid towing point (25) is the limit m -> inf (inverse mass matrix diag(0, 1/J_Az)),
    B = diag(1/m_x, 1/m_y).
    """
    L, v = p[_L], p[_V]
    psi, uy = x[_PSI], x[_UY]
    s, c = np.sin(psi), np.cos(psi)
    with_spring = anywhere(p[_ELASTIC] > 0.5)
    if with_spring:
        e = p[_ELASTIC]
        q, qd = e * x[_Q], e * x[_QD]
        rate = (-v * s + qd * c - uy) / L
        J, m, S = p[_J], p[_M], p[_S]
        det = e * (m * J - (S * c) ** 2) + (1.0 - e)
        # Inverse mass matrix of (q, psi); a rigid member (e = 0) gets diag(0, 1/J).
        i11 = e * J / det
        i12 = e * S * c / det
        i22 = e * m / det + (1.0 - e) / J
        fq = -p[_K] * q - p[_B] * qd
        q0 = fq - S * s * rate * rate
        qdd0 = i11 * q0 + i12 * u
        pdd0 = i12 * q0 + i22 * u
        # Generalised friction forces Q = G T with G = [[s, c], [0, -L]]; MG = M^-1 G.
        g11, g12 = i11 * s, i11 * c - i12 * L
        g21, g22 = i12 * s, i12 * c - i22 * L
        ax = -v * s * rate + qd * c * rate + s * qdd0
        ay = -v * c * rate - qd * s * rate + c * qdd0 - L * pdd0
        b11 = s * g11 + 1.0 / p[_MX]
        b12 = s * g12
        b22 = c * g12 - L * g22
    else:  # the expressions above with i11 = i12 = 0, q = q' = 0 folded (same numbers)
        zero = 0.0 * s
        q = qd = fq = qdd0 = g11 = g12 = g21 = b12 = zero
        rate = (-v * s - uy) / L
        i22 = 1.0 / p[_J]
        pdd0 = i22 * u
        g22 = -(i22 * L)
        ax = -v * s * rate
        ay = -v * c * rate - L * pdd0
        b11 = 1.0 / p[_MX] + zero
        b22 = -L * g22
    return (s, c, rate, q, qd, fq, qdd0, pdd0, g11, g12, g21, g22, ax, ay, b11, b12, b22, with_spring)


@jitable
def _required_force(mc):
    """Return the constraint force T* = -B^-1 a that keeps u' = 0 (rolling)."""
    ax, ay, b11, b12, b22 = mc[_AX], mc[_AY], mc[_B11], mc[_B12], mc[_B22]
    if mc[_WITH_SPRING]:
        det = b11 * b22 - b12**2
        return -(b22 * ax - b12 * ay) / det, -(-b12 * ax + b11 * ay) / det
    det = b11 * b22  # b12 = 0 folded (same numbers)
    return -(b22 * ax) / det, -(b11 * ay) / det


@jitable
def _excess(x, p, u):
    """Return |T*|/(mu N) - 1: > 0 means rolling cannot be sustained."""
    tx, ty = _required_force(_mech(x, p, u))
    return np.hypot(tx, ty) / p[_MUN] - 1.0


@jitable
def _creep_force(x, p):
    """Return the creep force: linear (18) T = -(c_x u_x, c_y u_y), or nonlinear (21) (row _NONLINEAR)."""
    ux, uy = x[_UX], x[_UY]
    cx, cy = p[_CX], p[_CY]
    if anywhere(p[_NONLINEAR] > 0.5):
        speed = np.hypot(ux, uy)
        mu_n = p[_MUN]
        return -cx * ux * _tanhc(cx * speed / mu_n), -cy * uy * _tanhc(cy * speed / mu_n)
    return -cx * ux, -cy * uy


@jitable
def _coulomb_slip_force(x, p, mc):
    """Return the slipping Coulomb force -mu N u/|u|; at u = 0 (set-valued) T* clipped to the cone."""
    ux, uy = x[_UX], x[_UY]
    mu_n = p[_MUN]
    speed = np.hypot(ux, uy)
    moving = speed > 0.0
    if anywhere(np.logical_not(moving)):
        tsx, tsy = _required_force(mc)
        clip = np.minimum(1.0, mu_n / np.maximum(np.hypot(tsx, tsy), 1e-300))
        safe = select(moving, speed, 1.0)
        return select(moving, -mu_n * ux / safe, tsx * clip), select(moving, -mu_n * uy / safe, tsy * clip)
    return -mu_n * ux / speed, -mu_n * uy / speed


@jitable
def _dynamics(mc, tx, ty):
    """Return (psi', psi'', u_x', u_y', q', q'') under the friction force (tx, ty)."""
    if mc[_WITH_SPRING]:
        drate = mc[_PDD0] + mc[_G21] * tx + mc[_G22] * ty
        dux = mc[_AX] + mc[_B11] * tx + mc[_B12] * ty
        duy = mc[_AY] + mc[_B12] * tx + mc[_B22] * ty
        dqd = mc[_QDD0] + mc[_G11] * tx + mc[_G12] * ty
        return mc[_YAW_RATE], drate, dux, duy, mc[_KP_QD], dqd
    # The zero terms (g11 = g12 = g21 = b12 = qdd0 = 0) folded: same numbers.
    drate = mc[_PDD0] + mc[_G22] * ty
    dux = mc[_AX] + mc[_B11] * tx
    duy = mc[_AY] + mc[_B22] * ty
    return mc[_YAW_RATE], drate, dux, duy, mc[_KP_QD], mc[_QDD0]


@jitable
def towed_wheel_creep_kernel(x, p, u):
    """Return dx/dt of (25) with the creep law (18) or (21) (kernel row ``nonlinear`` 0 or 1), elementwise.

    Parameters
    ----------
    x : sequence of float or ndarray
        The 7 state rows (caster_angle, caster_rate, slip_velocity_x, slip_velocity_y,
        kingpin_displacement, kingpin_velocity, mode).
    p : sequence of float or ndarray
        The rows of :meth:`TowedWheel.kernel_parameters`.
    u : float or ndarray
        King-pin torque [N m].

    Returns
    -------
    tuple
        The 7 derivatives; the caster_rate entry is psi'', the mode entry's is 0.
    """
    mc = _mech(x, p, u)
    tx, ty = _creep_force(x, p)
    d = _dynamics(mc, tx, ty)
    return (d[0], d[1], d[2], d[3], d[4], d[5], 0.0 * d[0])


@jitable
def towed_wheel_rolling_kernel(x, p, u):
    """Return dx/dt of a rolling Coulomb wheel (u' = 0, T = T*; rigid: psi' = -(v/L) sin psi (36)).

    Parameters
    ----------
    x : sequence of float or ndarray
        The 7 state rows (caster_angle, caster_rate, slip_velocity_x, slip_velocity_y,
        kingpin_displacement, kingpin_velocity, mode).
    p : sequence of float or ndarray
        The rows of :meth:`TowedWheel.kernel_parameters`.
    u : float or ndarray
        King-pin torque [N m].

    Returns
    -------
    tuple
        The 7 derivatives; the caster_rate entry is psi'', the mode entry's is 0.
    """
    mc = _mech(x, p, u)
    tx, ty = _required_force(mc)
    d = _dynamics(mc, tx, ty)
    zero = 0.0 * d[0]
    return (d[0], d[1], zero, zero, d[4], d[5], zero)


@jitable
def towed_wheel_slipping_kernel(x, p, u):
    """Return dx/dt of a slipping Coulomb wheel ((32): T = -mu N u/|u|; at u = 0 T* clipped to the cone).

    Parameters
    ----------
    x : sequence of float or ndarray
        The 7 state rows (caster_angle, caster_rate, slip_velocity_x, slip_velocity_y,
        kingpin_displacement, kingpin_velocity, mode).
    p : sequence of float or ndarray
        The rows of :meth:`TowedWheel.kernel_parameters`.
    u : float or ndarray
        King-pin torque [N m].

    Returns
    -------
    tuple
        The 7 derivatives; the caster_rate entry is psi'', the mode entry's is 0.
    """
    mc = _mech(x, p, u)
    tx, ty = _coulomb_slip_force(x, p, mc)
    d = _dynamics(mc, tx, ty)
    return (d[0], d[1], d[2], d[3], d[4], d[5], 0.0 * d[0])


@jitable
def _caster_rate(x, p):
    """Return psi' = (-v sin psi + q' cos psi - u_y)/L, the value the caster_rate entry is kept at."""
    psi = x[_PSI]
    return (-p[_V] * np.sin(psi) + p[_ELASTIC] * x[_QD] * np.cos(psi) - x[_UY]) / p[_L]


@jitable
def _creep_project(y, p):
    """After a creep step: no modes (entry 0), caster_rate rewritten from the state (in place)."""
    y[_MODE] = SLIPPING
    y[_RATE] = _caster_rate(y, p)


@jitable
def _shifted_solve(ax, ay, a11, a12, a22, r):
    """Return (A + r I)^-1 a for the symmetric 2x2 A = [[a11, a12], [a12, a22]]."""
    d11, d22 = a11 + r, a22 + r
    det = d11 * d22 - a12 * a12
    return (d22 * ax - a12 * ay) / det, (d11 * ay - a12 * ax) / det


@jitable
def _repelling_direction(mc, p):
    """Return (n_x, n_y, R) of the repelling limit direction at u = 0 (requires |T*| > mu N).

    Solves a = (mu N B + R I) n, |n| = 1, R > 0: |(mu N B + R I)^-1 a| decreases in R > 0 (B is positive
    definite) from > 1 (exactly when |T*| > mu N) to < 1 at R = |a|, so bisection finds the unique root.
    """
    ax, ay = mc[_AX], mc[_AY]
    mu_n = p[_MUN]
    a11, a12, a22 = mu_n * mc[_B11], mu_n * mc[_B12], mu_n * mc[_B22]
    lo = 0.0 * ax
    hi = np.hypot(ax, ay) + 1e-300
    for _ in range(60):
        mid = 0.5 * (lo + hi)
        nx, ny = _shifted_solve(ax, ay, a11, a12, a22, mid)
        big = nx * nx + ny * ny > 1.0
        lo, hi = select(big, mid, lo), select(big, hi, mid)
    r = 0.5 * (lo + hi)
    nx, ny = _shifted_solve(ax, ay, a11, a12, a22, r)
    norm = np.hypot(nx, ny)
    return nx / norm, ny / norm, r


@jitable
def _seed_slip(x, p, u, tau0):
    """Return the state tau0 after a slip starts at u = 0 along the repelling direction: u = R tau0 n."""
    mc = _mech(x, p, u)
    nx, ny, r = _repelling_direction(mc, p)
    mu_n = p[_MUN]
    d = _dynamics(mc, -mu_n * nx, -mu_n * ny)
    psi = x[_PSI] + tau0 * d[0]
    ux, uy = r * tau0 * nx, r * tau0 * ny
    q, qd = x[_Q] + tau0 * d[4], x[_QD] + tau0 * d[5]
    mode = SLIPPING + 0.0 * psi
    rate = _caster_rate((psi, 0.0 * psi, ux, uy, q, qd, mode), p)
    return (psi, rate, ux, uy, q, qd, mode)


# ----------------------------------------------------------------------------- numpy row helpers


def _cols(rows) -> np.ndarray:
    """Stack elementwise results (rows of M values; later ones may be scalars) into an (M, n) array."""
    out = np.empty(np.shape(rows[0]) + (len(rows),))
    for i, r in enumerate(rows):
        out[..., i] = r
    return out


def _sub(P: tuple, idx: np.ndarray) -> tuple:
    """Return the kernel rows ``P`` of the members ``idx`` (a row shared by all stays a float)."""
    return tuple(r[idx] if isinstance(r, np.ndarray) else r for r in P)


def _sync_rate(X: np.ndarray, P) -> None:
    """Rewrite the caster_rate column of the (M, 7) states ``X`` from the state (in place)."""
    X[:, _RATE] = _caster_rate(X.T, P)
