"""Towed wheel with dry friction (antali_towed) against the paper's results."""

import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp
from scipy.linalg import expm
from scipy.optimize import brentq

from shimmy_ros.integrate.fixed_step import simulate
from shimmy_ros.models import ParameterError, create_model
from shimmy_ros.models.towed_wheel import _MAX_SUBSTEPS, TowedWheel, run_with_modes

# Sect. 6.2, parameters of Figs 9-11.
PAPER = dict(L=0.4, N=18.75, mx=0.5, my=1.458, mu=0.8, cx=100.0, cy=100.0, v=10.0)
MU_N = PAPER["mu"] * PAPER["N"]
PSI, RATE, UX, UY, Q, QD, MODE = range(7)


@pytest.fixture(scope="module")
def model():
    return create_model("towed_wheel", "towed_wheel_figs9_11")


@pytest.fixture(scope="module")
def scenario_runs(model):
    """Coulomb runs started rolling at the paper's psi = 0.024, 0.048, 0.096 rad (scenarios 1-3)."""
    return {
        psi0: run_with_modes(model, model.initial_state(caster_angle=psi0), 0.15, 1e-3)
        for psi0 in (0.024, 0.048, 0.096)
    }


def tan_half_solution(psi0, t, v=PAPER["v"], L=PAPER["L"]):
    """(38) in the form tan(psi/2) = tan(psi0/2) exp(-v t/L)."""
    return 2.0 * np.arctan(np.tan(psi0 / 2.0) * np.exp(-v * t / L))


def paper_R_V(phi, psi, p=PAPER):
    """(43)-(44): radial and circumferential parts of the limit vector field (35)."""
    k = p["v"] ** 2 / p["L"] * math.sin(psi)
    inv_mhat = 1 / p["mx"] - 1 / p["my"]
    R = k * np.sin(psi + phi) - MU_N * (np.cos(phi) ** 2 / p["mx"] + np.sin(phi) ** 2 / p["my"])
    V = k * np.cos(psi + phi) + MU_N * inv_mhat * np.sin(phi) * np.cos(phi)
    return R, V


def paper_slip_rhs(t, y, p=PAPER):
    """(32): slipping with the Coulomb law, state (u_x, u_y, psi)."""
    ux, uy, psi = y
    u = math.hypot(ux, uy)
    w = (p["v"] * math.sin(psi) + uy) / p["L"]
    return [
        w * p["v"] * math.sin(psi) - MU_N / p["mx"] * ux / u,
        w * p["v"] * math.cos(psi) - MU_N / p["my"] * uy / u,
        -w,
    ]


# ----------------------------------------------------------------------------- parameters
def test_parameter_set_is_the_paper_values_and_coulomb_is_default(model):
    p = model.params
    assert p["caster_length"] == 0.4 and p["towing_speed"] == 10.0 and p["normal_load"] == 18.75
    assert p["equivalent_mass_x"] == 0.5 and p["equivalent_mass_y"] == 1.458
    assert p["friction_coefficient"] == 0.8
    assert p["creep_coefficient_x"] == 100.0 and p["creep_coefficient_y"] == 100.0
    assert p["kingpin_lateral_stiffness"] == 0.0
    assert model.contact_law == "coulomb"
    assert create_model("towed_wheel").contact_law == "coulomb"
    assert create_model("towed_wheel", overrides={"towing_speed": 5.0}).params["towing_speed"] == 5.0
    creep = model.with_contact_law("nonlinear_creep")
    assert creep.contact_law == "nonlinear_creep"
    assert creep.with_params(towing_speed=3.0).contact_law == "nonlinear_creep"
    assert model.state_names()[:4] == ["caster_angle", "caster_rate", "slip_velocity_x", "slip_velocity_y"]


@pytest.mark.parametrize(
    "changes, name",
    [
        ({"caster_length": 0.0}, "caster_length"),
        ({"caster_length": -0.1}, "caster_length"),
        ({"towing_speed": -1.0}, "towing_speed"),
        ({"normal_load": 0.0}, "normal_load"),
        ({"equivalent_mass_x": -0.5}, "equivalent_mass_x"),
        ({"equivalent_mass_y": float("nan")}, "equivalent_mass_y"),
        ({"friction_coefficient": 0.0}, "friction_coefficient"),
        ({"friction_coefficient": 7.0}, "friction_coefficient"),
        ({"creep_coefficient_x": 0.0}, "creep_coefficient_x"),
        ({"creep_coefficient_y": -1.0}, "creep_coefficient_y"),
        ({"kingpin_lateral_stiffness": -1.0}, "kingpin_lateral_stiffness"),
        ({"kingpin_lateral_damping": 3.0}, "kingpin_lateral_damping"),  # damper without spring
        ({"kingpin_lateral_stiffness": 100.0, "caster_first_moment": 0.8}, "caster_first_moment"),
        ({"lateral_mass": 0.0}, "lateral_mass"),
        ({"wheel_radius": 0.1}, "wheel_radius"),
    ],
)
def test_bad_parameters_are_rejected_by_name(changes, name):
    with pytest.raises(ParameterError, match=name):
        TowedWheel(changes)


def test_bad_contact_law_is_rejected():
    with pytest.raises(ParameterError, match="contact_law"):
        TowedWheel(contact_law="stribeck")


# ----------------------------------------------------------------------------- thresholds (56)-(57)
def test_bifurcation_angles_psi_T_and_psi_P(model):
    # Seed notes / paper Sect. 6.2: psi_T = 0.0412 rad, psi_P = 0.0788 rad.
    assert model.tangency_angle() == pytest.approx(0.8 * 18.75 * 0.4 / (100 * 1.458), rel=1e-12)
    assert model.tangency_angle() == pytest.approx(0.0412, abs=5e-5)
    assert model.pitchfork_angle() == pytest.approx(0.0788, abs=5e-5)
    # The paper's three angles lie in regions 1, 2, 3 (psi < psi_T < psi < psi_P < psi).
    assert 0.024 < model.tangency_angle() < 0.048 < model.pitchfork_angle() < 0.096
    # The exact (nonlinear) rolling limit |T*| = mu N differs from psi_T only at O(psi^2).
    lim = model.rolling_limit_angle()
    assert lim == pytest.approx(model.tangency_angle(), rel=2e-3)
    for psi, util in ((lim * (1 - 1e-9), "below"), (lim * (1 + 1e-9), "above")):
        u = model.output_values(model.initial_state(caster_angle=psi))["friction_utilisation"]
        assert (u < 1.0) if util == "below" else (u > 1.0)


def test_rolling_threshold_in_simulation(model):
    """Started rolling just below the exact limit it keeps rolling; just above it slips at once."""
    lim = model.rolling_limit_angle()
    x0 = model.initial_state(caster_angle=[lim * 0.999, lim * 1.001])
    _, t_roll, _, trans = run_with_modes(model, x0, 0.01, 1e-3)
    assert t_roll[0] == pytest.approx(0.01) and t_roll[1] < 0.01
    assert [(e["member"], e["t"], e["to"]) for e in trans][0] == ((1,), 0.0, "slipping")
    assert all(e["member"] == (1,) for e in trans)


def test_limit_directions_match_paper_43_44_and_propositions(model):
    """Limit directions of the model's field = roots of the paper's V (44); kinds as in Fig. 6/7."""
    expected = {0.024: (4, 0), 0.048: (4, 1), 0.096: (2, 1)}  # (number, repelling) in regions 1, 2, 3
    for psi, (count, repelling) in expected.items():
        dirs = model.limit_directions(psi)
        grid = np.linspace(-math.pi, math.pi, 4001)
        v_grid = paper_R_V(grid, psi)[1]
        roots = [
            brentq(lambda f, psi=psi: paper_R_V(f, psi)[1], a, b, xtol=1e-14)
            for a, b, va, vb in zip(grid[:-1], grid[1:], v_grid[:-1], v_grid[1:], strict=True)
            if va * vb < 0
        ]
        assert len(dirs) == len(roots) == count
        for d, r in zip(dirs, sorted(roots), strict=True):
            assert d["phi"] == pytest.approx(r, abs=1e-8)
            assert d["R"] == pytest.approx(paper_R_V(r, psi)[0], rel=1e-9)
        assert sum(d["kind"] == "repelling" for d in dirs) == repelling
        # Proposition 3 / Fig. 6: repelling directions are isolated; in region 1 two dominant + two isolated.
        assert all(d["type"] == "isolated" for d in dirs if d["kind"] == "repelling")
        if psi == 0.024:
            dominant = sorted(d["phi"] for d in dirs if d["type"] == "dominant")
            assert dominant == pytest.approx([-math.pi / 2, math.pi / 2], abs=0.03)  # (48) up to O(psi)
        # For psi > 0 the repelling direction is phi_1 = +pi/2 (52): slip with u_y > 0.
        for d in dirs:
            if d["kind"] == "repelling":
                assert d["phi"] == pytest.approx(math.pi / 2, abs=0.06)
                assert d["R"] > 0


def test_repelling_direction_appears_exactly_at_the_rolling_limit(model):
    """Paper, after Prop. 2: the attracting/repelling boundary coincides with |T*| = mu N."""
    lo, hi = 0.02, 0.06
    for _ in range(40):
        mid = 0.5 * (lo + hi)
        if any(d["kind"] == "repelling" for d in model.limit_directions(mid)):
            hi = mid
        else:
            lo = mid
    assert hi == pytest.approx(model.rolling_limit_angle(), rel=1e-8)


# ----------------------------------------------------------------------------- rolling (36)-(38)
@pytest.mark.parametrize("psi0, speed, mu", [(0.024, 10.0, 0.8), (0.8, 1.0, 0.8), (-1.2, 0.5, 1.0)])
def test_pure_rolling_is_the_analytic_solution_38(psi0, speed, mu):
    m = create_model(
        "towed_wheel", "towed_wheel_figs9_11", {"towing_speed": speed, "friction_coefficient": mu}
    )
    duration, dt = 6 * 0.4 / speed, 0.4 / speed / 100  # (v/L) dt = 0.01
    traj, t_roll, t_slip, trans = run_with_modes(m, m.initial_state(caster_angle=psi0), duration, dt)
    assert trans == [] and t_slip == pytest.approx(0.0, abs=1e-12)
    assert t_roll == pytest.approx(duration)
    psi = traj.x[:, PSI]
    assert np.max(np.abs(psi - tan_half_solution(psi0, traj.t, v=speed))) < 1e-6
    # (38) as printed (arccos form) for psi0 > 0
    if psi0 > 0:
        k = (1 + math.cos(psi0)) / (1 - math.cos(psi0))
        e = np.exp(-2 * speed * traj.t / 0.4)
        assert np.max(np.abs(psi - np.arccos((k - e) / (k + e)))) < 1e-6
    # (36): caster_rate = -(v/L) sin psi at every step; no slip while rolling.
    assert np.max(np.abs(traj.x[:, RATE] + speed / 0.4 * np.sin(psi))) < 1e-12
    assert np.all(traj.x[:, UX] == 0) and np.all(traj.x[:, UY] == 0) and np.all(traj.x[:, MODE] == 1)


# ----------------------------------------------------------------------------- scenarios 1-3
def test_scenario_1_keeps_rolling(scenario_runs):
    traj, t_roll, t_slip, trans = scenario_runs[0.024]
    assert trans == [] and t_roll == pytest.approx(0.15) and t_slip <= 1e-12


def test_scenario_1_small_slip_returns_to_rolling_in_finite_time(model):
    """Region 1: a small slip in any direction dies out and the wheel rolls again in finite time.

    Paper, Sect. 5.3.2: 'if a perturbation initiates a small amount of slipping, the system returns back'.
    """
    angles = np.linspace(-math.pi, math.pi, 8, endpoint=False)
    x0 = model.initial_state(
        caster_angle=0.024, slip_velocity_x=1e-3 * np.cos(angles), slip_velocity_y=1e-3 * np.sin(angles)
    )
    traj, t_roll, t_slip, trans = run_with_modes(model, x0, 0.01, 1e-3)
    assert np.all(traj.x[-1, :, MODE] == 1)
    assert sorted(e["member"][0] for e in trans) == list(range(8))
    assert all(e["to"] == "rolling" for e in trans)
    # Finite-time decay: |u| shrinks at least at the rate min|R| of (43) (~4.3 m/s^2 here) -> < 1e-3/4.3 s.
    assert np.all(t_slip < 1e-3 / 4.0)


@pytest.mark.parametrize("psi0", [0.048, 0.096])
def test_scenarios_2_3_slip_along_repelling_direction_then_restick(model, scenario_runs, psi0):
    traj, t_roll, t_slip, trans = scenario_runs[psi0]
    # Rolling is not sustained: slip starts at t = 0 ...
    assert trans[0] == {"t": 0.0, "from": "rolling", "to": "slipping", "member": ()}
    # ... along the repelling limit direction (u_y > 0 for psi > 0).
    x = model.step(model.initial_state(caster_angle=psi0), 1e-4)
    rep = [d for d in model.limit_directions(psi0) if d["kind"] == "repelling"]
    assert len(rep) == 1
    assert math.atan2(x[UY], x[UX]) == pytest.approx(rep[0]["phi"], abs=1e-3)
    # The caster then swings back faster than rolling would, the slip decays to zero in finite time and
    # the wheel sticks again (region 1 is reached) and rolls for the rest of the run.
    assert len(trans) == 2 and trans[1]["from"] == "slipping" and trans[1]["to"] == "rolling"
    t1 = trans[1]["t"]
    assert t_slip == pytest.approx(t1, abs=1e-12) and t_roll == pytest.approx(0.15 - t1, abs=1e-12)
    slipping = traj.t < t1
    assert np.all(traj.x[slipping, UY][1:] > 0)
    out = model.output_values(traj.x)
    assert np.allclose(out["friction_utilisation"][slipping][1:], 1.0, atol=1e-12)
    assert np.all(out["friction_utilisation"][~slipping] <= 1.0)
    # After re-sticking: pure rolling (38) from the re-stick state.
    k = int(np.ceil(t1 / 1e-3))
    psi1 = traj.x[k, PSI]
    assert abs(psi1) < model.rolling_limit_angle()
    assert np.max(np.abs(traj.x[k:, PSI] - tan_half_solution(psi1, traj.t[k:] - traj.t[k]))) < 1e-6
    if psi0 == 0.096:  # scenario 3: the caster overshoots the centre before it sticks
        assert psi1 < 0


def test_region_2_area_d_sticks_and_slips_again_at_the_same_instant(model):
    """Region 2, area 'd' (Fig. 7): slip vanishes along the attracting phi_2 and restarts along phi_1."""
    psi = 0.06
    assert model.rolling_limit_angle() < psi < model.pitchfork_angle()
    x0 = model.initial_state(caster_angle=psi, slip_velocity_y=-1e-3)
    traj, _, _, trans = run_with_modes(model, x0, 0.002, 1e-3)
    assert [(e["from"], e["to"]) for e in trans[:2]] == [("slipping", "rolling"), ("rolling", "slipping")]
    assert trans[0]["t"] == trans[1]["t"] > 0
    assert traj.x[-1, UY] > 0  # now slipping along the repelling direction phi_1 = +pi/2


# ----------------------------------------------------------------------------- events
def test_roll_to_slip_event_time_with_yaw_torque_matches_analytic_crossing(model):
    """A king-pin torque M makes |T*| = |(-m_x w v s/L, -m_y w v c/L + M/L)| leave the cone mid-run."""
    torque, psi0 = -16.0 * 0.4, -0.03  # T*_y -> M/L = -16 N as psi -> 0, outside mu N = 15 N

    def excess(t):
        psi = tan_half_solution(psi0, t)
        s, c = math.sin(psi), math.cos(psi)
        w = 10.0 * s
        return math.hypot(0.5 * w * 10 * s / 0.4, -1.458 * w * 10 * c / 0.4 + torque / 0.4) - MU_N

    t_cross = brentq(excess, 0.0, 1.0, xtol=1e-15)
    errors = []
    for dt in (1e-3, 4e-3):
        _, _, _, trans = run_with_modes(
            model, model.initial_state(caster_angle=psi0), 0.1, dt, yaw_torque=torque
        )
        assert trans[0]["from"] == "rolling" and trans[0]["to"] == "slipping"
        errors.append(abs(trans[0]["t"] - t_cross))
    # Observed 3.2e-10 s at dt = 1e-3 and 8.6e-8 s at 4e-3: limited by the RK4 error of psi (order 4),
    # not by the location (bisection to dt/2^50).
    assert errors[0] < 1e-6 * 1e-3 and errors[1] < 1e-4 * 4e-3
    assert errors[1] / errors[0] > 4**3.5


def test_slip_to_roll_time_agrees_with_fine_steps_and_with_scipy(model, scenario_runs):
    t_coarse = scenario_runs[0.096][3][1]["t"]  # dt = 1e-3
    _, _, _, fine = run_with_modes(model, model.initial_state(caster_angle=0.096), 0.11, 1e-4)
    assert abs(fine[1]["t"] - t_coarse) < 1e-9  # dt = 1e-3: located to 1e-6 dt
    # Peer: (32) with DOP853 from a seed on the repelling direction of (44), until |u| = 1e-10 m/s.
    psi0 = 0.096
    phi = brentq(lambda f: paper_R_V(f, psi0)[1], 1.3, 1.7, xtol=1e-15)
    R = paper_R_V(phi, psi0)[0]
    tau0 = 1e-9
    y0 = [R * tau0 * math.cos(phi), R * tau0 * math.sin(phi), psi0 - 10 / 0.4 * math.sin(psi0) * tau0]

    def stuck(t, y):
        return math.hypot(y[0], y[1]) - 1e-10 if t > 1e-4 else 1.0

    stuck.terminal, stuck.direction = True, -1
    sol = solve_ivp(paper_slip_rhs, (tau0, 0.2), y0, method="DOP853", rtol=1e-12, atol=1e-15, events=stuck)
    assert abs(sol.t_events[0][0] - t_coarse) < 1e-8


# ----------------------------------------------------------------------------- convergence
def test_halving_dt_changes_the_trajectory_little_and_converges():
    """Self-convergence e(dt) = max |x_dt - x_dt/2| over samples every 10 ms, all four public states.

    Observed (Figs 9-11 parameters, psi0 = 0.096, both events inside steps): Coulomb e(2e-3) = 4.4e-8,
    e(1e-3) = 1.1e-8 (order 2.0, set by u_x: a small transient of the fast slip-direction mode where the
    sub-steps, bounded by its relaxation time |u|/(mu N lambda_max(B)), grow into full steps); psi alone
    converges at order about 3.9. Nonlinear creep: RK4 order 4 (about 3.8 observed).
    """
    model = create_model("towed_wheel", "towed_wheel_figs9_11")
    for m, tol, min_order in ((model, 2e-8, 1.8), (model.with_contact_law("nonlinear_creep"), 5e-8, 3.6)):
        runs = {
            dt: simulate(
                m, m.initial_state(caster_angle=0.096), 0.12, dt, record_every=int(round(0.01 / dt))
            ).x
            for dt in (2e-3, 1e-3, 5e-4)
        }
        e1 = np.max(np.abs(runs[2e-3][:, :4] - runs[1e-3][:, :4]))
        e2 = np.max(np.abs(runs[1e-3][:, :4] - runs[5e-4][:, :4]))
        assert e2 < tol  # halving the default step 1e-3 s changes the trajectory by less than tol
        assert math.log2(e1 / e2) > min_order, math.log2(e1 / e2)
        psi_order = math.log2(
            np.max(np.abs(runs[2e-3][:, 0] - runs[1e-3][:, 0]))
            / np.max(np.abs(runs[1e-3][:, 0] - runs[5e-4][:, 0]))
        )
        assert psi_order > 3.3, psi_order


# ----------------------------------------------------------------------------- creep laws (18), (21), (30)
def test_linear_creep_roots_are_eq_30(model):
    lin = model.with_contact_law("linear_creep")
    v, L, my, mx, c = 10.0, 0.4, 1.458, 0.5, 100.0
    lam1 = -c / mx
    disc = np.sqrt(complex(1 - 4 * v * my / (L * c)))
    lam23 = -c / my * (0.5 + np.array([1, -1]) * 0.5 * disc)
    expected = sorted([lam1, *lam23], key=lambda z: (-z.real, -z.imag))
    assert np.allclose(lin.characteristic_roots(), expected, atol=1e-9)
    # S = (v/L)/(c_y/m_y) > 1/4 -> complex pair (Sect. 4)
    assert (v / L) / (c / my) > 0.25 and abs(lam23[0].imag) > 0
    # Jacobian of the model's rhs in (psi, u_x, u_y): same roots, for linear and nonlinear creep.
    for law in ("linear_creep", "nonlinear_creep"):
        jac = model.with_contact_law(law).jacobian()[np.ix_([PSI, UX, UY], [PSI, UX, UY])]
        roots = sorted(np.linalg.eigvals(jac), key=lambda z: (-z.real, -z.imag))
        assert np.allclose(roots, expected, atol=1e-5)
    # Coulomb rolling: the single root -v/L of (36)
    assert np.allclose(model.characteristic_roots(), [-v / L])


def test_linear_creep_small_motion_matches_linearised_28(model):
    lin = model.with_contact_law("linear_creep")
    A = np.array(
        [[-200.0, 0, 0], [0, 25 - 100 / 1.458, 250.0], [0, -1 / 0.4, -25.0]]
    )  # (28), (u_x, u_y, psi)
    x0 = lin.initial_state(caster_angle=1e-5, slip_velocity_x=1e-6)
    traj = simulate(lin, x0, 0.2, 1e-3, record_every=10)
    lin_sol = np.array([expm(A * t) @ [1e-6, 0.0, 1e-5] for t in traj.t])
    err = np.abs(traj.x[:, [UX, UY, PSI]] - lin_sol).max()
    assert err < 1e-9  # nonlinear terms are O(1e-10) at this amplitude


def test_nonlinear_creep_tends_to_coulomb_and_to_linear_creep(model):
    """Sect. 3.4: C >> 1 gives the Coulomb model, C << 1 the linear creep model."""
    coulomb = simulate(model, model.initial_state(caster_angle=0.096), 0.15, 1e-3, record_every=10).x[:, PSI]
    diffs = []
    for c in (300.0, 3000.0):
        m = TowedWheel(dict(creep_coefficient_x=c, creep_coefficient_y=c), contact_law="nonlinear_creep")
        k = int(math.ceil(1e-3 * c / 0.25))
        traj = simulate(m, m.initial_state(caster_angle=0.096), 0.15, 1e-3 / k, record_every=10 * k)
        diffs.append(np.max(np.abs(traj.x[:, PSI] - coulomb)))
    assert diffs[1] < 1e-3 and diffs[0] / diffs[1] > 5  # ~1/c convergence
    lin, nl = model.with_contact_law("linear_creep"), model.with_contact_law("nonlinear_creep")
    x0 = lin.initial_state(caster_angle=1e-3)  # |u| ~ 1e-3 m/s << mu N/c = 0.15 m/s
    a = simulate(lin, x0, 0.2, 1e-3, record_every=10).x[:, :4]
    b = simulate(nl, x0, 0.2, 1e-3, record_every=10).x[:, :4]
    assert np.max(np.abs(a - b)) < 1e-4 * np.max(np.abs(a))


# ----------------------------------------------------------------------------- energy
def test_friction_only_dissipates_and_energy_balance_closes(model):
    """Vehicle frame: E' = road power + friction power (T.u <= 0) + torque power, between events."""
    elastic = model.with_params(kingpin_lateral_stiffness=2000.0, kingpin_lateral_damping=5.0)
    cases = [
        (model, 0.096, 0.0, 0.12),
        (model.with_contact_law("linear_creep"), 0.1, 0.0, 0.12),
        (model.with_contact_law("nonlinear_creep"), 0.1, 0.5, 0.12),
        # elastic king pin (k q^2/2 in E, damper power -b q'^2), large angle so that S psi'^2 matters
        (elastic.with_contact_law("nonlinear_creep"), 0.6, 0.3, 0.05),
        (elastic, 0.6, 0.0, 0.05),
    ]
    for m, psi0, torque, duration in cases:
        x0 = m.initial_state(caster_angle=psi0, kingpin_displacement=0.01)
        traj, _, _, trans = run_with_modes(m, x0, duration, 1e-4, yaw_torque=torque)
        out = m.output_values(traj.x)
        assert np.all(out["friction_power"] <= 1e-12)
        if m.contact_law == "coulomb":
            rolling = out["rolling"] == 1
            assert np.all(out["friction_power"][rolling] == 0) and rolling.any() and (~rolling).any()
        damper = m.params["kingpin_lateral_damping"] * traj.x[:, QD] ** 2
        power = out["friction_power"] + out["road_power"] + torque * traj.x[:, RATE] - damper
        d_energy = np.diff(out["energy"])
        work = 0.5 * (power[1:] + power[:-1]) * np.diff(traj.t)
        event_steps = {int(e["t"] // 1e-4) for e in trans}
        keep = np.array([i not in event_steps for i in range(d_energy.size)])
        residual = np.abs(d_energy - work)[keep]
        assert residual.sum() < 1e-4 * np.abs(work).sum()


# ----------------------------------------------------------------------------- state handling
def test_ensemble_equals_one_by_one_with_members_in_different_modes():
    mus = np.array([0.8, 0.8, 0.8, 1.2, 0.8])
    stiff = np.array([0.0, 0.0, 0.0, 0.0, 2000.0])
    psi0 = np.array([0.024, 0.048, 0.096, 0.096, 0.04])
    ens = TowedWheel(dict(friction_coefficient=mus, kingpin_lateral_stiffness=stiff, caster_first_moment=0.4))
    torque = np.array([0.0, 0.0, 0.3, 0.0, 0.0])
    x0 = ens.initial_state(caster_angle=psi0)
    traj, t_roll, t_slip, trans = run_with_modes(ens, x0, 0.06, 1e-3, yaw_torque=torque)
    assert len({tuple(traj.x[5, i, [MODE]]) for i in range(5)}) == 2  # rolling and slipping at once
    for i in range(5):
        one = TowedWheel(
            dict(friction_coefficient=mus[i], kingpin_lateral_stiffness=stiff[i], caster_first_moment=0.4)
        )
        tr1, r1, s1, ev1 = run_with_modes(
            one, one.initial_state(caster_angle=psi0[i]), 0.06, 1e-3, yaw_torque=torque[i]
        )
        assert np.allclose(traj.x[:, i], tr1.x, rtol=0, atol=1e-12)
        assert t_roll[i] == pytest.approx(r1, abs=1e-12) and t_slip[i] == pytest.approx(s1, abs=1e-12)
        mine = [(e["t"], e["from"], e["to"]) for e in trans if e["member"] == (i,)]
        assert len(mine) == len(ev1)
        for a, b in zip(mine, ev1, strict=True):
            assert a[0] == pytest.approx(b["t"], abs=1e-12) and a[1:] == (b["from"], b["to"])


def test_yaw_rate_kick_is_an_impulsive_torque(model):
    x = model.initial_state()  # straight rolling
    kicked = model.apply_yaw_rate_kick(x, 0.5)
    assert kicked[RATE] == pytest.approx(0.5) and kicked[UY] == pytest.approx(-0.4 * 0.5)
    assert kicked[MODE] == 0  # bounded friction gives no impulse: the wheel slips
    e0, e1 = (model.output_values(y)["energy"] for y in (x, kicked))
    assert e1 - e0 == pytest.approx(0.5 * 1.458 * 0.4**2 * 0.5**2, rel=1e-12)  # J_Az delta^2/2
    # Straight running is region 1: the slip dies out and the wheel rolls again.
    _, _, t_slip, trans = run_with_modes(model, kicked, 0.1, 1e-3)
    assert [e["to"] for e in trans] == ["rolling"] and 0 < t_slip < 0.1
    # Elastic king pin: the impulse also moves the king pin; energy = delta^2 det(M)/(2 m).
    el = model.with_params(kingpin_lateral_stiffness=1000.0)
    m, S, J = 2.327, 0.6654, 1.458 * 0.4**2
    k2 = el.apply_yaw_rate_kick(el.initial_state(), 0.5)
    assert k2[RATE] == pytest.approx(0.5) and k2[QD] == pytest.approx(S * 0.5 / m)
    de = el.output_values(k2)["energy"] - el.output_values(el.initial_state())["energy"]
    assert de == pytest.approx(0.5**2 * (m * J - S**2) / (2 * m), rel=1e-12)


def test_caster_rate_is_kept_consistent(model):
    x = model.initial_state(caster_angle=0.1, caster_rate=0.3)
    assert x[UY] == pytest.approx(-0.4 * 0.3 - 10 * math.sin(0.1)) and x[MODE] == 0
    with pytest.raises(ParameterError, match="caster_rate"):
        model.initial_state(caster_angle=0.1, caster_rate=0.3, slip_velocity_y=0.0)
    y = x.copy()
    y[RATE] = 99.0  # written by hand: ignored and rewritten by the step
    assert np.allclose(model.step(y, 1e-3), model.step(x, 1e-3), rtol=0, atol=0)
    creep = model.with_contact_law("nonlinear_creep")
    traj = simulate(creep, creep.initial_state(caster_angle=0.1), 0.05, 1e-4)
    psi, uy, rate = traj.x[:, PSI], traj.x[:, UY], traj.x[:, RATE]
    assert np.allclose(rate, -(10 * np.sin(psi) + uy) / 0.4, rtol=0, atol=1e-12)
    # rhs' caster_rate entry is psi'' (compare with the central difference of the stored psi')
    d_rate = (rate[2:] - rate[:-2]) / 2e-4
    rhs_rate = creep.rhs(traj.x[1:-1])[:, RATE]
    assert np.max(np.abs(d_rate - rhs_rate)) < 1e-4 * np.max(np.abs(rhs_rate))


# ----------------------------------------------------------------------------- elastic king pin (outlook)
def test_elastic_kingpin_rolling_roots_match_thesis_polynomial_and_self_excite():
    """Rolling on an elastic king pin: the seed notes' (thesis ch. 4) characteristic polynomial.

    (J - 2 S L + m L^2) l^3 + ((m L - S) v + b L^2) l^2 + (k L^2 + b L v) l + k L v = 0.
    """
    for b, S in ((0.0, 0.4), (0.0, 0.7), (20.0, 0.4)):
        m = TowedWheel(
            dict(kingpin_lateral_stiffness=2000.0, kingpin_lateral_damping=b, caster_first_moment=S)
        )
        mass, J, L, v, k = 2.327, 1.458 * 0.16, 0.4, 10.0, 2000.0
        poly = [J - 2 * S * L + mass * L**2, (mass * L - S) * v + b * L**2, k * L**2 + b * L * v, k * L * v]
        expected = sorted(np.roots(poly), key=lambda z: (-z.real, -z.imag))
        assert np.allclose(m.characteristic_roots(), expected, rtol=1e-6)
        # undamped: stable iff S L > J_Az (L > l_cr)
        if b == 0:
            assert (m.characteristic_roots()[0].real > 0) == (S * L < J)
    # Unstable rolling (S L < J): the oscillation grows at Re(lambda) until the wheel slips.
    m = TowedWheel(dict(kingpin_lateral_stiffness=2000.0, caster_first_moment=0.4))
    growth = m.characteristic_roots()[0].real
    traj, _, _, trans = run_with_modes(m, m.initial_state(caster_angle=0.01), 1.9, 2e-3, record_every=5)
    psi = np.abs(traj.x[:, PSI])
    a1, a2 = psi[(traj.t > 0.6) & (traj.t < 0.9)].max(), psi[(traj.t > 1.2) & (traj.t < 1.5)].max()
    assert a1 < 0.03 and math.log(a2 / a1) / 0.6 == pytest.approx(growth, rel=0.1)
    assert trans and trans[0]["from"] == "rolling" and trans[0]["t"] > 1.5
    assert psi.max() < 0.2


# ----------------------------------------------------------------------------- compiled single-system path
ELASTIC = {"kingpin_lateral_stiffness": 2000.0, "caster_first_moment": 0.4}
ELASTIC_DAMPED = {"kingpin_lateral_stiffness": 2000.0, "kingpin_lateral_damping": 5.0}
COMPILED_CASES = {
    # name: (parameters, contact law, initial public states, duration [s], yaw torque [N m])
    "rolling": ({}, "coulomb", {"caster_angle": 0.024}, 0.3, 0.0),
    "scenario_3": ({}, "coulomb", {"caster_angle": 0.096}, 0.15, 0.0),
    "area_d": ({}, "coulomb", {"caster_angle": 0.06, "slip_velocity_y": -1e-3}, 0.02, 0.0),
    "torque_event": ({}, "coulomb", {"caster_angle": -0.03}, 0.1, -6.4),
    "elastic_slip_stick": (ELASTIC, "coulomb", {"caster_angle": 0.05}, 0.02, 0.0),
    "elastic_damped": (
        ELASTIC_DAMPED,
        "coulomb",
        {"caster_angle": 0.6, "kingpin_displacement": 0.01},
        0.1,
        0.0,
    ),
    "linear_creep": ({}, "linear_creep", {"caster_angle": 0.096}, 0.3, 0.3),
    "nonlinear_creep": ({}, "nonlinear_creep", {"caster_angle": 0.096}, 0.3, 0.3),
    "nonlinear_creep_elastic": (
        ELASTIC_DAMPED,
        "nonlinear_creep",
        {"caster_angle": 0.6, "kingpin_displacement": 0.01},
        0.1,
        0.3,
    ),
}


@pytest.mark.parametrize("case", sorted(COMPILED_CASES))
def test_compiled_single_system_equals_the_numpy_path(case):
    """One system steps compiled (numba); the numpy path (the ensemble code) gives the same run."""
    params, law, initial, duration, torque = COMPILED_CASES[case]
    m = TowedWheel(params, contact_law=law)
    x0 = m.initial_state(**initial)
    fast = run_with_modes(m, x0, duration, 1e-3, yaw_torque=torque, compiled_path=True)
    slow = run_with_modes(m, x0, duration, 1e-3, yaw_torque=torque, compiled_path=False)
    assert np.max(np.abs(fast[0].x - slow[0].x)) < 1e-10
    assert fast[1] == pytest.approx(slow[1], abs=1e-12) and fast[2] == pytest.approx(slow[2], abs=1e-12)
    assert [(e["from"], e["to"], e["member"]) for e in fast[3]] == [
        (e["from"], e["to"], e["member"]) for e in slow[3]
    ]
    assert np.allclose([e["t"] for e in fast[3]], [e["t"] for e in slow[3]], rtol=0, atol=1e-12)
    if law == "coulomb" and case != "rolling":
        assert slow[3], "the case has no transition"
    # advance() (the real-time node, simulate) is the compiled stepper; step() loops numpy.
    n = int(round(duration / 1e-3))
    looped = x0
    for _ in range(n):
        looped = m.step(looped, 1e-3, torque)
    assert np.max(np.abs(m.advance(x0, 1e-3, n, torque) - looped)) < 1e-10
    assert np.array_equal(m.advance(x0, 1e-3, n, torque), fast[0].x[-1])


def test_one_creep_kernel_serves_both_laws_through_its_nonlinear_row():
    lin = TowedWheel(ELASTIC_DAMPED, contact_law="linear_creep")
    nl = lin.with_contact_law("nonlinear_creep")
    rows_lin, rows_nl = lin.kernel_parameters(), nl.kernel_parameters()
    differ = np.nonzero(rows_lin != rows_nl)[0]
    assert differ.tolist() == [13] and rows_lin[13] == 0 and rows_nl[13] == 1
    x = nl.initial_state(caster_angle=0.3, slip_velocity_x=0.05, slip_velocity_y=-0.1, kingpin_velocity=0.2)
    assert np.allclose(np.array(TowedWheel.kernel(x, rows_nl, 0.4)), nl.rhs(x, 0.4), rtol=1e-14, atol=0)
    assert np.allclose(np.array(TowedWheel.kernel(x, rows_lin, 0.4)), lin.rhs(x, 0.4), rtol=1e-14, atol=0)
    # Linear law (18): T = -c u exactly, so u_x' = a_x + B_11 T_x + B_12 T_y differs between the laws
    # by the tanh saturation of (21) only.
    assert not np.allclose(nl.rhs(x), lin.rhs(x))


def test_compiled_stepper_resumes_when_its_event_buffer_is_full():
    """A long elastic stick-slip run (9 transitions) with room for only 3 events per compiled call."""
    m = TowedWheel(ELASTIC)
    x0 = m.initial_state(caster_angle=0.05)
    full = run_with_modes(m, x0, 1.3, 1e-3, record_every=10)
    small = TowedWheel(ELASTIC)
    small._event_buffer = np.zeros((3, 3 * _MAX_SUBSTEPS + 2))  # the compiled run stops after 3 events
    chunked = run_with_modes(small, x0, 1.3, 1e-3, record_every=1300)  # one call of 1300 steps
    assert len(full[3]) == 9 and chunked[3] == full[3]
    assert np.array_equal(chunked[0].x[-1], full[0].x[-1]) and chunked[1] == full[1]
    assert np.array_equal(small.advance(x0, 1e-3, 1300), full[0].x[-1])


def test_without_numba_single_systems_fall_back_to_numpy(monkeypatch):
    from shimmy_ros.integrate import compiled

    m = TowedWheel()
    x0 = m.initial_state(caster_angle=0.096)
    reference = m.advance(x0, 1e-3, 30)
    monkeypatch.setattr(compiled, "HAVE_NUMBA", False)
    assert np.max(np.abs(m.advance(x0, 1e-3, 30) - reference)) < 1e-10
    with pytest.raises(ValueError, match="compiled"):
        run_with_modes(m, x0, 0.01, 1e-3, compiled_path=True)


def test_rolling_constraint_force_includes_the_yaw_torque(model):
    """Docstring / (7): while rolling, a king-pin torque M changes the required T*_y by +M/L."""
    x = model.initial_state(caster_angle=0.02)
    plain, pushed = model.output_values(x), model.output_values(x, 0.3)
    assert pushed["friction_force_y"] - plain["friction_force_y"] == pytest.approx(0.3 / 0.4, rel=1e-12)
    assert pushed["friction_force_x"] == pytest.approx(plain["friction_force_x"], rel=1e-12)


def test_compiled_runs_stop_at_an_invalid_record_like_the_numpy_path():
    m = TowedWheel()
    x0 = m.initial_state(caster_angle=0.02)
    x0[Q] = np.nan  # rigid king pin: q is not used, the state is not finite from the first record on
    runs = [run_with_modes(m, x0, 0.05, 1e-3, record_every=2, compiled_path=c) for c in (True, False)]
    for traj, t_roll, _, _ in runs:
        assert traj.stopped_reason == "state is not finite" and len(traj.t) == 2
        assert t_roll == pytest.approx(2e-3, abs=1e-15)
    assert np.array_equal(runs[0][0].x, runs[1][0].x, equal_nan=True)

    class Guarded(TowedWheel):
        """A model with its own validity(): called at every record of the compiled run as well."""

        def validity(self, x):
            return bool(np.all(np.abs(x[..., PSI]) > 0.01)), "caster angle below 0.01 rad"

    g = Guarded()
    x1 = g.initial_state(caster_angle=0.096)
    fast, slow = (run_with_modes(g, x1, 0.15, 1e-3, record_every=3, compiled_path=c) for c in (True, False))
    assert fast[0].stopped_reason == slow[0].stopped_reason == "caster angle below 0.01 rad"
    assert len(fast[0].t) == len(slow[0].t) < 51 and np.max(np.abs(fast[0].x - slow[0].x)) < 1e-10
    assert [e["to"] for e in fast[3]] == [e["to"] for e in slow[3]] and fast[2] == pytest.approx(
        slow[2], abs=1e-12
    )
