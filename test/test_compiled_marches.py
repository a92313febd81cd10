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
