"""Risk maps: what they say against simulations and orbits, their files, queries, resume and command."""

from __future__ import annotations

import json
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from conftest import REPO_ROOT, run_shimmy

from shimmy_ros.analysis.shooting import cycle_guess_from_run, periodic_orbit_by_shooting
from shimmy_ros.analysis.sweep import GridAxis
from shimmy_ros.errors import ParameterError
from shimmy_ros.maps import MapFileError, MapQuery, MapSettings, build_map, read_map, write_map
from shimmy_ros.models import create_model

FAST = MapSettings(kick_max=1.0, damping_steps=3)
V_CR = 0.1556  # m/s, brush paper l = 0.02 m (the largest Hopf point)


@pytest.fixture(scope="module")
def brush_map():
    """beregi_table1 at l = 0.02 m over speeds below and above V_cr."""
    return build_map(
        "brush_sliding",
        [GridAxis("towing_speed", 0.12, 0.17, 3)],
        parameter_set="beregi_table1",
        settings=FAST,
    )


def brush(v):
    return create_model("brush_sliding", "beregi_table1", {"towing_speed": v})


def test_brush_map_is_bistable_below_v_cr_and_shimmies_above(brush_map):
    speeds = brush_map.axes[0].values
    regions = list(brush_map.region_names())
    assert regions == ["bistable", "bistable", "shimmy"], regions
    assert np.all(speeds[:2] < V_CR) and speeds[2] > V_CR
    kick = brush_map.fields["kick_threshold"]
    assert np.all(kick[:2] > 0) and not kick[2] > 0  # 0 marks shimmy from any kick
    stable_amp, unstable_amp = (
        brush_map.fields["stable_cycle_amplitude"],
        brush_map.fields["unstable_cycle_amplitude"],
    )
    assert np.all(unstable_amp[:2] < 0.5 * stable_amp[:2])
    assert np.isnan(unstable_amp[2])
    assert np.all(brush_map.fields["required_damping"] >= brush_map.fields["required_damping_linear"])


def test_stable_cycle_amplitude_is_that_of_the_periodic_orbit(brush_map):
    """The map's cycle (settled runs) against the orbit shooting converges on at the same speed."""
    v = brush_map.axes[0].values[1]
    model = brush(v)
    state, period = cycle_guess_from_run(model, model.apply_yaw_rate_kick(model.initial_state(), 1.0), 30.0)
    orbit = periodic_orbit_by_shooting(model, state, period)
    assert brush_map.fields["stable_cycle_amplitude"][1] == pytest.approx(
        orbit.amplitudes["caster_angle"], rel=0.02
    )
    assert brush_map.fields["shimmy_frequency_hz"][1] == pytest.approx(1.0 / orbit.period, rel=0.02)


@pytest.mark.parametrize("index", [0, 1])
def test_kicks_either_side_of_the_threshold_decay_or_end_in_shimmy(brush_map, index):
    """Acceptance: simulate from kicks 20 % below and above the map's threshold."""
    v = brush_map.axes[0].values[index]
    threshold = brush_map.fields["kick_threshold"][index]
    cycle = brush_map.fields["stable_cycle_amplitude"][index]
    model = brush(v)
    finals = []
    for factor in (0.8, 1.2):
        x0 = model.apply_yaw_rate_kick(model.initial_state(), factor * threshold)
        run, _ = model.simulate_run(x0, 40.0)
        psi = run.x[:, model.state_index("caster_angle")]
        finals.append(0.5 * np.ptp(psi[-len(psi) // 8 :]))
    assert finals[0] < 0.05 * cycle  # decays
    assert finals[1] == pytest.approx(cycle, rel=0.05)  # ends on the map's shimmy cycle


def test_map_file_round_trip_refusals_and_queries(brush_map, tmp_path):
    path = write_map(brush_map, tmp_path / "brush.nc")
    back = read_map(path)
    for name, data in brush_map.fields.items():
        assert np.array_equal(back.fields[name], data, equal_nan=True), name
    assert back.parameter_hash == brush_map.parameter_hash
    # other tools read it: plain scipy, no package code
    from scipy.io import netcdf_file

    with netcdf_file(path, "r", mmap=False) as nc:
        assert nc.variables["towing_speed"].units == b"m/s"
        assert nc.variables["kick_threshold"].units == b"rad/s"
    with pytest.raises(ParameterError, match=r"caster_length \(map 0.02, asked 0.05\)"):
        back.check_parameters({"caster_length": 0.05, "mass": 5.236})
    back.check_parameters({"caster_length": 0.02})
    truncated = tmp_path / "truncated.nc"
    truncated.write_bytes(path.read_bytes()[: path.stat().st_size // 2])
    with pytest.raises(MapFileError, match="truncated or corrupt"):
        read_map(truncated)
    (tmp_path / "other.nc").write_text("not a map")
    with pytest.raises(MapFileError):
        read_map(tmp_path / "other.nc")
    query = MapQuery(back)
    inside = query.at(towing_speed=0.13)
    assert inside["inside_grid"] and inside["region"] == "bistable"
    lo, hi = sorted(brush_map.fields["kick_threshold"][:2])
    assert lo <= inside["kick_threshold"] <= hi  # interpolated between the two bistable points
    # the shimmy region lies above: at the linear boundary V_cr (rightmost root interpolated between the
    # grid points 0.145 and 0.17 m/s), not half-way between them (0.1575 m/s)
    assert inside["speed_margin"] == pytest.approx(V_CR - 0.13, rel=0.05)
    assert query.at(towing_speed=0.165)["speed_margin"] == pytest.approx(V_CR - 0.165, rel=0.2)
    outside = query.at(towing_speed=0.3)
    assert outside == {**{k: None for k in outside if k != "inside_grid"}, "inside_grid": False}


def _sigint_default() -> None:
    signal.signal(signal.SIGINT, signal.SIG_DFL)


def test_a_killed_build_resumes_with_the_same_command_without_recomputing_finished_chunks(tmp_path):
    """Ctrl-C, then SIGKILL, a ``shimmy maps build`` after some chunks; the same command finishes it.

    The resumed result equals an uninterrupted build (bit for bit: the same computation per chunk),
    and its log says how many chunks came from the checkpoint.
    """
    n_points = 6
    store = tmp_path / "chunks"
    command = [
        "maps", "build", "rigid_caster", "--params", "takacs2005_trolley",
        "--grid", f"caster_length=0.03:0.08:{n_points}", "--kick-max", "10", "--chunk-points", "1",
        "--refine-depth", "0", "--checkpoint", str(store), "--json", "--out", str(tmp_path / "map.nc"),
    ]  # fmt: skip

    def chunks() -> int:
        return len(list(store.rglob("chunk_*[0-9].npz")))

    for sig, after in ((signal.SIGINT, 1), (signal.SIGKILL, 2)):
        build = subprocess.Popen(
            [sys.executable, "-m", "shimmy_ros.cli.main", *command],
            cwd=REPO_ROOT,
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
            # Ctrl-C at a terminal: a suite started in the background of a non-interactive shell
            # passes SIGINT on ignored, and Python then installs no KeyboardInterrupt handler
            preexec_fn=_sigint_default,
        )
        try:
            deadline = time.monotonic() + 120.0
            while chunks() < after and build.poll() is None:
                assert time.monotonic() < deadline, f"no {after} chunks within 120 s"
                time.sleep(0.05)  # polling the file system: no event to wait on
            build.send_signal(sig)
        finally:
            _, err = build.communicate(timeout=60)
        if sig == signal.SIGINT:
            assert build.returncode == 130, err
            assert "interrupted; finished chunks are kept" in err and "Traceback" not in err
        else:
            assert build.returncode == -signal.SIGKILL, "the build finished before it could be killed"
    done = len(list(store.rglob("chunk_*[0-9].npz")))
    assert 2 <= done < n_points

    resumed = run_shimmy(*command, cwd=REPO_ROOT)
    assert resumed.returncode == 0, resumed.stderr
    assert f"{done} of {n_points} chunks from the checkpoint, {n_points - done} to compute" in resumed.stderr
    assert not store.exists()  # a finished build leaves no checkpoint
    reference = build_map(
        "rigid_caster",
        [GridAxis("caster_length", 0.03, 0.08, n_points)],
        parameter_set="takacs2005_trolley",
        settings=MapSettings(kick_max=10.0),
        chunk_points=1,
        refine_depth=0,
    )
    result = read_map(tmp_path / "map.nc")
    for name, data in reference.fields.items():
        assert np.array_equal(result.fields[name], data, equal_nan=True), name


def test_maps_commands_build_query_info_show(tmp_path):
    out = tmp_path / "trolley.nc"
    done = run_shimmy(
        "maps", "build", "rigid_caster", "--params", "takacs2005_trolley",
        "--grid", "caster_length=0.03:0.06:4", "--kick-max", "10", "--out", str(out), "--json", cwd=tmp_path,
    )  # fmt: skip
    assert done.returncode == 0, done.stderr
    summary = json.loads(done.stdout)
    assert summary["grid"] == [4]
    assert summary["refined_points"] > 0  # the grid crosses l_cr = 0.046 m: its cell is split
    query = run_shimmy("maps", "query", str(out), "--set", "caster_length=0.035", "--json", cwd=tmp_path)
    assert query.returncode == 0, query.stderr
    answer = json.loads(query.stdout)
    for key in ("region", "linearly_stable", "stable_cycle_amplitude", "unstable_cycle_amplitude",
                "kick_threshold", "shimmy_frequency_hz", "required_damping", "required_damping_linear",
                "speed_margin", "inside_grid"):  # fmt: skip
        assert key in answer
    assert answer["linearly_stable"] is False and not answer["kick_threshold"] > 0  # below l_cr = 0.046 m
    info = run_shimmy("maps", "info", str(out), "--json", cwd=tmp_path)
    assert json.loads(info.stdout)["command"].startswith("shimmy maps build rigid_caster")
    show = run_shimmy("maps", "show", str(out), "--out", str(tmp_path / "map.png"), cwd=tmp_path)
    assert show.returncode == 0 and (tmp_path / "map.png").stat().st_size > 5000
    wrong = run_shimmy(
        "maps",
        "query",
        str(out),
        "--set",
        "caster_length=0.04",
        "--set",
        "lateral_stiffness=50",
        cwd=tmp_path,
    )
    assert wrong.returncode == 2 and "lateral_stiffness" in wrong.stderr
    (tmp_path / "bad.nc").write_bytes(out.read_bytes()[:300])
    bad = run_shimmy("maps", "query", str(tmp_path / "bad.nc"), "--set", "caster_length=0.04", cwd=tmp_path)
    assert bad.returncode == 2 and "risk map" in bad.stderr
    grid = run_shimmy(
        "maps", "build", "rigid_caster", "--grid", "caster_length=0.06:0.03:4", "--out", "x.nc", cwd=tmp_path
    )
    assert grid.returncode == 2 and "HI > LO" in grid.stderr


@pytest.mark.parametrize("dims", [1, 2, 3])
def test_query_interpolates_like_a_regular_grid_interpolator(dims):
    from scipy.interpolate import RegularGridInterpolator

    from shimmy_ros.maps import RiskMap
    from shimmy_ros.maps.refine import Refinement
    from shimmy_ros.maps.risk_map import FIELDS

    axes = (GridAxis("towing_speed", 0.1, 0.5, 5), GridAxis("caster_length", 0.01, 0.1, 4),
            GridAxis("yaw_damping", 0.0, 1.0, 3))[:dims]  # fmt: skip
    rng = np.random.default_rng(dims)
    shape = tuple(a.n for a in axes)
    fields = {name: rng.uniform(0.1, 1.0, shape) for name in FIELDS}
    # One region and linear stability, and a refinement tolerance the random thresholds stay within:
    # every cell is resolved, so the answer is the interpolation (a boundary cell's is its worst corner).
    fields["region"] = np.ones(shape, dtype=np.int8)
    fields["linearly_stable"] = np.ones(shape, dtype=np.int8)
    resolved = Refinement(depth=0, tolerance=10.0, index=np.zeros((0, dims), dtype=np.int64))
    risk_map = RiskMap(
        "brush_sliding", "beregi_table1", {}, {}, axes, fields, MapSettings(), refinement=resolved
    )
    peer = RegularGridInterpolator(tuple(a.values for a in axes), fields["kick_threshold"])
    query = MapQuery(risk_map)
    for _ in range(50):
        point = [rng.uniform(a.lo, a.hi) for a in axes]
        answer = query.at(**{a.name: v for a, v in zip(axes, point, strict=True)})
        assert answer["kick_threshold"] == pytest.approx(float(peer([point])[0]), rel=1e-12)
        assert answer["region"] == "bistable" and answer["boundary_cell"] is False


SHIPPED = sorted((Path(__file__).resolve().parent.parent / "config" / "maps").glob("*.nc"))


def _trend(model, kick, duration, angle=0.0):
    """Caster-angle amplitude over the last eighth of a run from a kick, over that of its middle eighth.

    The run starts from straight rolling kicked by ``kick`` [rad/s], or tilted by ``angle`` [rad].
    Below 1 the motion is dying out, about 1 or above it is sustained or growing.
    """
    start = model.apply_yaw_rate_kick(model.initial_state(caster_angle=angle), kick)
    run, _ = model.simulate_run(start, duration)
    psi = run.x[:, model.state_index("caster_angle")]
    if not np.all(np.isfinite(psi)) or run.stopped_reason:
        return np.inf  # left the model's validity: shimmy beyond the model
    eighth = max(len(psi) // 8, 2)
    middle = psi[4 * eighth : 5 * eighth]
    return np.ptp(psi[-eighth:]) / max(np.ptp(middle), 1e-300)


@pytest.mark.parametrize("path", SHIPPED, ids=[p.stem for p in SHIPPED])
def test_shipped_map_agrees_with_simulation_in_every_region(path):
    """Acceptance: at a point of every region, runs from kicks either side of the threshold agree with it."""
    risk_map = read_map(path)
    assert path.stat().st_size < 1_000_000
    names = risk_map.region_names()
    settings = risk_map.settings
    for region in sorted(set(names.ravel())):
        # The region's median point by its margin (kick threshold of a bistable point, growth rate
        # otherwise): a point at a region's edge grows or decays too slowly for any finite run to decide.
        cells = np.argwhere(names == region)
        fields = risk_map.fields
        key = fields["max_real"]
        if region == "bistable":  # the kick threshold where kicks up to kick_max reach the cycle
            key = np.where(np.isfinite(fields["kick_threshold"]), fields["kick_threshold"], np.inf)
            if not np.isfinite(key[tuple(cells.T)]).any():
                key = fields["angle_threshold"]
        index = tuple(cells[np.argsort([key[tuple(c)] for c in cells])[len(cells) // 2]])
        point = {a.name: float(a.values[i]) for a, i in zip(risk_map.axes, index, strict=True)}
        model = create_model(risk_map.model, risk_map.parameter_set or None, {**risk_map.parameters, **point})
        omega = float(risk_map.fields["omega"][index])
        duration = float(np.clip(2 * settings.periods * 2 * np.pi / max(omega, 1e-9), 4.0, 120.0))
        if region == "stable":
            assert _trend(model, settings.kick_max, duration) < 0.9, (region, point)
            assert _trend(model, 0.0, duration, angle=settings.angle_max) < 0.9, (region, point)
        elif region == "bistable":
            kick, angle = float(fields["kick_threshold"][index]), float(fields["angle_threshold"][index])
            assert np.isfinite(kick) or np.isfinite(angle)
            if np.isfinite(kick):
                assert _trend(model, 0.8 * kick, duration) < 0.9, (region, point)
                assert _trend(model, 1.2 * kick, duration) > 0.9, (region, point)
            if np.isfinite(angle) and 1.2 * angle < 0.5 * np.pi:
                assert _trend(model, 0.0, duration, angle=0.8 * angle) < 0.9, (region, point)
                assert _trend(model, 0.0, duration, angle=1.2 * angle) > 0.9, (region, point)
        else:  # shimmy, micro_shimmy, divergent: a small kick grows or stays
            assert _trend(model, settings.kick_max / 100, duration) > 0.9, (region, point)


def test_trolley_isola_splits_the_bistable_region_above_the_birth_damping_and_agrees_with_continuation():
    """Damped trolley at 5 m/s, 1 % either side of the isola birth (thesis ch. 4, Figs 40-47 and 54).

    Below the birth (k = 0.2688349 N s/m) one branch of cycles makes every linearly stable caster length
    bistable; above it the neck of the branch has pinched off, and at the neck's caster length straight
    rolling is the only motion. The map's cycles are those of the collocation branch (a smooth model:
    both methods apply).
    """
    from shimmy_ros.analysis.continuation import ContinuationSettings, continue_orbits
    from shimmy_ros.maps.compute import REGIONS, risk_fields

    neck = 0.03694  # m, where the fold curve turns at the birth (test_continuation: k = 0.26884 N s/m)
    lengths = np.array([0.028, neck, 0.052])  # m: Hopf-branch side, neck, isola side
    below, above = 0.266, 0.2715  # N s/m: 1 % either side of the birth
    ll, kk = np.meshgrid(lengths, [below, above], indexing="ij")
    trolley = create_model(
        "rigid_caster",
        "takacs2005_trolley",
        {"towing_speed": 5.0, "caster_length": ll.ravel(), "lateral_damping": kk.ravel()},
    )
    fields = risk_fields(trolley, MapSettings(kick_max=10.0))
    regions = np.array(REGIONS)[fields["region"]].reshape(ll.shape)
    assert regions[:, 0].tolist() == ["bistable", "bistable", "bistable"]
    assert regions[:, 1].tolist() == ["bistable", "stable", "bistable"]
    assert np.all(fields["linearly_stable"] == 1)

    model = create_model(
        "rigid_caster", "takacs2005_trolley", {"towing_speed": 5.0, "lateral_damping": below}
    )
    branch = continue_orbits(
        model, "caster_length", 0.005, 2.5, settings=ContinuationSettings(max_points=300)
    )
    stable = [(p.param, p.amplitudes["caster_angle"]) for p in branch.points if p.stable and p.period > 0]
    stable_l, stable_amp = np.array(sorted(stable)).T
    amplitude = fields["stable_cycle_amplitude"].reshape(ll.shape)[:, 0]
    unstable = fields["unstable_cycle_amplitude"].reshape(ll.shape)[:, 0]
    for i, length in enumerate(lengths):
        assert amplitude[i] == pytest.approx(np.interp(length, stable_l, stable_amp), rel=0.01), length
        # the branch from the Hopf point is unstable up to its far fold: landing on the length itself
        landed = continue_orbits(model, "caster_length", 0.005, length).points[-1]
        assert landed.param == pytest.approx(length, rel=1e-9) and not landed.stable
        assert unstable[i] == pytest.approx(landed.amplitudes["caster_angle"], rel=0.01), length


def test_compiled_and_numpy_kick_runs_agree():
    """The map's runs of a kernel model go through compiled code; the numpy loop is the reference."""
    from shimmy_ros.integrate import HAVE_NUMBA
    from shimmy_ros.maps import compute, runs

    if not HAVE_NUMBA:
        pytest.skip("numba is not installed: only the numpy path exists")
    model = create_model(
        "rigid_caster",
        "takacs2005_trolley",
        {"caster_length": np.array([0.02, 0.1, 0.1, 0.1]), "lateral_damping": 0.3},
    )
    x = compute._kicked(model, np.array([0.5, 1.0, 60.0, 50.0]))
    x[3, model.state_index("caster_angle")] = (
        1.53  # next to the 90 degree singularity: leaves validity at once
    )
    args = (model, x, 4, 6, 200, model.default_time_step, 0, 1)
    with np.errstate(over="ignore", invalid="ignore"):
        fast = runs.march(*args, keep_states=True, count_from=1)
        slow = runs.march(*args, keep_states=True, count_from=1, compiled=False)
    assert model.compiled_march() is not None
    assert fast["verdict"].tolist() == slow["verdict"].tolist() == [1, 0, 1, 3]
    for key in ("amp", "rate_amp", "frequency_hz", "x", "states"):
        np.testing.assert_allclose(fast[key], slow[key], rtol=1e-9, atol=1e-12, err_msg=key)


def test_map_lookup_follows_the_model_parameters_and_says_why_there_is_no_map(tmp_path):
    """A monitor's view: the shipped map of the model and set, valid for the parameters it was built for."""
    from shimmy_ros.maps.lookup import MapLookup

    model = create_model("rigid_caster", "takacs2005_trolley")
    parameters = {n: float(v) for n, v in model.p.items()}
    lookup = MapLookup("rigid_caster", "takacs2005_trolley", parameters)
    assert lookup.reason == "" and lookup.axis_names == ["towing_speed", "caster_length"]
    here = lookup.answer(towing_speed=5.0)  # the caster length from the parameters
    assert here["inside_grid"] and here["region"] in ("bistable", "shimmy")
    assert here == lookup.query.at(towing_speed=5.0, caster_length=parameters["caster_length"])
    lookup.update_parameters({"wheel_mass": parameters["wheel_mass"] * 2})
    assert lookup.answer(towing_speed=5.0) is None and "wheel_mass" in lookup.reason
    lookup.update_parameters({"wheel_mass": parameters["wheel_mass"]})
    assert lookup.answer(towing_speed=5.0) is not None
    missing = MapLookup("rigid_caster", "takacs2005_trolley", parameters, tmp_path / "none.nc")
    assert missing.answer(towing_speed=5.0) is None and missing.reason.startswith("no valid map: no map file")
    (tmp_path / "bad.nc").write_bytes(b"CDF\x01garbage")
    corrupt = MapLookup("rigid_caster", "takacs2005_trolley", parameters, tmp_path / "bad.nc")
    assert corrupt.answer(towing_speed=5.0) is None and "not a" in corrupt.reason
    other = MapLookup("creep_tyre", "creep_brush_table1", {}, lookup.path)
    assert "a map of rigid_caster, not creep_tyre" in other.reason


def test_map_figure_legend_names_the_regions_and_both_contours(tmp_path):
    from shimmy_ros.maps import RiskMap
    from shimmy_ros.maps.compute import REGIONS
    from shimmy_ros.maps.plot import map_figure, plot_map
    from shimmy_ros.maps.risk_map import FIELDS

    axes = (GridAxis("towing_speed", 0.1, 0.5, 6), GridAxis("caster_length", 0.01, 0.1, 5))
    v, length = np.meshgrid(axes[0].values, axes[1].values, indexing="ij")
    fields = {name: np.full(v.shape, np.nan) for name in FIELDS}
    fields["region"] = np.where(v > 0.3, REGIONS.index("bistable"), REGIONS.index("stable")).astype(np.int8)
    fields["linearly_stable"] = np.ones(v.shape, dtype=np.int8)
    fields["stable_cycle_amplitude"] = 0.1 + v + length  # solid contours [rad]
    fields["kick_threshold"] = 1.0 + 2 * v - length  # dashed contours [rad/s]
    risk_map = RiskMap("rigid_caster", "takacs2005_trolley", {}, {}, axes, fields, MapSettings())
    fig = map_figure(risk_map)
    (legend,) = [a.get_legend() for a in fig.axes if a.get_legend() is not None]
    texts = [t.get_text() for t in legend.get_texts()]
    assert texts == [*REGIONS, "stable cycle amplitude [rad]", "kick threshold [rad/s]"]
    assert legend.get_lines()[-1].get_linestyle() == "--"
    import matplotlib.pyplot as plt

    plt.close(fig)
    assert plot_map(risk_map, tmp_path / "map.png").stat().st_size > 5000
