"""Towed caster on a brush tyre with partial sliding in the contact patch (non-smooth, delayed).

Model
-----
The delayed tyre of :mod:`shimmy_ros.models.delayed_tyre` (same yaw equation, same transport PDE
for sticking bristles, brush paper eqs (2), (7)-(9)) with the friction limit of the brush paper:
parabolic pressure p(x) = 3 F_z (a^2 - x^2)/(4 a^3), so a bristle can hold at most
k |q| <= mu p(x), i.e. |q(x)| <= N (a^2 - x^2) with N = 3 F_z mu / (4 a^3 k)  (eq (6)).
A sticking bristle moves with the ground (the PDE). A bristle whose sticking motion would carry
it beyond the limit slides and stays on the limiting parabola (its deformation at the fixed
patch position x is then constant: dq/dt = 0 there); it sticks again as soon as its sticking
motion points back inside. This is evaluated at every node, so sliding may occur anywhere in the
patch (the paper assumes rear-end sliding for its analysis only). The zero-pressure edges
x = +-a always have q = 0. Friction is Coulomb with equal static and kinetic coefficient mu.

Discretisation
--------------
The deformation is non-smooth where bristles start to slide, so the patch uses a uniform grid
with upwind-biased differences (third order: two upstream and one downstream node) instead of
Chebyshev collocation, and trapezoidal force integrals (the ``upwind`` and ``upwind2`` grids of
:mod:`shimmy_ros.models.delayed_tyre.patch`), with two non-smooth repairs:

* a node whose downstream neighbour sits at the friction limit differentiates with the fully
  upwind second-order stencil, so no sticking node reads across the kink of a sliding zone
  (without this the amplitudes near a boundary converged erratically, by several per cent);
* small oscillations slide only in a zone at the rear edge whose length grows with the amplitude
  (x* + a = H / (2 a N), H = rear deformation if it stuck; brush (32)). The cell ahead of that zone
  integrates the sticking field extrapolated from the three nodes ahead of it (a quadratic), the
  zone itself the exact parabola, with the stick/slip point x* in closed form. Without it a zone
  shorter than a cell is rounded to whole cells and the small-amplitude dynamics change by
  O(h / a), hiding the paper's second-order non-smooth terms (the limit-cycle cone).
  Other sliding zones (front, interior, at large amplitude) are integrated by the trapezoid,
  O(h^2): with the whole patch sliding the force is 0.24 % below mu F_z at 20 nodes.

Every switch on "a node at its friction limit" (the outward rate frozen, the stencil ahead of it, the
rear zone's last sticking node j*) blends across a band of 1 % of the limit
(:func:`~shimmy_ros.models.brush_sliding.rear_zone.limit_weight`, C1, exactly the hard switch outside
the band), and a state is projected onto the limits before it is stepped, so one step is continuous in
state and parameters (hard switches made states 1e-12 apart step O(h) apart, and shooting's answers
depended on round-off; the band changes trajectories by far less than the grid's own error).

Time stepping: three-stage SSP-RK3 (Shu-Osher) on the stick rates with sliding nodes frozen,
projecting every node onto [-N (a^2 - x^2), N (a^2 - x^2)] after each stage; Courant number
V dt / h kept <= 1 by equal sub-steps (the one-sided stencils are unstable with RK schemes well
below the eigenvalue estimate). Defaults, 20 intervals and 10 ms, come from a convergence study on
10 s trajectories (l = 0.02 m at V = 0.35 and 0.6 (violent), 0.14 (bistable cycle), 0.108 (near the
boundary); l = 0.2 at 0.6 (micro-shimmy); l = 0.1 at 0.35): amplitude within 0.75 % and frequency
within 0.45 % of a 192-node, 1.25 ms RK4 reference, and changes below 0.71 % (amplitude) and 0.4 %
(frequency) when the step is halved and the nodes doubled. One step of 10 ms is one sub-step up to
V = 0.4 m/s; above that the cost grows with V.
Near a boundary the growth rate mu is tiny and the amplitude -mu/delta is sensitive to the
linear accuracy: use more nodes there (64 in the cone test).

Stepping (:meth:`step`, :meth:`advance`) is compiled by numba for one system and for ensembles
alike (:mod:`~shimmy_ros.models.brush_sliding.compiled`, looping over the members): under a
microsecond per sub-step and member at 20 nodes, against about 130 us for one system and 2.5 us per
member of a 512-member ensemble on the numpy path (:meth:`numpy_step`, the reference and the path
without numba; the two agree to round-off). The rear zone's arithmetic is shared by both
(:mod:`~shimmy_ros.models.brush_sliding.rear_zone`), as are the SSP-RK3 stages.

Defaults caster_length = 0.02 m, towing_speed = 0.35 m/s are the paper's Fig 7 violent-shimmy point.

The linearisation about straight rolling is that of the delayed tyre (sliding enters at second
order only: brush paper section 4.3), so :meth:`characteristic_roots` is inherited.

Sign conventions and units as in :mod:`shimmy_ros.models.delayed_tyre`.
Sources (keys of REFERENCES.md): beregi2019brush, eqs (2)-(12), (6), (31)-(37), Table 1
(F_z = 51.3651 N, mu = 0.6).
"""

from __future__ import annotations

import math
from typing import ClassVar

import numpy as np

from shimmy_ros.integrate import compiled as integrate_compiled
from shimmy_ros.models.base import Parameter, Signal
from shimmy_ros.models.brush_sliding import compiled as brush_compiled
from shimmy_ros.models.brush_sliding.compiled import advance_members, operands
from shimmy_ros.models.brush_sliding.rear_zone import limit_band, limit_weight, rear_zone_terms
from shimmy_ros.models.delayed_tyre import DelayedTyre, contact_patch

__all__ = ["BrushSliding"]


# Grid values rear_zone_terms takes, as (array of BrushSliding._flat, offset from j*).
_ZONE_GRID = (("xn", 1), ("xn", 0), ("b", 1), ("t0", 0), ("t1", 0), ("p0", 1), ("p1", 1))

_BRUSH_DEFAULTS = {
    "caster_length": Parameter(
        "caster_length", "m", 0.02, -1.0, 10.0, description="king pin to wheel centre, l"
    ),
    "towing_speed": Parameter(
        "towing_speed", "m/s", 0.35, 0.0, 50.0, low_open=True, description="towing speed V"
    ),
    "patch_nodes": Parameter(
        "patch_nodes",
        "1",
        20.0,
        6.0,
        1024.0,
        description="intervals of the uniform contact-patch grid (one value for an ensemble)",
    ),
}


class BrushSliding(DelayedTyre):
    """Delayed brush tyre with parabolic pressure and Coulomb sliding of the bristles anywhere."""

    name: ClassVar[str] = "brush_sliding"
    hopf_criticality: ClassVar[str] = "nonsmooth_normal_form"
    summary: ClassVar[str] = (
        "caster on a brush tyre with delay and partial sliding (non-smooth, parabolic pressure)"
    )
    source: ClassVar[str] = "beregi2019brush, eqs (2)-(12), (6), (31)-(37), (52), Table 1"
    parameters: ClassVar[tuple[Parameter, ...]] = tuple(
        [
            _BRUSH_DEFAULTS.get(spec.name, spec)
            for spec in DelayedTyre.parameters
            if spec.name != "relaxation_length"
        ]
        + [
            Parameter(
                "normal_load",
                "N",
                51.3651,
                0.0,
                math.inf,
                low_open=True,
                description="vertical tyre load F_z",
            ),
            Parameter(
                "friction_coefficient",
                "1",
                0.6,
                0.0,
                math.inf,
                low_open=True,
                description="tyre-ground friction coefficient mu",
            ),
        ]
    )
    outputs: ClassVar[tuple[Signal, ...]] = DelayedTyre.outputs + (
        Signal(
            "sliding_fraction", "1", "fraction of the patch length whose bristles are at the friction limit"
        ),
        Signal("stick_slip_point", "m", "x* where the rear sliding zone begins (-a: no rear sliding)"),
    )
    default_time_step: ClassVar[float] = 1e-2  # s
    diagnostic_outputs = ("max_deformation", "sliding_fraction")
    patch_kind: ClassVar[str] = "upwind"
    scheme: ClassVar[str] = "ssprk3"

    # ----------------------------------------------------------------- operators
    def _build_operators(self) -> None:
        super()._build_operators()
        p = self.p
        a = p["contact_half_length"]
        nb = 3.0 * p["normal_load"] * p["friction_coefficient"] / (4.0 * a**3 * p["tyre_stiffness"])
        self._nb = nb
        xn = a[..., None] * self.patch.xi
        bound = nb[..., None] * (a[..., None] ** 2 - xn**2)
        bound[..., 0] = 0.0
        bound[..., -1] = 0.0
        self._bound = np.ascontiguousarray(bound)
        self._neg_bound = -self._bound
        self._band_start, self._band_inverse = limit_band(self._bound)
        w = a[..., None] * self.patch.weights
        # Suffix sums of the trapezoid of B and x B behind node j, exact integrals from the rear edge.
        wb0, wb1 = w * bound, w * xn * bound
        self._tb0 = np.flip(np.cumsum(np.flip(wb0, -1), -1), -1) - wb0
        self._tb1 = np.flip(np.cumsum(np.flip(wb1, -1), -1), -1) - wb1
        # Exact integrals of B and x B from the rear edge -a to each node, in factored form: the
        # expanded a^2 (x + a) - (x^3 + a^3)/3 cancels to a machine-dependent 1e-21 at x = -a
        # (numpy's SIMD and scalar pow round differently), which seeded shimmy from straight rolling.
        a1 = a[..., None]
        behind, ahead = xn + a1, a1 - xn  # both exactly 0 at their edge
        self._pb0 = nb[..., None] * behind * behind * (a1 + ahead) / 3.0
        self._pb1 = -nb[..., None] * (behind * ahead) * (behind * ahead) / 4.0
        self._xn = xn
        h = a * 2.0 / self.patch.n
        self._h_phys = self._sc(h)
        self._nb_s = self._sc(nb)
        self._k = self._sc(p["tyre_stiffness"])
        self._rows = np.arange(int(np.prod(self.ensemble_shape, dtype=int)))
        n1 = self._n1
        self._flat = {
            name: np.ascontiguousarray(np.broadcast_to(arr, self.ensemble_shape + (n1,)).reshape(-1, n1))
            for name, arr in (
                ("xn", xn),
                ("b", bound),
                ("t0", self._tb0),
                ("t1", self._tb1),
                ("p0", self._pb0),
                ("p1", self._pb1),
                ("band0", self._band_start),
                ("band_inv", self._band_inverse),
            )
        }
        self._compiled_ops = None  # built on the first compiled step

    # ----------------------------------------------------------------- rear sliding zone
    def rear_zone_correction(self, q, g0, g1):
        """Return exact minus trapezoidal int (g0 + g1 x) q dx over the rear sliding zone's cells.

        The rear zone is every node behind the last sticking node j*; each candidate j counts with the
        weight that it sticks while every node behind it is at its limit (the product of their
        :func:`~shimmy_ros.models.brush_sliding.rear_zone.limit_weight`), so the zone moves continuously
        as nodes reach or leave their limits (outside the band: exactly one j*). In the cell ahead of the zone
        the sticking field is the quadratic through nodes j*, j*-1, j*-2, the sliding part is the
        exact parabola; the stick/slip point x* is their intersection (closed form, brush (32);
        :func:`~shimmy_ros.models.brush_sliding.rear_zone.rear_zone_terms`). ``q`` has the
        ensemble's shape + (nodes,); returns the ensemble shape (a float for one system).
        """
        n = self.patch.n
        weight = limit_weight(q, self._bound, self._band_start, self._band_inverse)
        flat = self._flat
        if self._single:  # Python floats: several times cheaper than arithmetic on 0-d arrays
            out, behind = 0.0, 1.0
            for j in range(n - 1, 1, -1):
                w = weight.item(j)
                share = behind * (1.0 - w) if j > 2 else behind
                behind *= w
                if share > 0.0:
                    nodes = [q.item(j + o) for o in (0, -1, -2, 1)]
                    grid = [flat[name].item(j + o) for name, o in _ZONE_GRID]
                    out += share * float(rear_zone_terms(*nodes, *grid, self._h_phys, self._nb_s, g0, g1))
                if behind == 0.0:
                    break
            return out
        shape = q.shape[:-1]
        rows = self._rows
        qf = q.reshape(-1, n + 1)
        wf = weight.reshape(-1, n + 1)
        out = np.zeros(shape)
        behind = np.ones(rows.size)
        for j in range(n - 1, 1, -1):
            share = behind * (1.0 - wf[:, j]) if j > 2 else behind
            behind = behind * wf[:, j]
            if np.any(share > 0.0):
                nodes = [qf[:, j + o].reshape(shape) for o in (0, -1, -2, 1)]
                grid = [flat[name][:, j + o].reshape(shape) for name, o in _ZONE_GRID]
                terms = rear_zone_terms(*nodes, *grid, self._h_phys, self._nb_s, g0, g1)
                out = out + np.where(share.reshape(shape) > 0.0, share.reshape(shape) * terms, 0.0)
            if not np.any(behind > 0.0):
                break
        return out

    # ----------------------------------------------------------------- dynamics
    def _extra_derivatives(self) -> list[np.ndarray]:
        """Return the fully upwind second-order d/dxi, used at nodes just ahead of a sliding node."""
        return [contact_patch("upwind2", self.patch.n).diff]

    def _q_rates(self, psi, om, q, y, dq=None):
        """Stick rates, frozen where a bristle sits on its friction limit and would move outwards.

        A node whose downstream neighbour is at the limit differentiates with the fully upwind
        stencil, so no sticking node reads across the kink of a sliding zone.
        """
        n1 = self._n1
        weight = limit_weight(q, self._bound, self._band_start, self._band_inverse)
        ahead = weight[..., 1:]
        dq = np.array(y[..., :n1])
        dq[..., :-1] = dq[..., :-1] * (1.0 - ahead) + y[..., n1 + 2 : n1 + 1 + n1 + 1][..., :-1] * ahead
        qdot = super()._q_rates(psi, om, q, y, dq)
        np.multiply(qdot, 1.0 - weight, out=qdot, where=q * qdot > 0.0)
        qdot[..., -1] = 0.0
        return qdot

    def _tyre_torque(self, q, y, qdot):
        """Trapezoidal tyre torque plus the exact rear sliding zone (k int (x - l) q dx)."""
        torque = super()._tyre_torque(q, y, qdot)
        return torque + self._k * self.rear_zone_correction(q, -self._l, 1.0)

    def _project(self, q):
        """Clip every node onto its friction limit (bristles that overshot within the step slide)."""
        np.minimum(q, self._bound, out=q)
        np.maximum(q, self._neg_bound, out=q)
        return q

    def _project_state(self, state: np.ndarray) -> np.ndarray:
        state = np.array(state, copy=True)
        self._project(state[..., 2:])
        return state

    # ----------------------------------------------------------------- stepping
    def step(self, x: np.ndarray, dt: float, yaw_torque: np.ndarray | float = 0.0) -> np.ndarray:
        """Advance by ``dt`` [s] in SSP-RK3 sub-steps; compiled (numba) for one system and ensembles alike.

        The compiled stepper (:mod:`~shimmy_ros.models.brush_sliding.compiled`) loops over the members;
        it gives the numbers of :meth:`numpy_step` to round-off. An ensemble advances in lock-step
        with the sub-step count of its most demanding member.
        """
        out = self._compiled(x, dt, 1, yaw_torque)
        return self.numpy_step(x, dt, yaw_torque) if out is None else out

    def advance(
        self, x: np.ndarray, dt: float, n_steps: int, yaw_torque: np.ndarray | float = 0.0
    ) -> np.ndarray:
        """Advance ``n_steps`` steps of ``dt`` [s] at a constant ``yaw_torque`` [N m] (compiled: one call)."""
        out = self._compiled(x, dt, n_steps, yaw_torque)
        if out is not None:
            return out
        for _ in range(n_steps):
            x = self.numpy_step(x, dt, yaw_torque)
        return x

    def compiled_march(self, profile: bool = False):
        """Return (march, operands) for compiled map-build runs or shooting of a flat ensemble, or None.

        The marches of :func:`~shimmy_ros.models.brush_sliding.compiled.compiled_march`: the member
        stepping of :meth:`step`, a whole window or period in one call.
        """
        if len(self.ensemble_shape) != 1:
            return None
        if self._compiled_ops is None:
            self._compiled_ops = operands(self)
        return brush_compiled.compiled_march(self, self._compiled_ops, profile)

    def numpy_step(self, x: np.ndarray, dt: float, yaw_torque: np.ndarray | float = 0.0) -> np.ndarray:
        """Advance by ``dt`` [s] through numpy: the compiled path's reference, and the path without numba."""
        # Projected first, as the compiled path does (a state off the admissible set steps as its projection).
        return super().step(self._project_state(x), dt, yaw_torque)

    def _compiled(self, x, dt, n_steps, yaw_torque) -> np.ndarray | None:
        """Return the state after ``n_steps`` compiled steps, or None where numpy must step it.

        None without numba and for a state or torque whose shape is not the ensemble's (numpy then
        broadcasts, or refuses, as it always did).
        """
        if not integrate_compiled.HAVE_NUMBA:
            return None
        x = np.asarray(x, dtype=float)
        shape = self.ensemble_shape
        if x.shape != shape + (self.state_size,):
            return None
        m = self._rows.size
        if isinstance(yaw_torque, float | int):  # the common case, without numpy's broadcasting machinery
            yaw = np.full(m, float(yaw_torque))
        else:
            try:
                yaw = np.broadcast_to(np.asarray(yaw_torque, dtype=float), shape).reshape(m)
            except ValueError:
                return None
        if self._compiled_ops is None:
            self._compiled_ops = operands(self)
        out = advance_members(
            self._compiled_ops,
            np.ascontiguousarray(x.reshape(m, self.state_size)),
            np.ascontiguousarray(yaw),
            dt,
            self.substeps(dt),
            n_steps,
        )
        return None if out is None else out.reshape(x.shape)

    # ----------------------------------------------------------------- outputs
    def friction_limit(self) -> np.ndarray:
        """Return the deformation limit N (a^2 - x^2) [m] at the patch nodes, shape E + (nodes,)."""
        return np.array(self._bound, copy=True)

    def output_values(self, x: np.ndarray, yaw_torque: np.ndarray | float = 0.0) -> dict[str, np.ndarray]:
        """Delayed-tyre outputs with the exact rear sliding zone, plus sliding measures."""
        x = np.asarray(x, dtype=float)
        out = super().output_values(x)
        q = x[..., 2:]
        p = self.p
        k = p["tyre_stiffness"]
        if self._single:
            corr_f = self.rear_zone_correction(q, 1.0, 0.0)
            corr_m = self.rear_zone_correction(q, 0.0, 1.0)
        else:
            ones = np.ones(self.ensemble_shape)
            corr_f = self.rear_zone_correction(q, ones, 0.0)
            corr_m = self.rear_zone_correction(q, 0.0 * ones, 1.0)
        out["lateral_force"] = out["lateral_force"] + k * corr_f
        out["aligning_moment"] = out["aligning_moment"] + k * corr_m
        out["tyre_torque"] = out["aligning_moment"] - out["lateral_force"] * p["caster_length"]
        at_limit = np.abs(q) >= self._bound * (1 - 1e-9)
        w = self.patch.weights
        out["sliding_fraction"] = np.sum(at_limit[..., 1:-1] * w[1:-1], axis=-1) / 2.0
        out["stick_slip_point"] = self._stick_slip_point(q)
        return out

    def _stick_slip_point(self, q):
        a = self.p["contact_half_length"]
        n = self.patch.n
        at = np.abs(q) >= self._bound
        stick = ~at[..., n - 1 :: -1]
        js = n - 1 - np.argmax(stick, axis=-1)
        return np.where(
            js >= n - 1,
            -a,
            np.take_along_axis(np.broadcast_to(self._xn, q.shape), (js + 1)[..., None], -1)[..., 0],
        )
