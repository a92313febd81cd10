"""Stability charts: grids agree with single-point roots, traced boundaries with the analytic ones."""

import json
import subprocess
import sys

import numpy as np
import pytest
from scipy.io import netcdf_file

from shimmy_ros.analysis import hopf_boundaries as hb
from shimmy_ros.analysis.chart_files import read_chart, write_chart
from shimmy_ros.analysis.charts import characteristic_value, compute_chart
from shimmy_ros.analysis.criticality import first_lyapunov_coefficient
from shimmy_ros.analysis.sweep import GridAxis, SweepSpec, parse_axis, run_sweep
from shimmy_ros.cli.stability_cmd import stability_report
from shimmy_ros.errors import ParameterError
from shimmy_ros.models import Parameter, create_model
from shimmy_ros.models.base import Model

# takacs2005thesis, ch. 4, parameters (113): l_cr = (m_c l_c^2 + theta_wz + theta_cz)/(m_c l_c) and
# omega = sqrt(s l/(m_c (l - l_c))) there.
M_C, L_C, TH_WZ, TH_CZ, S = 0.0668, 0.012, 2.38e-5, 3.48e-6, 100.0
L_CR = (M_C * L_C**2 + TH_WZ + TH_CZ) / (M_C * L_C)
OMEGA_CR = np.sqrt(S * L_CR / (M_C * (L_CR - L_C)))


@pytest.fixture(scope="module")
def trolley_chart():
    return compute_chart(
        "rigid_caster",
        GridAxis("towing_speed", 0.5, 20.0, 30),
        GridAxis("caster_length", 0.01, 0.2, 40),
        "takacs2005_trolley",
        quiet=True,
    )


@pytest.fixture(scope="module")
def brush_chart():
    return compute_chart(
        "delayed_tyre",
        GridAxis("towing_speed", 0.1, 1.0, 24),
        GridAxis("caster_length", 0.005, 0.25, 24),
        "beregi_table1",
        quiet=True,
    )


def test_trolley_boundary_is_the_analytic_critical_length_with_the_hopf_frequency(trolley_chart):
    (boundary,) = trolley_chart.boundaries
    assert boundary.x.size >= 25
    assert np.allclose(boundary.y, L_CR, rtol=1e-9, atol=0)
    assert np.allclose(boundary.omega, OMEGA_CR, rtol=1e-6)
    assert OMEGA_CR == pytest.approx(45.0, abs=0.01)  # the thesis' 45.0 rad/s
    assert set(boundary.criticality) == {"subcritical"}  # thesis (108): delta > 0


def test_a_grid_point_has_the_sign_of_shimmy_stability_there(trolley_chart, brush_chart):
    rng = np.random.default_rng(0)
    for chart in (trolley_chart, brush_chart):
        for _ in range(6):
            j, i = rng.integers(chart.y.size), rng.integers(chart.x.size)
            point = {chart.x_axis.name: chart.x[i], chart.y_axis.name: chart.y[j]}
            report = stability_report(create_model(chart.model, chart.parameter_set, point), 8)
            assert report["stable"] == bool(chart.stable[j, i]), (chart.model, point)


def test_a_model_whose_roots_take_one_point_charts_point_by_point():
    # The towed wheel computes its roots one parameter point at a time (antali_towed (30) or the
    # Jacobian of its independent coordinates); with an elastic king pin and a creep law it has a Hopf
    # boundary in (v, l).
    options = {"contact_law": "linear_creep"}
    fixed = {"kingpin_lateral_stiffness": 500.0}
    chart = compute_chart(
        "towed_wheel",
        GridAxis("towing_speed", 0.5, 20.0, 8),
        GridAxis("caster_length", 0.6, 1.2, 8),
        fixed=fixed,
        options=options,
        quiet=True,
    )
    assert 0 < chart.stable.sum() < chart.stable.size
    for j, i in ((0, 0), (7, 7), (3, 5), (6, 1)):
        point = {**fixed, "towing_speed": chart.x[i], "caster_length": chart.y[j]}
        report = stability_report(create_model("towed_wheel", None, point, options), 8)
        assert report["stable"] == bool(chart.stable[j, i]), point
    (boundary,) = chart.boundaries
    for x, y, omega in zip(boundary.x, boundary.y, boundary.omega, strict=True):
        point = {**fixed, "towing_speed": x, "caster_length": y}
        first = create_model("towed_wheel", None, point, options).characteristic_roots()[0]
        assert abs(first.real) < 1e-6 * abs(first)
        assert abs(abs(first.imag) - omega) < 1e-6 * omega


def test_delayed_tyre_boundaries_satisfy_eq_56_and_the_equal_length_line(brush_chart):
    a = 0.04
    checked = 0
    for b in brush_chart.boundaries:
        model = create_model("delayed_tyre", "beregi_table1", {"towing_speed": b.x, "caster_length": b.y})
        d = characteristic_value(model, 1j * b.omega)
        scale = np.abs(characteristic_value(model, 1j * b.omega * 1.01))  # D's size nearby
        assert np.all(np.abs(d) <= 1e-7 * scale)  # on D(i omega) = 0
        on_line = np.abs(b.y - a) < 1e-9
        alpha = 2 * a * b.omega[~on_line] / b.x[~on_line]
        lcr = hb.caster_length_on_boundary(alpha, a)
        assert np.allclose(b.y[~on_line], lcr, rtol=1e-6, atol=0)  # (56)
        # and V_cr from the corrected Re D(i omega) = 0 (the printed (55) does not solve D = 0)
        ja_l = 0.164 + 5.236 * b.y[~on_line] ** 2  # J_A = J_C + m l^2 (Table 1, cg at the wheel centre)
        v_cr = hb.critical_speed(alpha, b.y[~on_line], a, 240000.0, ja_l)
        assert np.allclose(b.x[~on_line], v_cr, rtol=1e-6, atol=0)
        ja = 0.164 + 5.236 * a**2
        assert np.allclose(b.omega[on_line], hb.equal_length_frequency(a, 240000.0, ja), rtol=1e-6)
        checked += b.x.size
    assert checked > 40


def test_chart_file_is_plain_netcdf_and_round_trips(trolley_chart, tmp_path):
    path = write_chart(trolley_chart, tmp_path / "chart.nc")
    with netcdf_file(path, "r", mmap=False) as nc:  # scipy alone, no shimmy_ros
        assert nc.variables["max_real_part"].shape == (40, 30)
        assert nc.variables["boundary_x"].parameter in (b"towing_speed", "towing_speed")
        assert np.allclose(nc.variables["boundary_y"][:], L_CR, rtol=1e-9)
        assert set(np.array(nc.variables["boundary_criticality"][:])) == {1}
    back = read_chart(path)
    assert np.array_equal(back.max_real, trolley_chart.max_real)
    assert np.array_equal(back.boundaries[0].y, trolley_chart.boundaries[0].y)
    assert back.boundaries[0].criticality == trolley_chart.boundaries[0].criticality
    png = write_chart(trolley_chart, tmp_path / "chart.png")
    assert png.stat().st_size > 10_000


def _cf_checked(ds) -> None:
    """Assert every variable has units and a long_name, and integer codes their flags."""
    for name, var in ds.variables.items():
        assert "units" in var.attrs and var.attrs.get("long_name"), name
        counts = name == "boundary_curve" or name.endswith("_lattice") or name == "pocket_size"
        if var.dtype.kind in "iu" and not counts:
            assert len(var.attrs["flag_values"]) == len(var.attrs["flag_meanings"].split()), name


def test_chart_and_map_files_follow_cf_as_xarray_reads_them(trolley_chart, tmp_path):
    """Coordinates named by their parameters: ``sel`` by parameter works on a chart as on a map."""
    xr = pytest.importorskip("xarray")
    path = write_chart(trolley_chart, tmp_path / "chart.nc")
    with xr.open_dataset(path, engine="scipy", mask_and_scale=False) as ds:
        assert ds.attrs["Conventions"].startswith("CF-")
        point = ds.sel(caster_length=0.05, towing_speed=5.0, method="nearest")
        i = int(np.argmin(np.abs(trolley_chart.x - 5.0)))
        j = int(np.argmin(np.abs(trolley_chart.y - 0.05)))
        assert float(point["max_real_part"]) == pytest.approx(trolley_chart.max_real[j, i], rel=1e-12)
        assert ds["caster_length"].attrs["units"] == "m" and ds["towing_speed"].attrs["units"] == "m/s"
        assert ds["frequency"].attrs["units"] == "Hz"
        flags = ds["boundary_criticality"].attrs
        meanings = dict(zip(flags["flag_values"].tolist(), flags["flag_meanings"].split(), strict=True))
        assert meanings == {-1: "supercritical", 0: "unknown", 1: "subcritical", 2: "neutral"}
        _cf_checked(ds)
    from shimmy_ros.config_paths import config_dir

    with xr.open_dataset(config_dir() / "maps" / "rigid_caster_takacs2005_trolley.nc", engine="scipy") as ds:
        region = ds.sel(caster_length=0.05, towing_speed=5.0, method="nearest")["region"]
        assert int(region) in range(5)
    # a map written now carries the flags too
    from shimmy_ros.maps.risk_map import read_map, write_map

    written = write_map(
        read_map(config_dir() / "maps" / "rigid_caster_takacs2005_trolley.nc"), tmp_path / "m.nc"
    )
    with xr.open_dataset(written, engine="scipy", mask_and_scale=False) as ds:
        assert ds["region"].attrs["flag_meanings"].split() == ["stable", "bistable", "shimmy", "micro_shimmy",
                                                               "divergent"]  # fmt: skip
        _cf_checked(ds)


class HopfNormalForm(Model):
    """x' = mu x - w y + c x r^2, y' = w x + mu y + c y r^2: l1 = 2 c / w for the unit eigenvector."""

    name = "hopf_normal_form"
    parameters = (Parameter("w", "rad/s", 2.0), Parameter("c", "1", -0.7))
    states = ()
    internal_state_size = 2

    def rhs(self, x, yaw_torque=0.0):
        w, c = self.p["w"], self.p["c"]
        r2 = x[0] ** 2 + x[1] ** 2
        return np.array([-w * x[1] + c * x[0] * r2, w * x[0] + c * x[1] * r2])


@pytest.mark.parametrize("c", [-0.7, 0.3])
def test_first_lyapunov_coefficient_of_the_normal_form(c):
    model = HopfNormalForm({"w": 2.0, "c": c})
    assert first_lyapunov_coefficient(model) == pytest.approx(2 * c / 2.0, rel=1e-6)


def test_sweep_resumes_from_its_checkpoint_without_recomputing(tmp_path):
    spec = SweepSpec("rigid_caster", "takacs2005_trolley", {}, {}, (GridAxis("towing_speed", 1, 5, 7),))
    calls = []

    def fn(model):
        calls.append(model.ensemble_shape)
        return {"v": np.asarray(model.p["towing_speed"]) * 2}

    first = run_sweep(spec, fn, "double/1", chunk_points=3, checkpoint_dir=tmp_path, quiet=True)
    assert len(calls) == 3
    again = run_sweep(spec, fn, "double/1", chunk_points=3, checkpoint_dir=tmp_path, quiet=True)
    assert len(calls) == 3 and np.array_equal(first["v"], again["v"])
    assert np.allclose(first["v"], 2 * np.linspace(1, 5, 7))


@pytest.mark.parametrize(
    "text", ["towing_speed=1:0.5:10", "towing_speed=0:1:0", "towing_speed=1:2", "=1:2:3", "v=a:b:3"]
)
def test_a_bad_axis_is_refused(text):
    with pytest.raises(ParameterError):
        parse_axis(text)


def run_cli(*args):
    return subprocess.run(
        [sys.executable, "-m", "shimmy_ros.cli.main", *args], capture_output=True, text=True, timeout=300
    )


@pytest.mark.parametrize(
    "args, message",
    [
        (["--x", "towing_speed=1:0:10", "--y", "caster_length=0.01:0.2:10"], "HI > LO"),
        (["--x", "towing_sped=1:2:10", "--y", "caster_length=0.01:0.2:10"], "has no parameter towing_sped"),
        (["--x", "towing_speed=-1:2:10", "--y", "caster_length=0.01:0.2:10"], "towing_speed"),
        (["--x", "towing_speed=1:2:10", "--y", "towing_speed=1:2:10"], "repeat"),
    ],
)
def test_chart_command_refuses_bad_input_with_status_2(args, message, tmp_path):
    run = run_cli(
        "chart", "rigid_caster", "--params", "takacs2005_trolley", *args, "--out", str(tmp_path / "c.nc")
    )
    assert run.returncode == 2 and message in run.stderr and "Traceback" not in run.stderr


def test_chart_command_writes_both_files_and_a_json_summary(tmp_path):
    run = run_cli(
        "chart", "rigid_caster", "--params", "takacs2005_trolley", "--x", "towing_speed=1:10:12",
        "--y", "caster_length=0.02:0.1:15", "--out", str(tmp_path / "c.nc"), "--out", str(tmp_path / "c.png"),
        "--json",
    )  # fmt: skip
    assert run.returncode == 0, run.stderr
    summary = json.loads(run.stdout)
    assert summary["boundaries"][0]["criticality"] == ["subcritical"]
    assert (tmp_path / "c.nc").exists() and (tmp_path / "c.png").exists()
    assert not (tmp_path / "c.nc.partial").exists()  # the checkpoint is removed once written
    assert run.stderr == ""  # --json: no progress bar
