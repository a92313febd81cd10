"""Fixed-step integration: RK4 order, compiled stepping equals numpy stepping, real-time pacing."""

import numpy as np
import pytest

from shimmy_ros.integrate.compiled import HAVE_NUMBA
from shimmy_ros.integrate.fixed_step import rk4_step, simulate
from shimmy_ros.integrate.realtime import MAX_PERIODS_PER_CALL, RealTimeStepper
from shimmy_ros.models import create_model, model_class, model_names, parameter_sets

KERNEL_MODELS = [n for n in model_names() if model_class(n).kernel is not None]


def test_rk4_is_fourth_order_on_a_harmonic_oscillator():
    def f(x):
        return np.array([x[1], -x[0]])

    errors = []
    for n in (50, 100, 200):
        x = np.array([1.0, 0.0])
        for _ in range(n):
            x = rk4_step(f, x, 2 * np.pi / n)
        errors.append(np.abs(x - [1.0, 0.0]).max())
    orders = np.log2(np.array(errors[:-1]) / errors[1:])
    assert np.all(np.abs(orders - 4.0) < 0.2), orders


def test_numba_is_available_in_the_project_environment():
    assert HAVE_NUMBA, "numba missing: single systems step through the slow numpy path"


@pytest.mark.parametrize("name", KERNEL_MODELS)
def test_compiled_single_system_stepping_equals_the_numpy_path(name):
    model = create_model(name, sorted(parameter_sets(name))[0])
    x0 = model.initial_state(caster_angle=0.1)
    dt = model.default_time_step
    compiled = model.advance(x0, dt, 500, yaw_torque=0.01)
    looped = x0
    for _ in range(500):
        looped = model.step(looped, dt, 0.01)
    assert np.allclose(compiled, looped, rtol=1e-12, atol=1e-14)
    assert not np.allclose(compiled, x0), "the run did not move"


def test_simulate_records_every_nth_step_and_stops_on_invalid_state():
    model = create_model("rigid_caster", "takacs2005_trolley", {"caster_length": 0.05})
    traj = simulate(model, model.initial_state(caster_angle=0.05), 1.0, dt=1e-3, record_every=10)
    assert traj.t.shape == (101,) and traj.x.shape == (101, model.state_size)
    assert np.isclose(traj.t[-1], 1.0) and traj.stopped_reason == ""
    near_singular = model.initial_state(caster_angle=np.radians(89.5))
    bad = simulate(model, near_singular, 30.0, dt=model.default_time_step)
    assert "90" in bad.stopped_reason and bad.t[-1] < 30.0 and np.all(np.isfinite(bad.x))


def test_realtime_stepper_has_no_drift_and_catches_up_every_missed_period():
    model = create_model("rigid_caster", "takacs2005_trolley")
    dt = model.default_time_step
    stepper = RealTimeStepper(model, dt, steps_per_period=4, initial={"caster_angle": 0.01})
    samples = []  # period index at each on_period call: integers, so a repeat or a skip is exact

    def on_period():
        samples.append(stepper.period_count)

    for k in range(1, 101):  # punctual calls every period (2 ms)
        assert stepper.catch_up(k * stepper.period, on_period=on_period) == 1
    assert stepper.health.late_calls == 0 and stepper.period_count == 100
    assert np.isclose(stepper.sim_time, 100 * stepper.period)
    # A 50 ms stall: the next call integrates all 25 missed periods, one sample each, and reports them.
    taken = stepper.catch_up(100 * stepper.period + 0.050, on_period=on_period)
    assert taken == 25 and stepper.health.caught_up_periods == 24 and stepper.health.late_calls == 1
    assert samples == list(range(1, 126))  # every period once, in order
    # Same trajectory as an uninterrupted run: catching up loses nothing.
    assert np.allclose(stepper.state, model.advance(model.initial_state(caster_angle=0.01), dt, 500))
    # Call times that are not multiples of the period, repeated, or just below a period boundary:
    # still every period exactly once.
    for target in (0.2501, 0.2501, 0.2519999999999, 0.252, 0.252, 0.3333, 0.3):
        stepper.catch_up(target, on_period=on_period)
    assert samples == list(range(1, stepper.period_count + 1)) and stepper.period_count == 166


def test_realtime_stepper_catches_up_a_long_stall_in_bounded_bursts():
    model = create_model("rigid_caster", "takacs2005_trolley")
    stepper = RealTimeStepper(model, model.default_time_step, steps_per_period=4)
    samples, bursts = [], []
    # A 1 s stall: 500 periods due. Each call takes at most MAX_PERIODS_PER_CALL, so the executor
    # serves other callbacks in between; together they take every period once, in order.
    while taken := stepper.catch_up(1.0, on_period=lambda: samples.append(stepper.period_count)):
        bursts.append(taken)
    assert bursts == [MAX_PERIODS_PER_CALL] * (500 // MAX_PERIODS_PER_CALL)
    assert samples == list(range(1, 501)) and stepper.health.max_burst == MAX_PERIODS_PER_CALL
    assert stepper.catch_up(1.5, max_periods=1000) == 250  # a caller may allow more


def test_realtime_stepper_freezes_an_invalid_state_keeps_time_and_recovers_on_reset():
    model = create_model("rigid_caster", "takacs2005_trolley", {"caster_length": 0.05})
    start = np.radians(89.5)
    stepper = RealTimeStepper(model, model.default_time_step, 4, initial={"caster_angle": start})
    stepper.catch_up(0.01)
    assert not stepper.running and ("90" in stepper.stopped_reason or "finite" in stepper.stopped_reason)
    frozen = stepper.state.copy()
    stepper.catch_up(0.02)
    assert np.array_equal(stepper.state, frozen, equal_nan=True) and np.isclose(stepper.sim_time, 0.02)
    stepper.reset_state()
    assert stepper.running and np.isclose(stepper.sim_time, 0.02)
    assert np.isclose(stepper.public_state()[0], start)


@pytest.mark.parametrize("speed", [0.35, 3.0, 8.0])  # 1, 2 and 4 RK4 sub-steps per step
def test_linear_delayed_tyre_one_matrix_step_equals_its_rk4_steps(speed):
    overrides = {"caster_length": 0.2, "towing_speed": speed, "nonlinear_kinematics": 0}
    model = create_model("delayed_tyre", "beregi_table1", overrides)
    x0, dt = model.mode_state(1e-3), model.default_time_step
    fast = model.advance(x0, dt, 200, yaw_torque=0.1)
    looped = x0
    for _ in range(200):
        looped = model.step(looped, dt, 0.1)
    assert np.allclose(fast, looped, rtol=1e-10, atol=1e-14) and not np.allclose(fast, x0)


def test_models_with_friction_limits_do_not_take_the_linear_shortcut():
    brush = create_model("brush_sliding", "beregi_table1", {"nonlinear_kinematics": 0})
    assert not brush._uses_linear_propagator()
    nonlinear = create_model("delayed_tyre", "beregi_table1", {"nonlinear_kinematics": 1})
    assert not nonlinear._uses_linear_propagator()
