"""Towed wheel with dry friction: slipping-rolling transitions of a rigid caster (Antali & Stepan).

Source: /work/shared/seeds/towed_wheel_nonsmooth_slip_roll.txt ("On the nonsmooth dynamics of towed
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
sub-steps (about 0.2-0.3 s of CPU for one slip episode of the Figs 9-11 scenarios); rolling steps and
large-slip steps cost one RK4 step. Measured self-convergence (psi0 = 0.096): psi order about 4, the
fast u_x component order about 2 (tiny transient where sub-steps grow into full steps; 1e-8 m/s at dt).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field

import numpy as np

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


@dataclass
class StepReport:
    """What happened inside one step: rolling time per member [s] and transitions (flat index, offset)."""

    time_rolling: np.ndarray
    events: list[tuple[int, float, str, str]] = field(default_factory=list)


def _tanhc(y: np.ndarray) -> np.ndarray:
    """Return tanh(y)/y, smooth at y = 0."""
    y = np.asarray(y, dtype=float)
    small = np.abs(y) < 1e-4
    safe = np.where(small, 1.0, y)
    return np.where(small, 1.0 - y * y / 3.0, np.tanh(safe) / safe)


class TowedWheel(Model):
    """Towed wheel on a rigid (or laterally elastic) king pin with Coulomb, linear or nonlinear creep."""

    name = "towed_wheel"
    summary = "towed wheel with dry friction: slipping-rolling transitions (Coulomb set-valued or creep law)"
    source = "towed_wheel_nonsmooth_slip_roll.txt, system (25) with (15)-(17), (18), (21)"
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

    # ----------------------------------------------------------------- helpers on flat arrays
    def _flat(self, x: np.ndarray, yaw_torque: np.ndarray | float = 0.0):
        """Broadcast state, parameters and torque to one leading shape and flatten to (M, ...)."""
        x = np.asarray(x, dtype=float)
        if x.shape[-1:] != (_N_STATE,):
            raise ValueError(f"state must end in {_N_STATE} entries, got shape {x.shape}")
        lead = np.broadcast_shapes(x.shape[:-1], self.ensemble_shape, np.shape(yaw_torque))
        X = np.broadcast_to(x, lead + (_N_STATE,)).reshape(-1, _N_STATE).copy()
        cache = self.__dict__.setdefault("_flat_cache", {})
        if lead not in cache:  # parameters never change after construction
            cache[lead] = {k: np.broadcast_to(v, lead).reshape(-1).copy() for k, v in self.p.items()}
        P = cache[lead]
        Mk = np.broadcast_to(np.asarray(yaw_torque, dtype=float), lead).reshape(-1).copy()
        return X, P, Mk, lead

    @staticmethod
    def _sub(P: dict, idx: np.ndarray) -> dict:
        first = next(iter(P.values()))
        if idx.size == first.size and (idx.size == 0 or idx[-1] == idx.size - 1):
            return P  # idx is arange(M): every member
        return {k: v[idx] for k, v in P.items()}

    @staticmethod
    def _mech(X: np.ndarray, P: dict, Mk: np.ndarray) -> dict:
        """Kinematics and the affine slip dynamics u' = a + B T (and q'', psi'' = ... + G T)."""
        L, v = P["caster_length"], P["towing_speed"]
        comp = P["kingpin_lateral_stiffness"] > 0
        psi, uy = X[..., _PSI], X[..., _UY]
        if not comp.any():  # rigid towing point: (25) directly, B = diag(1/m_x, 1/m_y)
            s, c = np.sin(psi), np.cos(psi)
            w = v * s + uy
            my_l = P["equivalent_mass_y"] * L
            return {
                "comp": False, "s": s, "c": c, "p": -w / L, "q": 0.0, "qd": 0.0, "fq": 0.0,
                "qdd0": 0.0, "pdd0": Mk / (my_l * L), "g11": 0.0, "g12": 0.0, "g21": 0.0, "g22": -1.0 / my_l,
                "ax": w * v * s / L, "ay": w * v * c / L - Mk / my_l,
                "b11": 1.0 / P["equivalent_mass_x"], "b12": 0.0, "b22": 1.0 / P["equivalent_mass_y"],
            }  # fmt: skip
        q = np.where(comp, X[..., _Q], 0.0)
        qd = np.where(comp, X[..., _QD], 0.0)
        s, c = np.sin(psi), np.cos(psi)
        p = (-v * s + qd * c - uy) / L
        J = P["equivalent_mass_y"] * L**2
        m, S = P["lateral_mass"], P["caster_first_moment"]
        det = np.where(comp, m * J - (S * c) ** 2, 1.0)
        # Inverse mass matrix of (q, psi); a rigid king pin is the limit m -> inf.
        i11 = np.where(comp, J / det, 0.0)
        i12 = np.where(comp, S * c / det, 0.0)
        i22 = np.where(comp, m / det, 1.0 / J)
        fq = -P["kingpin_lateral_stiffness"] * q - P["kingpin_lateral_damping"] * qd
        q0 = fq - S * s * p**2
        qdd0 = i11 * q0 + i12 * Mk
        pdd0 = i12 * q0 + i22 * Mk
        # Generalised friction forces Q = G T with G = [[s, c], [0, -L]]; MG = M^-1 G.
        g11, g12 = i11 * s, i11 * c - i12 * L
        g21, g22 = i12 * s, i12 * c - i22 * L
        return {
            "comp": comp,
            "s": s,
            "c": c,
            "p": p,
            "q": q,
            "qd": qd,
            "fq": fq,
            "qdd0": qdd0,
            "pdd0": pdd0,
            "g11": g11,
            "g12": g12,
            "g21": g21,
            "g22": g22,
            "ax": -v * s * p + qd * c * p + s * qdd0,
            "ay": -v * c * p - qd * s * p + c * qdd0 - L * pdd0,
            "b11": s * g11 + 1.0 / P["equivalent_mass_x"],
            "b12": s * g12,
            "b22": c * g12 - L * g22,
        }

    @staticmethod
    def _required_force(mc: dict) -> tuple[np.ndarray, np.ndarray]:
        """Constraint force T* = -B^-1 a that keeps u' = 0 (rolling)."""
        det = mc["b11"] * mc["b22"] - mc["b12"] ** 2
        tx = -(mc["b22"] * mc["ax"] - mc["b12"] * mc["ay"]) / det
        ty = -(-mc["b12"] * mc["ax"] + mc["b11"] * mc["ay"]) / det
        return tx, ty

    def _law_force(self, X: np.ndarray, P: dict, mc: dict, rolling: np.ndarray | None):
        """Friction force of the contact law; Coulomb rolling members get the constraint force."""
        ux, uy = X[..., _UX], X[..., _UY]
        mu_n = P["friction_coefficient"] * P["normal_load"]
        if self.contact_law == "linear_creep":
            return -P["creep_coefficient_x"] * ux, -P["creep_coefficient_y"] * uy
        if rolling is not None and rolling.all():
            return self._required_force(mc)
        speed = np.hypot(ux, uy)
        if self.contact_law == "nonlinear_creep":
            cx, cy = P["creep_coefficient_x"], P["creep_coefficient_y"]
            return -cx * ux * _tanhc(cx * speed / mu_n), -cy * uy * _tanhc(cy * speed / mu_n)
        moving = speed > 0
        if moving.all() and (rolling is None or not rolling.any()):
            return -mu_n * ux / speed, -mu_n * uy / speed
        tsx, tsy = self._required_force(mc)
        safe = np.where(moving, speed, 1.0)
        # At u = 0 without the rolling flag the law is set-valued; take T* clipped to the cone.
        clip = np.minimum(1.0, mu_n / np.maximum(np.hypot(tsx, tsy), 1e-300))
        tx = np.where(moving, -mu_n * ux / safe, tsx * clip)
        ty = np.where(moving, -mu_n * uy / safe, tsy * clip)
        if rolling is not None:
            tx, ty = np.where(rolling, tsx, tx), np.where(rolling, tsy, ty)
        return tx, ty

    @staticmethod
    def _deriv_with_force(X: np.ndarray, mc: dict, tx, ty, rolling) -> np.ndarray:
        D = np.zeros_like(X)
        D[..., _PSI] = mc["p"]
        D[..., _RATE] = mc["pdd0"] + mc["g21"] * tx + mc["g22"] * ty
        if rolling is None or not rolling.all():
            dux = mc["ax"] + mc["b11"] * tx + mc["b12"] * ty
            duy = mc["ay"] + mc["b12"] * tx + mc["b22"] * ty
            if rolling is not None:
                dux, duy = np.where(rolling, 0.0, dux), np.where(rolling, 0.0, duy)
            D[..., _UX], D[..., _UY] = dux, duy
        if mc["comp"] is not False:
            qdd = mc["qdd0"] + mc["g11"] * tx + mc["g12"] * ty
            D[..., _Q] = np.where(mc["comp"], mc["qd"], 0.0)
            D[..., _QD] = np.where(mc["comp"], qdd, 0.0)
        return D

    def _deriv(self, X: np.ndarray, P: dict, Mk: np.ndarray, rolling) -> np.ndarray:
        if rolling is not None and rolling.all() and not (P["kingpin_lateral_stiffness"] > 0).any():
            # Rigid rolling (36): psi' = -(v/L) sin psi, psi'' = -(v/L) cos psi psi'; u stays 0.
            D = np.zeros_like(X)
            k = P["towing_speed"] / P["caster_length"]
            D[:, _PSI] = -k * np.sin(X[:, _PSI])
            D[:, _RATE] = -k * np.cos(X[:, _PSI]) * D[:, _PSI]
            return D
        rigid = not (P["kingpin_lateral_stiffness"] > 0).any()
        if rigid and (rolling is None or not rolling.any()):
            ux, uy = X[:, _UX], X[:, _UY]
            if self.contact_law != "coulomb" or ((ux != 0) | (uy != 0)).all():
                # Rigid slipping / creeping: (25) written out (the generic path below gives the same).
                tx, ty = self._law_force(X, P, None, None)
                L, v = P["caster_length"], P["towing_speed"]
                s, c = np.sin(X[:, _PSI]), np.cos(X[:, _PSI])
                D = np.zeros_like(X)
                w = (v * s + uy) / L
                D[:, _PSI] = -w
                D[:, _UX] = w * v * s + tx / P["equivalent_mass_x"]
                D[:, _UY] = w * v * c + (ty - Mk / L) / P["equivalent_mass_y"]
                D[:, _RATE] = (v * c * w - D[:, _UY]) / L
                return D
        mc = self._mech(X, P, Mk)
        tx, ty = self._law_force(X, P, mc, rolling)
        return self._deriv_with_force(X, mc, tx, ty, rolling)

    def _excess(self, X: np.ndarray, P: dict, Mk: np.ndarray) -> np.ndarray:
        """Return |T*|/(mu N) - 1: > 0 means rolling cannot be sustained."""
        tx, ty = self._required_force(self._mech(X, P, Mk))
        return np.hypot(tx, ty) / (P["friction_coefficient"] * P["normal_load"]) - 1.0

    @staticmethod
    def _sync_rate(X: np.ndarray, P: dict) -> None:
        comp = P["kingpin_lateral_stiffness"] > 0
        qd = np.where(comp, X[..., _QD], 0.0)
        X[..., _RATE] = (
            -P["towing_speed"] * np.sin(X[..., _PSI]) + qd * np.cos(X[..., _PSI]) - X[..., _UY]
        ) / (P["caster_length"])

    def _repelling_direction(self, X: np.ndarray, P: dict, Mk: np.ndarray):
        """Return (n_x, n_y, R) of the repelling limit direction at u = 0 (requires |T*| > mu N).

        Solves a = (mu N B + R I) n, |n| = 1, R > 0: in B's eigenbasis sum alpha_i^2/(mu N b_i + R)^2 = 1,
        decreasing in R > 0, so bisection on [0, |a|] finds the unique root.
        """
        mc = self._mech(X, P, Mk)
        mu_n = P["friction_coefficient"] * P["normal_load"]
        b11, b12, b22 = np.broadcast_arrays(mc["b11"], mc["b12"], mc["b22"], mu_n)[:3]
        B = np.stack([np.stack([b11, b12], -1), np.stack([b12, b22], -1)], -2)
        evals, evecs = np.linalg.eigh(B)
        a = np.stack([mc["ax"], mc["ay"]], -1)
        alpha = np.einsum("...ji,...j->...i", evecs, a)
        cc = mu_n[..., None] * evals
        lo = np.zeros(mu_n.shape)
        hi = np.hypot(mc["ax"], mc["ay"]) + 1e-300
        for _ in range(60):
            mid = 0.5 * (lo + hi)
            big = np.sum((alpha / (cc + mid[..., None])) ** 2, -1) > 1.0
            lo, hi = np.where(big, mid, lo), np.where(big, hi, mid)
        r = 0.5 * (lo + hi)
        n = np.einsum("...ij,...j->...i", evecs, alpha / (cc + r[..., None]))
        n /= np.linalg.norm(n, axis=-1, keepdims=True)
        return n[..., 0], n[..., 1], r

    # ----------------------------------------------------------------- public dynamics
    def rhs(self, x: np.ndarray, yaw_torque: np.ndarray | float = 0.0) -> np.ndarray:
        """Return dx/dt; Coulomb members use the mode entry (rolling: u' = 0 with T = T*).

        The caster_rate entry is psi'' (true derivative of psi'); the mode entry has derivative 0.
        """
        X, P, Mk, lead = self._flat(x, yaw_torque)
        rolling = (X[:, _MODE] > 0.5) if self.contact_law == "coulomb" else None
        return self._deriv(X, P, Mk, rolling).reshape(lead + (_N_STATE,))

    def step(self, x: np.ndarray, dt: float, yaw_torque: np.ndarray | float = 0.0) -> np.ndarray:
        """Advance one fixed step ``dt`` [s]; Coulomb transitions are located and handled inside the step."""
        return self.step_with_events(x, dt, yaw_torque)[0]

    def step_with_events(
        self, x: np.ndarray, dt: float, yaw_torque: np.ndarray | float = 0.0
    ) -> tuple[np.ndarray, StepReport]:
        """Advance one step and report the rolling time per member and the transitions in it.

        Events are (flat member index, time offset in the step [s], from mode, to mode). Creep laws have
        no modes: RK4 on the smooth rhs, no rolling time, no events. A slipping flag with exactly zero slip
        (a hand-made state) is first set to rolling without recording a transition.
        """
        X, P, Mk, lead = self._flat(x, yaw_torque)
        M = X.shape[0]
        if self.contact_law != "coulomb":
            X = rk4_step(lambda y: self._deriv(y, P, Mk, None), X, dt)
            X[:, _MODE] = SLIPPING
            self._sync_rate(X, P)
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
            Ps = self._sub(P, idx)
            nx, ny, r = self._repelling_direction(X[idx], Ps, Mk[idx])
            mu_n = Ps["friction_coefficient"] * Ps["normal_load"]
            tau0 = np.minimum(_SEED_FRACTION * dt, np.maximum(dt - t_used[idx], 0.0))
            Xs = X[idx]
            mc = self._mech(Xs, Ps, Mk[idx])
            D = self._deriv_with_force(Xs, mc, -mu_n * nx, -mu_n * ny, None)
            Xs = Xs + tau0[:, None] * D
            Xs[:, _UX], Xs[:, _UY] = r * tau0 * nx, r * tau0 * ny
            Xs[:, _MODE] = SLIPPING
            self._sync_rate(Xs, Ps)
            X[idx] = Xs
            t_used[idx] += tau0

        for _ in range(_MAX_SUBSTEPS):
            rem = dt - t_used
            active = rem > 1e-12 * dt
            if not active.any():
                break
            # Rolling members whose required force left the cone start slipping now.
            ri = np.nonzero(active & (X[:, _MODE] == ROLLING))[0]
            if ri.size:
                out = ri[self._excess(X[ri], self._sub(P, ri), Mk[ri]) > 0]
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
                    stick = arrived[self._excess(X[arrived], self._sub(P, arrived), Mk[arrived]) <= 0]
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

    def _finish_plainly(self, X, P, Mk, rem, t_roll, tiny) -> None:
        """Finish the members with time left by one RK4 sub-step in their current mode."""
        left = np.nonzero(rem > tiny)[0]
        if left.size:
            Ps, Ms = self._sub(P, left), Mk[left]
            rolling = X[left, _MODE] == ROLLING
            X[left] = rk4_step(lambda y: self._deriv(y, Ps, Ms, rolling), X[left], rem[left][:, None])
            t_roll[left] += np.where(rolling, rem[left], 0.0)

    def _roll_phase(self, X, idx, h, P, Mk) -> np.ndarray:
        """Advance rolling members by ``h`` or, if |T*| leaves the cone, to just past the crossing."""
        Ps, Ms = self._sub(P, idx), Mk[idx]
        X0 = X[idx]

        def advance(Xa, Pa, Ma, hh):
            rolling = np.ones(Xa.shape[0], dtype=bool)
            return rk4_step(lambda y: self._deriv(y, Pa, Ma, rolling), Xa, hh[:, None])

        X1 = advance(X0, Ps, Ms, h)
        bad = np.nonzero(self._excess(X1, Ps, Ms) > 0)[0]
        if bad.size:
            Pb, Mb, Xb = self._sub(Ps, bad), Ms[bad], X0[bad]
            lo, hi = np.zeros(bad.size), h[bad].copy()
            for _ in range(_BISECTIONS):
                mid = 0.5 * (lo + hi)
                out = self._excess(advance(Xb, Pb, Mb, mid), Pb, Mb) > 0
                lo, hi = np.where(out, lo, mid), np.where(out, mid, hi)
            X1[bad] = advance(Xb, Pb, Mb, hi)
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
        is moved there linearly instead of taking a sub-step.
        """
        Ps, Ms = self._sub(P, idx), Mk[idx]
        X0 = X[idx]
        slipping = np.zeros(idx.size, dtype=bool)
        mc = self._mech(X0, Ps, Ms)
        tx, ty = self._law_force(X0, Ps, mc, None)
        D0 = self._deriv_with_force(X0, mc, tx, ty, None)
        speed = np.hypot(X0[:, _UX], X0[:, _UY])
        rate = np.hypot(D0[:, _UX], D0[:, _UY])
        radial = (X0[:, _UX] * D0[:, _UX] + X0[:, _UY] * D0[:, _UY]) / np.maximum(speed, 1e-300)
        tau = np.where(radial < 0, speed / np.maximum(-radial, 1e-300), np.inf)
        snap = (tau <= np.minimum(_SNAP_FRACTION * dt, rem)) | (speed == 0)
        # The slip direction relaxes at the rate mu N lambda_max(B)/|u| (stiff near u = 0): the sub-step
        # resolves it and the time scale |u|/|u'| of the approach to / departure from u = 0.
        half_tr, half_diff = 0.5 * (mc["b11"] + mc["b22"]), 0.5 * (mc["b11"] - mc["b22"])
        b_max = half_tr + np.hypot(half_diff, mc["b12"])
        mu_n = Ps["friction_coefficient"] * Ps["normal_load"]
        limit = mu_n * b_max / _STIFF_FRACTION + rate / _SUBSTEP_FRACTION
        h = np.where(
            snap, np.where(np.isfinite(tau), tau, 0.0), np.minimum(rem, speed / np.maximum(limit, 1e-300))
        )

        def f(y):
            return self._deriv(y, Ps, Ms, slipping)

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
            comp = P["kingpin_lateral_stiffness"] > 0
            qd = np.where(comp, X[:, _QD], 0.0)
            uy = -P["caster_length"] * r - P["towing_speed"] * np.sin(X[:, _PSI]) + qd * np.cos(X[:, _PSI])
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
        comp = P["kingpin_lateral_stiffness"] > 0
        s, c = np.sin(X[:, _PSI]), np.cos(X[:, _PSI])
        dqd = np.where(comp, P["caster_first_moment"] * c * d / P["lateral_mass"], 0.0)
        X[:, _QD] += dqd
        X[:, _UX] += s * dqd
        X[:, _UY] += c * dqd - P["caster_length"] * d
        if self.contact_law == "coulomb":
            moved = (X[:, _UX] != 0) | (X[:, _UY] != 0)
            X[:, _MODE] = np.where(moved, SLIPPING, X[:, _MODE])
        self._sync_rate(X, P)
        return X.reshape(lead + (_N_STATE,))

    def mode(self, x: np.ndarray) -> np.ndarray:
        """Return 1.0 where the member rolls, 0.0 where it slips (creep laws: 0)."""
        return np.asarray(x, dtype=float)[..., _MODE].copy()

    # ----------------------------------------------------------------- outputs
    def output_values(self, x: np.ndarray) -> dict[str, np.ndarray]:
        """Return contact forces, utilisation, mode, slip speed, powers, energy and king-pin force."""
        X, P, Mk, lead = self._flat(x)
        mc = self._mech(X, P, Mk)
        rolling = (X[:, _MODE] > 0.5) if self.contact_law == "coulomb" else np.zeros(X.shape[0], bool)
        tx, ty = self._law_force(X, P, mc, rolling if self.contact_law == "coulomb" else None)
        ux, uy = np.where(rolling, 0.0, X[:, _UX]), np.where(rolling, 0.0, X[:, _UY])
        mu_n = P["friction_coefficient"] * P["normal_load"]
        v, L = P["towing_speed"], P["caster_length"]
        s, c, p, qd = mc["s"], mc["c"], mc["p"], mc["qd"]
        J = P["equivalent_mass_y"] * L**2
        spin = v * c + qd * s - ux  # R theta'
        energy = (
            0.5 * P["equivalent_mass_x"] * spin**2
            + 0.5 * J * p**2
            + np.where(
                mc["comp"],
                0.5 * P["lateral_mass"] * qd**2
                - P["caster_first_moment"] * c * qd * p
                + 0.5 * P["kingpin_lateral_stiffness"] * mc["q"] ** 2,
                0.0,
            )
        )
        out = {
            "friction_force_x": tx,
            "friction_force_y": ty,
            "friction_utilisation": np.hypot(tx, ty) / mu_n,
            "rolling": rolling.astype(float),
            "slip_speed": np.hypot(ux, uy),
            "friction_power": tx * ux + ty * uy,
            "road_power": -v * (tx * c - ty * s),
            "energy": energy,
            "kingpin_force": np.where(mc["comp"], mc["fq"], 0.0),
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
        P = {k: np.atleast_1d(v) for k, v in self.p.items()}
        P["kingpin_lateral_stiffness"] = np.zeros(1)
        X = np.zeros((1, _N_STATE))
        X[0, _PSI] = caster_angle
        mc = self._mech(X, P, np.zeros(1))
        mu_n = float(P["friction_coefficient"][0] * P["normal_load"][0])
        ax, ay, b11, b12, b22 = (float(np.ravel(mc[k])[0]) for k in ("ax", "ay", "b11", "b12", "b22"))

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
):
    """Integrate like :func:`shimmy_ros.integrate.fixed_step.simulate` and account for the Coulomb modes.

    Returns ``(trajectory, time_rolling, time_slipping, transitions)``: times [s] spent rolling and
    slipping (floats for one system, arrays of the ensemble shape otherwise; creep laws: 0 rolling)
    and the transitions in time order as dicts ``{"t": s, "from": "rolling"|"slipping", "to": ...,
    "member": index tuple (() for one system)}``.
    """
    dt = model.default_time_step if dt is None else float(dt)
    if not dt > 0:
        raise ValueError(f"time step dt must be > 0 s, got {dt}")
    if not duration >= 0:
        raise ValueError(f"duration must be >= 0 s, got {duration}")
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
