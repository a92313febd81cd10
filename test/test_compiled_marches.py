"""The compiled marches of map builds and shooting give the numbers of the model's own stepping.

A map point's runs and its shooting Newton step whole windows or periods in one compiled call; the
reference is the loop over ``Model.step`` they replace. brush_sliding steps as compiled code either
way (one step a call, or a window a call), so there the two agree bit for bit; a kernel model's
numpy loop forms the same sums but through numpy's own sin and cos, so there they agree to round-off.
"""

from __future__ import annotations

import numpy as np
import pytest

from shimmy_ros.analysis.shooting import periodic_orbit_by_shooting
from shimmy_ros.integrate import HAVE_NUMBA
from shimmy_ros.maps import runs
from shimmy_ros.models import create_model

pytestmark = pytest.mark.skipif(not HAVE_NUMBA, reason="numba is not installed: only the numpy path exists")


def _brush_ensemble():
    model = create_model("brush_sliding", "beregi_table1")
    n = 6
    ens = model.with_params(towing_speed=np.linspace(0.05, 0.9, n), caster_length=np.linspace(0.01, 0.3, n))
    x = ens.apply_yaw_rate_kick(ens.initial_state(), np.array([0.05, 0.3, 1.0, 3.0, 30.0, 0.7]))
    return ens, x


@pytest.mark.parametrize("count_from", [None, 1])
def test_brush_window_march_is_the_stepping_window_by_window(count_from):
    """Verdicts, amplitudes, crossings, final and window states: those of a loop over step(), exactly."""
    ens, x = _brush_ensemble()
    assert ens.compiled_march() is not None
    args = (ens, x, x.shape[0], 6, 300, float(ens.default_time_step), 0, 1, True, count_from)
    with np.errstate(over="ignore", invalid="ignore"):
        fast = runs.march(*args)
        slow = runs.march(*args, compiled=False)
    # a small kick decays, larger ones are sustained, 30 rad/s leaves validity: every branch is taken
    verdicts = set(fast["verdict"].tolist())
    assert {runs.DECAYED, runs.SUSTAINED} <= verdicts and verdicts & {runs.DIVERGENT, runs.INVALID}
    for key in ("verdict", "amp", "rate_amp", "frequency_hz", "x", "states"):
        assert np.array_equal(fast[key], slow[key], equal_nan=True), key


def _without_compiled_marches(monkeypatch, model):
    monkeypatch.setattr(type(model), "compiled_march", lambda self, profile=False: None)


def test_brush_shooting_period_map_is_the_stepping(monkeypatch):
    """Newton on the compiled period march lands where Newton on step() does, bit for bit."""
    model = create_model("brush_sliding", "beregi_table1", {"towing_speed": 0.13, "caster_length": 0.02})
    x = model.apply_yaw_rate_kick(model.initial_state(), 0.7)
    x = model.advance(x, model.default_time_step, 20000)  # on the stable cycle (0.2 rad, 0.73 Hz)
    fast = periodic_orbit_by_shooting(model, x, 1 / 0.728, tol=1e-7, max_iter=12)
    _without_compiled_marches(monkeypatch, model)
    slow = periodic_orbit_by_shooting(model, x, 1 / 0.728, tol=1e-7, max_iter=12)
    assert fast.amplitudes["caster_angle"] == pytest.approx(0.2028, rel=0.01)
    assert fast.iterations == slow.iterations
    assert np.array_equal(fast.state, slow.state) and fast.period == slow.period
    assert np.array_equal(fast.profile, slow.profile)


def test_kernel_shooting_period_map_agrees_with_the_numpy_stepping(monkeypatch):
    """The trolley's large stable cycle (thesis ch. 4) from the compiled and the numpy period map."""
    model = create_model(
        "rigid_caster", "takacs2005_trolley",
        {"towing_speed": 4.5, "caster_length": 0.03, "lateral_damping": 0.28},
    )  # fmt: skip
    start = model.initial_state(caster_angle=0.9)
    x = model.advance(start, model.default_time_step, 20000)  # on the 0.92 rad, 4.2 Hz cycle (isola map)
    fast = periodic_orbit_by_shooting(model, x, 1 / 4.2, tol=1e-9)
    _without_compiled_marches(monkeypatch, model)
    slow = periodic_orbit_by_shooting(model, x, 1 / 4.2, tol=1e-9)
    assert fast.stable and fast.amplitudes["caster_angle"] == pytest.approx(0.921, rel=0.01)
    assert fast.period == pytest.approx(slow.period, rel=1e-9)
    np.testing.assert_allclose(fast.state, slow.state, rtol=1e-7, atol=1e-9)
    assert fast.amplitudes["caster_angle"] == pytest.approx(slow.amplitudes["caster_angle"], rel=1e-9)


def _kernel_ensemble(name, parameter_set, axis, values, **fixed):
    model = create_model(name, parameter_set, fixed)
    ens = model.with_params(**{axis: values})
    x = ens.apply_yaw_rate_kick(ens.initial_state(), np.linspace(0.05, 4.0, values.size))
    return ens, x


# 7 members: one full set of lanes and a part-filled one; the friction case takes the kernel's tanh branch
KERNEL_ENSEMBLES = [
    ("rigid_caster", "takacs2005_trolley", "caster_length", {}),
    ("rigid_caster", "takacs2005_trolley", "caster_length", {"kingpin_friction_torque": 0.01}),
    ("creep_tyre", "creep_brush_table1", "caster_length", {}),
]


@pytest.mark.parametrize(("name", "parameter_set", "axis", "fixed"), KERNEL_ENSEMBLES)
def test_a_member_of_a_kernel_march_is_the_same_alone_and_among_others(name, parameter_set, axis, fixed):
    """Members stepped side by side: each gives its bits alone, in another order and with other neighbours."""
    ens, x = _kernel_ensemble(name, parameter_set, axis, np.linspace(0.03, 0.12, 7), **fixed)
    dt = float(ens.default_time_step)
    together = runs.march(ens, x, 7, 8, 200, dt, 0, 1, True)
    order = np.array([6, 2, 5, 0, 3, 1, 4])
    shuffled = runs.march(runs.subset(ens, order), x[order], 7, 8, 200, dt, 0, 1, True)
    verdicts = set(together["verdict"].tolist())
    assert len(verdicts) >= 1 and np.ptp(together["amp"][:, -1]) > 0  # the members differ
    for i in range(7):
        alone = runs.march(runs.subset(ens, np.array([i])), x[i : i + 1], 1, 8, 200, dt, 0, 1, True)
        where = int(np.flatnonzero(order == i)[0])
        for key in ("verdict", "amp", "rate_amp", "frequency_hz", "x", "states"):
            assert np.array_equal(together[key][i], alone[key][0], equal_nan=True), (i, key)
            assert np.array_equal(shuffled[key][where], alone[key][0], equal_nan=True), (i, key)


@pytest.mark.parametrize(("name", "parameter_set", "axis", "fixed"), KERNEL_ENSEMBLES)
def test_the_kernel_period_march_steps_each_member_as_alone(name, parameter_set, axis, fixed):
    """Shooting's period map (a state and its difference columns): every column as if stepped alone."""
    ens, x = _kernel_ensemble(name, parameter_set, axis, np.linspace(0.03, 0.12, 6), **fixed)
    march, members = ens.compiled_march(profile=True)
    dt = float(ens.default_time_step)
    final, profile = march(np.ascontiguousarray(x), members, dt, 700, 2)
    for i in range(6):
        alone, alone_profile = march(np.ascontiguousarray(x[i : i + 1]), members[i : i + 1], dt, 700, 2)
        assert np.array_equal(final[i], alone[0])
        if i == 0:
            assert np.array_equal(profile, alone_profile)
    # and one system's compiled stepping (the sim's) is the same arithmetic
    one = create_model(name, parameter_set, {**fixed, axis: float(ens.p[axis][0])})
    assert np.array_equal(one.advance(x[0], dt, 700), final[0])


def _trolley_rates_with_the_friction_term(x, p, u):
    """Eq. (127) as the kernel writes it, with the king-pin friction term always evaluated."""
    psi, w, q = x
    c, sn = np.cos(psi), np.sin(psi)
    c2 = c * c
    sn2 = 1.0 - c2
    torque = u - p[8] * w - p[9] * np.tanh(w / p[10])
    num = (
        c2 * torque
        - (p[1] - p[2] * c2 + p[3] * sn2) * w / c
        - p[4] * w
        - p[5] * w * w * (sn / c)
        - p[6] * q * c
        - p[7] * sn
    )
    return w, num / (p[0] * c2 + p[5] * sn2), (p[11] * sn + p[12] * w) / c


@pytest.mark.parametrize("friction", [0.0, 0.01])
def test_the_trolley_kernel_skips_a_zero_friction_term_without_changing_a_bit(friction):
    """Rates at random states (signed zeros included) equal those with the term evaluated, exactly."""
    model = create_model("rigid_caster", "takacs2005_trolley", {"kingpin_friction_torque": friction})
    rng = np.random.default_rng(7)
    x = rng.normal(scale=[0.5, 5.0, 0.01], size=(2000, 3))
    x[:10, 1] = 0.0
    x[10:20, 1] = -0.0
    p = model._kernel_rows()
    for u in (0.0, -0.0, 0.3):
        ours = model.kernel(x.T, p, u)
        reference = _trolley_rates_with_the_friction_term(x.T, p, u)
        for a, b in zip(ours, reference, strict=True):
            assert np.array_equal(a, b)


@pytest.mark.parametrize("count_from", [None, 2])
@pytest.mark.parametrize(("name", "parameter_set", "axis", "fixed"), KERNEL_ENSEMBLES)
def test_the_kernel_window_march_keeps_the_step_loop_statistics(name, parameter_set, axis, fixed, count_from):
    """Verdicts, crossings and the window of divergence as the loop over step(); amplitudes to round-off."""
    ens, x = _kernel_ensemble(name, parameter_set, axis, np.linspace(0.03, 0.12, 7), **fixed)
    x[-1, :2] = 1.56, 30.0  # the last member starts past the angles of validity
    args = (ens, x, 7, 8, 200, float(ens.default_time_step), 0, 1, True, count_from)
    with np.errstate(over="ignore", invalid="ignore", divide="ignore"):
        fast = runs.march(*args)
        slow = runs.march(*args, compiled=False)
    assert runs.DIVERGENT in fast["verdict"] or runs.INVALID in fast["verdict"]
    assert np.array_equal(fast["verdict"], slow["verdict"])
    assert np.array_equal(np.isnan(fast["frequency_hz"]), np.isnan(slow["frequency_hz"]))
    for key in ("amp", "rate_amp", "frequency_hz", "x", "states"):
        np.testing.assert_allclose(fast[key], slow[key], rtol=1e-9, atol=1e-12, err_msg=key)
