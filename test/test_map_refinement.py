"""Maps refined where they matter: cells that hold a change are split, stored, and queried at the leaf.

A synthetic map (fields from formulas, no model) checks the splitting, the lattice, the file and the
query against the formulas; a small creep-tyre build checks that a refined map is the same to the
last bit whatever the chunking, the number of workers or a Dask cluster.
"""

from __future__ import annotations

import itertools

import numpy as np
import pytest

from shimmy_ros.analysis.sweep import GridAxis
from shimmy_ros.errors import ParameterError
from shimmy_ros.maps import MapQuery, MapSettings, RiskMap, build_map, read_map, write_map
from shimmy_ros.maps.compute import REGIONS
from shimmy_ros.maps.refine import cell_unresolved, lattice_values, refine
from shimmy_ros.maps.risk_map import FIELDS

AXES = (GridAxis("towing_speed", 0.0, 1.0, 5), GridAxis("caster_length", 0.0, 0.4, 5))
RADIUS = 0.61  # the region boundary: a quarter circle in (speed, 2.5 * length)


def synthetic(points: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
    """Stable inside the circle, bistable outside with a threshold growing slowly with the length."""
    v, length = points["towing_speed"], points["caster_length"]
    outside = np.hypot(v, 2.5 * length) > RADIUS
    out = {k: np.full(v.shape, np.nan) for k in FIELDS}
    out["region"] = np.where(outside, REGIONS.index("bistable"), REGIONS.index("stable")).astype(np.int8)
    out["linearly_stable"] = np.ones(v.shape, dtype=np.int8)
    out["max_real"] = -1.0 - v
    out["omega"] = 10.0 + v
    out["kick_threshold"] = np.where(outside, 1.0 + 0.05 * length, np.nan)
    out["angle_threshold"] = np.where(outside, 0.1 + 0.001 * v, np.nan)
    out["stable_cycle_amplitude"] = np.where(outside, 0.3, np.nan)
    out["required_damping"] = out["required_damping_linear"] = 0.2 + 0 * v
    return out


def synthetic_map(depth: int, calls: list | None = None) -> RiskMap:
    mesh = np.meshgrid(*(a.values for a in AXES), indexing="ij")
    grid = synthetic({a.name: m for a, m in zip(AXES, mesh, strict=True)})

    def compute(level, points):
        if calls is not None:
            calls.append((level, {k: v.copy() for k, v in points.items()}))
        return synthetic(points)

    refined = refine(AXES, grid, depth, 0.1, 5e-3, compute)
    return RiskMap(
        "rigid_caster", "takacs2005_trolley", {}, {}, AXES, grid, MapSettings(), refinement=refined
    )


def test_only_cells_the_boundary_crosses_are_split_and_every_leaf_corner_is_computed():
    calls = []
    risk_map = synthetic_map(3, calls)
    refined = risk_map.refinement
    assert [level for level, _ in calls] == [1, 2, 3]
    scale = 8
    index = refined.index
    assert index.shape[1] == 2 and len({tuple(r) for r in index.tolist()}) == refined.size  # no duplicate
    assert not np.any(np.all(index % scale == 0, axis=1))  # no grid point recomputed
    # every refined point lies in a grid cell the circle crosses
    values = lattice_values(AXES, index, 3)
    for vi, li in (index / scale).tolist():
        holding = itertools.product(_cells_holding(vi), _cells_holding(li))  # an edge's point: either cell
        assert any(_crossed(i, j) for i, j in holding), (vi, li)
    # the stored fields are the formulas' at the stored coordinates
    exact = synthetic(values)
    for name in FIELDS:
        np.testing.assert_array_equal(refined.fields[name], exact[name], err_msg=name)
    # grid cells the circle does not cross get no point inside them
    crossed = sum(_crossed(i, j) for i in range(4) for j in range(4))
    assert 1 <= crossed < 16
    for vi, li in (index / scale).tolist():
        if vi % 1 and li % 1:  # inside a grid cell, not on its edge
            assert _crossed(int(vi), int(li))


def _cells_holding(u: float) -> list[int]:
    """Grid cells along one axis (of 4) holding the point at grid coordinate ``u``."""
    return sorted({min(max(int(np.floor(u)), 0), 3), min(max(int(np.ceil(u)) - 1, 0), 3)})


def _crossed(i: int, j: int) -> bool:
    inside = [np.hypot(0.25 * (i + a), 2.5 * 0.1 * (j + b)) > RADIUS for a in (0, 1) for b in (0, 1)]
    return len(set(inside)) == 2


def test_queries_descend_to_the_leaf_and_flag_only_leaves_the_boundary_crosses():
    risk_map = synthetic_map(3)
    query = MapQuery(risk_map)
    rng = np.random.default_rng(4)
    leaf = 0.25 / 8  # speed extent of the finest cell
    flagged = 0
    for v, length in rng.uniform((0.0, 0.0), (1.0, 0.4), size=(400, 2)):
        answer = query.at(towing_speed=v, caster_length=length)
        r = np.hypot(v, 2.5 * length)
        truth = "bistable" if r > RADIUS else "stable"
        if answer["boundary_cell"]:
            flagged += 1
            assert answer["region"] == "bistable"  # the worse of the two
            # within one finest cell of the circle (its diagonal, in these units)
            assert abs(r - RADIUS) <= np.hypot(leaf, 2.5 * 0.1 / 8) + 1e-12
        else:
            assert answer["region"] == truth, (v, length)
            if truth == "bistable":
                assert answer["kick_threshold"] == pytest.approx(1.0 + 0.05 * length, rel=1e-12)
    assert 0 < flagged < 80


def test_a_deeper_refinement_narrows_the_band_of_boundary_answers():
    rng = np.random.default_rng(9)
    points = rng.uniform((0.0, 0.0), (1.0, 0.4), size=(2000, 2))
    counts = []
    for depth in (0, 1, 3):
        query = MapQuery(synthetic_map(depth))
        counts.append(sum(query.at(towing_speed=v, caster_length=c)["boundary_cell"] for v, c in points))
    assert counts[0] > 1.8 * counts[1] > 0 and counts[1] > 3 * counts[2] > 0


def test_the_refinement_survives_the_file_and_other_readers_see_it(tmp_path):
    risk_map = synthetic_map(2)
    path = write_map(risk_map, tmp_path / "refined.nc")
    back = read_map(path)
    assert back.refinement.depth == 2 and back.refinement.tolerance == pytest.approx(0.1, rel=1e-15)
    np.testing.assert_array_equal(back.refinement.index, risk_map.refinement.index)
    for name in FIELDS:
        np.testing.assert_array_equal(back.refinement.fields[name], risk_map.refinement.fields[name])
    from scipy.io import netcdf_file

    with netcdf_file(path, "r", mmap=False) as nc:
        assert nc.dimensions["refined_point"] == risk_map.refinement.size
        assert nc.variables["refined_towing_speed"].units == b""  # the map's units (none given here)
        assert nc.variables["refined_kick_threshold"].units == b"rad/s"
        assert (
            nc.variables["refined_kick_threshold"].coordinates
            == b"refined_towing_speed refined_caster_length"
        )
        speeds = np.array(nc.variables["refined_towing_speed"][:])
    np.testing.assert_allclose(speeds, lattice_values(AXES, risk_map.refinement.index, 2)["towing_speed"])
    point = {"towing_speed": 0.52, "caster_length": 0.127}
    assert MapQuery(back).at(**point) == MapQuery(risk_map).at(**point)
    unrefined = synthetic_map(0)
    assert read_map(write_map(unrefined, tmp_path / "plain.nc")).refinement.size == 0


def test_what_makes_a_cell_unresolved():
    base = {"region": 1, "linearly_stable": 1, "kick_threshold": 1.0, "angle_threshold": 0.1,
            "stable_cycle_amplitude": 0.3}  # fmt: skip

    def cell(**change):
        return [base, {**base, **change}]

    assert not cell_unresolved(cell(), 0.1, 5e-3)
    assert cell_unresolved(cell(region=0), 0.1, 5e-3)
    assert cell_unresolved(cell(linearly_stable=0), 0.1, 5e-3)
    assert not cell_unresolved(cell(kick_threshold=1.09), 0.1, 5e-3)
    assert cell_unresolved(cell(kick_threshold=1.11), 0.1, 5e-3)
    assert cell_unresolved(cell(angle_threshold=np.nan), 0.1, 5e-3)  # a threshold appears: a fold
    assert cell_unresolved(cell(stable_cycle_amplitude=0.2), 0.1, 5e-3)
    small = {**base, "stable_cycle_amplitude": 1e-3}
    assert not cell_unresolved([small, {**small, "stable_cycle_amplitude": 2e-3}], 0.1, 5e-3)  # micro
    with pytest.raises(ParameterError, match="depth"):
        refine(AXES, synthetic({a.name: np.array([a.lo]) for a in AXES}), 7, 0.1, 5e-3, None)


# Three more busy processes (scheduler, two workers): never beside the real-time ROS tests.
@pytest.mark.xdist_group("ros")
def test_a_refined_map_is_the_same_to_the_last_bit_whatever_the_chunking_and_the_engine():
    """1, 3 and 7 chunks of the grid, 2 worker processes, and a 2-worker Dask LocalCluster on loopback."""
    from dask.distributed import LocalCluster

    axes = [GridAxis("caster_length", 0.05, 0.11, 7)]  # across l_cr = a + sigma = 0.08 m
    kwargs = dict(parameter_set="creep_brush_table1", settings=MapSettings(kick_max=1.0), quiet=True,
                  refine_depth=2)  # fmt: skip
    alone = build_map("creep_tyre", axes, chunk_points=7, **kwargs)
    assert alone.refinement.size > 0
    builds = {
        "3 chunks": build_map("creep_tyre", axes, chunk_points=3, **kwargs),
        "7 chunks, 2 workers": build_map("creep_tyre", axes, chunk_points=1, workers=2, **kwargs),
    }
    with LocalCluster(
        n_workers=2, threads_per_worker=1, processes=True, host="127.0.0.1", dashboard_address=None
    ) as cluster:
        builds["dask"] = build_map("creep_tyre", axes, scheduler=cluster.scheduler_address, **kwargs)
    for what, other in builds.items():
        for name, data in alone.fields.items():
            assert np.array_equal(other.fields[name], data, equal_nan=True), (what, name)
        np.testing.assert_array_equal(other.refinement.index, alone.refinement.index, err_msg=what)
        for name, data in alone.refinement.fields.items():
            assert np.array_equal(other.refinement.fields[name], data, equal_nan=True), (what, name)


def test_leaf_corners_of_every_refined_cell_exist():
    """The query relies on it: a split cell's children have all their corners among the points."""
    risk_map = synthetic_map(3)
    points = {tuple(r) for r in risk_map.refinement.index.tolist()}
    points |= {(i * 8, j * 8) for i in range(5) for j in range(5)}
    for lo in points:
        size = 8
        while size > 1 and not (lo[0] % size == 0 and lo[1] % size == 0):
            size //= 2
        centre = (lo[0] + size // 2, lo[1] + size // 2)
        if size > 1 and centre in points:
            for a, b in itertools.product((0, 1, 2), repeat=2):
                assert (lo[0] + a * size // 2, lo[1] + b * size // 2) in points


def test_a_linear_stability_pocket_between_agreeing_corners_is_found_and_answered_unstable():
    """Lobes narrower than a cell: the corners agree (stable), the roots inside do not."""
    from shimmy_ros.maps.pockets import leaves, root_pockets

    risk_map = synthetic_map(0)  # linearly stable everywhere on the grid

    def stable_at(points):  # an unstable strip 0.36-0.39 m/s, inside the grid cell 0.25-0.5 m/s
        return ~((points["towing_speed"] > 0.36) & (points["towing_speed"] < 0.39))

    found = root_pockets(AXES, risk_map.fields["linearly_stable"], risk_map.refinement, stable_at, samples=3)
    cells = {(tuple(row[:-1]), row[-1]) for row in found.tolist()}
    # the strip lies in speed cell 1 (0.25-0.5) of every length cell: those four, and their neighbours
    # in speed (cells 0 and 2) touch them; cell 3 does not
    with_strip = {((1, j), 1) for j in range(4)}
    assert with_strip <= cells
    assert {((0, j), 1) for j in range(4)} | {((2, j), 1) for j in range(4)} <= cells
    assert not any(lo[0] == 3 for lo, _ in cells)
    assert len(leaves(AXES, risk_map.refinement)) == 16
    risk_map.refinement.pockets = found
    query = MapQuery(risk_map)
    inside = query.at(towing_speed=0.37, caster_length=0.05)
    assert inside["boundary_cell"] is True and inside["linearly_stable"] is False
    assert inside["kick_threshold"] == pytest.approx(0.0, abs=1e-15)
    assert inside["angle_threshold"] == pytest.approx(0.0, abs=1e-15)
    far = query.at(towing_speed=0.9, caster_length=0.05)
    assert far["boundary_cell"] is False and far["linearly_stable"] is True
    # a strip narrower than the samples' spacing in a cell far from any other is missed: say so
    narrow = root_pockets(
        AXES, risk_map.fields["linearly_stable"], risk_map.refinement,
        lambda p: ~((p["towing_speed"] > 0.90) & (p["towing_speed"] < 0.91)), samples=3,
    )  # fmt: skip
    assert narrow.shape[0] == 0
