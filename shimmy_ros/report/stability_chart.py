"""Report panel of the model's linear stability chart: largest real root over towing speed x caster length.

The model of the run is rebuilt from its configuration and its straight-rolling characteristic
roots (:meth:`shimmy_ros.models.base.Model.characteristic_roots`, e.g. the rightmost roots of
beregi2019brush, eq. (52) for the delayed tyre) are evaluated on a grid around the run's
operating points; the zero contour of the largest real part is the Hopf boundary (as in the
stability charts of beregi2019brush and takacs2005thesis, ch. 3). The run's operating points are
classified by the same roots.
"""

from __future__ import annotations

import time
import warnings
from dataclasses import dataclass
from typing import Any

import numpy as np
from matplotlib.patches import Patch

from shimmy_ros.analysis.charts import rightmost_at
from shimmy_ros.models import Model, ParameterError, create_model
from shimmy_ros.report.panel_base import Panel, figure_or_new
from shimmy_ros.report.run_data import RunData

__all__ = ["STABLE_COLOR", "UNSTABLE_COLOR", "StabilityChart", "StabilityChartPanel", "max_real_part"]

STABLE_COLOR = "#cfe8cf"
UNSTABLE_COLOR = "#f4c7c3"


@dataclass(frozen=True)
class StabilityChart:
    """Largest real part of the characteristic roots on a (towing speed, caster length) grid."""

    model: str
    parameter_set: str | None
    speeds_mps: np.ndarray  # (n_speed,)
    lengths_m: np.ndarray  # (n_length,)
    max_real_1_s: np.ndarray  # (n_length, n_speed); NaN where no root was found
    path_t_s: np.ndarray  # operating path over time
    path_speed_mps: np.ndarray
    caster_length_m: float
    points_t_s: np.ndarray  # operating points classified exactly
    points_speed_mps: np.ndarray
    points_max_real_1_s: np.ndarray
    compute_s: float

    @property
    def stable(self) -> np.ndarray:
        """Grid mask: straight rolling linearly stable (largest real part < 0)."""
        return self.max_real_1_s < 0

    @property
    def points_stable(self) -> np.ndarray:
        """Per operating point: linearly stable."""
        return self.points_max_real_1_s < 0

    def summary(self) -> dict[str, Any]:
        """Return the JSON-friendly numbers of the chart."""
        finite = np.isfinite(self.max_real_1_s)
        return {
            "model": self.model,
            "parameter_set": self.parameter_set,
            "caster_length_m": self.caster_length_m,
            "speed_range_mps": [float(self.speeds_mps[0]), float(self.speeds_mps[-1])],
            "length_range_m": [float(self.lengths_m[0]), float(self.lengths_m[-1])],
            "grid": [int(self.speeds_mps.size), int(self.lengths_m.size)],
            "stable_grid_points": int(np.count_nonzero(self.stable & finite)),
            "unstable_grid_points": int(np.count_nonzero(~self.stable & finite)),
            "compute_s": round(self.compute_s, 3),
            "operating_points": [
                {
                    "t_s": float(t),
                    "towing_speed_mps": float(v),
                    "caster_length_m": self.caster_length_m,
                    "max_real_part_1_s": float(r),
                    "stable": bool(r < 0),
                }
                for t, v, r in zip(
                    self.points_t_s, self.points_speed_mps, self.points_max_real_1_s, strict=True
                )
            ],
        }


def max_real_part(model: Model, speeds: np.ndarray, lengths: np.ndarray) -> np.ndarray:
    """Return the largest real part of the characteristic roots at each (speed, length) pair.

    Parameters
    ----------
    model : Model
        Model with ``towing_speed`` and ``caster_length`` parameters; the other parameters are kept.
    speeds : numpy.ndarray
        Towing speeds [m/s].
    lengths : numpy.ndarray
        Caster lengths [m], the shape of ``speeds``.

    Returns
    -------
    numpy.ndarray
        Largest real part [1/s] at each pair, the shape of ``speeds``; NaN where no root was found.
    """
    return rightmost_at(model, towing_speed=speeds, caster_length=lengths)["max_real"]


def _axis(spec, center_lo: float, center_hi: float, lo_factor: float, hi_factor: float, n: int) -> np.ndarray:
    lo, hi = center_lo * lo_factor, center_hi * hi_factor
    if not hi > lo:
        lo, hi = (0.5 * hi, 2 * hi) if hi > 0 else (0.01, 1.0)
    # Keep strictly inside the parameter's allowed range.
    eps = 1e-9 * max(abs(hi), 1.0)
    lo = max(lo, spec.low + eps if spec.low_open else spec.low)
    hi = min(hi, spec.high - eps if spec.high_open else spec.high)
    return np.linspace(lo, hi, n)


class StabilityChartPanel(Panel):
    """Operating points on the model's linear stability chart over towing speed x caster length.

    The model is rebuilt from the run configuration (model, parameter set, start parameters,
    options); the chart is that of the model alone, without the damper. The operating path is the
    ``towing/velocity`` series (the start parameter ``towing_speed`` if there is none) at the start
    caster length. The towing speed axis spans
    ``speed_factors`` times the run's lowest/highest speed, the caster length axis ``length_factors``
    times the run's caster length.
    """

    name = "stability_chart"
    file_name = "stability_chart.png"
    title = "Linear stability of straight rolling"
    varied = ("towing_speed", "caster_length")

    def __init__(
        self,
        n_speed: int = 40,
        n_length: int = 30,
        speed_factors: tuple[float, float] = (0.5, 2.0),
        length_factors: tuple[float, float] = (0.25, 2.5),
        max_points: int = 6,
    ):
        """Set the grid size and the ranges relative to the run's operating points."""
        self.n_speed, self.n_length = n_speed, n_length
        self.speed_factors, self.length_factors = speed_factors, length_factors
        self.max_points = max_points

    def _model(self, run: RunData):
        cfg = run.run_config
        params = cfg.get("parameters") or {}
        overrides = {k: v for k, v in params.items() if k not in self.varied}
        return create_model(
            cfg["model"], cfg.get("parameter_set") or None, overrides, cfg.get("model_options") or {}
        )

    def skip_reason(self, run: RunData) -> str | None:
        """Need a model in the run config with both varied parameters, and a positive speed."""
        cfg = run.run_config
        if not cfg.get("model"):
            return "the run configuration names no model"
        params = cfg.get("parameters") or {}
        missing = [k for k in self.varied if k not in params]
        if missing:
            return f"the run configuration's parameters lack {', '.join(missing)}"
        try:
            model = self._model(run)
        except (ParameterError, ValueError, FileNotFoundError) as exc:
            return f"cannot rebuild model {cfg['model']}: {exc}"
        names = {p.name for p in model.parameters}
        if not set(self.varied) <= names:
            return f"model {cfg['model']} has no {' or '.join(sorted(set(self.varied) - names))} parameter"
        if not self._path(run)[1].size:
            return "the towing speed is never positive"
        return None

    def _path(self, run: RunData) -> tuple[np.ndarray, np.ndarray]:
        # The start parameter only when no speed was commanded: a scenario's first command
        # arrives right after start-up and the parameter-set speed before it is no operating point.
        if run.towing_speed is not None and len(run.towing_speed):
            t, v = run.towing_speed.t_s, run.towing_speed.value
        else:
            v0 = float(run.run_config["parameters"]["towing_speed"])
            t, v = np.array([run.start_s, run.end_s]), np.array([v0, v0])
        keep = np.isfinite(v) & (v > 0)
        return t[keep], v[keep]

    def compute(self, run: RunData) -> StabilityChart:
        """Compute the chart and classify the run's operating points."""
        started = time.perf_counter()
        model = self._model(run)
        cfg = run.run_config
        length = float(cfg["parameters"]["caster_length"])
        path_t, path_v = self._path(run)
        speeds = _axis(
            model.parameter("towing_speed"), path_v.min(), path_v.max(), *self.speed_factors, self.n_speed
        )
        lengths = _axis(model.parameter("caster_length"), length, length, *self.length_factors, self.n_length)
        V, L = np.meshgrid(speeds, lengths)
        grid = max_real_part(model, V, L)
        idx = np.unique(
            np.linspace(0, path_v.size - 1, min(self.max_points, path_v.size)).round().astype(int)
        )
        points = max_real_part(model, path_v[idx], np.full(idx.size, length))
        return StabilityChart(
            model=cfg["model"],
            parameter_set=cfg.get("parameter_set"),
            speeds_mps=speeds,
            lengths_m=lengths,
            max_real_1_s=grid,
            path_t_s=path_t,
            path_speed_mps=path_v,
            caster_length_m=length,
            points_t_s=path_t[idx],
            points_speed_mps=path_v[idx],
            points_max_real_1_s=points,
            compute_s=time.perf_counter() - started,
        )

    def draw(self, run: RunData, figure=None):
        """Compute the chart and draw it."""
        return self.draw_chart(self.compute(run), figure)

    def render(self, run: RunData):
        """Return the figure and the chart's numbers."""
        chart = self.compute(run)
        return self.draw_chart(chart), chart.summary()

    def draw_chart(self, chart: StabilityChart, figure=None):
        """Stable/unstable regions, the zero contour and the operating path."""
        fig = figure_or_new(figure, (9, 6))
        ax = fig.subplots()
        V, L = np.meshgrid(chart.speeds_mps, chart.lengths_m)
        finite = np.isfinite(chart.max_real_1_s)
        # Fill by the largest real part itself so the regions meet exactly at the drawn zero contour.
        real = np.where(finite, chart.max_real_1_s, np.nan)
        span = float(np.nanmax(np.abs(real))) + 1.0 if finite.any() else 1.0
        ax.contourf(V, L, real, levels=[-span, 0.0, span], colors=[STABLE_COLOR, UNSTABLE_COLOR])
        if np.any(chart.stable & finite) and np.any(~chart.stable & finite):
            with warnings.catch_warnings():
                warnings.simplefilter("ignore", UserWarning)
                ax.contour(V, L, real, levels=[0.0], colors="k", linewidths=1.2)
        ax.plot(
            chart.path_speed_mps,
            np.full(chart.path_speed_mps.size, chart.caster_length_m),
            "-",
            color="0.3",
            lw=1,
        )
        ok = chart.points_stable
        ax.plot(
            chart.points_speed_mps[ok],
            np.full(ok.sum(), chart.caster_length_m),
            "o",
            color="tab:green",
            mec="k",
        )
        ax.plot(
            chart.points_speed_mps[~ok],
            np.full((~ok).sum(), chart.caster_length_m),
            "o",
            color="tab:red",
            mec="k",
        )
        ax.plot(chart.path_speed_mps[:1], [chart.caster_length_m], "k>", ms=9)
        ax.plot(chart.path_speed_mps[-1:], [chart.caster_length_m], "ks", ms=7)
        handles = [
            Patch(color=STABLE_COLOR, label="stable"),
            Patch(color=UNSTABLE_COLOR, label="unstable"),
            ax.plot([], [], "k-", label="stability boundary (max Re = 0)")[0],
            ax.plot([], [], "o", color="tab:green", mec="k", label="run point, stable")[0],
            ax.plot([], [], "o", color="tab:red", mec="k", label="run point, unstable")[0],
            ax.plot([], [], "k>", label="start")[0],
            ax.plot([], [], "ks", label="end")[0],
        ]
        ax.legend(handles=handles, loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize=8)
        ax.set_xlabel("towing speed [m/s]")
        ax.set_ylabel("caster length [m]")
        pset = f" / {chart.parameter_set}" if chart.parameter_set else ""
        fig.suptitle(f"{self.title}: {chart.model}{pset} (no damper)")
        return fig
