"""Report panel of the run's operating points on the risk map of its model and parameter set.

The map is the run configuration's ``map_file`` if it names one, else the shipped map of the model
and set (:func:`~shimmy_ros.maps.lookup.shipped_map_path`); it must be a map of the run's model built
for the run's parameters off its axes (:class:`~shimmy_ros.maps.lookup.MapLookup`). Regions,
cycle-amplitude and kick-threshold contours are drawn by :func:`shimmy_ros.maps.plot.draw_map` over
towing speed x caster length. The operating path is the towing speed over time (``towing/velocity``,
each command holding until the next, or the run's ``towing_speed`` parameter) at the run's caster
length, coloured by the monitor's level where it has one, with the kicks marked.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from shimmy_ros.errors import ParameterError
from shimmy_ros.maps.lookup import MapLookup
from shimmy_ros.maps.plot import MapSlice, draw_map, map_slice
from shimmy_ros.maps.query import MapQuery
from shimmy_ros.maps.risk_map import RiskMap
from shimmy_ros.report.panel_base import Panel, figure_or_new
from shimmy_ros.report.run_data import DIAGNOSTIC_LEVEL_NAMES, RunData

__all__ = ["LEVEL_COLORS", "RiskMapPanel", "RiskMapView", "held"]

LEVEL_COLORS = ("tab:green", "tab:orange", "tab:red")  # OK, WARN, ERROR
MAP_AXES = ("towing_speed", "caster_length")


def held(t_s: np.ndarray, value: np.ndarray, at_s: np.ndarray) -> np.ndarray:
    """Return the ``value`` holding at each of ``at_s``: the last at or before it (the first before any)."""
    i = np.searchsorted(t_s, np.asarray(at_s, dtype=float), side="right") - 1
    return np.asarray(value)[np.clip(i, 0, len(value) - 1)]


@dataclass(frozen=True)
class RiskMapView:
    """A run's operating points over the risk map they are drawn on (times [s] on the report's time axis)."""

    map_path: Path
    risk_map: RiskMap
    map_slice: MapSlice
    caster_length_m: float
    speed_source: str
    path_t_s: np.ndarray  # towing speed commands (or the parameter at start and end)
    path_speed_mps: np.ndarray
    level_t_s: np.ndarray  # the monitor's verdicts (empty without them)
    level: np.ndarray
    level_speed_mps: np.ndarray  # the towing speed holding at each verdict
    kick_t_s: np.ndarray
    kick_rad_s: np.ndarray
    kick_speed_mps: np.ndarray

    def speed_at(self, t_s: np.ndarray) -> np.ndarray:
        """Return the towing speed [m/s] holding at ``t_s`` (:func:`held`)."""
        return held(self.path_t_s, self.path_speed_mps, t_s)

    def level_at(self, t_s: float) -> str | None:
        """Return the monitor's level holding at ``t_s`` (None before its first verdict or without one)."""
        i = int(np.searchsorted(self.level_t_s, t_s, side="right")) - 1
        if i < 0 or not np.isfinite(self.level[i]):
            return None
        return DIAGNOSTIC_LEVEL_NAMES[int(np.clip(self.level[i], 0, 2))]

    def operating_points(self) -> list[dict[str, Any]]:
        """Return the start, every kick and the end with the map's answer there (JSON-friendly)."""
        query = MapQuery(self.risk_map)
        fixed = self.map_slice.fixed
        points = [("start", float(self.path_t_s[0]), None)]
        points += [("kick", float(t), float(k)) for t, k in zip(self.kick_t_s, self.kick_rad_s, strict=True)]
        points.append(("end", float(self.path_t_s[-1]), None))
        out = []
        for what, t, kick in points:
            speed = float(self.speed_at(np.array([t]))[0])
            answer = query.at(towing_speed=speed, caster_length=self.caster_length_m, **fixed)
            threshold = answer.get("kick_threshold")
            out.append(
                {
                    "what": what,
                    "t_s": t,
                    "kick_rad_s": kick,
                    "towing_speed_mps": speed,
                    "caster_length_m": self.caster_length_m,
                    "region": answer["region"],
                    "kick_threshold_rad_s": None if threshold is None else float(threshold),
                    "monitor_level": self.level_at(t),
                }
            )
        return out

    def summary(self) -> dict[str, Any]:
        """Return the JSON-friendly numbers of the panel."""
        m = self.risk_map
        names, counts = np.unique(self.map_slice.region_names, return_counts=True)
        return {
            "map_file": str(self.map_path),
            "model": m.model,
            "parameter_set": m.parameter_set,
            "kick_max_rad_s": float(m.settings.kick_max),
            "axes": {a.name: [float(a.lo), float(a.hi), int(a.n)] for a in m.axes},
            "fixed_axes": dict(self.map_slice.fixed),
            "region_points": {str(n): int(c) for n, c in zip(names, counts, strict=True)},
            "caster_length_m": self.caster_length_m,
            "speed_source": self.speed_source,
            "speed_range_mps": [float(self.path_speed_mps.min()), float(self.path_speed_mps.max())],
            "operating_points": self.operating_points(),
        }


class RiskMapPanel(Panel):
    """The run's operating points on the risk map: regions, kick thresholds, monitor levels, kicks."""

    name = "risk_map"
    file_name = "risk_map.png"
    title = "Risk map"

    def _lookup(self, run: RunData) -> tuple[MapLookup | None, str]:
        cfg = run.run_config
        model = cfg.get("model")
        if not model:
            return None, "the run configuration names no model"
        params = cfg.get("parameters") or {}
        if "caster_length" not in params:
            return None, "the run configuration's parameters lack caster_length"
        try:
            lookup = MapLookup(model, cfg.get("parameter_set") or "", params, cfg.get("map_file") or "")
        except (TypeError, ValueError) as exc:
            return None, f"run configuration parameters unusable for a map: {exc}"
        if lookup.reason:
            return None, f"{model} / {cfg.get('parameter_set') or 'defaults'}: {lookup.reason}"
        missing = [a for a in MAP_AXES if a not in lookup.axis_names]
        if missing:
            return None, f"the map {lookup.path} has no {' or '.join(missing)} axis"
        return lookup, ""

    def _path(self, run: RunData) -> tuple[np.ndarray, np.ndarray, str]:
        if run.towing_speed is not None and len(run.towing_speed):
            t, v = run.towing_speed.t_s, run.towing_speed.value
            source = f"{run.roles['towing_velocity']} messages"
        else:
            v0 = (run.run_config.get("parameters") or {}).get("towing_speed")
            if v0 is None:
                return np.zeros(0), np.zeros(0), ""
            t, v = np.array([run.start_s, run.end_s]), np.full(2, float(v0))
            source = "run configuration parameter"
        keep = np.isfinite(v) & (v > 0)
        return t[keep], v[keep], source

    def skip_reason(self, run: RunData) -> str | None:
        """Need a map of the run's model and set, built for its parameters, and a positive speed."""
        lookup, reason = self._lookup(run)
        if lookup is None:
            return reason
        if not self._path(run)[1].size:
            return "the towing speed is never positive"
        return None

    def compute(self, run: RunData) -> RiskMapView:
        """Find the map and place the run's operating points on it."""
        lookup, reason = self._lookup(run)
        if lookup is None:
            raise ParameterError(reason)
        params = run.run_config["parameters"]
        path_t, path_v, source = self._path(run)
        # A third axis (e.g. yaw damping) is held at the grid value nearest the run's parameter.
        at = {k: float(v) for k, v in params.items() if k not in MAP_AXES}
        m = run.monitor
        if m is not None and len(m) and "level" in m.columns:
            level_t, level = m.t_s, m.columns["level"]
        else:
            level_t, level = np.zeros(0), np.zeros(0)
        kick_t = run.kicks.t_s if run.kicks is not None else np.zeros(0)
        kick_v = run.kicks.value if run.kicks is not None else np.zeros(0)
        return RiskMapView(
            map_path=lookup.path,
            risk_map=lookup.map,
            map_slice=map_slice(lookup.map, *MAP_AXES, at=at),
            caster_length_m=float(params["caster_length"]),
            speed_source=source,
            path_t_s=path_t,
            path_speed_mps=path_v,
            level_t_s=level_t,
            level=level,
            level_speed_mps=held(path_t, path_v, level_t),
            kick_t_s=kick_t,
            kick_rad_s=kick_v,
            kick_speed_mps=held(path_t, path_v, kick_t),
        )

    def draw(self, run: RunData, figure=None):
        """Compute the view and draw it."""
        return self.draw_view(self.compute(run), figure)

    def render(self, run: RunData):
        """Return the figure and the view's numbers."""
        view = self.compute(run)
        return self.draw_view(view), view.summary()

    def zoom_limits(self, view: RiskMapView) -> tuple[tuple[float, float], tuple[float, float]]:
        """Return the (speed, length) limits of the view around the run.

        Half to twice its speeds, a quarter to 2.5 times its caster length, at least two grid cells
        either side of the run, and no more than the map's grid.
        """
        part = view.map_slice
        limits = []
        for values, lo, hi in (
            (part.x_values, view.path_speed_mps.min(), view.path_speed_mps.max()),
            (part.y_values, view.caster_length_m, view.caster_length_m),
        ):
            cell = float(values[1] - values[0]) if values.size > 1 else max(abs(lo), 1e-3)
            low, high = min(0.5 * lo, lo - 2 * cell), max(2.0 * hi, hi + 2 * cell)
            limits.append((max(low, values[0] - cell / 2), min(high, values[-1] + cell / 2)))
        return limits[0], limits[1]

    def _draw_run(self, ax, view: RiskMapView, labels: bool) -> list:
        """Draw the operating path, the monitor's levels, the kicks, start and end; return legend handles."""
        length = view.caster_length_m
        ax.plot(
            view.path_speed_mps,
            np.full(view.path_speed_mps.size, length),
            "-",
            color="0.2",
            lw=1.2,
            gid="operating_path",
        )
        handles = [ax.plot([], [], "-", color="0.2", label=f"towing speed ({view.speed_source})")[0]]
        if view.level.size:
            ok = np.isfinite(view.level)
            level = np.clip(view.level[ok], 0, 2).astype(int)
            ax.scatter(
                view.level_speed_mps[ok],
                np.full(level.size, length),
                c=[LEVEL_COLORS[i] for i in level],
                s=14,
                zorder=3,
                gid="monitor_levels",
            )
            for i, name in enumerate(DIAGNOSTIC_LEVEL_NAMES[:3]):
                handles.append(ax.plot([], [], "o", color=LEVEL_COLORS[i], ms=4, label=f"monitor {name}")[0])
        if view.kick_t_s.size:
            ax.plot(
                view.kick_speed_mps,
                np.full(view.kick_t_s.size, length),
                "*",
                color="tab:purple",
                mec="k",
                ms=13,
                zorder=4,
                gid="kicks",
            )
            if labels:  # kicks at one speed share a point: stack their labels
                kicks = zip(view.kick_t_s, view.kick_rad_s, view.kick_speed_mps, strict=True)
                for i, (t, kick, v) in enumerate(kicks):
                    ax.annotate(
                        f"{kick:+g} rad/s at {t:.1f} s",
                        (v, length),
                        xytext=(6, 8 + 10 * i),
                        textcoords="offset points",
                        fontsize=7,
                        color="tab:purple",
                    )
            handles.append(ax.plot([], [], "*", color="tab:purple", mec="k", label="kick")[0])
        ax.plot(view.path_speed_mps[:1], [length], "k>", ms=8, zorder=5)
        ax.plot(view.path_speed_mps[-1:], [length], "ks", ms=6, zorder=5)
        handles += [ax.plot([], [], "k>", label="start")[0], ax.plot([], [], "ks", label="end")[0]]
        return handles

    def draw_view(self, view: RiskMapView, figure=None):
        """Draw the whole map with the run, and the map around the run with the kicks labelled."""
        from matplotlib.patches import Rectangle

        fig = figure_or_new(figure, (14, 6))
        whole, near = fig.subplots(1, 2, width_ratios=(1.0, 1.0))
        m = view.risk_map
        (x0, x1), (y0, y1) = self.zoom_limits(view)
        for ax, labels in ((whole, False), (near, True)):
            _, regions = draw_map(m, ax, *MAP_AXES, at=view.map_slice.fixed)
            handles = self._draw_run(ax, view, labels)
        whole.add_patch(Rectangle((x0, y0), x1 - x0, y1 - y0, fill=False, ec="k", lw=0.8, ls=":"))
        whole.set_title("whole map (dotted: the right-hand view)", fontsize=9)
        near.set_xlim(x0, x1)
        near.set_ylim(y0, y1)
        near.set_title("around the run", fontsize=9)
        handles = regions + handles
        handles.append(near.plot([], [], "k-", lw=0.7, label="stable cycle amplitude [rad]")[0])
        handles.append(near.plot([], [], "--", color="tab:blue", lw=0.7, label="kick threshold [rad/s]")[0])
        near.legend(handles=handles, loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize=8)
        fixed = "".join(f", {k} = {v:g}" for k, v in view.map_slice.fixed.items())
        pset = f" / {m.parameter_set}" if m.parameter_set else ""
        fig.suptitle(
            f"{self.title}: {m.model}{pset}, kicks up to {m.settings.kick_max:g} rad/s{fixed} "
            f"({view.map_path.name}); the run at caster length {view.caster_length_m:g} m"
        )
        return fig
