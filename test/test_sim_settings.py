"""SimSettings: the sim's start-up settings are validated in the core, with the reason in the error."""

import pytest

from shimmy_ros.errors import ParameterError, ShimmyError
from shimmy_ros.integrate.settings import RUN_TIME_SETTINGS, SimSettings


@pytest.mark.parametrize(
    "changes, named",
    [
        ({"publish_rate": 0.0}, "publish_rate must be a finite number > 0 Hz, got 0"),
        ({"publish_rate": float("inf")}, "publish_rate"),
        ({"time_step": -1e-3}, "time_step must be a finite number >= 0 s"),
        ({"real_time_factor": float("nan")}, "real_time_factor"),
        ({"torque_noise_std": -0.1}, "torque_noise_std must be a finite number >= 0 N m, got -0.1"),
        ({"command_timeout": 0.0}, "command_timeout"),
        ({"qos_depth": 0}, "qos_depth must be an integer >= 1, got 0"),
        ({"wrench_decimation": 0}, "wrench_decimation"),
        ({"initial_caster_angle": float("inf")}, "initial_caster_angle"),
    ],
)
def test_a_bad_setting_is_refused_naming_it(changes, named):
    with pytest.raises(ParameterError, match=named.replace("(", r"\(").replace(")", r"\)")):
        SimSettings(**changes)
    with pytest.raises(ShimmyError):  # the family the CLI and the node runner catch
        SimSettings().with_changes(**changes)


def test_unknown_setting_is_refused():
    with pytest.raises(ParameterError, match="unknown sim setting"):
        SimSettings().with_changes(publish_rat=100.0)


@pytest.mark.parametrize(
    "rate, step, default, expected",
    [
        (500.0, 0.0, 5e-4, (0.002 / 4, 4)),  # the model's default divides the period
        (500.0, 0.0, 1e-2, (0.002, 1)),  # a default longer than the period: one step per period
        (300.0, 1e-3, 5e-4, (1 / 300 / 3, 3)),  # rounded so a whole number of steps fills the period
    ],
)
def test_the_step_divides_the_publish_period(rate, step, default, expected):
    dt, steps = SimSettings(publish_rate=rate, time_step=step).stepping(default)
    assert steps == expected[1]
    assert dt == pytest.approx(expected[0], rel=1e-12)
    assert dt * steps == pytest.approx(1.0 / rate, rel=1e-12)


def test_descriptions_give_every_field_a_unit_or_meaning_and_run_time_ones_exist():
    described = SimSettings.descriptions()
    assert set(RUN_TIME_SETTINGS) <= set(described)
    for name, (default, doc) in described.items():
        assert doc and getattr(SimSettings(), name) == default
