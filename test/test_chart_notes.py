"""What a chart tells its user: points traced again on a finer step, dropped points, warnings as notes."""

import subprocess
import sys
import warnings

import numpy as np
import pytest

from shimmy_ros.analysis import charts
from shimmy_ros.analysis.chart_files import chart_figure, read_chart
from shimmy_ros.analysis.charts import characteristic_value, compute_chart, rightmost_at
from shimmy_ros.analysis.hopf_boundaries import normal_form
from shimmy_ros.analysis.sweep import GridAxis
from shimmy_ros.analysis.warning_notes import CountedWarnings
from shimmy_ros.models import create_model

# The user's chart (rigid_caster, lateral damping 0.3, caster length 0.005-2.5 m on 50 points) at five
# speeds: above 6.6 m/s the cell at the smallest length holds a real root at one corner and the
# complex pair at the other, and Newton from the cell's seed leaves it.
SPEEDS = GridAxis("towing_speed", 6.0, 10.0, 5)
LENGTHS = GridAxis("caster_length", 0.005, 2.5, 50)
DAMPED = {"lateral_damping": 0.3}


def damped_chart():
    return compute_chart("rigid_caster", SPEEDS, LENGTHS, "takacs2005_trolley", fixed=DAMPED, quiet=True)


def no_runtime_warning(record):
    return [w for w in record if issubclass(w.category, RuntimeWarning)] == []


def test_points_the_coarse_cell_cannot_seed_are_traced_again_and_the_supercritical_part_kept():
    with warnings.catch_warnings(record=True) as record:
        warnings.simplefilter("always")
        chart = damped_chart()
    assert no_runtime_warning(record)
    (boundary,) = chart.boundaries
    assert sorted(boundary.x) == pytest.approx(SPEEDS.values)  # none dropped
    assert chart.notes == [
        "4 of 4 boundary points that did not converge from the grid cell converged when traced again "
        "on a finer step"
    ]
    supercritical = boundary.x[np.array(boundary.criticality) == "supercritical"]
    assert sorted(supercritical) == pytest.approx([7.0, 8.0, 9.0, 10.0])
    # the points traced again are on the boundary: D(i omega) = 0 and the rightmost root is i omega
    model = create_model("rigid_caster", "takacs2005_trolley", {**DAMPED, "towing_speed": boundary.x,
                                                                 "caster_length": boundary.y})  # fmt: skip
    d = characteristic_value(model, 1j * boundary.omega)
    assert np.all(np.abs(d) < 1e-8 * np.abs(characteristic_value(model, 2j * boundary.omega)))
    root = rightmost_at(model)
    assert np.all(np.abs(root["max_real"]) < 1e-8) and root["omega"] == pytest.approx(boundary.omega)


def test_points_that_still_fail_are_dropped_with_how_many_and_where(monkeypatch):
    monkeypatch.setattr(charts, "_RETRY_LEVELS", 0)  # no finer step: the four points stay unconverged
    chart = damped_chart()
    assert chart.boundaries[0].x.size == 1
    (note,) = chart.notes
    assert note.startswith("4 boundary points did not converge")
    assert note.endswith("dropped: towing_speed in [7, 10] m/s, caster_length in [0.005, 0.05592] m")


def test_warnings_while_tracing_are_counted_in_the_notes_and_none_escapes(monkeypatch, tmp_path):
    real = charts.criticality

    def warning_criticality(model, omega):
        np.float64(1.0) / np.float64(0.0)  # a RuntimeWarning at every boundary point
        return real(model, omega)

    monkeypatch.setattr(charts, "criticality", warning_criticality)
    with warnings.catch_warnings(record=True) as record:
        warnings.simplefilter("always")
        chart = damped_chart()
    assert no_runtime_warning(record)
    counted = [n for n in chart.notes if "RuntimeWarning" in n]
    assert counted == [
        "5 numpy RuntimeWarning(s) 'divide by zero encountered in scalar divide' (test_chart_notes.py:"
        f"{warning_criticality.__code__.co_firstlineno + 1}) during the boundary tracing "
        "(Newton on D(i omega) = 0, criticality)"
    ]
    chart_file = tmp_path / "c.nc"
    from shimmy_ros.analysis.chart_files import write_chart

    write_chart(chart, chart_file)
    assert read_chart(chart_file).notes == chart.notes  # the file carries them


def test_counted_warnings_pass_other_categories_on_and_everything_when_the_block_raises():
    with warnings.catch_warnings(record=True) as record:
        warnings.simplefilter("always")
        with CountedWarnings("a test") as caught:
            warnings.warn("numeric", RuntimeWarning, stacklevel=1)
            warnings.warn("old api", DeprecationWarning, stacklevel=1)
        with pytest.raises(ValueError), CountedWarnings("a failing test"):
            warnings.warn("lost otherwise", RuntimeWarning, stacklevel=1)
            raise ValueError
    assert caught.total == 1
    assert [str(w.message) for w in record] == ["old api", "lost otherwise"]


def test_normal_form_on_the_equal_length_line_is_neutral_without_a_warning():
    # l = a: delta and mu' both vanish (beregi2019brush, Fig 6); the cone slope is 0/0.
    a, k, ja = 0.04, 1.0e6, 0.05
    omega = 2 * a * np.sqrt(2 * k * a / (3 * ja))
    with warnings.catch_warnings(record=True) as record:
        warnings.simplefilter("always")
        form = normal_form(omega, 0.5, a, a, k, ja, 1000.0, 0.8)
    assert no_runtime_warning(record)
    # l - a is exactly 0 for equal floats on every IEEE machine; the slope is then 0/0
    assert abs(form["delta"]) <= 1e-12 and np.isnan(form["slope"])


def test_chart_command_prints_the_notes_and_no_warning(tmp_path):
    run = subprocess.run(
        [sys.executable, "-m", "shimmy_ros.cli.main", "chart", "rigid_caster",
         "--params", "takacs2005_trolley", "--set", "lateral_damping=0.3",
         "--x", "towing_speed=6:10:5", "--y", "caster_length=0.005:2.5:50", "--out", str(tmp_path / "c.nc")],
        capture_output=True, text=True, timeout=300,
    )  # fmt: skip
    assert run.returncode == 0, run.stderr
    assert "note: 4 of 4 boundary points that did not converge" in run.stdout
    assert "Warning" not in run.stderr


def test_chart_figure_legend_names_the_shading_and_the_criticalities_drawn():
    chart = damped_chart()
    fig = chart_figure(chart)
    (legend,) = [a.get_legend() for a in fig.axes if a.get_legend() is not None]
    assert [t.get_text() for t in legend.get_texts()] == [
        "stable (every root Re < 0)",
        "unstable",
        "Hopf boundary, subcritical",
        "Hopf boundary, supercritical",
    ]
    import matplotlib.pyplot as plt

    plt.close(fig)
