"""The treadmill test on the real-time graph, identified back: ``shimmy run`` then ``shimmy identify``.

config/scenarios/treadmill_test.yaml runs the trolley caster with a wheel of its own (caster length
0.06 m, lateral damping 0.05 N s/m) at 3, 5 and 7 m/s, kicked three times at each speed; the graph
records its bag (noise-free: ``shimmy run`` adds none), and identify must give each parameter back
inside its 95 % interval and within 2 %, the two responses that ring on through a speed ramp skipped
(or, asked, at their mean speed), the output saying which.
"""

from __future__ import annotations

import json
import time

import pytest
from conftest import run_shimmy

from shimmy_ros.scenario import load_scenario

TRUTH = {"caster_length": 0.06, "lateral_damping": 0.05}  # the scenario's overrides
FIT = ["--model", "rigid_caster", "--params", "takacs2005_trolley", "--fit", "caster_length,lateral_damping"]
LINEAR_RAD = 0.02  # peak angle below which the trolley's response is linear


@pytest.fixture(scope="module")
def treadmill_run(shared_runs):
    # the run docs/identify.md's commands identify too
    out, proc, wall = shared_runs.run("--scenario", "treadmill_test", output="treadmill_run")
    assert proc.returncode == 0, proc.stderr
    print(f"\nTIMING treadmill_test run: {wall:.1f} s wall")
    return out, json.loads(proc.stdout)


def test_the_scenario_kicks_at_three_held_speeds_and_stays_linear(treadmill_run):
    _, summary = treadmill_run
    scenario = load_scenario("treadmill_test")
    assert (scenario.model, scenario.parameter_set) == ("rigid_caster", "takacs2005_trolley")
    assert scenario.overrides == pytest.approx(TRUTH, rel=1e-12)
    assert scenario.damper == ((0.0, {"mode": "off"}),)
    assert "beregi2019brush sect. 2" in scenario.description
    assert 15.0 <= scenario.duration <= 20.0
    assert summary["recorded"]["/caster/kick"] == len(scenario.impulses) == 9
    assert summary["recorded"]["/towing/velocity"] >= 3
    peak = max(p["peak_abs_caster_angle_rad"] for p in summary["phases"])
    print(f"\npeak caster angle {peak:.4g} rad")
    assert 1e-3 < peak < LINEAR_RAD


def _identify(bag, *extra):
    wall = time.monotonic()
    proc = run_shimmy("identify", str(bag), *FIT, "--json", *extra)
    assert proc.returncode == 0, proc.stderr
    print(f"\nTIMING identify {' '.join(extra)}: {time.monotonic() - wall:.1f} s wall")
    return json.loads(proc.stdout)


def test_its_bag_identifies_back_to_the_wheel_it_ran(treadmill_run):
    out, _ = treadmill_run
    result = _identify(out / "bag")
    responses = result["responses"]
    assert len(responses) == 9 and {r["kick_source"] for r in responses} == {"topic"}
    skipped = [r for r in responses if r["skipped"]]
    # the last kick at 3 and at 5 m/s: its response runs on through the ramp to the next speed
    assert [r["index"] for r in skipped] == [2, 5]
    assert all("towing speed changed" in r["skipped"] for r in skipped)
    assert any("2 responses skipped: the towing speed changed" in n for n in result["notes"])
    measured = [r for r in responses if not r["skipped"]]
    for speed, count in ((3.0, 2), (5.0, 2), (7.0, 3)):
        at = [r for r in measured if abs(r["speed_m_s"] - speed) < 1e-6]
        assert len(at) == count, speed
    # noise-free: every response's std devs are the angle resolution's
    assert all(r["measurement"]["std_at_resolution_rad"] > 0 for r in measured)
    fit = result["identification"]
    assert not fit["poor_fit"], fit["verdict"]
    for name, truth in TRUTH.items():
        p = fit["parameters"][name]
        low, high = p["ci95"]
        print(f"\n{name}: truth {truth}, fitted {p['value']:.7g} [{low:.7g}, {high:.7g}] {p['unit']}")
        assert low < p["value"] < high
        assert low <= truth <= high
        assert p["value"] == pytest.approx(truth, rel=0.02)


def test_asked_the_ramps_responses_are_taken_at_their_mean_speed_and_said_so(treadmill_run):
    out, _ = treadmill_run
    result = _identify(out / "bag", "--speed-policy", "mean")
    averaged = [r for r in result["responses"] if r["speed_note"].startswith("mean")]
    assert [r["index"] for r in averaged] == [2, 5]
    assert not any(r["skipped"] for r in result["responses"])
    assert 3.0 < averaged[0]["speed_m_s"] < 5.0 and 5.0 < averaged[1]["speed_m_s"] < 7.0
    assert any("2 responses at their mean towing speed" in n for n in result["notes"])
