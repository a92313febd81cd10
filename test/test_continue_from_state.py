"""`shimmy continue --from-state`: a settle run that settled, decayed or still changes, and where it was made.

The trolley of takacs2005thesis ch. 4 at 5 m/s: at the isola's birth damping (k = 0.2688349 N s/m) the
parameter set's caster length 0.05 m rolls straight (a kick decays), at k = 0.35 N s/m and l = 0.3 m a
large start settles on the isola's stable cycle (caster amplitude 1.40 rad, period 0.35 s).
"""

from __future__ import annotations

import json
import re

import numpy as np
import pytest

from shimmy_ros.analysis.branch import read_branch
from shimmy_ros.cli import continue_cmd
from shimmy_ros.cli.main import main
from shimmy_ros.models import create_model

TROLLEY = ["continue", "rigid_caster", "--params", "takacs2005_trolley", "--speed", "5"]
BIRTH = ["--set", "lateral_damping=0.2688349", "--param", "caster_length=0.1:0.45"]
ISOLA = ["--set", "lateral_damping=0.35", "--set", "caster_length=0.3"]


def run(capsys, *args: str) -> tuple[int, str, str]:
    status = main([*TROLLEY, *args])
    captured = capsys.readouterr()
    return status, captured.out, captured.err


def number_before(text: str, tail: str) -> float:
    found = re.search(r"([-+0-9.e]+) " + re.escape(tail), text)
    assert found, f"no number before '{tail}' in: {text}"
    return float(found.group(1))


@pytest.mark.parametrize("settle", ["10", "20"])
def test_a_kick_that_decays_is_called_decayed_with_the_amplitude_and_the_length_it_was_run_at(
    capsys, tmp_path, settle
):
    out = tmp_path / "b.csv"
    status, _, err = run(
        capsys, *BIRTH, "--from-state", "caster_rate=40", "--settle", settle, "--out", str(out)
    )
    assert status == 2
    assert err.count("\n") == 1 and "Traceback" not in err
    assert "decayed to straight rolling" in err
    # made at the parameter set's length, outside the range asked for, and it says so
    assert "caster_length = 0.05 m (the parameter set's value)" in err
    assert "inside the range 0.1:0.45 m" in err
    assert number_before(err, f"rad after {settle} s") < 1e-9
    # no relative change of round-off, no advice to settle longer
    assert "%" not in err and "not settled" not in err and "settle longer" not in err
    assert not out.exists()


def test_a_kick_onto_the_stable_cycle_is_continued_and_says_where_the_run_was_made(capsys, tmp_path):
    out = tmp_path / "b.csv"
    status, stdout, err = run(
        capsys, *ISOLA, "--param", "caster_length=0.005:1.5", "--from-state", "caster_angle=1.4",
        "--settle", "8", "--max-points", "3", "--out", str(out),
    )  # fmt: skip
    assert status == 0, err
    assert "3 orbits over caster_length" in stdout
    note = "settle run (8 s) from caster_angle=1.4 at caster_length = 0.3 m (--set), not at the range's start"
    assert note in stdout and "0.005 m" in stdout
    meta, rows = read_branch(out)
    assert meta["notes"][0].startswith("settle run (8 s)")  # the branch file records it too
    assert rows[0]["param"] == pytest.approx(0.3, rel=1e-9)  # held at the length the run was made at
    assert rows[0]["amplitude_caster_angle"] == pytest.approx(1.40, rel=0.01)
    assert rows[0]["stable"] is True


@pytest.mark.parametrize(("lo", "at_start"), [("0.005", False), ("0.3", True)])
def test_the_json_summary_says_at_which_value_the_settle_run_was_made(capsys, tmp_path, lo, at_start):
    status, stdout, err = run(
        capsys, *ISOLA, "--param", f"caster_length={lo}:1.5", "--from-state", "caster_angle=1.4",
        "--settle", "8", "--max-points", "2", "--out", str(tmp_path / "b.json"), "--json",
    )  # fmt: skip
    assert status == 0, err
    summary = json.loads(stdout)
    run_at = summary["settle_run"]
    assert run_at["param"] == "caster_length" and run_at["unit"] == "m"
    assert run_at["value"] == pytest.approx(0.3) and run_at["value_from"] == "--set"
    assert run_at["range"][0] == pytest.approx(float(lo)) and run_at["at_range_start"] is at_start
    assert run_at["from_state"] == {"caster_angle": pytest.approx(1.4)} and run_at["settle_s"] == 8
    expected = "the range's start" if at_start else "not at the range's start 0.005 m"
    assert summary["notes"][0].endswith(expected)


def test_a_start_from_the_hopf_point_has_no_settle_run(capsys, tmp_path):
    status, stdout, err = run(
        capsys, "--param", "caster_length=0.03:0.2", "--max-points", "3", "--out", str(tmp_path / "b.csv"),
        "--json",
    )  # fmt: skip
    assert status == 0, err
    summary = json.loads(stdout)
    assert summary["settle_run"] is None and not any("settle run" in n for n in summary["notes"])


@pytest.mark.parametrize(
    ("kick", "settle", "way"),
    [("caster_angle=1.2", "2", "grows"), ("caster_angle=0.8", "1", "shrinks")],
)
def test_a_run_still_changing_on_a_cycle_sized_amplitude_says_by_how_much_and_to_settle_longer(
    capsys, tmp_path, kick, settle, way
):
    status, _, err = run(
        capsys, *ISOLA, "--param", "caster_length=0.005:1.5", "--from-state", kick, "--settle", settle,
        "--out", str(tmp_path / "b.csv"),
    )  # fmt: skip
    assert status == 2
    assert err.count("\n") == 1
    assert f"has not settled on a cycle after {settle} s" in err
    assert "caster_length = 0.3 m (--set)" in err
    assert number_before(err, "rad) still") > 0.05  # measured on the cycle-sized swing
    assert number_before(err, "% per period") > 1.0  # more than the analysis accepts
    assert f"still {way} by" in err and "settle longer (--settle)" in err
    assert "decay" not in err and "larger state" not in err


def test_a_cycle_found_outside_the_range_is_refused_not_continued_outside_it(capsys, tmp_path):
    out = tmp_path / "b.csv"
    status, _, err = run(
        capsys, *ISOLA, "--param", "caster_length=0.5:1.5", "--from-state", "caster_angle=1.4",
        "--settle", "8", "--out", str(out),
    )  # fmt: skip
    assert status == 2
    assert "caster_length = 0.3 m (--set) settled on a cycle outside the range 0.5:1.5 m" in err
    assert not out.exists()


# The verdicts on made-up runs: round-off never gives a relative change, a steady geometric decay far
# below the first swing is a decay, an approach to a cycle from above is not.
def _verdict(amplitude, periods=40, samples=200):
    t = np.linspace(0.0, periods, periods * samples + 1)  # period 1 s
    sig = np.sin(2 * np.pi * t) * amplitude(t)
    where = continue_cmd._SettleRun(
        {"caster_rate": 40.0}, float(periods), "caster_length", 0.05, "m", "--set", 0.1, 0.45
    )
    return continue_cmd._why_not_settled(create_model("rigid_caster"), where, t, sig)


def test_round_off_is_a_decay_and_never_a_relative_change():
    rng = np.random.default_rng(1)
    noise = rng.uniform(0.5, 1.5, 40 * 200 + 1)
    message = _verdict(lambda t: np.where(t < 1, 0.5, 1e-25 * noise))
    assert "decayed to straight rolling" in message and "%" not in message
    assert number_before(message, "rad after 40 s") < 1e-20


def test_a_steady_geometric_decay_far_below_the_first_swing_is_a_decay():
    message = _verdict(lambda t: 0.5 * 0.7**t, periods=25)  # 2e-4 of the swing, far above the floor
    assert "decays to straight rolling" in message
    assert number_before(message, "% per period") == pytest.approx(30, abs=1)


@pytest.mark.parametrize(
    ("cycle", "periods"),
    [(0.3, 8), (1e-5, 30)],  # a cycle-sized amplitude; a small cycle at three times its amplitude
)
def test_an_approach_to_a_cycle_from_above_is_still_changing_not_a_decay(cycle, periods):
    message = _verdict(lambda t: cycle + 0.5 * 0.7**t, periods=periods)
    assert "has not settled" in message and "shrinks by" in message and "decay" not in message
