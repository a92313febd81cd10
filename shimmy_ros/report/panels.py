"""Report panels: one PNG figure each, drawn from :class:`~shimmy_ros.report.run_data.RunData`.

The time-series panels (caster state, spectrogram with running frequency and amplitude, tyre
wrench, damper torque, diagnostic levels, the monitor's estimates with the damper's mode) live here,
the stability chart in :mod:`shimmy_ros.report.stability_chart`, the risk map in
:mod:`shimmy_ros.report.risk_map_panel`, the :class:`Panel` interface in
:mod:`shimmy_ros.report.panel_base`. No model equations: the panels plot recorded series. To add a
panel, subclass :class:`Panel` and add an instance to :data:`DEFAULT_PANELS` (or pass your own
tuple to ``build_report``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.ndimage import maximum_filter1d, minimum_filter1d
from scipy.signal import spectrogram

from shimmy_ros.analysis.oscillation import dominant_frequency
from shimmy_ros.report.panel_base import Panel, figure_or_new, mark_kicks
from shimmy_ros.report.risk_map_panel import RiskMapPanel
from shimmy_ros.report.run_data import DIAGNOSTIC_LEVEL_NAMES, CasterState, RunData
from shimmy_ros.report.stability_chart import (
    STABLE_COLOR,
    UNSTABLE_COLOR,
    StabilityChart,
    StabilityChartPanel,
)
from shimmy_ros.scenario import phase_modes

__all__ = [
    "DEFAULT_PANELS",
    "STABLE_COLOR",
    "UNSTABLE_COLOR",
    "CasterStatePanel",
    "DamperPanel",
    "DiagnosticsPanel",
    "MonitorPanel",
    "Panel",
    "RiskMapPanel",
    "RunningOscillation",
    "SpectrogramPanel",
    "StabilityChart",
    "StabilityChartPanel",
    "TyreWrenchPanel",
    "running_oscillation",
]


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
        fig = figure_or_new(figure, (10, 6))
        s = run.state
        ax1, ax2 = fig.subplots(2, 1, sharex=True)
        ax1.plot(s.t_s, s.angle_rad, lw=0.8, color="tab:blue")
        ax1.set_ylabel("caster angle [rad]")
        ax2.plot(s.t_s, s.rate_rad_s, lw=0.8, color="tab:orange")
        ax2.set_ylabel("caster rate [rad/s]")
        ax2.set_xlabel(run.time_label)
        mark_kicks(run, (ax1, ax2), label_axis=ax1)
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
        fig = figure_or_new(figure, (10, 8))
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
        ax3.set_xlabel(
            run.time_label
            if run.scenario_clock
            else f"{run.time_label} (simulated time from the first state)"
        )
        ax3.set_title(f"half peak-to-peak over the trailing {osc.amp_window_s:.3g} s", fontsize=9)
        mark_kicks(run, (ax2, ax3))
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
        fig = figure_or_new(figure, (10, 3 + 2.5 * len(groups)))
        axes = np.atleast_1d(fig.subplots(len(groups), 1, sharex=True))
        for ax, (kind, unit, names) in zip(axes, groups, strict=True):
            for f in names:
                ax.plot(w.t_s, w.field(f), lw=0.8, label=f)
            ax.set_ylabel(f"{'force' if kind == 'force' else 'moment'} [{unit}]")
            ax.legend(loc="upper right", fontsize=8)
            ax.grid(True, alpha=0.3)
        axes[-1].set_xlabel(run.time_label)
        mark_kicks(run, tuple(axes))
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
        fig = figure_or_new(figure, (10, 4))
        ax = fig.subplots()
        cmd = run.damper_command
        ax.step(cmd.t_s, cmd.torque_nm[:, 2], where="post", lw=1.0, label="command (torque.z)")
        if run.state is not None and np.any(np.isfinite(run.state.effort_nm)):
            ax.plot(run.state.t_s, run.state.effort_nm, lw=0.8, alpha=0.8, label="applied (caster effort)")
        ax.set_ylabel("yaw torque [N m]")
        ax.set_xlabel(run.time_label)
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
        fig = figure_or_new(figure, (10, 3.5 + 0.25 * len(names)))
        ax = fig.subplots()
        spread = min(0.08, 0.4 / max(1, len(names)))
        end = run.end_s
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
        ax.set_xlabel(run.time_label)
        ax.grid(True, axis="x", alpha=0.3)
        ax.legend(loc="upper center", bbox_to_anchor=(0.5, -0.18), fontsize=7, ncol=2, frameon=False)
        fig.suptitle(self.title)
        return fig


# The damper's modes bottom-up on the mode axis in the order auto escalates; unknown ones above, sorted.
DAMPER_MODE_ORDER = ("off", "passive", "floor", "scheduled", "active")


class MonitorPanel(Panel):
    """The monitor's amplitude, frequency and level, and the damper's mode, under the caster angle.

    The level comes from ``monitor/estimate``, the damper's mode (``effective_mode``, else ``mode``)
    from its diagnostic status; the mode row is left out without damper diagnostics.
    """

    name = "monitor"
    file_name = "monitor.png"
    title = "Shimmy monitor"

    def skip_reason(self, run: RunData) -> str | None:
        """Need the monitor's estimates and the caster state."""
        if run.monitor is None:
            return run.missing("monitor_estimate")
        return None if run.state is not None and len(run.state) else run.missing("state")

    def render(self, run: RunData):
        """Draw, and return the time [s] the monitor spent at each level and the damper in each mode."""
        m = run.monitor
        level = m.columns["level"]
        dt = np.diff(np.append(m.t_s, m.t_s[-1]))
        spent = {n: float(dt[level == i].sum()) for i, n in enumerate(DIAGNOSTIC_LEVEL_NAMES[:3])}
        values = {"monitor_time_at_level_s": spent}
        modes = run.damper_modes()
        if modes is not None:
            # each report's mode holds until the next, the last one to the end of the bag
            held = phase_modes(
                [float(modes.t_s[0]), max(run.end_s, float(modes.t_s[-1]))], modes.t_s, modes.mode
            )
            values["damper_time_in_mode_s"] = held[0]["damper_time_in_mode_s"]
        return self.draw(run), values

    @staticmethod
    def mode_axis(modes: tuple[str, ...]) -> list[str]:
        """Return the damper modes of the mode row, bottom-up: the known order, then the others."""
        return [m for m in DAMPER_MODE_ORDER if m in modes] + sorted(set(modes) - set(DAMPER_MODE_ORDER))

    def draw(self, run: RunData, figure=None):
        """Caster angle with the estimated amplitude envelope, the frequency, the level, the damper mode."""
        s, m = run.state, run.monitor
        modes = run.damper_modes()
        fig = figure_or_new(figure, (10, 8 if modes is not None else 7))
        rows = (3, 2, 1, 1) if modes is not None else (3, 2, 1)
        axes = fig.subplots(len(rows), 1, sharex=True, height_ratios=rows)
        ax1, ax2, ax3 = axes[:3]
        ax1.plot(s.t_s, s.angle_rad, lw=0.6, color="tab:blue", label="caster angle")
        amplitude = m.columns["amplitude_rad"]
        ax1.plot(m.t_s, amplitude, lw=1.2, color="tab:red", label="monitor amplitude (half peak-to-peak)")
        ax1.plot(m.t_s, -amplitude, lw=1.2, color="tab:red")
        ax1.set_ylabel("caster angle [rad]")
        ax1.legend(loc="lower right", fontsize=8)
        mark_kicks(run, (ax1, ax2, ax3))
        ax2.plot(m.t_s, m.columns["frequency_hz"], lw=1.0, color="tab:green")
        ax2.set_ylabel("frequency [Hz]")
        ax3.step(m.t_s, m.columns["level"], where="post", lw=1.2, color="black", gid="monitor_level")
        ax3.set_yticks(range(3), list(DIAGNOSTIC_LEVEL_NAMES[:3]))
        ax3.set_ylim(-0.5, 2.5)
        ax3.set_ylabel("monitor level")
        if modes is not None:
            ax4 = axes[3]
            names = self.mode_axis(modes.mode)
            index = np.array([names.index(mode) for mode in modes.mode], dtype=float)
            # Hold the last mode one reporting period, as the diagnostics panel does.
            period = float(np.median(np.diff(modes.t_s))) if len(modes) > 1 else 1.0
            end = min(modes.t_s[-1] + period, max(run.end_s, modes.t_s[-1]))
            ax4.step(
                np.append(modes.t_s, end),
                np.append(index, index[-1]),
                where="post",
                lw=1.2,
                color="tab:brown",
                gid="damper_mode",
            )
            ax4.set_yticks(range(len(names)), names)
            ax4.set_ylim(-0.5, len(names) - 0.5)
            ax4.set_ylabel("damper mode")
            mark_kicks(run, (ax4,))
        axes[-1].set_xlabel(run.time_label)
        for ax in axes:
            ax.grid(True, alpha=0.3)
        fig.suptitle(f"{self.title} ({run.roles['monitor_estimate']})")
        return fig


DEFAULT_PANELS: tuple[Panel, ...] = (
    CasterStatePanel(),
    SpectrogramPanel(),
    TyreWrenchPanel(),
    DamperPanel(),
    DiagnosticsPanel(),
    MonitorPanel(),
    RiskMapPanel(),
    StabilityChartPanel(),
)
