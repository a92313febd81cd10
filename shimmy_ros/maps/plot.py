"""Draw a risk map as the thesis' Figs 54-55: regions over two axes, cycle amplitude and kick contours."""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from shimmy_ros.maps.compute import REGIONS
from shimmy_ros.maps.risk_map import RiskMap

__all__ = ["REGION_COLORS", "plot_map"]

REGION_COLORS = {
    "stable": "#ffffff",
    "bistable": "#ffd27f",
    "shimmy": "#f4a6a6",
    "micro_shimmy": "#c6dbef",
    "divergent": "#7f7f7f",
}


def plot_map(risk_map: RiskMap, path: str | os.PathLike[str], dpi: int = 120) -> Path:
    """Write the regions (first two axes; a third at its first value) with contours as a PNG."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.colors import ListedColormap
    from matplotlib.patches import Patch

    axes = [a for a in risk_map.axes]
    take = tuple(slice(None) if i < 2 else 0 for i in range(len(axes)))
    region = risk_map.fields["region"][take].astype(float)
    fig, ax = plt.subplots(figsize=(7, 4.8), layout="constrained")
    cmap = ListedColormap([REGION_COLORS[r] for r in REGIONS])
    x = axes[0].values
    if len(axes) == 1:
        ax.pcolormesh(x, [0, 1], np.vstack([region, region]), cmap=cmap, vmin=-0.5, vmax=len(REGIONS) - 0.5)
        ax.plot(
            x, risk_map.fields["stable_cycle_amplitude"][take], "k-", label="stable cycle amplitude [rad]"
        )
        ax.plot(
            x,
            risk_map.fields["unstable_cycle_amplitude"][take],
            "k--",
            label="unstable cycle amplitude [rad]",
        )
        ax.set_ylabel("caster-angle amplitude [rad]")
    else:
        y = axes[1].values
        ax.pcolormesh(x, y, region.T, cmap=cmap, vmin=-0.5, vmax=len(REGIONS) - 0.5, shading="nearest")
        amp = risk_map.fields["stable_cycle_amplitude"][take].T
        if np.isfinite(amp).sum() > 3:
            cs = ax.contour(x, y, amp, colors="k", linewidths=0.7)
            ax.clabel(cs, fontsize=6, fmt="%.2g rad")
        kick = risk_map.fields["kick_threshold"][take].T
        kick = np.where(kick > 0, kick, np.nan)
        if np.isfinite(kick).sum() > 3:
            ks = ax.contour(x, y, kick, colors="tab:blue", linewidths=0.7, linestyles="--")
            ax.clabel(ks, fontsize=6, fmt="%.2g rad/s")
        ax.set_ylabel(f"{axes[1].name} [{risk_map.units.get(axes[1].name, '')}]")
    handles = [Patch(facecolor=REGION_COLORS[r], edgecolor="0.5", label=r) for r in REGIONS]
    ax.legend(handles=handles, fontsize=7, loc="upper right")
    ax.set_xlabel(f"{axes[0].name} [{risk_map.units.get(axes[0].name, '')}]")
    ax.set_title(
        f"{risk_map.model} ({risk_map.parameter_set or 'defaults'}): risk map, kicks up to "
        f"{risk_map.settings.kick_max:g} rad/s",
        fontsize=9,
    )
    path = Path(path)
    fig.savefig(path, dpi=dpi)
    plt.close(fig)
    return path
