"""Straight rolling is an exact equilibrium of every caster model, on any machine.

A round-off residual at the zero state is a seed: where straight rolling is linearly unstable it grows
into shimmy by itself, so a run's onset would depend on the machine's floating-point paths. The models
are written so that zero state and zero input give exactly zero rates; these tests step 10 s of
simulated time through the path the sim node uses (``Model.advance``) and through the ensemble path the
maps use (``Model.step`` on parameter arrays) and require the state to stay exactly the straight-rolling
state (all zero, but for the towed wheel's internal rolling flag, which stays 1).
"""

import numpy as np
import pytest

from shimmy_ros.models import create_model

DURATION_S = 10.0

# (model, parameter set, overrides, options): points on both sides of the linear boundary, since an
# unstable point is where a residual would grow, and every code path (linear/nonlinear kinematics,
# tyre damping, stretched-string leading edge, sliding, each towed-wheel contact law).
CASES = [
    ("rigid_caster", "takacs2005_trolley", {"caster_length": 0.03, "towing_speed": 1.0}, {}),
    ("rigid_caster", "takacs2005_trolley", {"caster_length": 0.06, "towing_speed": 5.0}, {}),
    ("creep_tyre", "creep_brush_table1", {"towing_speed": 2.0}, {}),
    ("creep_tyre", "creep_brush_table1", {"caster_length": 0.3, "towing_speed": 2.0}, {}),
    ("delayed_tyre", "beregi_table1", {}, {}),
    ("delayed_tyre", "beregi_table1", {"nonlinear_kinematics": 0.0}, {}),
    ("delayed_tyre", "beregi_table1", {"tyre_damping": 20.0}, {}),
    ("delayed_tyre", "takacs2005_tyre", {}, {}),
    ("brush_sliding", "beregi_table1", {"towing_speed": 0.13}, {}),
    ("brush_sliding", "beregi_table1", {"towing_speed": 0.35}, {}),
    ("brush_sliding", "beregi_table1", {"towing_speed": 0.35, "yaw_damping": 0.61}, {}),
    ("towed_wheel", "towed_wheel_figs9_11", {}, {"contact_law": "coulomb"}),
    ("towed_wheel", "towed_wheel_figs9_11", {}, {"contact_law": "linear_creep"}),
    ("towed_wheel", "towed_wheel_figs9_11", {}, {"contact_law": "nonlinear_creep"}),
]


def _case_id(case):
    name, pset, over, opts = case
    extra = ",".join(f"{k}={v}" for k, v in {**over, **opts}.items())
    return f"{name}[{extra}]"


@pytest.mark.parametrize("case", CASES, ids=[_case_id(c) for c in CASES])
def test_zero_state_with_zero_input_stays_exactly_zero_for_ten_seconds(case):
    name, pset, over, opts = case
    model = create_model(name, pset, over, opts)
    dt = model.default_time_step
    n_steps = round(DURATION_S / dt)
    x0 = model.initial_state()
    assert np.all(model.public_state(x0) == 0.0)
    x = model.advance(x0, dt, n_steps, 0.0)
    moved = np.flatnonzero(x != x0)
    assert moved.size == 0, f"state components {moved.tolist()} moved: {x[moved].tolist()}"


ENSEMBLE_CASES = sorted({(name, pset) for name, pset, _, _ in CASES})


@pytest.mark.parametrize("name,pset", ENSEMBLE_CASES)
def test_an_ensemble_at_straight_rolling_stays_exactly_zero(name, pset):
    # The vectorised path (array parameters, numpy instead of the compiled single-system code).
    base = create_model(name, pset)
    speed = base.params["towing_speed"]
    model = create_model(name, pset, {"towing_speed": speed * np.array([0.5, 1.0, 1.5])})
    x0 = model.initial_state()
    x = x0
    dt = model.default_time_step
    for _ in range(round(2.0 / dt)):
        x = model.step(x, dt, 0.0)
    assert np.all(model.public_state(x0) == 0.0)
    assert np.array_equal(x, x0)
