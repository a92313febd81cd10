"""Draw a risk map as the thesis' Figs 54-55: regions over two axes, cycle amplitude and kick contours.

:func:`draw_map` draws onto given matplotlib axes (the run report puts a run's operating points on
it); :func:`plot_map` writes the figure of ``shimmy maps show`` (:func:`map_figure`), its legend
beside the axes naming the regions and the contours drawn.
"""

from __future__ import annotations

import os
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from shimmy_ros.errors import ParameterError
from shimmy_ros.maps.compute import REGIONS
from shimmy_ros.maps.risk_map import RiskMap

__all__ = ["REGION_COLORS", "MapSlice", "contour_handles", "draw_map", "map_figure", "map_slice", "plot_map"]

REGION_COLORS = {
    "stable": "#ffffff",
    "bistable": "#ffd27f",
    "shimmy": "#f4a6a6",
    "micro_shimmy": "#c6dbef",
    "divergent": "#7f7f7f",
}


@dataclass(frozen=True)
class MapSlice:
    """The fields of a map over one or two of its axes, the others held at one grid value each."""

    x_name: str
    x_values: np.ndarray
    y_name: str | None  # None for a map of one axis
    y_values: np.ndarray | None
    fixed: dict[str, float]  # axis -> grid value held
    fields: dict[str, np.ndarray]  # name -> (nx,) or (nx, ny)

    @property
    def region_names(self) -> np.ndarray:
        """Return the region of every point of the slice as names."""
        return np.asarray(REGIONS, dtype=object)[self.fields["region"].astype(int)]


def map_slice(
    risk_map: RiskMap, x: str | None = None, y: str | None = None, at: Mapping[str, float] | None = None
) -> MapSlice:
    """Return the fields over axes ``x`` and ``y`` (default: the first two), others nearest ``at``.

    An axis neither ``x`` nor ``y`` is held at its grid value nearest ``at[name]`` (its first value
    if ``at`` has none).
    """
    names = [a.name for a in risk_map.axes]
    x = x or names[0]
    y = y if y is not None else next((n for n in names if n != x), None)
    for name in (x, y):
        if name is not None and name not in names:
            raise ParameterError(f"the map has no axis {name}; its axes: {', '.join(names)}")
    at = at or {}
    take: list = []
    fixed = {}
    for axis in risk_map.axes:
        if axis.name in (x, y):
            take.append(slice(None))
        else:
            i = int(np.argmin(np.abs(axis.values - float(at[axis.name])))) if axis.name in at else 0
            take.append(i)
            fixed[axis.name] = float(axis.values[i])
    swap = y is not None and names.index(y) < names.index(x)
    fields = {}
    for name, data in risk_map.fields.items():
        part = np.asarray(data)[tuple(take)]
        fields[name] = part.T if swap else part
    y_values = risk_map.axes[names.index(y)].values if y is not None else None
    return MapSlice(x, risk_map.axes[names.index(x)].values, y, y_values, fixed, fields)


def draw_map(
    risk_map: RiskMap,
    ax,
    x: str | None = None,
    y: str | None = None,
    at: Mapping[str, float] | None = None,
) -> tuple[MapSlice, list]:
    """Draw the regions of ``risk_map`` over axes ``x``, ``y`` (see :func:`map_slice`) onto ``ax``.

    Regions shaded on the grid, the points a refinement added as small squares of their region's
    colour (grey edges), the stable cycle's amplitude as black contours [rad] and the kick threshold as
    dashed blue contours [rad/s]; with one axis, the cycle amplitudes over it. Returns the slice
    drawn and the legend handles of the regions.
    """
    from matplotlib.colors import ListedColormap
    from matplotlib.patches import Patch

    part = map_slice(risk_map, x, y, at)
    region = part.fields["region"].astype(float)
    cmap = ListedColormap([REGION_COLORS[r] for r in REGIONS])
    xv = part.x_values
    if part.y_name is None:
        ax.pcolormesh(xv, [0, 1], np.vstack([region, region]), cmap=cmap, vmin=-0.5, vmax=len(REGIONS) - 0.5)
        ax.plot(xv, part.fields["stable_cycle_amplitude"], "k-", label="stable cycle amplitude [rad]")
        ax.plot(xv, part.fields["unstable_cycle_amplitude"], "k--", label="unstable cycle amplitude [rad]")
        ax.set_ylabel("caster-angle amplitude [rad]")
    else:
        yv = part.y_values
        ax.pcolormesh(
            xv, yv, region.T, cmap=cmap, vmin=-0.5, vmax=len(REGIONS) - 0.5, shading="nearest", gid="regions"
        )
        amp = part.fields["stable_cycle_amplitude"].T
        if np.isfinite(amp).sum() > 3:
            # Where the contours crowd (the amplitude grows steeply at a boundary) their labels would
            # overlap: about six levels, every other one labelled.
            cs = ax.contour(xv, yv, amp, levels=6, colors="k", linewidths=0.7)
            cs.set_gid("stable_cycle_amplitude")
            ax.clabel(cs, cs.levels[::2], fontsize=6, fmt="%.2g rad")
        kick = part.fields["kick_threshold"].T
        kick = np.where(kick > 0, kick, np.nan)
        if np.isfinite(kick).sum() > 3:
            ks = ax.contour(xv, yv, kick, levels=6, colors="tab:blue", linewidths=0.7, linestyles="--")
            ks.set_gid("kick_threshold")
            ax.clabel(ks, ks.levels[::2], fontsize=6, fmt="%.2g rad/s")
        _draw_refined(risk_map, ax, part, cmap)
        ax.set_ylabel(f"{part.y_name} [{risk_map.units.get(part.y_name, '')}]")
    ax.set_xlabel(f"{part.x_name} [{risk_map.units.get(part.x_name, '')}]")
    handles = [Patch(facecolor=REGION_COLORS[r], edgecolor="0.5", label=r) for r in REGIONS]
    return part, handles


def _draw_refined(risk_map: RiskMap, ax, part: MapSlice, cmap) -> None:
    """Mark the points the refinement added in the slice, coloured by region (the grid is shaded)."""
    refined = risk_map.refinement
    if refined.size == 0:
        return
    from shimmy_ros.maps.refine import lattice_values

    values = lattice_values(risk_map.axes, refined.index, refined.depth)
    keep = np.ones(refined.size, dtype=bool)
    for name, value in part.fixed.items():
        keep &= np.isclose(values[name], value, rtol=1e-9, atol=1e-12)
    if not keep.any():
        return
    ax.scatter(
        values[part.x_name][keep], values[part.y_name][keep], c=refined.fields["region"][keep].astype(float),
        cmap=cmap, vmin=-0.5, vmax=len(REGIONS) - 0.5, s=6, marker="s", edgecolors="0.35", linewidths=0.3,
        gid="refined_points",
    )  # fmt: skip


def contour_handles(ax) -> list:
    """Return legend proxies of the contour sets :func:`draw_map` drew on ``ax`` (solid, dashed)."""
    from matplotlib.lines import Line2D

    drawn = {artist.get_gid() for artist in ax.get_children()}
    proxies = {
        "stable_cycle_amplitude": Line2D([], [], color="k", lw=0.7, label="stable cycle amplitude [rad]"),
        "kick_threshold": Line2D([], [], color="tab:blue", lw=0.7, ls="--", label="kick threshold [rad/s]"),
    }
    return [handle for gid, handle in proxies.items() if gid in drawn]


def map_figure(risk_map: RiskMap):
    """Return the figure of :func:`plot_map` (the caller saves and closes it).

    The legend, beside the axes so that it hides no region, names the regions and the contours drawn.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(8.4, 4.8), layout="constrained")
    _, handles = draw_map(risk_map, ax)
    handles = handles + contour_handles(ax)
    ax.legend(handles=handles, fontsize=7, loc="upper left", bbox_to_anchor=(1.02, 1.0), frameon=False)
    ax.tick_params(labelsize=7)
    ax.xaxis.label.set_fontsize(8)
    ax.yaxis.label.set_fontsize(8)
    ax.set_title(
        f"{risk_map.model} ({risk_map.parameter_set or 'defaults'}): risk map, kicks up to "
        f"{risk_map.settings.kick_max:g} rad/s",
        fontsize=9,
    )
    return fig


def plot_map(risk_map: RiskMap, path: str | os.PathLike[str], dpi: int = 120) -> Path:
    """Write the regions (first two axes; a third at its first value) with contours as a PNG."""
    import matplotlib.pyplot as plt

    fig = map_figure(risk_map)
    path = Path(path)
    fig.savefig(path, dpi=dpi)
    plt.close(fig)
    return path
