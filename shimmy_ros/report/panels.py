"""Report panels: one PNG figure each, drawn from :class:`~shimmy_ros.report.run_data.RunData`.

A panel is a small object with a ``name``, a ``file_name``, :meth:`Panel.skip_reason` (None when the
run has the data it needs; :meth:`Panel.wanted` is its boolean form) and :meth:`Panel.draw`, which
returns a :class:`matplotlib.figure.Figure` (a new one, or the figure/subfigure it is given, so
panels can also be composed onto one page). :meth:`Panel.render` returns the figure and the numbers
the panel computed for the summary (empty for most). Figures are built without pyplot (no global
state); saving them to PNG uses the Agg renderer. To add a panel, subclass :class:`Panel` and add
an instance to :data:`DEFAULT_PANELS` (or pass your own tuple to ``build_report``).
"""

from __future__ import annotations

import math
import time
import warnings
from dataclasses import dataclass
from typing import Any, ClassVar

import numpy as np
from matplotlib.figure import Figure, SubFigure
from matplotlib.patches import Patch
from scipy.ndimage import maximum_filter1d, minimum_filter1d
from scipy.signal import spectrogram

from shimmy_ros.analysis.oscillation import dominant_frequency
from shimmy_ros.models import ParameterError, create_model
from shimmy_ros.report.run_data import DIAGNOSTIC_LEVEL_NAMES, CasterState, RunData

STABLE_COLOR = "#cfe8cf"
UNSTABLE_COLOR = "#f4c7c3"


def _figure(figure: Figure | SubFigure | None, size: tuple[float, float]) -> Figure | SubFigure:
    return Figure(figsize=size, layout="constrained") if figure is None else figure


class Panel:
    """Base class of report panels; subclasses set ``name``/``file_name``/``title`` and draw."""

    name: ClassVar[str] = ""
    file_name: ClassVar[str] = ""
    title: ClassVar[str] = ""

    def skip_reason(self, run: RunData) -> str | None:
        """Return why this panel cannot be drawn for ``run`` (None if it can)."""
        return None

    def wanted(self, run: RunData) -> bool:
        """Return True if ``run`` has the data this panel needs."""
        return self.skip_reason(run) is None

    def draw(self, run: RunData, figure: Figure | SubFigure | None = None) -> Figure | SubFigure:
        """Draw the panel into ``figure`` (a new Figure if None) and return it."""
        raise NotImplementedError

    def render(self, run: RunData) -> tuple[Figure | SubFigure, dict[str, Any]]:
        """Return the drawn figure and the numbers computed on the way (for the summary)."""
        return self.draw(run), {}

    def __repr__(self) -> str:
        """Return the class and panel name."""
        return f"{type(self).__name__}({self.name!r})"


def _mark_kicks(run: RunData, axes, label_axis=None) -> None:
    if run.kicks is None:
        return
    for i, (t, kick) in enumerate(zip(run.kicks.t_s, run.kicks.value, strict=True)):
        for ax in axes:
            ax.axvline(
                t, color="tab:purple", lw=0.8, ls="--", label="kick" if (i == 0 and ax is axes[0]) else None
            )
        if label_axis is not None:
            label_axis.annotate(
                f"{kick:+g} rad/s",
                (t, 1.0),
                xycoords=("data", "axes fraction"),
                xytext=(2, -2),
                textcoords="offset points",
                va="top",
                fontsize=7,
                color="tab:purple",
            )


class CasterStatePanel(Panel):
    """Caster angle [rad] and rate [rad/s] over time, kicks marked."""

    name = "caster_state"
    file_name = "caster_state.png"
    title = "Caster angle and rate"

    def skip_reason(self, run: RunData) -> str | None:
        """Need the caster state."""
        return None if run.state is not None and len(run.state) else run.missing("state")

    def draw(self, run: RunData, figure=None):
        """Two stacked axes sharing time."""
        fig = _figure(figure, (10, 6))
        s = run.state
        ax1, ax2 = fig.subplots(2, 1, sharex=True)
        ax1.plot(s.t_s, s.angle_rad, lw=0.8, color="tab:blue")
        ax1.set_ylabel("caster angle [rad]")
        ax2.plot(s.t_s, s.rate_rad_s, lw=0.8, color="tab:orange")
        ax2.set_ylabel("caster rate [rad/s]")
        ax2.set_xlabel("time since bag start [s]")
        _mark_kicks(run, (ax1, ax2), label_axis=ax1)
        for ax in (ax1, ax2):
            ax.grid(True, alpha=0.3)
        if run.kicks is not None:
            ax1.legend(loc="lower right", fontsize=8)
        fig.suptitle(f"{self.title} ({run.roles['state']})")
        return fig


@dataclass(frozen=True)
class RunningOscillation:
    """Spectrogram and running dominant frequency / amplitude of the caster angle (simulated time)."""

    fs_hz: float
    window_s: float  # spectrogram segment length
    freqs_hz: np.ndarray
    seg_t_s: np.ndarray
    power_rad2_hz: np.ndarray  # (freqs, segments) power spectral density
    dominant_hz: np.ndarray  # per segment, NaN where the angle is quiet
    amp_t_s: np.ndarray
    amplitude_rad: np.ndarray  # half peak-to-peak over a sliding window of amp_window_s
    amp_window_s: float


def running_oscillation(
    state: CasterState, window_periods: float = 3.0, amplitude_periods: float = 2.0
) -> RunningOscillation:
    """Return the caster angle's spectrogram with running dominant frequency and amplitude.

    The angle is resampled onto a uniform grid of its median sampling interval (simulated time).
    With T the period of the run's overall dominant frequency (an eighth of the run if it never
    oscillates), spectrogram segments span ``window_periods`` T but at most a sixth of the run (and at
    least 1.5 T); the running amplitude at t is half the peak-to-peak value over the trailing window
    (t - ``amplitude_periods`` T, t], so it rises at a kick, not before it.
    """
    ok = np.isfinite(state.angle_rad) & np.isfinite(state.sim_t_s)
    t, y = state.sim_t_s[ok], state.angle_rad[ok]
    if t.size < 32 or not t[-1] > t[0]:
        raise ValueError(f"need at least 32 finite caster angle samples over a positive time, got {t.size}")
    dt = float(np.median(np.diff(t)))
    fs = 1.0 / dt
    n = int(math.floor((t[-1] - t[0]) * fs)) + 1
    tu = t[0] + np.arange(n) * dt
    yu = np.interp(tu, t, y)
    f0 = dominant_frequency(tu, yu, tail_fraction=1.0)
    duration = tu[-1] - tu[0]
    period = 1.0 / f0 if f0 > 0 else duration / 8.0
    segment_s = min(window_periods * period, max(duration / 6.0, 1.5 * period))
    nperseg = int(np.clip(round(segment_s * fs), 16, max(16, n // 2)))
    nfft = 1 << int(math.ceil(math.log2(4 * nperseg)))
    freqs, seg_t, power = spectrogram(
        yu, fs=fs, nperseg=nperseg, noverlap=(3 * nperseg) // 4, nfft=nfft, detrend="constant"
    )
    k = 1 + np.argmax(power[1:], axis=0)  # skip the DC bin
    cols = np.arange(power.shape[1])
    peak = power[k, cols]
    # Parabolic interpolation of the log power around the peak bin refines the bin spacing.
    log_p = np.log(np.maximum(power, 1e-300))
    inner = (k > 0) & (k < power.shape[0] - 1)
    kk = np.clip(k, 1, power.shape[0] - 2)
    a, b, c = log_p[kk - 1, cols], log_p[kk, cols], log_p[kk + 1, cols]
    denom = a - 2 * b + c
    delta = np.where(inner & (denom < 0), 0.5 * (a - c) / np.where(denom < 0, denom, -1.0), 0.0)
    dominant = freqs[k] + np.clip(delta, -0.5, 0.5) * (freqs[1] - freqs[0])
    quiet = peak < 1e-6 * peak.max() if peak.size and peak.max() > 0 else np.ones_like(peak, bool)
    dominant = np.where(quiet, np.nan, dominant)
    w = max(3, int(round(amplitude_periods * period * fs)))
    trailing = (w - 1) // 2  # scipy's origin that puts the window at samples i - w + 1 .. i
    amplitude = 0.5 * (
        maximum_filter1d(yu, w, mode="nearest", origin=trailing)
        - minimum_filter1d(yu, w, mode="nearest", origin=trailing)
    )
    return RunningOscillation(
        fs_hz=fs,
        window_s=nperseg / fs,
        freqs_hz=freqs,
        seg_t_s=tu[0] + seg_t,
        power_rad2_hz=power,
        dominant_hz=dominant,
        amp_t_s=tu,
        amplitude_rad=amplitude,
        amp_window_s=w / fs,
    )


class SpectrogramPanel(Panel):
    """Spectrogram of the caster angle, running dominant frequency [Hz] and amplitude [rad]."""

    name = "caster_spectrogram"
    file_name = "caster_spectrogram.png"
    title = "Caster angle spectrum"

    def skip_reason(self, run: RunData) -> str | None:
        """Need enough caster angle samples for a spectrum."""
        if run.state is None:
            return run.missing("state")
        if np.count_nonzero(np.isfinite(run.state.angle_rad)) < 32:
            return f"only {len(run.state)} caster states (need 32 for a spectrum)"
        return None

    def draw(self, run: RunData, figure=None):
        """Spectrogram, running frequency and running amplitude on three axes."""
        return self.render_into(run, figure)[0]

    def render(self, run: RunData):
        """Return the figure and the running-analysis settings."""
        return self.render_into(run, None)

    def render_into(self, run: RunData, figure):
        """Draw into ``figure``; return it and the summary numbers."""
        osc = running_oscillation(run.state)
        fig = _figure(figure, (10, 8))
        ax1, ax2, ax3 = fig.subplots(3, 1, sharex=True, height_ratios=(2, 1, 1))
        db = 10 * np.log10(np.maximum(osc.power_rad2_hz, 1e-300))
        top = float(db.max())
        mesh = ax1.pcolormesh(
            osc.seg_t_s, osc.freqs_hz, db, shading="nearest", vmin=top - 60, vmax=top, cmap="viridis"
        )
        fig.colorbar(mesh, ax=ax1, label="PSD [dB rad²/Hz]")
        finite = osc.dominant_hz[np.isfinite(osc.dominant_hz)]
        f_top = max(4.0 * float(np.median(finite)), 2.0) if finite.size else 5.0
        ax1.set_ylim(0, min(osc.fs_hz / 2, f_top))
        ax1.set_ylabel("frequency [Hz]")
        ax1.set_title(f"segments of {osc.window_s:.3g} s", fontsize=9)
        ax2.plot(osc.seg_t_s, osc.dominant_hz, ".-", ms=3, lw=0.8, color="tab:red")
        ax2.set_ylabel("dominant freq. [Hz]")
        ax3.plot(osc.amp_t_s, osc.amplitude_rad, lw=0.8, color="tab:blue")
        ax3.set_ylabel("amplitude [rad]")
        ax3.set_xlabel("time since bag start [s] (simulated time from the first state)")
        ax3.set_title(f"half peak-to-peak over the trailing {osc.amp_window_s:.3g} s", fontsize=9)
        _mark_kicks(run, (ax2, ax3))
        for ax in (ax2, ax3):
            ax.grid(True, alpha=0.3)
        fig.suptitle(self.title)
        values = {
            "segment_s": osc.window_s,
            "amplitude_window_s": osc.amp_window_s,
            "sample_rate_hz": osc.fs_hz,
            "final_running_frequency_hz": float(finite[-1]) if finite.size else None,
        }
        return fig, values


class TyreWrenchPanel(Panel):
    """Non-zero tyre force [N] and moment [N m] fields over time."""

    name = "tyre_wrench"
    file_name = "tyre_wrench.png"
    title = "Tyre force and moment"

    def skip_reason(self, run: RunData) -> str | None:
        """Need a tyre wrench with a non-zero field."""
        w = run.tyre_wrench
        if w is None:
            return run.missing("tyre_wrench")
        if not w.nonzero_fields():
            return f"every field of {run.roles['tyre_wrench']} is zero"
        return None

    def draw(self, run: RunData, figure=None):
        """One axis for the forces, one for the moments (if non-zero)."""
        w = run.tyre_wrench
        fields = w.nonzero_fields()
        groups = [
            (kind, unit, [f for f in fields if f.startswith(kind)])
            for kind, unit in (("force", "N"), ("torque", "N m"))
        ]
        groups = [g for g in groups if g[2]]
        fig = _figure(figure, (10, 3 + 2.5 * len(groups)))
        axes = np.atleast_1d(fig.subplots(len(groups), 1, sharex=True))
        for ax, (kind, unit, names) in zip(axes, groups, strict=True):
            for f in names:
                ax.plot(w.t_s, w.field(f), lw=0.8, label=f)
            ax.set_ylabel(f"{'force' if kind == 'force' else 'moment'} [{unit}]")
            ax.legend(loc="upper right", fontsize=8)
            ax.grid(True, alpha=0.3)
        axes[-1].set_xlabel("time since bag start [s]")
        _mark_kicks(run, tuple(axes))
        fig.suptitle(f"{self.title} ({run.roles['tyre_wrench']})")
        return fig


class DamperPanel(Panel):
    """Damper torque command [N m] and the torque the simulation applied (state effort)."""

    name = "damper_torque"
    file_name = "damper_torque.png"
    title = "Damper yaw torque"

    def skip_reason(self, run: RunData) -> str | None:
        """Need damper commands."""
        return None if run.damper_command is not None else run.missing("damper_command")

    def draw(self, run: RunData, figure=None):
        """Command as steps, applied effort as a line."""
        fig = _figure(figure, (10, 4))
        ax = fig.subplots()
        cmd = run.damper_command
        ax.step(cmd.t_s, cmd.torque_nm[:, 2], where="post", lw=1.0, label="command (torque.z)")
        if run.state is not None and np.any(np.isfinite(run.state.effort_nm)):
            ax.plot(run.state.t_s, run.state.effort_nm, lw=0.8, alpha=0.8, label="applied (caster effort)")
        ax.set_ylabel("yaw torque [N m]")
        ax.set_xlabel("time since bag start [s]")
        ax.grid(True, alpha=0.3)
        ax.legend(loc="upper right", fontsize=8)
        fig.suptitle(f"{self.title} ({run.roles['damper_command']})")
        return fig


class DiagnosticsPanel(Panel):
    """Diagnostic level of every status name over time (0 OK .. 3 STALE)."""

    name = "diagnostics"
    file_name = "diagnostics.png"
    title = "Diagnostic levels"

    def skip_reason(self, run: RunData) -> str | None:
        """Need at least one diagnostic status."""
        return None if run.diagnostics else run.missing("diagnostics")

    def draw(self, run: RunData, figure=None):
        """One step line per status name, slightly offset so overlapping lines stay visible."""
        names = list(run.diagnostics)
        fig = _figure(figure, (10, 3.5 + 0.25 * len(names)))
        ax = fig.subplots()
        spread = min(0.08, 0.4 / max(1, len(names)))
        end = run.duration_s
        for i, name in enumerate(names):
            d = run.diagnostics[name]
            offset = (i - (len(names) - 1) / 2) * spread
            # Hold the last level one reporting period, not to the bag's end: a status that stopped
            # reporting must not look current.
            period = float(np.median(np.diff(d.t_s))) if len(d) > 1 else 1.0
            t = np.append(d.t_s, min(d.t_s[-1] + period, max(end, d.t_s[-1])))
            level = np.append(d.level, d.level[-1])
            ax.step(t, level + offset, where="post", lw=1.2, label=name)
        ax.set_yticks(
            range(len(DIAGNOSTIC_LEVEL_NAMES)), [f"{i} {n}" for i, n in enumerate(DIAGNOSTIC_LEVEL_NAMES)]
        )
        ax.set_ylim(-0.5, len(DIAGNOSTIC_LEVEL_NAMES) - 0.5)
        ax.set_xlabel("time since bag start [s]")
        ax.grid(True, axis="x", alpha=0.3)
        ax.legend(loc="upper center", bbox_to_anchor=(0.5, -0.18), fontsize=7, ncol=2, frameon=False)
        fig.suptitle(self.title)
        return fig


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


def _max_real(model, speeds: np.ndarray, lengths: np.ndarray) -> np.ndarray:
    """Largest real part of the roots at each (speed, length) pair (same shapes), NaN if none."""
    try:
        roots = np.asarray(
            model.with_params(towing_speed=speeds, caster_length=lengths).characteristic_roots()
        )
    except ParameterError:  # models whose roots need a single parameter point
        roots = None
    if roots is None or roots.shape[:-1] != np.shape(speeds):
        flat = [
            np.asarray(model.with_params(towing_speed=v, caster_length=l).characteristic_roots())
            for v, l in zip(np.ravel(speeds), np.ravel(lengths), strict=True)
        ]
        width = max(r.size for r in flat)
        roots = np.full((len(flat), width), np.nan, dtype=complex)
        for i, r in enumerate(flat):
            roots[i, : r.size] = r
        roots = roots.reshape(np.shape(speeds) + (width,))
    real = np.where(np.isnan(roots.real), -np.inf, roots.real).max(axis=-1)
    return np.where(np.isinf(real), np.nan, real)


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
            t, v = np.array([0.0, run.duration_s]), np.array([v0, v0])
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
        grid = _max_real(model, V, L)
        idx = np.unique(
            np.linspace(0, path_v.size - 1, min(self.max_points, path_v.size)).round().astype(int)
        )
        points = _max_real(model, path_v[idx], np.full(idx.size, length))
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
        fig = _figure(figure, (9, 6))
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


DEFAULT_PANELS: tuple[Panel, ...] = (
    CasterStatePanel(),
    SpectrogramPanel(),
    TyreWrenchPanel(),
    DamperPanel(),
    DiagnosticsPanel(),
    StabilityChartPanel(),
)
