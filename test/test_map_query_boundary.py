"""A map query is never safer than the model: a cell a region boundary crosses answers for its worst corner.

Inside such a cell the point may lie on either side of the boundary, so nearest-point regions and
interpolated thresholds there contradicted each other and the model (a kick 22 % below the stated
threshold grew into the trolley's 1.5 rad cycle). The cases reported on the shipped maps, checked
against the model's roots and runs, then properties of every shipped map's answers.
"""

from __future__ import annotations

import random
from pathlib import Path

import numpy as np
import pytest
from conftest import leaf_corners

from shimmy_ros.analysis.charts import rightmost_root
from shimmy_ros.integrate.fixed_step import simulate
from shimmy_ros.maps import MapQuery, read_map
from shimmy_ros.maps.compute import REGIONS
from shimmy_ros.maps.query import REGION_SEVERITY
from shimmy_ros.maps.refine import cell_unresolved
from shimmy_ros.models import create_model

MAPS = Path(__file__).resolve().parent.parent / "config" / "maps"
SHIPPED = sorted(MAPS.glob("*.nc"))
FIELDS = (
    "stable_cycle_amplitude",
    "stable_cycle_rate_amplitude",
    "unstable_cycle_amplitude",
    "kick_threshold",
    "angle_threshold",
    "shimmy_frequency_hz",
    "required_damping",
    "required_damping_linear",
    "speed_margin",
)
FROM_REST = ("shimmy", "micro_shimmy", "divergent")


@pytest.fixture(scope="module")
def trolley():
    return MapQuery(read_map(MAPS / "rigid_caster_takacs2005_trolley.nc"))


@pytest.fixture(scope="module", params=SHIPPED, ids=[p.stem for p in SHIPPED])
def shipped(request):
    return MapQuery(read_map(request.param))


def _speed_step(query: MapQuery) -> float:
    axis = next(a for a in query.map.axes if a.name == "towing_speed")
    return (axis.hi - axis.lo) / (axis.n - 1)


def _amplitude(run, model, part: slice) -> float:
    psi = run.x[part, model.state_index("caster_angle")]
    return 0.5 * float(np.ptp(psi))


def _trend(model, kick: float = 0.0, angle: float = 0.0, duration: float = 12.0) -> float:
    """Return the caster-angle amplitude of a run's last sixth over that of its first (< 1: dying out)."""
    start = model.apply_yaw_rate_kick(model.initial_state(caster_angle=angle), kick)
    run = simulate(model, start, duration, record_every=20)
    assert not run.stopped_reason
    sixth = len(run.t) // 6
    return _amplitude(run, model, slice(-sixth, None)) / _amplitude(run, model, slice(0, sixth))


# ----------------------------------------------------------------- the reported cases
# The refined cells around l_cr = 0.046 m are 2.5 mm long in l: [0.0425, 0.045] m lies below l_cr (all
# corners shimmy), [0.045, 0.0475] m holds it (a boundary cell).
@pytest.mark.parametrize("length, boundary", [(0.044, False), (0.046, True), (0.047, True)])
def test_the_trolley_between_the_grid_lengths_around_l_cr_is_unstable_shimmy_without_threshold(
    trolley, length, boundary
):
    """Reported: bistable with 5.49 and 6.40 rad/s (0.046, 0.047 m), shimmy with 3.66 rad/s (0.044 m)."""
    answer = trolley.at(towing_speed=3.2, caster_length=length)
    assert answer["inside_grid"] and answer["boundary_cell"] is boundary
    expected = ["bistable", "shimmy"] if boundary else ["shimmy"]
    assert sorted(set(answer["corner_regions"])) == expected
    assert answer["region"] == "shimmy" and answer["linearly_stable"] is False
    assert answer["kick_threshold"] == pytest.approx(0.0, abs=1e-15)
    assert answer["angle_threshold"] == pytest.approx(0.0, abs=1e-15)
    assert answer["unstable_cycle_amplitude"] is None  # no bistable answer, no separatrix
    assert answer["stable_cycle_amplitude"] > 1.4  # rad: the worst corner's cycle, near 90 degrees
    if boundary:  # the region along the speed does not change, but a corner of another is at most a step away
        assert (
            answer["speed_margin"] is not None and abs(answer["speed_margin"]) <= _speed_step(trolley) + 1e-12
        )


def test_the_reported_kicks_below_the_old_thresholds_grow_into_the_cycle_the_answer_now_states(trolley):
    """The model shimmies from kicks the old answer called safe; the answer's threshold is below them."""
    for length, kick, duration in ((0.047, 5.0, 60.0), (0.046, 4.39, 20.0)):
        model = create_model(
            "rigid_caster", "takacs2005_trolley", {"towing_speed": 3.2, "caster_length": length}
        )
        start = model.apply_yaw_rate_kick(model.initial_state(), kick)
        run = simulate(model, start, duration, record_every=20)
        tail = _amplitude(run, model, slice(-len(run.t) // 10, None))
        answer = trolley.at(towing_speed=3.2, caster_length=length)
        assert tail > 1.2, (length, kick)  # rad: on the shimmy cycle
        assert tail == pytest.approx(answer["stable_cycle_amplitude"], rel=0.1)
        assert answer["kick_threshold"] < kick


def test_trolley_answers_are_linearly_unstable_wherever_the_model_is(trolley):
    speeds = np.linspace(0.6, 7.9, 8)
    lengths = np.linspace(0.036, 0.064, 57)  # m, across l_cr = 0.046 m, 0.5 mm apart
    vv, ll = (x.ravel() for x in np.meshgrid(speeds, lengths, indexing="ij"))
    model = create_model("rigid_caster", "takacs2005_trolley", {"towing_speed": vv, "caster_length": ll})
    max_real = rightmost_root(model)["max_real"]
    assert (max_real > 0).any() and (max_real < 0).any()
    for v, length, re in zip(vv, ll, max_real, strict=True):
        answer = trolley.at(towing_speed=float(v), caster_length=float(length))
        if re > 0:
            assert answer["linearly_stable"] is False, (v, length, re)
            assert answer["kick_threshold"] == pytest.approx(0.0, abs=1e-15), (v, length)
    # the reported point: Re +0.0025 1/s at 3.2 m/s, 0.046 m (`shimmy stability`)
    at_report = create_model(
        "rigid_caster", "takacs2005_trolley", {"towing_speed": 3.2, "caster_length": 0.046}
    )
    assert float(rightmost_root(at_report)["max_real"]) > 0
    assert trolley.at(towing_speed=3.2, caster_length=0.046)["linearly_stable"] is False


@pytest.mark.parametrize(
    "name, speed, length",
    [
        ("rigid_caster_takacs2005_trolley", 3.2, 0.052),  # bistable cell, a corner without a kick threshold
        ("rigid_caster_takacs2005_trolley", 1.2, 0.051),
        ("rigid_caster_takacs2005_trolley", 3.2, 0.058),  # no kick up to kick_max: the angle threshold
        ("rigid_caster_takacs2005_trolley_isola", 6.3, 0.062),  # a stable/bistable boundary cell
        ("rigid_caster_takacs2005_trolley_isola", 5.25, 0.052),
    ],
)
def test_a_disturbance_of_80_percent_of_the_stated_threshold_dies_out(name, speed, length):
    risk_map = read_map(MAPS / f"{name}.nc")
    answer = MapQuery(risk_map).at(towing_speed=speed, caster_length=length)
    assert answer["region"] == "bistable"
    model = create_model(
        risk_map.model,
        risk_map.parameter_set,
        {**risk_map.parameters, "towing_speed": speed, "caster_length": length},
    )
    kick, angle = answer["kick_threshold"], answer["angle_threshold"]
    assert kick is not None or angle is not None
    if kick is not None:
        assert _trend(model, kick=0.8 * kick) < 0.3, ("kick", kick)
    if angle is not None:
        assert _trend(model, angle=0.8 * angle) < 0.3, ("angle", angle)


def test_the_brush_tyre_just_above_its_hopf_point_answers_for_the_shimmy_corner():
    """Reported: shimmy, not linearly stable, yet 0.136 rad/s, and a margin to a boundary below the point."""
    query = MapQuery(read_map(MAPS / "brush_sliding_beregi_table1.nc"))
    answer = query.at(towing_speed=0.112, caster_length=0.02)
    assert answer["boundary_cell"] is True and set(answer["corner_regions"]) == {"shimmy", "bistable"}
    assert answer["region"] == "shimmy" and answer["linearly_stable"] is False
    assert answer["kick_threshold"] == pytest.approx(0.0, abs=1e-15)
    assert answer["angle_threshold"] == pytest.approx(0.0, abs=1e-15)
    # the region the answer states lies below; another lies above, within one speed step
    assert 0 < answer["speed_margin"] <= _speed_step(query) + 1e-12
    # a hair off the grid line of l = 0.02 m the cell has two more (shimmy) corners: the same answer
    off = query.at(towing_speed=0.112, caster_length=0.0201)
    assert off["region"] == "shimmy" and off["linearly_stable"] is False and off["boundary_cell"] is True


def test_away_from_boundaries_the_answer_is_interpolated_as_before(trolley):
    """All four corners bistable and within the tolerance: thresholds between the corners', no flag."""
    point = {"towing_speed": 1.1, "caster_length": 0.0901}
    answer = trolley.at(**point)
    assert answer["boundary_cell"] is False and answer["corner_regions"] == ["bistable"] * 4
    corners, _ = _corners(trolley, point)
    for key in ("kick_threshold", "angle_threshold"):
        values = [float(c[key]) for c in corners]
        assert min(values) <= answer[key] <= max(values)
        assert min(values) < max(values)  # interpolated, not one corner's
    on_line = trolley.at(towing_speed=5.0, caster_length=0.05)  # the set's own caster length, a grid line
    assert on_line["boundary_cell"] is False and on_line["region"] == "bistable"
    assert on_line["corner_regions"] == ["bistable"]  # a grid point: its own answer


# ----------------------------------------------------------------- every shipped map
def _corners(query: MapQuery, point: dict[str, float]) -> tuple[list[dict], float]:
    return leaf_corners(query.map, point)


def _random_points(query: MapQuery, count: int, seed: int) -> list[dict[str, float]]:
    rng = random.Random(seed)
    return [{a.name: rng.uniform(a.lo, a.hi) for a in query.map.axes} for _ in range(count)]


def test_every_answer_of_a_shipped_map_is_self_consistent_and_no_safer_than_its_corners(shipped):
    boundary_cells = 0
    tolerance, micro = shipped.map.refinement.tolerance, shipped.map.settings.micro_amplitude
    for point in _random_points(shipped, 400, seed=7):
        answer = shipped.at(**point)
        corners, extent = _corners(shipped, point)
        regions = [REGIONS[int(c["region"])] for c in corners]
        stable = [bool(c["linearly_stable"]) for c in corners]
        kick, angle = answer["kick_threshold"], answer["angle_threshold"]
        # one answer never contradicts itself
        if not answer["linearly_stable"] or answer["region"] in FROM_REST:
            assert kick == pytest.approx(0.0, abs=1e-15) and angle == pytest.approx(0.0, abs=1e-15), point
        if answer["region"] != "bistable":
            assert answer["unstable_cycle_amplitude"] is None or not answer["boundary_cell"], point
        disagree = corners[0]["_pocket"] or cell_unresolved(corners, tolerance, micro)
        assert answer["boundary_cell"] is disagree, point
        assert sorted(answer["corner_regions"]) == sorted(regions), point
        if not disagree:
            assert answer["region"] == regions[0] and answer["linearly_stable"] is stable[0], point
            continue
        boundary_cells += 1
        assert answer["region"] == max(regions, key=REGION_SEVERITY.index), point
        assert answer["linearly_stable"] is (all(stable) and not corners[0]["_pocket"]), point
        for key, value in (("kick_threshold", kick), ("angle_threshold", angle)):
            values = [float(c[key]) for c in corners if np.isfinite(c[key])]
            if values:
                assert value is not None and value <= min(values) + 1e-15, (point, key)
        for key in ("stable_cycle_amplitude", "stable_cycle_rate_amplitude"):
            values = [float(c[key]) for c in corners if np.isfinite(c[key])]
            if values:
                assert answer[key] >= max(values) - 1e-15, (point, key)
        for key in ("required_damping", "required_damping_linear"):
            values = [float(c[key]) for c in corners]
            if all(np.isfinite(values)):
                assert answer[key] >= max(values) - 1e-15, (point, key)
            else:  # a corner needs more than the map's damping_max
                assert answer[key] is None, (point, key)
        if len(set(zip(regions, stable, strict=True))) > 1:
            # near a boundary by construction: within the cell's extent of a corner of another answer
            assert answer["speed_margin"] is not None and abs(answer["speed_margin"]) <= extent + 1e-12, point
    assert boundary_cells > 0  # every shipped map has a boundary


def _same(a: dict, b: dict, where) -> None:
    for key in ("inside_grid", "region", "linearly_stable", "boundary_cell", "corner_regions"):
        assert a[key] == b[key], (where, key)
    for key in FIELDS:
        if a[key] is None or b[key] is None:
            assert a[key] is None and b[key] is None, (where, key)
        else:
            assert a[key] == pytest.approx(b[key], rel=1e-9, abs=1e-9), (where, key)


def _perturbed(point: dict[str, float], rng: random.Random) -> dict[str, float]:
    return {k: v * (1.0 + rng.choice((-1e-12, 1e-12))) for k, v in point.items()}


def test_answers_do_not_change_under_a_relative_perturbation_of_1e_12(shipped):
    rng = random.Random(11)
    for point in _random_points(shipped, 300, seed=5):
        _same(shipped.at(**point), shipped.at(**_perturbed(point, rng)), point)


def test_on_an_inner_grid_line_either_neighbouring_cell_gives_the_same_answer(shipped):
    """A point within roundoff of a grid line lies on it: which cell holds it does not matter."""
    rng = random.Random(13)
    axes = [a for a in shipped.map.axes if a.n > 2]
    for point in _random_points(shipped, 200, seed=3):
        axis = rng.choice(axes)
        point[axis.name] = float(axis.values[rng.randrange(1, axis.n - 1)])
        _same(shipped.at(**point), shipped.at(**_perturbed(point, rng)), point)
