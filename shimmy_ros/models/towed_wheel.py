"""Towed wheel with dry friction: slipping-rolling transitions of a rigid caster (Antali & Stepan).

Source: antali_towed (REFERENCES.md: "On the nonsmooth dynamics of towed
wheels"). A wheel on a caster of length L trails a king pin A that is towed straight at the constant speed
v. The state is the caster angle psi and the slip velocities (u_x, u_y) of the contact point, the 3-D
system (25):

    u_x' = (v sin psi + u_y) v sin psi / L + T_x / m_x
    u_y' = (v sin psi + u_y) v cos psi / L + T_y / m_y - M / (m_y L)
    psi' = -(v sin psi + u_y) / L

with the equivalent masses m_x = J_Cy/R^2, m_y = J_Az/L^2 (13) and the friction force (T_x, T_y) from
``contact_law`` (constructor keyword, default ``"coulomb"``):

- ``"coulomb"``: set-valued law (15)-(17). Slipping: T = -mu N u/|u|. Rolling: u = 0 and T is the
  constraint force T* = -B^-1 a that keeps u' = 0 (u' = a + B T), admissible while |T*| <= mu N ((16) is
  misprinted as T_x^2 + T_y^2 <= mu N; the cone is |T| <= mu N). Rolling gives (36)
  psi' = -(v/L) sin psi, solved by (38), tan(psi/2) = tan(psi0/2) exp(-v t/L).
- ``"linear_creep"``: (18), T = -(c_x u_x, c_y u_y); straight-rolling roots (30).
- ``"nonlinear_creep"``: (21), T_i = -mu N u_i/|u| tanh(c_i |u|/(mu N)); its linearisation is (18).

The law is a keyword, not a parameter: parameters are floats, and an ensemble shares one law.
``create_model("towed_wheel", ...)`` builds the Coulomb model; use ``TowedWheel(params,
contact_law=...)`` or :meth:`TowedWheel.with_contact_law` for the creep laws.

External king-pin torque ``yaw_torque`` M [N m] (positive in the psi direction) enters the yaw equation
(7), J_Az psi'' = -L T_y + M, i.e. the term -M/(m_y L) in u_y' (the paper's M_z/L term of (10) with an
external instead of a contact moment). While rolling it changes the required force T*_y by +M/L.

Coulomb events (inside each fixed step, :meth:`TowedWheel.step_with_events`):

- roll -> slip when |T*| leaves the cone: the crossing is located by bisection on a fresh RK4 sub-step
  (50 halvings), then the slip starts along the repelling limit direction (Sect. 5.3): the unit n and R > 0
  with a = (mu N B + R I) n. That secular equation has one root R > 0 exactly when |T*| > mu N (so the
  repelling direction exists exactly when rolling is not admissible, the paper's remark after
  Proposition 2); its other roots (R < 0) are the attracting limit directions.
- slip -> roll: the slip speed |u| reaches 0 in finite time (Sect. 5.4.1). Near u = 0 the slipping
  sub-steps are cut to a fraction of the time scale |u|/|u'| (geometric approach) and of the
  slip-direction relaxation time, and the remaining time-to-zero |u|/(-d|u|/dt), once below 1e-5 dt, is
  bridged linearly. There the wheel sticks if |T*| <=
  mu N; otherwise it re-slips at once along the repelling direction (region 2, area 'd' of Fig. 7: a
  slip -> roll and a roll -> slip transition at the same instant, both recorded).
- The mode (1 rolling, 0 slipping) is the internal state entry, so copies, resets and ensembles carry it.

:func:`run_with_modes` returns the trajectory, time rolling / slipping and the list of transitions.

States: public ``caster_angle`` psi, ``caster_rate`` psi', ``slip_velocity_x`` u_x,
``slip_velocity_y`` u_y, ``kingpin_displacement`` q, ``kingpin_velocity`` q'; internal ``mode``.
System (25) is first order in psi: psi' = (-v sin psi + q' cos psi - u_y)/L is a function of the state.
``caster_rate`` is stored so that it can be published, and every step rewrites it with that value (a
value written into it by hand is overwritten). To change psi' use :meth:`TowedWheel.apply_yaw_rate_kick`
(an impulsive king-pin torque; bounded friction gives no impulse, so u_y jumps by -L delta and a rolling
Coulomb wheel starts to slip), or ``initial_state(caster_rate=...)`` (it sets u_y to match).

King-pin compliance (the paper's outlook, Sect. 7): ``kingpin_lateral_stiffness`` k > 0 lets the king pin
move laterally by q (ground frame, positive left) against a spring k and damper b; the caster and wheel
(total ``lateral_mass`` m, first moment ``caster_first_moment`` S about A, yaw inertia J_Az = m_y L^2)
then obey the Lagrange equations (derived here, not in the paper):

    m q'' - S cos psi psi'' + S sin psi psi'^2 = T_x sin psi + T_y cos psi - k q - b q'
    -S cos psi q'' + J_Az psi'' = -L T_y + M
    u_x = v cos psi + q' sin psi - R theta',   u_y = -v sin psi + q' cos psi - L psi'

k = 0 (default) means the paper's rigid towing point: q and q' are then ignored and stay constant. The
defaults m = 2.327 kg, S = 0.6654 kg m are one decomposition consistent with m_x, m_y of Figs 9-11 via (58)
(assumed, not from the paper): disc wheel m_w = 1 kg, j_wy = 1/2, j_wz = 1/4, R = 0.1 m; caster a uniform
rod of m_c = 1.327 kg from A to C (j_cz = 1/3, centre at L/2). The rolling-mode linearisation
reproduces the elastic-king-pin caster polynomial of the thesis (seed notes),
(J - 2 S L + m L^2) lambda^3 + ((m L - S) v + b L^2) lambda^2 + (k L^2 + b L v) lambda + k L v = 0;
rolling on the elastic king pin is unstable without damping when S L < J_Az, and the growing
oscillation is then limited by slipping (a sliding caster).

Sign conventions: psi > 0 turns the caster axis i (pointing from the contact point C to the king pin A)
counter-clockwise seen from above, so the wheel trails to the right of the towing line; j = k x i points
left; T and u are components in (i, j).

Paper checks and discrepancies: psi_T = mu N L/(v^2 m_y) (57) and psi_P = mu N L/(v^2 m_hat) (56) with
1/m_hat = 1/m_x - 1/m_y are :meth:`TowedWheel.tangency_angle` and :meth:`TowedWheel.pitchfork_angle`.
For psi > 0, (52) and Proposition 2 make phi_1 = +pi/2 (slip with u_y > 0) the repelling direction above
psi_T, and the model slips with u_y > 0; the text of Sect. 5.4.4 says the slip starts along phi_2 in the
negative u_y direction, which contradicts (52) for psi > 0 (it fits psi < 0).

The exact limit-direction field of (25) differs from the linearised (45)-(47) in the u_x-component
(v^2/L) sin^2 psi that (45) drops; it turns the pitchfork of limit directions into an imperfect one, so for
Figs 9-11 the count of limit directions falls from 4 to 2 at psi = 0.0634 rad, not at psi_P = 0.0788 rad
(the shift Fig. 8 sketches); the tangency (first repelling direction) sits exactly at the exact rolling
limit 0.041195 rad (:meth:`TowedWheel.rolling_limit_angle`), 0.1 % above psi_T.

Time step: RK4 between events (order 4). ``default_time_step`` = 1e-3 s resolves the fastest smooth rate
of the Figs 9-11 parameters, c_x/m_x = 200 1/s (lambda dt = 0.2, well inside RK4's stability limit 2.78)
and the kinematic rate v/L = 25 1/s; Coulomb events are located inside the step regardless of dt.
Near u = 0 the Coulomb slip direction relaxes at mu N lambda_max(B)/|u| (stiff), so slipping sub-steps are
bounded by |u|/(mu N lambda_max(B)) as well: a slip phase with small slip velocities costs hundreds of
sub-steps (scenario 3: 268 sub-steps in its 106 slipping steps); rolling steps and large-slip steps cost
one RK4 step. A slip that starts at a located roll -> slip crossing (|T*| = mu N exactly, so R = 0 in the
seed u = R tau0 n) stays near |u| ~ 1e-25 m/s: that step uses up the _MAX_SUBSTEPS cap and finishes its
remaining time with one plain RK4 sub-step (seen in the elastic king-pin runs and the yaw-torque run).
Measured self-convergence (psi0 = 0.096): psi order about 4, the fast u_x component order about 2 (tiny
transient where sub-steps grow into full steps; 1e-8 m/s at dt).

Implementation: the physics is written once, as elementwise functions of state rows x[i], kernel parameter
rows p[j] (:meth:`TowedWheel.kernel_parameters`) and the torque: :func:`towed_wheel_creep_kernel` (both
creep laws, chosen by the 0/1 row ``nonlinear``), :func:`towed_wheel_rolling_kernel` and
:func:`towed_wheel_slipping_kernel` (the Coulomb modes) and the event helpers (sub-step rule, slip seed
along the repelling direction). Called with numpy rows they advance ensembles (:meth:`TowedWheel.step`,
:meth:`TowedWheel.step_with_events`, :meth:`TowedWheel.rhs`); compiled by numba they advance one system
(:meth:`TowedWheel.advance`, used by the real-time stepper and ``simulate``, and :func:`run_with_modes`):
creep laws by RK4 on the creep kernel, Coulomb by a compiled copy of the step_with_events event logic
(:func:`_coulomb_step`), both inside one compiled run loop (:func:`_single_run`, which also writes the
recorded states for run_with_modes). Both paths give the same numbers to round-off (tests: 1e-10;
observed bit-identical in the cases tested).
Measured at dt = 1 ms (shared 2-core machine, best of repeats): one system runs 1600-1900x real time
rolling or in nonlinear creep (linear creep ~3700x), 850-900x through the slip and re-stick of scenario 3
(psi0 = 0.096), 450x over a 3 s elastic king-pin stick-slip run (each capped onset step above costs
~1 ms); a call of advance() costs ~5-10 us on top. The numpy path of one system: 1-4x real time
(elastic stick-slip ~0.2x).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from functools import cache

import numpy as np

from shimmy_ros.integrate import compiled
from shimmy_ros.integrate.compiled import anywhere, jitable, select
from shimmy_ros.integrate.fixed_step import Trajectory, rk4_step
from shimmy_ros.models.base import Model, Parameter, ParameterError, Signal, sort_rightmost

# State indices.
_PSI, _RATE, _UX, _UY, _Q, _QD, _MODE = range(7)
_N_STATE = 7
ROLLING, SLIPPING = 1.0, 0.0
_MODE_NAMES = {ROLLING: "rolling", SLIPPING: "slipping"}

# Event handling constants (fractions of the step dt, or of the local time scale |u|/|u'|).
_SUBSTEP_FRACTION = 0.25  # slipping sub-step <= this * |u|/|u'| near u = 0
_STIFF_FRACTION = 1.0  # ... and <= this / (slip-direction relaxation rate mu N lambda_max(B)/|u|)
_SNAP_FRACTION = 1e-5  # bridge the last time-to-zero linearly once below this * dt
_SEED_FRACTION = 1e-5  # a new slip starts as u = R tau0 n with tau0 = this * dt
_BISECTIONS = 50  # roll -> slip crossing located to dt / 2**50
_MAX_SUBSTEPS = 2000  # safety cap per step (a chattering accumulation point would need infinitely many)

CONTACT_LAWS = ("coulomb", "linear_creep", "nonlinear_creep")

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

# Event codes of the compiled Coulomb stepper.
_ROLL_TO_SLIP, _SLIP_TO_ROLL = 0, 1
_EVENT_NAMES = (("rolling", "slipping"), ("slipping", "rolling"))
_EVENT_BUFFER = 3 * _MAX_SUBSTEPS + 1024  # a step records at most 3 events per sub-step


@dataclass
class StepReport:
    """What happened inside one step: rolling time per member [s] and transitions (flat index, offset)."""

    time_rolling: np.ndarray
    events: list[tuple[int, float, str, str]] = field(default_factory=list)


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
    terms are skipped downstream). From the Lagrange equations of the module docstring; the rigid towing
    point (25) is the limit m -> inf (inverse mass matrix diag(0, 1/J_Az)), B = diag(1/m_x, 1/m_y).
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

    ``x`` the 7 state rows, ``p`` the rows of :meth:`TowedWheel.kernel_parameters`, ``u`` the king-pin
    torque [N m]. The caster_rate entry is psi'', the mode entry's derivative is 0.
    """
    mc = _mech(x, p, u)
    tx, ty = _creep_force(x, p)
    d = _dynamics(mc, tx, ty)
    return (d[0], d[1], d[2], d[3], d[4], d[5], 0.0 * d[0])


@jitable
def towed_wheel_rolling_kernel(x, p, u):
    """Return dx/dt of a rolling Coulomb wheel (u' = 0, T = T*; rigid: psi' = -(v/L) sin psi (36))."""
    mc = _mech(x, p, u)
    tx, ty = _required_force(mc)
    d = _dynamics(mc, tx, ty)
    zero = 0.0 * d[0]
    return (d[0], d[1], zero, zero, d[4], d[5], zero)


@jitable
def towed_wheel_slipping_kernel(x, p, u):
    """Return dx/dt of a slipping Coulomb wheel ((32): T = -mu N u/|u|; at u = 0 T* clipped to the cone)."""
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


@jitable
def _slip_probe(x, p, u, rem, dt):
    """Return (first RK4 stage, sub-step h, snap) of a slipping member with ``rem`` [s] left in the step.

    The slip direction relaxes at the rate mu N lambda_max(B)/|u| (stiff near u = 0): h resolves it and
    the time scale |u|/|u'| of the approach to / departure from u = 0. snap: the time-to-zero
    |u|/(-d|u|/dt) is below _SNAP_FRACTION dt and within the step, h is that time (bridged linearly).
    """
    mc = _mech(x, p, u)
    tx, ty = _coulomb_slip_force(x, p, mc)
    d = _dynamics(mc, tx, ty)
    ux, uy = x[_UX], x[_UY]
    speed = np.hypot(ux, uy)
    rate = np.hypot(d[2], d[3])
    radial = (ux * d[2] + uy * d[3]) / np.maximum(speed, 1e-300)
    tau = select(radial < 0.0, speed / np.maximum(-radial, 1e-300), math.inf)
    snap = np.logical_or(tau <= np.minimum(_SNAP_FRACTION * dt, rem), speed == 0.0)
    b11, b12, b22 = mc[_B11], mc[_B12], mc[_B22]
    b_max = 0.5 * (b11 + b22) + np.hypot(0.5 * (b11 - b22), b12)
    limit = p[_MUN] * b_max / _STIFF_FRACTION + rate / _SUBSTEP_FRACTION
    h = select(snap, select(np.isfinite(tau), tau, 0.0), np.minimum(rem, speed / np.maximum(limit, 1e-300)))
    return (d[0], d[1], d[2], d[3], d[4], d[5], 0.0 * d[0]), h, snap


# ----------------------------------------------------------------------------- one system, compiled
# The Coulomb event logic of TowedWheel.step_with_events for a single system, written on floats (state
# as a 7-tuple) and compiled by numba; the physics are the elementwise functions above.


@jitable
def _axpy(x, a, k):
    return (
        x[0] + a * k[0],
        x[1] + a * k[1],
        x[2] + a * k[2],
        x[3] + a * k[3],
        x[4] + a * k[4],
        x[5] + a * k[5],
        x[6] + a * k[6],
    )


@jitable
def _rk4_combine(x, h, k1, k2, k3, k4):
    w = h / 6.0
    return (
        x[0] + w * (k1[0] + 2.0 * k2[0] + 2.0 * k3[0] + k4[0]),
        x[1] + w * (k1[1] + 2.0 * k2[1] + 2.0 * k3[1] + k4[1]),
        x[2] + w * (k1[2] + 2.0 * k2[2] + 2.0 * k3[2] + k4[2]),
        x[3] + w * (k1[3] + 2.0 * k2[3] + 2.0 * k3[3] + k4[3]),
        x[4] + w * (k1[4] + 2.0 * k2[4] + 2.0 * k3[4] + k4[4]),
        x[5] + w * (k1[5] + 2.0 * k2[5] + 2.0 * k3[5] + k4[5]),
        x[6] + w * (k1[6] + 2.0 * k2[6] + 2.0 * k3[6] + k4[6]),
    )


@jitable
def _rk4_rolling(y, p, u, h):
    k1 = towed_wheel_rolling_kernel(y, p, u)
    k2 = towed_wheel_rolling_kernel(_axpy(y, 0.5 * h, k1), p, u)
    k3 = towed_wheel_rolling_kernel(_axpy(y, 0.5 * h, k2), p, u)
    k4 = towed_wheel_rolling_kernel(_axpy(y, h, k3), p, u)
    return _rk4_combine(y, h, k1, k2, k3, k4)


@jitable
def _rk4_slipping(y, p, u, h, k1):
    k2 = towed_wheel_slipping_kernel(_axpy(y, 0.5 * h, k1), p, u)
    k3 = towed_wheel_slipping_kernel(_axpy(y, 0.5 * h, k2), p, u)
    k4 = towed_wheel_slipping_kernel(_axpy(y, h, k3), p, u)
    return _rk4_combine(y, h, k1, k2, k3, k4)


@jitable
def _with_rate(y, p):
    return (y[0], _caster_rate(y, p), y[2], y[3], y[4], y[5], y[6])


@jitable
def _roll_substep(y, p, u, h):
    """Roll by ``h`` or, if |T*| leaves the cone, to just past the crossing; return (state, time used)."""
    y1 = _rk4_rolling(y, p, u, h)
    if _excess(y1, p, u) > 0.0:
        lo, hi = 0.0, h
        for _ in range(_BISECTIONS):
            mid = 0.5 * (lo + hi)
            if _excess(_rk4_rolling(y, p, u, mid), p, u) > 0.0:
                hi = mid
            else:
                lo = mid
        y1 = _rk4_rolling(y, p, u, hi)
        h = hi
    return _with_rate((y1[0], y1[1], 0.0, 0.0, y1[4], y1[5], y1[6]), p), h


@jitable
def _slip_substep(y, p, u, rem, dt):
    """One slipping sub-step; return (state, time used, whether the slip reached zero)."""
    d0, h, snap = _slip_probe(y, p, u, rem, dt)
    if snap:
        y1 = _axpy(y, h, d0)
        y1 = (y1[0], y1[1], 0.0, 0.0, y1[4], y1[5], y1[6])
    else:
        y1 = _rk4_slipping(y, p, u, h, d0)
    return _with_rate(y1, p), h, snap


@jitable
def _start_slip(y, p, u, dt, t_used):
    tau0 = min(_SEED_FRACTION * dt, max(dt - t_used, 0.0))
    return _seed_slip(y, p, u, tau0), t_used + tau0


@jitable
def _record(events, n_ev, step, off, kind):
    events[0, n_ev] = step
    events[1, n_ev] = off
    events[2, n_ev] = kind
    return n_ev + 1


@jitable
def _coulomb_step(y, p, u, dt, step, events, n_ev):
    """One Coulomb step of one system, as TowedWheel.step_with_events; return (state, t_roll, n_ev)."""
    mode = ROLLING if y[_MODE] > 0.5 else SLIPPING
    ux, uy = y[_UX], y[_UY]
    if mode == ROLLING:
        ux, uy = 0.0, 0.0
    if ux == 0.0 and uy == 0.0:
        mode = ROLLING
    y = _with_rate((y[0], y[1], ux, uy, y[4], y[5], mode), p)
    tiny = 1e-12 * dt
    t_used = 0.0
    t_roll = 0.0
    finished = False
    for _ in range(_MAX_SUBSTEPS):
        rem = dt - t_used
        if not rem > tiny:
            finished = True
            break
        if y[_MODE] == ROLLING and _excess(y, p, u) > 0.0:
            n_ev = _record(events, n_ev, step, t_used, _ROLL_TO_SLIP)
            y, t_used = _start_slip(y, p, u, dt, t_used)
        rem = dt - t_used
        if y[_MODE] == ROLLING:
            y, h = _roll_substep(y, p, u, rem)
            t_used += h
            t_roll += h
        elif rem > tiny:
            y, h, snap = _slip_substep(y, p, u, rem, dt)
            t_used += h
            if snap:
                n_ev = _record(events, n_ev, step, t_used, _SLIP_TO_ROLL)
                y = (y[0], y[1], y[2], y[3], y[4], y[5], ROLLING)
                if not _excess(y, p, u) <= 0.0:  # region 2, area 'd': slips again at once
                    n_ev = _record(events, n_ev, step, t_used, _ROLL_TO_SLIP)
                    y, t_used = _start_slip(y, p, u, dt, t_used)
    if not finished:  # pragma: no cover - safety net for an accumulation of events
        rem = dt - t_used
        if rem > tiny:
            if y[_MODE] == ROLLING:
                y = _rk4_rolling(y, p, u, rem)
                t_roll += rem
            else:
                y = _rk4_slipping(y, p, u, rem, towed_wheel_slipping_kernel(y, p, u))
    return _with_rate(y, p), t_roll, n_ev


@jitable
def _creep_step(y, p, u, dt):
    """One creep-law step of one system: RK4 on the creep kernel, then mode 0 and psi' rewritten."""
    k1 = towed_wheel_creep_kernel(y, p, u)
    k2 = towed_wheel_creep_kernel(_axpy(y, 0.5 * dt, k1), p, u)
    k3 = towed_wheel_creep_kernel(_axpy(y, 0.5 * dt, k2), p, u)
    k4 = towed_wheel_creep_kernel(_axpy(y, dt, k3), p, u)
    y1 = _rk4_combine(y, dt, k1, k2, k3, k4)
    return _with_rate((y1[0], y1[1], y1[2], y1[3], y1[4], y1[5], SLIPPING), p)


def _single_run(x, p, u, dt, n, step0, record_every, t_roll, events, xs, coulomb):
    """Run up to n steps of one system (compiled); return (state, t_roll, n_events, done, records, finite).

    ``coulomb`` selects the event stepper, else the creep step. Steps are numbered from ``step0`` (steps
    already done); after every global step that is a multiple of ``record_every`` (0: never) the state
    goes to the next row of ``xs``, and the run stops after a record with a non-finite entry (finite
    False; the check of Model.validity). Events go to the columns of ``events`` (3, size) as (step index
    in this call, offset in the step [s], code) and t_roll accumulates the rolling time; the run stops
    early (done < n) when the event buffer could overflow in the next step.
    """
    y = (x[0], x[1], x[2], x[3], x[4], x[5], x[6])
    n_ev = 0
    done = 0
    n_rec = 0
    finite = True
    room = events.shape[1] - 3 * _MAX_SUBSTEPS
    for i in range(n):
        if n_ev > room:
            break
        if coulomb:
            y, t_r, n_ev = _coulomb_step(y, p, u, dt, i, events, n_ev)
            t_roll = t_roll + t_r
        else:
            y = _creep_step(y, p, u, dt)
        done = i + 1
        if record_every > 0 and (step0 + done) % record_every == 0 and n_rec < xs.shape[0]:
            for j in range(7):
                xs[n_rec, j] = y[j]
                finite = finite and np.isfinite(y[j])
            n_rec += 1
            if not finite:
                break
    out = np.empty(7)
    for j in range(7):
        out[j] = y[j]
    return out, t_roll, n_ev, done, n_rec, finite


@cache
def _compiled_single_run():
    """Return :func:`_single_run` compiled by numba, None without numba.

    Compiling takes ~5 s, so the machine code is cached on disk (numba's cache, next to this file or in
    the user cache directory; it is keyed to this file, so edits here recompile, but edits to the
    helpers in shimmy_ros/integrate/compiled.py need the cache cleared). Loading it takes ~0.5 s.
    """
    if compiled.numba is None:
        return None
    try:
        return compiled.numba.njit(_single_run, cache=True)
    except RuntimeError:  # pragma: no cover - no writable cache location: compile in every process
        return compiled.numba.njit(_single_run)


_NO_RECORDS = np.empty((0, _N_STATE))


def _cols(rows) -> np.ndarray:
    """Stack elementwise results (rows of M values; later ones may be scalars) into an (M, n) array."""
    out = np.empty(np.shape(rows[0]) + (len(rows),))
    for i, r in enumerate(rows):
        out[..., i] = r
    return out


class TowedWheel(Model):
    """Towed wheel on a rigid (or laterally elastic) king pin with Coulomb, linear or nonlinear creep."""

    name = "towed_wheel"
    summary = "towed wheel with dry friction: slipping-rolling transitions (Coulomb set-valued or creep law)"
    source = "antali_towed, system (25) with (15)-(17), (18), (21)"
    parameters = (
        Parameter(
            "caster_length",
            "m",
            0.4,
            0.0,
            math.inf,
            low_open=True,
            description="L, king pin to contact point",
        ),
        Parameter("towing_speed", "m/s", 10.0, 0.0, math.inf, description="v, constant forward speed of A"),
        Parameter("normal_load", "N", 18.75, 0.0, math.inf, low_open=True, description="N, wheel load"),
        Parameter(
            "equivalent_mass_x",
            "kg",
            0.5,
            0.0,
            math.inf,
            low_open=True,
            description="m_x = J_Cy/R^2, wheel spin inertia reduced to the contact point (13)",
        ),
        Parameter(
            "equivalent_mass_y",
            "kg",
            1.458,
            0.0,
            math.inf,
            low_open=True,
            description="m_y = J_Az/L^2, yaw inertia about the king pin reduced to the contact (13)",
        ),
        Parameter(
            "friction_coefficient",
            "1",
            0.8,
            0.0,
            5.0,
            low_open=True,
            description="mu, Coulomb friction coefficient (static = kinetic), also the creep saturation",
        ),
        Parameter(
            "creep_coefficient_x",
            "N s/m",
            100.0,
            0.0,
            math.inf,
            low_open=True,
            description="c_x, longitudinal creep coefficient (18), (21)",
        ),
        Parameter(
            "creep_coefficient_y",
            "N s/m",
            100.0,
            0.0,
            math.inf,
            low_open=True,
            description="c_y, lateral creep coefficient (18), (21)",
        ),
        Parameter(
            "kingpin_lateral_stiffness",
            "N/m",
            0.0,
            0.0,
            math.inf,
            description="k, lateral king-pin spring; 0 = rigid towing point (the paper's model)",
        ),
        Parameter(
            "kingpin_lateral_damping",
            "N s/m",
            0.0,
            0.0,
            math.inf,
            description="b, lateral king-pin damper; needs kingpin_lateral_stiffness > 0",
        ),
        Parameter(
            "lateral_mass",
            "kg",
            2.327,
            0.0,
            math.inf,
            low_open=True,
            description="m, caster + wheel mass moving with the elastic king pin (only if k > 0)",
        ),
        Parameter(
            "caster_first_moment",
            "kg m",
            0.6654,
            description=(
                "S, first mass moment of caster + wheel about the king pin, positive behind it "
                "(only if k > 0)"
            ),
        ),
    )
    states = (
        Signal("caster_angle", "rad", "psi, caster angle from the towing direction (counter-clockwise)"),
        Signal("caster_rate", "rad/s", "psi', kept equal to (-v sin psi + q' cos psi - u_y)/L"),
        Signal("slip_velocity_x", "m/s", "u_x, contact-point slip velocity along the caster (8)"),
        Signal("slip_velocity_y", "m/s", "u_y, contact-point slip velocity across the caster (8)"),
        Signal("kingpin_displacement", "m", "q, lateral king-pin displacement (only if k > 0)"),
        Signal("kingpin_velocity", "m/s", "q', lateral king-pin velocity (only if k > 0)"),
    )
    outputs = (
        Signal("friction_force_x", "N", "T_x on the wheel (rolling: the constraint force)"),
        Signal("friction_force_y", "N", "T_y on the wheel (rolling: the constraint force)"),
        Signal("friction_utilisation", "1", "|T|/(mu N); <= 1 while rolling, 1 when Coulomb-slipping"),
        Signal("rolling", "1", "1 rolling, 0 slipping (creep laws: always 0)"),
        Signal("slip_speed", "m/s", "|u|"),
        Signal("friction_power", "W", "T . u, power of the friction force (<= 0: dissipation)"),
        Signal("road_power", "W", "-v T . X, power the moving road feeds in (vehicle frame)"),
        Signal("energy", "J", "kinetic energy in the vehicle frame + king-pin spring energy"),
        Signal("kingpin_force", "N", "-k q - b q', lateral king-pin force on the caster"),
    )
    internal_state_size = 1
    integrator_order = 4
    default_time_step = 1e-3  # s
    joints = (
        ("caster", "caster_angle", "caster_rate"),
        ("kingpin_lateral", "kingpin_displacement", "kingpin_velocity"),
    )
    wrench_outputs = {"force.x": "friction_force_x", "force.y": "friction_force_y"}
    diagnostic_outputs = ("friction_utilisation", "rolling")
    options = {"contact_law": CONTACT_LAWS}  # noqa: RUF012 - class-level variant table

    def __init__(self, params: Mapping[str, object] | None = None, contact_law: str = "coulomb"):
        """Validate ``params`` and select ``contact_law`` (one of :data:`CONTACT_LAWS`)."""
        if contact_law not in CONTACT_LAWS:
            raise ParameterError(
                f"parameter 'contact_law' = {contact_law!r} is not allowed; "
                f"choose one of {', '.join(CONTACT_LAWS)}"
            )
        self.contact_law = contact_law
        super().__init__(params)

    def _check_consistency(self) -> None:
        """Reject damping without a spring and a mass matrix that is not positive definite."""
        k, b = self.p["kingpin_lateral_stiffness"], self.p["kingpin_lateral_damping"]
        if np.any((k == 0) & (b > 0)):
            raise ParameterError(
                "parameter 'kingpin_lateral_damping' must be 0 when kingpin_lateral_stiffness = 0 "
                "(rigid towing point); allowed range [0, inf) N s/m only with a king-pin spring"
            )
        J = self.p["equivalent_mass_y"] * self.p["caster_length"] ** 2
        bad = (k > 0) & (self.p["caster_first_moment"] ** 2 >= self.p["lateral_mass"] * J)
        if np.any(bad):
            raise ParameterError(
                "parameter 'caster_first_moment' must satisfy S^2 < lateral_mass * equivalent_mass_y * "
                "caster_length^2 (positive-definite mass matrix) when kingpin_lateral_stiffness > 0"
            )

    def with_params(self, **changes: object) -> TowedWheel:
        """Return a new validated model with some parameters changed (same contact law)."""
        merged: dict[str, object] = dict(self.p)
        merged.update(changes)
        return type(self)(merged, contact_law=self.contact_law)

    def simulate_run(self, x0, duration, dt=None, record_every=1, yaw_torque=0.0):
        """Run with :func:`run_with_modes`; extras: contact law, rolling/slipping times, transitions."""
        traj, t_roll, t_slip, transitions = run_with_modes(self, x0, duration, dt, record_every, yaw_torque)
        extras = {
            "contact_law": self.contact_law,
            "time_rolling": t_roll,
            "time_slipping": t_slip,
            "transitions": transitions,
        }
        return traj, extras

    def with_contact_law(self, contact_law: str) -> TowedWheel:
        """Return the same parameter point(s) with another contact law."""
        return type(self)(dict(self.p), contact_law=contact_law)

    # ----------------------------------------------------------------- kernel
    kernel = staticmethod(towed_wheel_creep_kernel)

    def kernel_parameters(self) -> np.ndarray:
        """Return the rows of the elementwise physics' parameter vector (order of ``_KERNEL_ROWS``)."""
        p = self.p
        values = {
            **p,
            "mu_n": p["friction_coefficient"] * p["normal_load"],
            "yaw_inertia": p["equivalent_mass_y"] * p["caster_length"] ** 2,
            "elastic": (p["kingpin_lateral_stiffness"] > 0).astype(float),
            "nonlinear": float(self.contact_law == "nonlinear_creep"),
        }
        return np.stack([np.broadcast_to(values[name], self.ensemble_shape) for name in _KERNEL_ROWS])

    # ----------------------------------------------------------------- helpers on flat arrays
    def _flat(self, x: np.ndarray, yaw_torque: np.ndarray | float = 0.0):
        """Broadcast state, kernel rows and torque to one leading shape: X (M, 7), P, Mk (M,).

        P is the tuple of kernel parameter rows of the M members; a row that is the same for every member
        is a float (cheaper numpy calls; the anywhere() tests on the 0/1 flags then cost nothing).
        """
        x = np.asarray(x, dtype=float)
        if x.shape[-1:] != (_N_STATE,):
            raise ValueError(f"state must end in {_N_STATE} entries, got shape {x.shape}")
        lead = np.broadcast_shapes(x.shape[:-1], self.ensemble_shape, np.shape(yaw_torque))
        X = np.broadcast_to(x, lead + (_N_STATE,)).reshape(-1, _N_STATE).copy()
        cache_ = self.__dict__.setdefault("_flat_cache", {})
        if lead not in cache_:  # parameters never change after construction
            rows = self._kernel_rows()
            n = rows.shape[0]
            rows = rows.reshape((n,) + (1,) * (len(lead) - rows.ndim + 1) + rows.shape[1:])
            full = np.broadcast_to(rows, (n,) + lead).reshape(n, -1)
            cache_[lead] = tuple(float(r[0]) if r.size and np.all(r == r[0]) else r.copy() for r in full)
        P = cache_[lead]
        Mk = np.broadcast_to(np.asarray(yaw_torque, dtype=float), lead).reshape(-1).copy()
        return X, P, Mk, lead

    @staticmethod
    def _sub(P: tuple, idx: np.ndarray) -> tuple:
        return tuple(r[idx] if isinstance(r, np.ndarray) else r for r in P)

    @staticmethod
    def _sync_rate(X: np.ndarray, P: np.ndarray) -> None:
        X[:, _RATE] = _caster_rate(X.T, P)

    # ----------------------------------------------------------------- public dynamics
    def rhs(self, x: np.ndarray, yaw_torque: np.ndarray | float = 0.0) -> np.ndarray:
        """Return dx/dt; Coulomb members use the mode entry (rolling: u' = 0 with T = T*).

        The caster_rate entry is psi'' (true derivative of psi'); the mode entry has derivative 0.
        """
        X, P, Mk, lead = self._flat(x, yaw_torque)
        if self.contact_law != "coulomb":
            return _cols(towed_wheel_creep_kernel(X.T, P, Mk)).reshape(lead + (_N_STATE,))
        rolling = X[:, _MODE] > 0.5
        D = np.empty_like(X)
        for kern, idx in (
            (towed_wheel_rolling_kernel, np.nonzero(rolling)[0]),
            (towed_wheel_slipping_kernel, np.nonzero(~rolling)[0]),
        ):
            if idx.size:
                D[idx] = _cols(kern(X[idx].T, self._sub(P, idx), Mk[idx]))
        return D.reshape(lead + (_N_STATE,))

    def step(self, x: np.ndarray, dt: float, yaw_torque: np.ndarray | float = 0.0) -> np.ndarray:
        """Advance one fixed step ``dt`` [s] through numpy (any ensemble); Coulomb events inside the step.

        This is the reference path; :meth:`advance` steps a single system compiled, to round-off the same.
        """
        return self.step_with_events(x, dt, yaw_torque)[0]

    def advance(
        self, x: np.ndarray, dt: float, n_steps: int, yaw_torque: np.ndarray | float = 0.0
    ) -> np.ndarray:
        """Advance ``n_steps`` fixed steps of ``dt`` [s] with a constant ``yaw_torque`` [N m].

        A single system steps as compiled code when numba is there (creep laws: RK4 on the creep kernel;
        Coulomb: the event stepper on the rolling/slipping kernels), to round-off the numbers of the
        numpy :meth:`step`, which loops otherwise (ensembles, no numba).
        """
        if self._compiled_single(x, yaw_torque):
            x = np.asarray(x, dtype=float)  # read only: the compiled run returns a new array
            return self._run_compiled(x, float(dt), int(n_steps), float(yaw_torque))[0]
        for _ in range(n_steps):
            x = self.step(x, dt, yaw_torque)
        return x

    def _compiled_single(self, x: np.ndarray, yaw_torque: np.ndarray | float) -> bool:
        """Return True if ``x`` is one system that the compiled path can step (numba installed)."""
        if not compiled.HAVE_NUMBA or self.ensemble_shape != ():
            return False
        if not isinstance(yaw_torque, float | int) and np.ndim(yaw_torque) != 0:
            return False
        return (x.shape if isinstance(x, np.ndarray) else np.shape(x)) == (_N_STATE,)

    def _run_compiled(self, x, dt, n, u, step0=0, record_every=0, t_roll=0.0, xs=_NO_RECORDS):
        """Run n compiled steps of one system (see :func:`_single_run`, resumed while its buffer fills).

        Returns (x, t_roll, events, done, records, finite); events are (0-based step index in this
        run, offset in that step [s], from mode, to mode).
        """
        run = _compiled_single_run()
        buf = self.__dict__.get("_event_buffer")
        if buf is None:
            buf = self._event_buffer = np.zeros((3, _EVENT_BUFFER))
        p = self._kernel_rows()
        coulomb = self.contact_law == "coulomb"
        t_roll = float(t_roll)
        events = []
        done = n_rec = 0
        while True:
            x, t_roll, n_ev, d, r, finite = run(
                x, p, u, dt, n - done, step0 + done, record_every, t_roll, buf, xs[n_rec:], coulomb
            )
            events.extend(
                (done + int(buf[0, e]), float(buf[1, e]), *_EVENT_NAMES[int(buf[2, e])]) for e in range(n_ev)
            )
            done += d
            n_rec += r
            if done >= n or not finite:
                return x, t_roll, events, done, n_rec, finite

    def step_with_events(
        self, x: np.ndarray, dt: float, yaw_torque: np.ndarray | float = 0.0
    ) -> tuple[np.ndarray, StepReport]:
        """Advance one step (numpy, any ensemble) and report the rolling time per member and the transitions.

        Events are (flat member index, time offset in the step [s], from mode, to mode). Creep laws have
        no modes: RK4 on the smooth rhs, no rolling time, no events. A slipping flag with exactly zero slip
        (a hand-made state) is first set to rolling without recording a transition.
        """
        X, P, Mk, lead = self._flat(x, yaw_torque)
        M = X.shape[0]
        if self.contact_law != "coulomb":
            X = rk4_step(lambda y: _cols(towed_wheel_creep_kernel(y.T, P, Mk)), X, dt)
            _creep_project(X.T, P)
            return X.reshape(lead + (_N_STATE,)), StepReport(np.zeros(lead))
        X[:, _MODE] = np.where(X[:, _MODE] > 0.5, ROLLING, SLIPPING)
        roll0 = X[:, _MODE] == ROLLING
        X[roll0, _UX] = 0.0
        X[roll0, _UY] = 0.0
        X[(X[:, _UX] == 0) & (X[:, _UY] == 0), _MODE] = ROLLING
        self._sync_rate(X, P)
        t_used = np.zeros(M)
        t_roll = np.zeros(M)
        events: list[tuple[int, float, str, str]] = []

        def record(idx, frm, to):
            events.extend((int(i), float(t_used[i]), _MODE_NAMES[frm], _MODE_NAMES[to]) for i in idx)

        def start_slip(idx):
            """Seed a slip along the repelling limit direction at the members ``idx`` (u = 0 there)."""
            tau0 = np.minimum(_SEED_FRACTION * dt, np.maximum(dt - t_used[idx], 0.0))
            X[idx] = _cols(_seed_slip(X[idx].T, self._sub(P, idx), Mk[idx], tau0))
            t_used[idx] += tau0

        for _ in range(_MAX_SUBSTEPS):
            rem = dt - t_used
            active = rem > 1e-12 * dt
            if not active.any():
                break
            # Rolling members whose required force left the cone start slipping now.
            ri = np.nonzero(active & (X[:, _MODE] == ROLLING))[0]
            if ri.size:
                out = ri[_excess(X[ri].T, self._sub(P, ri), Mk[ri]) > 0]
                if out.size:
                    record(out, ROLLING, SLIPPING)
                    start_slip(out)
            rem = dt - t_used
            ri = np.nonzero(active & (X[:, _MODE] == ROLLING))[0]
            if ri.size:
                h = self._roll_phase(X, ri, rem[ri], P, Mk)
                t_used[ri] += h
                t_roll[ri] += h
            si = np.nonzero(active & (X[:, _MODE] == SLIPPING) & (rem > 1e-12 * dt))[0]
            if si.size:
                arrived = self._slip_phase(X, si, rem[si], P, Mk, t_used, dt)
                if arrived.size:
                    stick = arrived[_excess(X[arrived].T, self._sub(P, arrived), Mk[arrived]) <= 0]
                    again = np.setdiff1d(arrived, stick)
                    record(arrived, SLIPPING, ROLLING)
                    X[arrived, _MODE] = ROLLING
                    if again.size:
                        record(again, ROLLING, SLIPPING)
                        start_slip(again)
        else:  # pragma: no cover - safety net for an accumulation of events
            self._finish_plainly(X, P, Mk, dt - t_used, t_roll, 1e-12 * dt)
        self._sync_rate(X, P)
        events.sort(key=lambda e: (e[1], e[0]))
        return X.reshape(lead + (_N_STATE,)), StepReport(t_roll.reshape(lead), events)

    @staticmethod
    def _rk4_mode(kern, X, P, Mk, h):
        """One RK4 step of ``kern`` (rolling or slipping kernel) with per-member steps ``h``."""
        return rk4_step(lambda y: _cols(kern(y.T, P, Mk)), X, h[:, None])

    def _finish_plainly(self, X, P, Mk, rem, t_roll, tiny) -> None:
        """Finish the members with time left by one RK4 sub-step in their current mode."""
        left = np.nonzero(rem > tiny)[0]
        rolling = X[:, _MODE] == ROLLING
        for kern, idx in (
            (towed_wheel_rolling_kernel, left[rolling[left]]),
            (towed_wheel_slipping_kernel, left[~rolling[left]]),
        ):
            if idx.size:
                X[idx] = self._rk4_mode(kern, X[idx], self._sub(P, idx), Mk[idx], rem[idx])
        t_roll[left] += np.where(rolling[left], rem[left], 0.0)

    def _roll_phase(self, X, idx, h, P, Mk) -> np.ndarray:
        """Advance rolling members by ``h`` or, if |T*| leaves the cone, to just past the crossing."""
        Ps, Ms = self._sub(P, idx), Mk[idx]
        X0 = X[idx]
        kern = towed_wheel_rolling_kernel
        X1 = self._rk4_mode(kern, X0, Ps, Ms, h)
        bad = np.nonzero(_excess(X1.T, Ps, Ms) > 0)[0]
        if bad.size:
            Pb, Mb, Xb = self._sub(Ps, bad), Ms[bad], X0[bad]
            lo, hi = np.zeros(bad.size), h[bad].copy()
            for _ in range(_BISECTIONS):
                mid = 0.5 * (lo + hi)
                out = _excess(self._rk4_mode(kern, Xb, Pb, Mb, mid).T, Pb, Mb) > 0
                lo, hi = np.where(out, lo, mid), np.where(out, mid, hi)
            X1[bad] = self._rk4_mode(kern, Xb, Pb, Mb, hi)
            h = h.copy()
            h[bad] = hi
        X1[:, _UX] = 0.0
        X1[:, _UY] = 0.0
        self._sync_rate(X1, Ps)
        X[idx] = X1
        return h

    def _slip_phase(self, X, idx, rem, P, Mk, t_used, dt) -> np.ndarray:
        """One slipping sub-step per member; return the members whose slip reached zero (u set to 0).

        A member whose time-to-zero |u|/(-d|u|/dt) is below _SNAP_FRACTION * dt (and within the step)
        is moved there linearly instead of taking a sub-step (:func:`_slip_probe`).
        """
        Ps, Ms = self._sub(P, idx), Mk[idx]
        X0 = X[idx]
        d0, h, snap = _slip_probe(X0.T, Ps, Ms, rem, dt)
        D0 = _cols(d0)

        def f(y):
            return _cols(towed_wheel_slipping_kernel(y.T, Ps, Ms))

        # Classical RK4 with the already computed first stage.
        hh = h[:, None]
        k2 = f(X0 + 0.5 * hh * D0)
        k3 = f(X0 + 0.5 * hh * k2)
        k4 = f(X0 + hh * k3)
        X1 = X0 + (hh / 6.0) * (D0 + 2.0 * k2 + 2.0 * k3 + k4)
        if snap.any():
            X1[snap] = X0[snap] + hh[snap] * D0[snap]
            X1[snap, _UX] = 0.0
            X1[snap, _UY] = 0.0
        self._sync_rate(X1, Ps)
        X[idx] = X1
        t_used[idx] += h
        return idx[snap]

    # ----------------------------------------------------------------- state
    def initial_state(self, **public: float) -> np.ndarray:
        """Return a state with some public states set; Coulomb members with zero slip start rolling.

        Values may be arrays (an ensemble of initial conditions, broadcast with the parameter ensemble).

        ``caster_rate`` without ``slip_velocity_y`` sets u_y = -L psi' - v sin psi + q' cos psi; giving both
        must be consistent. The stored caster_rate always equals psi' of the state.
        """
        values = {self.state_index(k): np.asarray(v, dtype=float) for k, v in public.items()}
        lead = np.broadcast_shapes(self.ensemble_shape, *(v.shape for v in values.values()))
        x = np.zeros(lead + (self.state_size,))
        for i, value in values.items():
            x[..., i] = value
        X, P, _, lead = self._flat(x)
        if "caster_rate" in public:
            r = X[:, _RATE].copy()
            qd = P[_ELASTIC] * X[:, _QD]
            uy = -P[_L] * r - P[_V] * np.sin(X[:, _PSI]) + qd * np.cos(X[:, _PSI])
            if "slip_velocity_y" in public and not np.allclose(uy, X[:, _UY], rtol=1e-12, atol=1e-12):
                raise ParameterError(
                    "states 'caster_rate' and 'slip_velocity_y' are inconsistent: psi' = "
                    "(-v sin psi + q' cos psi - u_y)/L; give only one of them"
                )
            X[:, _UY] = uy
        self._sync_rate(X, P)
        if self.contact_law == "coulomb":
            X[:, _MODE] = np.where((X[:, _UX] == 0) & (X[:, _UY] == 0), ROLLING, SLIPPING)
        return X.reshape(lead + (_N_STATE,))

    def apply_yaw_rate_kick(self, x: np.ndarray, delta_rate: float | np.ndarray) -> np.ndarray:
        """Return the state after an impulsive king-pin torque that changes psi' by ``delta_rate`` [rad/s].

        Friction (Coulomb or creep) is bounded, so it gives no impulse: the slip jumps by
        du_y = -L delta (rigid king pin; elastic: q' also jumps by S cos psi delta/m and
        du = (sin psi, cos psi) dq' - (0, L delta)), and a rolling Coulomb wheel starts slipping.
        """
        X, P, _, lead = self._flat(x)
        d = np.broadcast_to(np.asarray(delta_rate, dtype=float), lead).reshape(-1)
        s, c = np.sin(X[:, _PSI]), np.cos(X[:, _PSI])
        dqd = P[_ELASTIC] * P[_S] * c * d / P[_M]
        X[:, _QD] += dqd
        X[:, _UX] += s * dqd
        X[:, _UY] += c * dqd - P[_L] * d
        if self.contact_law == "coulomb":
            moved = (X[:, _UX] != 0) | (X[:, _UY] != 0)
            X[:, _MODE] = np.where(moved, SLIPPING, X[:, _MODE])
        self._sync_rate(X, P)
        return X.reshape(lead + (_N_STATE,))

    def mode(self, x: np.ndarray) -> np.ndarray:
        """Return 1.0 where the member rolls, 0.0 where it slips (creep laws: 0)."""
        return np.asarray(x, dtype=float)[..., _MODE].copy()

    # ----------------------------------------------------------------- outputs
    def output_values(self, x: np.ndarray, yaw_torque: np.ndarray | float = 0.0) -> dict[str, np.ndarray]:
        """Return contact forces, utilisation, mode, slip speed, powers, energy and king-pin force.

        ``yaw_torque`` [N m] enters the constraint force of rolling Coulomb members.
        """
        X, P, Mk, lead = self._flat(x, yaw_torque)
        rows = X.T
        mc = _mech(rows, P, Mk)
        if self.contact_law == "coulomb":
            rolling = X[:, _MODE] > 0.5
            tsx, tsy = _required_force(mc)
            slx, sly = _coulomb_slip_force(rows, P, mc)
            tx, ty = np.where(rolling, tsx, slx), np.where(rolling, tsy, sly)
        else:
            rolling = np.zeros(X.shape[0], bool)
            tx, ty = _creep_force(rows, P)
        ux, uy = np.where(rolling, 0.0, X[:, _UX]), np.where(rolling, 0.0, X[:, _UY])
        v = P[_V]
        s, c, p, q, qd = mc[_SIN], mc[_COS], mc[_YAW_RATE], mc[_KP_Q], mc[_KP_QD]
        elastic = P[_ELASTIC] > 0.5
        spin = v * c + qd * s - ux  # R theta'
        energy = (
            0.5 * P[_MX] * spin**2
            + 0.5 * P[_J] * p**2
            + np.where(elastic, 0.5 * P[_M] * qd**2 - P[_S] * c * qd * p + 0.5 * P[_K] * q**2, 0.0)
        )
        out = {
            "friction_force_x": tx,
            "friction_force_y": ty,
            "friction_utilisation": np.hypot(tx, ty) / P[_MUN],
            "rolling": rolling.astype(float),
            "slip_speed": np.hypot(ux, uy),
            "friction_power": tx * ux + ty * uy,
            "road_power": -v * (tx * c - ty * s),
            "energy": energy,
            "kingpin_force": np.where(elastic, mc[_KP_FORCE], 0.0),
        }
        return {k: np.broadcast_to(val, (X.shape[0],)).reshape(lead).copy() for k, val in out.items()}

    # ----------------------------------------------------------------- paper quantities
    def tangency_angle(self) -> np.ndarray | float:
        """Return psi_T = mu N L/(v^2 m_y) [rad] (57): rolling stops being sustainable (linearised)."""
        p = self.p
        with np.errstate(divide="ignore"):
            val = (
                p["friction_coefficient"]
                * p["normal_load"]
                * p["caster_length"]
                / (p["towing_speed"] ** 2 * p["equivalent_mass_y"])
            )
        return float(val) if self.ensemble_shape == () else val

    def pitchfork_angle(self) -> np.ndarray | float:
        """Return psi_P = mu N L/(v^2 m_hat) [rad] (56), 1/m_hat = 1/m_x - 1/m_y; inf if m_hat <= 0."""
        p = self.p
        inv_mhat = 1.0 / p["equivalent_mass_x"] - 1.0 / p["equivalent_mass_y"]
        with np.errstate(divide="ignore", invalid="ignore"):
            val = (
                p["friction_coefficient"]
                * p["normal_load"]
                * p["caster_length"]
                * inv_mhat
                / p["towing_speed"] ** 2
            )
        val = np.where(inv_mhat > 0, val, np.inf)
        return float(val) if self.ensemble_shape == () else val

    def rolling_limit_angle(self) -> np.ndarray | float:
        """Return the smallest psi in (0, pi/2] [rad] where rolling needs |T*| = mu N (rigid pin, M = 0).

        Exact version of psi_T: (v^2 sin psi/L) sqrt(m_x^2 sin^2 psi + m_y^2 cos^2 psi) = mu N; inf if
        rolling is admissible at every angle up to pi/2.
        """
        p = {k: v[..., None] for k, v in self.p.items()}
        grid = np.linspace(0.0, 0.5 * math.pi, 4001)

        def excess(psi):
            s, c = np.sin(psi), np.cos(psi)
            need = (
                p["towing_speed"] ** 2
                * s
                / p["caster_length"]
                * np.hypot(p["equivalent_mass_x"] * s, p["equivalent_mass_y"] * c)
            )
            return need - p["friction_coefficient"] * p["normal_load"]

        e = excess(np.broadcast_to(grid, self.ensemble_shape + grid.shape))
        above = e > 0
        has = above.any(-1)
        k = np.argmax(above, -1)
        lo = grid[np.maximum(k - 1, 0)][..., None]
        hi = grid[k][..., None]
        for _ in range(60):
            mid = 0.5 * (lo + hi)
            up = excess(mid) > 0
            lo, hi = np.where(up, lo, mid), np.where(up, mid, hi)
        val = np.where(has, 0.5 * (lo + hi)[..., 0], np.inf)
        return float(val) if self.ensemble_shape == () else val

    def limit_directions(self, caster_angle: float) -> list[dict]:
        """Return the limit directions (Definition 1) of the Coulomb field at u = 0, psi = caster_angle.

        Rigid towing point, zero torque, single parameter point. Each entry: ``phi`` [rad] in (-pi, pi],
        ``R`` [m/s^2] (41), ``dV`` = dV/dphi [m/s^2] (42), ``kind`` attracting (R < 0) / repelling,
        ``type`` dominant (R dV > 0) / isolated. V and R come from the model's own limit vector field
        f*(phi) = a - mu N B n(phi), i.e. (35).
        """
        if self.ensemble_shape != ():
            raise ParameterError("limit_directions() needs a single parameter point, not an ensemble")
        P = self._kernel_rows().copy()
        P[[_K, _B, _ELASTIC]] = 0.0  # rigid towing point
        x = np.zeros(_N_STATE)
        x[_PSI] = caster_angle
        mc = _mech(x, P, 0.0)
        mu_n = float(P[_MUN])
        ax, ay, b11, b12, b22 = (float(mc[k]) for k in (_AX, _AY, _B11, _B12, _B22))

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

    # ----------------------------------------------------------------- linear
    def jacobian(self, x0: np.ndarray | None = None, eps: float = 1e-7) -> np.ndarray:
        """Return the numerical Jacobian of ``rhs`` at ``x0`` (default: straight rolling, mode rolling)."""
        return super().jacobian(self.initial_state() if x0 is None else x0, eps)

    def characteristic_roots(self) -> np.ndarray:
        """Return the roots of straight rolling [1/s], rightmost first.

        Creep laws, rigid king pin: (30), lambda_1 = -c_x/m_x and the roots of lambda^2 + (c_y/m_y) lambda
        + c_y v/(m_y L). Coulomb, rigid: the rolling root -v/L of (36). Elastic king pin: eigenvalues of
        the Jacobian in the independent coordinates (psi, u, q, q') (Coulomb: rolling, (psi, q, q')).
        """
        if self.ensemble_shape != ():
            raise ParameterError("characteristic_roots() needs a single parameter point, not an ensemble")
        p = self.params
        v, L = p["towing_speed"], p["caster_length"]
        rigid = p["kingpin_lateral_stiffness"] == 0
        if rigid and self.contact_law == "coulomb":
            return np.array([-v / L], dtype=complex)
        if rigid:
            cy_my = p["creep_coefficient_y"] / p["equivalent_mass_y"]
            quad = np.roots([1.0, cy_my, cy_my * v / L])
            return sort_rightmost(
                np.concatenate([[-p["creep_coefficient_x"] / p["equivalent_mass_x"]], quad])
            )
        coords = [_PSI, _Q, _QD] if self.contact_law == "coulomb" else [_PSI, _UX, _UY, _Q, _QD]
        x0 = self.initial_state()
        n = len(coords)
        jac = np.empty((n, n))
        for j, cj in enumerate(coords):
            h = np.zeros(_N_STATE)
            h[cj] = 1e-7
            jac[:, j] = (self.rhs(x0 + h)[coords] - self.rhs(x0 - h)[coords]) / 2e-7
        return sort_rightmost(np.linalg.eigvals(jac))


def run_with_modes(
    model: TowedWheel,
    x0: np.ndarray,
    duration: float,
    dt: float | None = None,
    record_every: int = 1,
    yaw_torque: float | np.ndarray = 0.0,
    compiled_path: bool | None = None,
):
    """Integrate like :func:`shimmy_ros.integrate.fixed_step.simulate` and account for the Coulomb modes.

    Returns ``(trajectory, time_rolling, time_slipping, transitions)``: times [s] spent rolling and
    slipping (floats for one system, arrays of the ensemble shape otherwise; creep laws: 0 rolling)
    and the transitions in time order as dicts ``{"t": s, "from": "rolling"|"slipping", "to": ...,
    "member": index tuple (() for one system)}``.

    A single system runs compiled (numba) unless ``compiled_path`` is False (the numpy
    :meth:`TowedWheel.step_with_events` loop, also used for ensembles); True demands the compiled path.
    """
    dt = model.default_time_step if dt is None else float(dt)
    if not dt > 0:
        raise ValueError(f"time step dt must be > 0 s, got {dt}")
    if not duration >= 0:
        raise ValueError(f"duration must be >= 0 s, got {duration}")
    fast = compiled_path is not False and model._compiled_single(x0, yaw_torque)
    if compiled_path and not fast:
        raise ValueError("the compiled path needs numba and a single system with a scalar yaw_torque")
    n_steps = int(round(duration / dt))
    n_rec = n_steps // record_every + 1
    x = np.array(x0, dtype=float, copy=True)
    xs = np.empty((n_rec,) + x.shape)
    xs[0] = x
    lead = x.shape[:-1]
    t_roll = np.zeros(np.broadcast_shapes(lead, model.ensemble_shape))
    transitions: list[dict] = []
    reason = ""
    k = 0
    done = 0
    if fast:
        # With the plain finite check of Model.validity the compiled run checks each record itself and
        # runs to the end in one call; a model with its own validity() gets it called at every record.
        plain = type(model).validity is Model.validity
        u = float(yaw_torque)
        t_roll = float(t_roll)
        while done < n_steps:
            n = n_steps - done if plain else min(record_every - done % record_every, n_steps - done)
            x, t_roll, events, d, n_new, finite = model._run_compiled(
                x, dt, n, u, done, record_every, t_roll, xs[k + 1 :]
            )
            for j, off, frm, to in events:
                transitions.append({"t": (done + j) * dt + off, "from": frm, "to": to, "member": ()})
            done += d
            k += n_new
            if n_new and not (plain and finite):
                ok, reason = model.validity(xs[k])
                if not ok:
                    break
    else:
        for i in range(1, n_steps + 1):
            t_start = (i - 1) * dt
            x, rep = model.step_with_events(x, dt, yaw_torque)
            t_roll = t_roll + rep.time_rolling
            done = i
            for flat, off, frm, to in rep.events:
                member = tuple(int(j) for j in np.unravel_index(flat, t_roll.shape)) if t_roll.shape else ()
                transitions.append({"t": t_start + off, "from": frm, "to": to, "member": member})
            if i % record_every == 0:
                k += 1
                xs[k] = x
                ok, reason = model.validity(x)
                if not ok:
                    break
    total = done * dt
    t_roll = np.minimum(t_roll, total)  # round-off of the summed sub-step lengths
    t_slip = np.maximum(total - t_roll, 0.0)
    if t_roll.shape == ():
        t_roll, t_slip = float(t_roll), float(t_slip)
    traj = Trajectory(t=np.arange(k + 1) * dt * record_every, x=xs[: k + 1], stopped_reason=reason)
    return traj, t_roll, t_slip, transitions
