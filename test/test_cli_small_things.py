"""What a new user trips over in ``shimmy maps query`` and ``shimmy simulate``: units, typos, NaN, ranges."""

from __future__ import annotations

import json
import math
import re

import numpy as np
import pytest
from conftest import REPO_ROOT

from shimmy_ros.analysis.oscillation import dominant_frequency, steady_oscillation
from shimmy_ros.cli.main import main
from shimmy_ros.maps.query import MapQuery
from shimmy_ros.maps.risk_map import read_map

# A point of the shipped delayed tyre map on a grid line of speed half-way between two points of different
# regions: the speed margin to the boundary there is -2.8e-17 m/s, zero but for roundoff.
DELAYED = str(REPO_ROOT / "config" / "maps" / "delayed_tyre_beregi_table1.nc")
ON_BOUNDARY = ["--speed", "0.225", "--set", "caster_length=0.0181"]
UNITS = ("m/s", "rad", "rad/s", "Hz", "N m s/rad", "1/s")


def shimmy(capsys, *args: str) -> tuple[int, str, str]:
    status = main(list(args))
    out, err = capsys.readouterr()
    return status, out, err


def test_query_text_gives_every_number_with_its_unit_and_roundoff_as_zero(capsys):
    status, out, err = shimmy(capsys, "maps", "query", DELAYED, *ON_BOUNDARY)
    assert status == 0, err
    lines = dict(line.split(": ", 1) for line in out.splitlines())
    numbers = {k: v for k, v in lines.items() if re.match(r"-?[0-9]", v)}
    assert {"kick_threshold", "stable_cycle_amplitude", "shimmy_frequency_hz", "speed_margin"} <= set(numbers)
    for key, text in numbers.items():
        assert text.split(" ", 1)[1] in UNITS, (key, text)
    assert lines["speed_margin"] == "0 m/s"
    assert lines["shimmy_frequency_hz"].endswith(" Hz") and lines["required_damping"].endswith(" N m s/rad")
    assert lines["grid_range"] == "towing_speed 0.05 to 1 m/s, caster_length 0.01 to 0.3 m"
    status, out, _ = shimmy(capsys, "maps", "query", DELAYED, *ON_BOUNDARY, "--json")
    margin = json.loads(out)["speed_margin"]
    exact = MapQuery(read_map(DELAYED)).at(towing_speed=0.225, caster_length=0.0181)["speed_margin"]
    assert margin == exact and abs(margin) < 1e-15  # the JSON keeps the exact value (0 or roundoff)


def test_query_outside_the_grid_says_the_grid_range(capsys):
    status, out, _ = shimmy(capsys, "maps", "query", DELAYED, "--speed", "3", "--set", "caster_length=0.02")
    assert status == 0
    first = out.splitlines()[0]
    assert first.startswith("inside_grid: False (towing_speed = 3 m/s outside the grid of")
    assert "towing_speed 0.05 to 1 m/s, caster_length 0.01 to 0.3 m" in first
    status, out, _ = shimmy(
        capsys, "maps", "query", DELAYED, "--speed", "3", "--set", "caster_length=0.02", "--json"
    )
    answer = json.loads(out)
    assert answer["inside_grid"] is False and answer["kick_threshold"] is None
    assert answer["grid_range"] == {
        "towing_speed": {"lo": 0.05, "hi": 1.0, "unit": "m/s"},
        "caster_length": {"lo": 0.01, "hi": 0.3, "unit": "m"},
    }


@pytest.mark.parametrize(
    "typo, expected",
    [
        ("caster_lenght=0.0181", "unknown parameter 'caster_lenght' (did you mean 'caster_length'?)"),
        (
            "nonsense=1",
            "unknown parameter 'nonsense' for the map's model 'delayed_tyre'; known: caster_length,",
        ),
    ],
)
def test_query_typo_is_an_unknown_parameter_with_the_likely_name(capsys, typo, expected):
    status, out, err = shimmy(capsys, "maps", "query", DELAYED, "--speed", "0.2", "--set", typo)
    assert status == 2 and out == ""
    assert err.count("\n") == 1 and err.startswith("shimmy maps query: error: ") and expected in err, err
    assert "built for other parameters" not in err


@pytest.mark.parametrize(
    "args, expected",
    [
        (["--speed", "nan", "--set", "caster_length=0.02"], "--speed must be a finite number, got nan"),
        (["--speed", "inf", "--set", "caster_length=0.02"], "--speed must be a finite number, got inf"),
        (
            ["--speed", "0.2", "--set", "caster_length=-inf"],
            "--set caster_length must be a finite number, got -inf",
        ),
        (["--speed", "0.2", "--set", "caster_length=0.02", "--set", "yaw_damping=nan"], "--set yaw_damping"),
    ],
)
def test_query_refuses_non_finite_values(capsys, args, expected):
    status, out, err = shimmy(capsys, "maps", "query", DELAYED, *args)
    assert status == 2 and out == ""
    assert err.count("\n") == 1 and expected in err, err


def test_simulate_motion_below_the_noise_floor_has_no_frequency(capsys):
    # At 2 m/s the towed wheel rolls straight: a 0.048 rad tilt dies out to 1.7e-10 rad in 5 s.
    run = ["simulate", "towed_wheel", "--params", "towed_wheel_figs9_11", "--speed", "2", "--duration", "5",
           "--initial", "caster_angle=0.048"]  # fmt: skip
    status, out, err = shimmy(capsys, *run, "--json")
    assert status == 0, err
    summary = json.loads(out)  # strict JSON: null, not NaN
    assert 0 < summary["amplitude"] < 1e-9
    assert summary["frequency_hz"] is None
    assert "below the noise floor 4.8e-08 rad" in summary["frequency_note"]
    status, out, _ = shimmy(capsys, *run)
    assert "frequency_hz: None" in out and "frequency_note: no oscillation: amplitude 1.72e-10 rad" in out


def test_a_decay_without_a_cycle_has_no_frequency_and_a_cycle_has_one():
    t = np.arange(0.0, 1.0, 1e-3)
    decay = 0.048 * np.exp(-2.5 * t)  # the towed wheel at 1 m/s for 1 s: once 1.996 Hz, 1 / the window
    assert math.isnan(dominant_frequency(t, decay))
    steady = steady_oscillation(t, decay)
    assert steady.amplitude > steady.noise_floor and steady.no_frequency == "no_cycle"
    assert math.isnan(steady.frequency_hz)
    cycle = steady_oscillation(t, 0.1 * np.sin(2 * np.pi * 7.0 * t))
    assert cycle.no_frequency is None and cycle.frequency_hz == pytest.approx(7.0, rel=1e-3)
    assert steady_oscillation(t, np.zeros_like(t)).no_frequency == "below_noise_floor"
