"""The `shimmy` command line: help, version, models, simulate, stability, bad input."""

import json
import subprocess
import sys

import pytest

from shimmy_ros import __version__
from shimmy_ros.cli.main import main
from shimmy_ros.models import model_names


def run_cli(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "shimmy_ros.cli.main", *args], capture_output=True, text=True, timeout=120
    )


def test_help_and_version():
    help_run = run_cli("--help")
    assert help_run.returncode == 0
    for sub in ("models", "simulate", "stability", "run"):
        assert sub in help_run.stdout
    version_run = run_cli("--version")
    assert version_run.returncode == 0 and __version__ in version_run.stdout


def test_models_json_lists_every_model_with_parameters_units_ranges_and_sets(capsys):
    assert main(["models", "--json"]) == 0
    data = json.loads(capsys.readouterr().out)
    names = [m["name"] for m in data["models"]]
    assert names == model_names()
    for m in data["models"]:
        assert m["parameters"], m["name"]
        for p in m["parameters"]:
            assert {"name", "unit", "default", "range"} <= set(p)
        assert m["parameter_sets"], f"{m['name']} has no parameter set"


def test_bad_parameter_is_a_one_line_error_naming_it():
    proc = run_cli("stability", "rigid_caster", "--speed", "1.0", "--set", "caster_length=-1")
    assert proc.returncode == 2
    assert "caster_length" in proc.stderr and "Traceback" not in proc.stderr


def test_unknown_model_error_lists_known_models():
    proc = run_cli("simulate", "nope", "--speed", "1", "--duration", "1")
    assert proc.returncode == 2 and "rigid_caster" in proc.stderr


@pytest.mark.parametrize("bad", ["caster_length", "caster_length=abc"])
def test_malformed_set_is_rejected(bad):
    proc = run_cli("stability", "rigid_caster", "--speed", "1.0", "--set", bad)
    assert proc.returncode == 2
    assert "NAME=VALUE" in proc.stderr or "must be a number" in proc.stderr
