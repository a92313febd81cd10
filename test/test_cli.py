"""The `shimmy` command line: help, version, models, simulate, stability, bad input, closed pipes."""

import fcntl
import json
import os
import subprocess
import sys

import pytest

from shimmy_ros import __version__
from shimmy_ros.cli.main import EXIT_BROKEN_PIPE, main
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


@pytest.mark.parametrize(
    "value, expected", [("nan", "must be finite, got nan;"), ("-0.5", "'caster_length' = -0.5 m is outside")]
)
def test_bad_parameter_value_is_printed_as_a_plain_number(value, expected):
    proc = run_cli("stability", "rigid_caster", "--speed", "1.0", "--set", f"caster_length={value}")
    assert proc.returncode == 2 and expected in proc.stderr, proc.stderr
    assert "array(" not in proc.stderr and "np.float64" not in proc.stderr


def test_unknown_model_error_lists_known_models():
    proc = run_cli("simulate", "nope", "--speed", "1", "--duration", "1")
    assert proc.returncode == 2 and "rigid_caster" in proc.stderr


@pytest.mark.parametrize("bad", ["caster_length", "caster_length=abc"])
def test_malformed_set_is_rejected(bad):
    proc = run_cli("stability", "rigid_caster", "--speed", "1.0", "--set", bad)
    assert proc.returncode == 2
    assert "NAME=VALUE" in proc.stderr or "must be a number" in proc.stderr


def _json(*args: str) -> dict:
    proc = run_cli(*args, "--json")
    assert proc.returncode == 0, proc.stderr
    return json.loads(proc.stdout)


def test_stability_of_the_trolley_changes_at_the_thesis_critical_length():
    common = ("stability", "rigid_caster", "--params", "takacs2005_trolley", "--speed", "2.0")
    below = _json(*common, "--set", "caster_length=0.0458", "--set", "lateral_damping=0")
    above = _json(*common, "--set", "caster_length=0.0462", "--set", "lateral_damping=0")
    assert below["stable"] is False and above["stable"] is True
    re = [r[0] for r in above["eigenvalues"]]
    assert re == sorted(re, reverse=True)
    # The rightmost pair sits at the Hopf frequency 45 rad/s near l_cr.
    assert abs(abs(above["eigenvalues"][0][1]) - 45.0) < 0.5


def test_simulate_towed_wheel_reports_slip_roll_times_and_transitions():
    out = _json(
        "simulate", "towed_wheel", "--params", "towed_wheel_figs9_11", "--speed", "10",
        "--duration", "0.5", "--initial", "caster_angle=0.048",
    )  # fmt: skip
    assert out["contact_law"] == "coulomb"
    assert abs(out["time_rolling"] + out["time_slipping"] - 0.5) < 1e-9
    kinds = [(t["from"], t["to"]) for t in out["transitions"]]
    assert kinds[:2] == [("rolling", "slipping"), ("slipping", "rolling")]
    assert out["transitions"][0]["t"] == 0.0 and 0.005 < out["transitions"][1]["t"] < 0.03
    assert set(out["final_state"]) >= {"caster_angle", "caster_rate"}


def test_simulate_option_selects_the_contact_law_and_bad_option_is_rejected():
    out = _json(
        "simulate", "towed_wheel", "--params", "towed_wheel_figs9_11", "--speed", "10",
        "--duration", "0.2", "--option", "contact_law=linear_creep",
    )  # fmt: skip
    assert out["contact_law"] == "linear_creep" and out["transitions"] == []
    bad = run_cli("simulate", "towed_wheel", "--speed", "1", "--duration", "1", "--option", "contact_law=x")
    assert bad.returncode == 2 and "contact_law" in bad.stderr and "coulomb" in bad.stderr


@pytest.mark.parametrize("suffix", [".csv", ".npz"])
def test_simulate_writes_the_trajectory_and_summarises_a_limit_cycle(tmp_path, suffix):
    path = tmp_path / f"run{suffix}"
    out = _json(
        "simulate", "rigid_caster", "--params", "takacs2005_trolley", "--speed", "5",
        "--set", "caster_length=0.04", "--set", "lateral_damping=0", "--duration", "10",
        "--initial", "caster_angle=0.05", "--out", str(path),
    )  # fmt: skip
    assert path.is_file()
    # Below l_cr the trolley shimmies: a large steady cycle near the Hopf frequency (45 rad/s ~ 7 Hz).
    assert out["amplitude"] > 0.5 and 3.0 < out["frequency_hz"] < 10.0
    if suffix == ".csv":
        header = path.read_text().splitlines()[0]
        assert header.startswith("t_s,caster_angle_rad,caster_rate_rad/s")
    else:
        import numpy as np

        data = np.load(path)
        assert data["t"][-1] == pytest.approx(10.0) and "caster_angle" in data


def test_models_json_lists_options():
    proc = run_cli("models", "--json")
    towed = next(m for m in json.loads(proc.stdout)["models"] if m["name"] == "towed_wheel")
    assert towed["options"]["contact_law"][0] == "coulomb"


def test_wheelset_rumbling_works_through_the_cli():
    stab = _json("stability", "wheelset_rumbling", "--params", "ice_stiff_track", "--speed", "72.22")
    assert stab["stable"] is True
    freqs_hz = sorted(abs(im) / (2 * 3.141592653589793) for re, im in stab["eigenvalues"] if im > 0)
    assert any(abs(f - 100.3) < 0.2 for f in freqs_hz) and any(abs(f - 114.4) < 0.2 for f in freqs_hz)
    sim = _json(
        "simulate", "wheelset_rumbling", "--params", "ice_stiff_track", "--speed", "72.22",
        "--duration", "0.5", "--record-interval", "0.0005",
    )  # fmt: skip
    # Driven by the fifth-harmonic out-of-roundness: the wheel vibrates at 5 x 24.99 Hz.
    assert sim["oscillation_state"] == "wheel_displacement_left"
    assert sim["amplitude"] > 0 and abs(sim["frequency_hz"] - 5 * 24.99) < 1.0


def _cli_into_pipe(args, reader_closes_after_one_line: bool) -> tuple[str, subprocess.Popen, str]:
    """Run the CLI with stdout into a pipe whose reader goes away; return (line read, process, stderr).

    The pipe holds one page (4 KiB), so a longer output blocks the writer until the reader has read
    a line and closed its end: the write that follows then meets the closed pipe every time, not only
    when the reader happens to be faster. Without ``reader_closes_after_one_line`` the read end is
    closed before the command starts, so even a short output (``--help``) meets a closed pipe.
    """
    r, w = os.pipe()
    fcntl.fcntl(w, fcntl.F_SETPIPE_SZ, 4096)
    if not reader_closes_after_one_line:
        os.close(r)
    proc = subprocess.Popen(
        [sys.executable, "-m", "shimmy_ros.cli.main", *args], stdout=w, stderr=subprocess.PIPE, text=True
    )
    os.close(w)
    line = ""
    if reader_closes_after_one_line:
        with os.fdopen(r, "r") as reader:
            line = reader.readline()
    _, stderr = proc.communicate(timeout=120)
    return line, proc, stderr


@pytest.mark.parametrize("args", [["models", "--json"], ["models"]])
def test_a_reader_that_goes_away_after_one_line_ends_the_command_quietly(args):
    line, proc, stderr = _cli_into_pipe(args, reader_closes_after_one_line=True)
    assert line.startswith("{" if "--json" in args else f"{model_names()[0]}: ")
    assert "Traceback" not in stderr and "BrokenPipeError" not in stderr and "Exception ignored" not in stderr
    assert stderr == ""
    assert proc.returncode == EXIT_BROKEN_PIPE == 141


@pytest.mark.parametrize(
    "args",
    [["models"], ["stability", "rigid_caster", "--speed", "1", "--json"], ["--help"], ["--version"]],
)
def test_output_into_an_already_closed_pipe_is_quiet(args):
    _, proc, stderr = _cli_into_pipe(args, reader_closes_after_one_line=False)
    assert stderr == "", stderr
    # argparse ignores write errors of --help/--version itself, so those end with its status 0.
    assert proc.returncode in ((0, EXIT_BROKEN_PIPE) if args[0].startswith("--") else (EXIT_BROKEN_PIPE,))


def test_an_initial_state_outside_the_model_is_refused_with_the_reason():
    # Past the rigid caster's 90 deg singularity the run could only stop at once: refuse it.
    run = run_cli(
        "simulate", "rigid_caster", "--params", "takacs2005_trolley", "--speed", "1", "--duration", "1",
        "--initial", "caster_angle=1.6", "--json",
    )  # fmt: skip
    assert run.returncode == 2 and run.stdout == ""
    assert "shimmy simulate: error: initial state (caster_angle = 1.6)" in run.stderr
    assert "singularity" in run.stderr and "Traceback" not in run.stderr


def test_a_bag_error_of_a_bag_subcommand_names_the_subcommand(tmp_path):
    run = run_cli("bag", "info", str(tmp_path))
    assert run.returncode == 2
    assert run.stderr.startswith("shimmy bag info: error:") and "Traceback" not in run.stderr
