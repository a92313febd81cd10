"""Stability charts as files: NetCDF (read by xarray or scipy without this package) and PNG figures.

NetCDF-3 following the CF conventions (1.8), as xarray and Panoply expect: the grid's dimensions and
coordinate variables are named by their parameters (``towing_speed``, ``caster_length``...), with
``units`` and ``long_name``, so ``ds.sel(caster_length=0.05, towing_speed=0.3, method="nearest")``
works as on a risk map; on (parameter 2, parameter 1): ``max_real_part`` [1/s] and ``frequency``
[Hz] of the rightmost root, ``stable`` (``flag_values`` 0 1, ``flag_meanings`` unstable stable); on
the dimension ``point`` (every traced boundary point): ``boundary_x``, ``boundary_y`` (the two
parameters, attribute ``parameter`` naming each), ``boundary_frequency`` [Hz], ``boundary_curve``
(which curve it belongs to), ``boundary_criticality_value`` (l1 or delta, NaN if unknown) and
``boundary_criticality`` (``flag_values`` -1 0 1 2: supercritical, unknown, subcritical, neutral).
Every variable has ``units`` and ``long_name``. Global attributes: ``Conventions``, ``x_parameter``
and ``y_parameter``, model, parameter set, fixed parameters and options (JSON), notes, the package
version. :func:`read_chart` also reads the earlier layout (dimensions ``x``, ``y``).

The figure follows brush paper Fig 6 (beregi2019brush): stable white, unstable light red, boundary
points coloured by criticality (red subcritical, blue supercritical, black neutral, grey unknown),
and below it the frequency along the boundaries; the legend beside the axes names the shading and
the criticalities drawn.
"""

from __future__ import annotations

import json
import os
import textwrap
from pathlib import Path

import numpy as np

from shimmy_ros import __version__
from shimmy_ros.analysis.charts import Boundary, StabilityChart
from shimmy_ros.analysis.sweep import GridAxis
from shimmy_ros.errors import ParameterError
from shimmy_ros.models import model_class

__all__ = ["chart_figure", "plot_chart", "read_chart", "write_chart"]

UNSTABLE_COLOR = "#f4c7c3"
CRITICALITY_COLORS = {
    "subcritical": "#c0392b",
    "supercritical": "#1f5fbf",
    "neutral": "black",
    "unknown": "0.5",
}
_CODE = {"subcritical": 1, "supercritical": -1, "neutral": 2, "unknown": 0}
_KIND = {v: k for k, v in _CODE.items()}


def write_chart(chart: StabilityChart, path: str | os.PathLike[str]) -> Path:
    """Write ``chart`` to ``path``: ``.nc`` (NetCDF-3) or ``.png`` (figure); return the path."""
    path = Path(path)
    if path.suffix == ".png":
        plot_chart(chart, path)
        return path
    if path.suffix != ".nc":
        raise ParameterError(f"--out must end in .nc or .png, got '{path}'")
    from scipy.io import netcdf_file

    points = [(i, b, k) for i, b in enumerate(chart.boundaries) for k in range(b.x.size)]
    model = model_class(chart.model)
    x_name, y_name = chart.x_axis.name, chart.y_axis.name
    if x_name == y_name or "point" in (x_name, y_name):
        raise ParameterError(f"a chart needs two different axes, got {x_name} and {y_name}")
    tmp = path.with_suffix(".nc.tmp")
    with netcdf_file(tmp, "w", version=2) as nc:
        nc.Conventions = "CF-1.8"
        nc.title = f"{chart.model}: linear stability of straight rolling over {x_name} and {y_name}"
        nc.x_parameter, nc.y_parameter = x_name, y_name
        nc.model = chart.model
        nc.parameter_set = chart.parameter_set or ""
        nc.fixed_parameters = json.dumps(chart.fixed)
        nc.options = json.dumps(chart.options)
        nc.notes = json.dumps(chart.notes)
        nc.shimmy_ros_version = __version__
        nc.createDimension(x_name, chart.x.size)
        nc.createDimension(y_name, chart.y.size)
        nc.createDimension("point", len(points))
        for axis in (chart.x_axis, chart.y_axis):
            parameter = model.parameter(axis.name)
            var = nc.createVariable(axis.name, "d", (axis.name,))
            var[:] = axis.values
            var.units = parameter.unit
            var.long_name = parameter.description or axis.name
        grid = (y_name, x_name)
        for name, data, unit, long_name in (
            ("max_real_part", chart.max_real, "1/s", "real part of the rightmost characteristic root"),
            ("frequency", chart.omega / (2 * np.pi), "Hz", "frequency of the rightmost root, Im / (2 pi)"),
        ):
            var = nc.createVariable(name, "d", grid)
            var[:] = data
            var.units, var.long_name = unit, long_name
        var = nc.createVariable("stable", "b", grid)
        var[:] = chart.stable.astype(np.int8)
        var.units, var.long_name = "1", "straight rolling linearly stable"
        var.flag_values, var.flag_meanings = np.array([0, 1], dtype=np.int8), "unstable stable"
        x_unit, y_unit = (model.parameter(n).unit for n in (x_name, y_name))
        columns = {
            "boundary_x": ("d", [b.x[k] for _, b, k in points], x_unit, f"{x_name} of the boundary point"),
            "boundary_y": ("d", [b.y[k] for _, b, k in points], y_unit, f"{y_name} of the boundary point"),
            "boundary_frequency": (
                "d", [b.frequency_hz[k] for _, b, k in points], "Hz", "frequency of the Hopf mode there"
            ),
            "boundary_curve": ("i", [i for i, _, _ in points], "1", "index of the boundary curve"),
            "boundary_criticality_value": (
                "d",
                [b.criticality_value[k] for _, b, k in points],
                "1",
                "first Lyapunov coefficient l1 or the brush tyre's delta (NaN: unknown)",
            ),
            "boundary_criticality": (
                "b", [_CODE[b.criticality[k]] for _, b, k in points], "1", "criticality of the Hopf point"
            ),
        }  # fmt: skip
        for name, (kind, values, unit, long_name) in columns.items():
            var = nc.createVariable(name, kind, ("point",))
            var[:] = np.asarray(values)
            var.units, var.long_name = unit, long_name
        nc.variables["boundary_x"].parameter = x_name
        nc.variables["boundary_y"].parameter = y_name
        codes = sorted(_KIND)
        var = nc.variables["boundary_criticality"]
        var.flag_values = np.array(codes, dtype=np.int8)
        var.flag_meanings = " ".join(_KIND[c] for c in codes)
    tmp.replace(path)
    return path


def read_chart(path: str | os.PathLike[str]) -> StabilityChart:
    """Read a chart written by :func:`write_chart` (``.nc``)."""
    from scipy.io import netcdf_file

    with netcdf_file(path, "r", mmap=False) as nc:

        def text(name):
            value = getattr(nc, name)
            return value.decode() if isinstance(value, bytes) else str(value)

        def axis(which):
            if hasattr(nc, f"{which}_parameter"):  # named coordinates (CF)
                name = text(f"{which}_parameter")
                values = np.array(nc.variables[name][:])
            else:  # the earlier layout: coordinates x and y, the parameter in an attribute
                values = np.array(nc.variables[which][:])
                name = nc.variables[which].parameter
                name = name.decode() if isinstance(name, bytes) else name
            return GridAxis(name, float(values[0]), float(values[-1]), values.size)

        curve = np.array(nc.variables["boundary_curve"][:])
        cols = {n: np.array(nc.variables[n][:]) for n in nc.variables if n.startswith("boundary_")}
        boundaries = []
        for i in np.unique(curve):
            sel = curve == i
            boundaries.append(
                Boundary(
                    cols["boundary_x"][sel],
                    cols["boundary_y"][sel],
                    2 * np.pi * cols["boundary_frequency"][sel],
                    cols["boundary_criticality_value"][sel],
                    [_KIND[int(c)] for c in cols["boundary_criticality"][sel]],
                )
            )
        return StabilityChart(
            text("model"),
            text("parameter_set") or None,
            json.loads(text("fixed_parameters")),
            json.loads(text("options")),
            axis("x"),
            axis("y"),
            np.array(nc.variables["max_real_part"][:]),
            2 * np.pi * np.array(nc.variables["frequency"][:]),
            boundaries,
            json.loads(text("notes")),
        )


def plot_chart(chart: StabilityChart, path: str | os.PathLike[str], dpi: int = 120) -> Path:
    """Draw ``chart`` as the papers do (stable white, unstable light red, boundaries by criticality)."""
    import matplotlib.pyplot as plt

    fig = chart_figure(chart)
    path = Path(path)
    fig.savefig(path, dpi=dpi)
    plt.close(fig)
    return path


def chart_figure(chart: StabilityChart):
    """Return the matplotlib figure of :func:`plot_chart` (the caller saves and closes it).

    The legend, outside the axes so that it hides no boundary, names the shading (stable, unstable)
    and the criticality of the boundary points drawn.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.colors import ListedColormap
    from matplotlib.lines import Line2D
    from matplotlib.patches import Patch
    from matplotlib.ticker import MaxNLocator

    fig, (ax, axf) = plt.subplots(
        2, 1, figsize=(8.0, 7.2), sharex=True, gridspec_kw={"height_ratios": [3, 1.4]}, layout="constrained"
    )
    unstable = np.where(np.isfinite(chart.max_real), (chart.max_real >= 0).astype(float), np.nan)
    cmap = ListedColormap(["white", UNSTABLE_COLOR])
    ax.pcolormesh(chart.x, chart.y, unstable, cmap=cmap, vmin=0, vmax=1, shading="nearest")
    for b in chart.boundaries:
        colors = [CRITICALITY_COLORS[k] for k in b.criticality]
        ax.scatter(b.x, b.y, c=colors, s=4, linewidths=0)
        axf.scatter(b.x, b.frequency_hz, c=colors, s=4, linewidths=0)
    drawn = {k for b in chart.boundaries for k in b.criticality}
    handles = [
        Patch(facecolor="white", edgecolor="0.5", label="stable (every root Re < 0)"),
        Patch(facecolor=UNSTABLE_COLOR, edgecolor="0.5", label="unstable"),
    ] + [
        Line2D([], [], ls="", marker="o", color=color, markersize=4, label=f"Hopf boundary, {kind}")
        for kind, color in CRITICALITY_COLORS.items()
        if kind in drawn
    ]
    ax.legend(handles=handles, loc="upper left", bbox_to_anchor=(1.02, 1.0), fontsize=7, frameon=False)
    unit = model_class(chart.model).parameter
    ax.set_ylabel(f"{chart.y_axis.name} [{unit(chart.y_axis.name).unit}]", fontsize=8)
    given = [f"{k}={v}" for k, v in chart.options.items()] + [f"{k}={v:g}" for k, v in chart.fixed.items()]
    where = textwrap.fill(", ".join([chart.parameter_set or "defaults", *given]), 90)
    ax.set_title(f"{chart.model}: linear stability of straight rolling\n{where}", fontsize=8)
    axf.set_xlabel(f"{chart.x_axis.name} [{unit(chart.x_axis.name).unit}]", fontsize=8)
    axf.set_ylabel("boundary frequency [Hz]", fontsize=8)
    for a in (ax, axf):
        a.tick_params(labelsize=7)
        # At most 8 ticks: long parameter values (0.0125, 1.5e-05) would run into each other.
        a.xaxis.set_major_locator(MaxNLocator(8))
    ax.set_xlim(chart.x[0], chart.x[-1])
    ax.set_ylim(chart.y[0], chart.y[-1])
    return fig
