"""The monitor's alarm rules on a map answer from a cell a region boundary crosses: no milder than a corner.

A boundary cell's answer is its worst corner's (``shimmy_ros.maps.query``), so the rules, which judge
the answer's region, linear stability, unstable cycle and speed margin, must raise at least the level
any corner's own answer raises: the trolley at 3.2 m/s between the grid's caster lengths of
0.04 and 0.05 m, once a WARN (bistable), is an ERROR (linearly unstable).
"""

from __future__ import annotations

import random
from pathlib import Path

import pytest
from conftest import leaf_corners

from shimmy_ros.estimation import AlarmRules, Estimate, Level
from shimmy_ros.maps import MapQuery, read_map

MAPS = Path(__file__).resolve().parent.parent / "config" / "maps"
SHIPPED = sorted(MAPS.glob("*.nc"))


@pytest.fixture(scope="module", params=SHIPPED, ids=[p.stem for p in SHIPPED])
def shipped(request):
    return MapQuery(read_map(request.param))


def _verdict(answer, estimate=None):
    """Return the verdict of fresh rules on one map answer (the map rules act at once, without cycles)."""
    return AlarmRules().evaluate(1_000_000_000, estimate, map_answer=answer)


def _oscillation(amplitude: float) -> Estimate:
    """Return a valid estimate of an ``amplitude`` [rad] oscillation at 2.5 Hz, not growing or decaying."""
    return Estimate(frequency_hz=2.5, amplitude=amplitude, frequency_valid=True, amplitude_valid=True)


def _corner_answers(query: MapQuery, point: dict[str, float]) -> list[dict]:
    """Return the answers at the corners of the smallest cell around ``point``: each corner's own."""
    corners, _ = leaf_corners(query.map, point)
    names = [a.name for a in query.map.axes]
    answers = []
    for corner in corners:
        at = {n: float(corner["_at"][n]) for n in names}
        answers.append(query.at(**at))
    return answers


def _boundary_points(query: MapQuery, count: int, seed: int):
    rng = random.Random(seed)
    found = 0
    for _ in range(100 * count):
        point = {a.name: rng.uniform(a.lo, a.hi) for a in query.map.axes}
        answer = query.at(**point)
        if answer["boundary_cell"]:
            found += 1
            yield point, answer
            if found == count:
                return


def test_the_trolley_between_the_grid_lengths_around_l_cr_is_an_error_not_a_bistable_warning():
    query = MapQuery(read_map(MAPS / "rigid_caster_takacs2005_trolley.nc"))
    answer = query.at(towing_speed=3.2, caster_length=0.047)
    verdict = _verdict(answer)
    assert verdict.level == Level.ERROR
    assert {"linearly_unstable", "near_boundary"} <= {r.rule for r in verdict.reasons}
    # the grid point of 0.05 m the old answer came from (nearest) says bistable: a WARN only
    corner = _verdict(query.at(towing_speed=3.0, caster_length=0.05))
    assert corner.level == Level.WARN and "bistable" in {r.rule for r in corner.reasons}


def test_the_brush_tyre_just_above_its_hopf_point_is_an_error():
    query = MapQuery(read_map(MAPS / "brush_sliding_beregi_table1.nc"))
    verdict = _verdict(query.at(towing_speed=0.112, caster_length=0.02))
    assert verdict.level == Level.ERROR and "linearly_unstable" in {r.rule for r in verdict.reasons}


def test_a_boundary_answer_raises_at_least_the_level_of_every_corner(shipped):
    checked = 0
    for point, answer in _boundary_points(shipped, 60, seed=17):
        level = _verdict(answer).level
        corners = [_verdict(c).level for c in _corner_answers(shipped, point)]
        assert level >= max(corners), (point, answer["corner_regions"])
        assert level >= Level.WARN, point  # near a boundary by construction
        if not answer["linearly_stable"]:
            assert level == Level.ERROR, point
        checked += 1
    assert checked > 0


def test_past_the_smallest_unstable_cycle_of_the_corners_is_an_error():
    """Isola trolley, a stable/bistable cell: the separatrix is the smallest of the bistable corners'."""
    query = MapQuery(read_map(MAPS / "rigid_caster_takacs2005_trolley_isola.nc"))
    point = {"towing_speed": 6.3, "caster_length": 0.062}
    answer = query.at(**point)
    assert answer["boundary_cell"] and answer["region"] == "bistable"
    corners = [c for c in _corner_answers(query, point) if c["unstable_cycle_amplitude"] is not None]
    separatrices = sorted(c["unstable_cycle_amplitude"] for c in corners)
    assert answer["unstable_cycle_amplitude"] == pytest.approx(separatrices[0], rel=1e-12)
    # amplitudes [rad] below, between and above the corners' unstable cycles
    for amplitude in (0.5 * separatrices[0], 1.01 * separatrices[0], 1.01 * separatrices[-1]):
        raised = "past_unstable_cycle" in {r.rule for r in _verdict(answer, _oscillation(amplitude)).reasons}
        by_corner = [
            "past_unstable_cycle" in {r.rule for r in _verdict(c, _oscillation(amplitude)).reasons}
            for c in corners
        ]
        assert raised >= any(by_corner), amplitude
        assert raised is (amplitude >= separatrices[0]), amplitude
