"""Build the report of a recorded run: one PNG per panel, ``summary.md`` and ``summary.json``.

:func:`build_report` decodes the bag (:func:`~shimmy_ros.report.run_data.load_run_data`), computes
the summary numbers, then loops over the panels: a panel whose data is missing is skipped with its
reason, a panel that raises is listed as failed with the error (the other panels are still drawn).
Caster oscillation numbers are over the last :data:`TAIL_FRACTION` of the state samples, with
:func:`~shimmy_ros.analysis.oscillation.steady_amplitude` and
:func:`~shimmy_ros.analysis.oscillation.dominant_frequency` (on simulated time).
"""

from __future__ import annotations

import json
import os
import traceback
from collections.abc import Sequence
from dataclasses import dataclass, field
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

import numpy as np

from shimmy_ros.analysis.oscillation import dominant_frequency, steady_amplitude
from shimmy_ros.bag.reader import Bag
from shimmy_ros.report.panels import DEFAULT_PANELS, Panel
from shimmy_ros.report.run_data import RunData, level_name, load_run_data
from shimmy_ros.scenario import Scenario, phase_summary

TAIL_FRACTION = 0.25
SUMMARY_MD = "summary.md"
SUMMARY_JSON = "summary.json"
DPI = 100


@dataclass
class ReportResult:
    """What :func:`build_report` wrote and computed."""

    out_dir: Path
    summary_md: Path
    summary_json: Path
    summary: dict[str, Any]
    figures: dict[str, Path] = field(default_factory=dict)  # panel name -> PNG
    skipped: dict[str, str] = field(default_factory=dict)  # panel name -> reason
    failed: dict[str, str] = field(default_factory=dict)  # panel name -> error

    @property
    def paths(self) -> list[Path]:
        """Every file written: the figures, then summary.md and summary.json."""
        return [*self.figures.values(), self.summary_md, self.summary_json]


def _utc(ns: int | None) -> str | None:
    if ns is None:
        return None
    return datetime.fromtimestamp(ns * 1e-9, tz=UTC).isoformat(timespec="milliseconds")


def _num(x: Any) -> Any:
    """JSON-friendly float: None for NaN/inf."""
    if x is None:
        return None
    x = float(x)
    return x if np.isfinite(x) else None


def _phases(run: RunData) -> list[dict]:
    """Per phase of the run's scenario: caster angle, the monitor's levels and the damper's modes.

    Empty without a scenario or caster states. On the scenario's clock every series is on the phases'
    time already; without it phase times are simulated seconds since the first caster state (within
    one publishing period) and the monitor's verdicts and the damper's diagnostic reports are placed
    on them through the states' receive times.
    """
    data = run.run_config.get("scenario")
    s, m = run.state, run.monitor
    if not data or s is None or len(s) < 2:
        return []
    scenario = Scenario.from_dict(data)
    if run.scenario_clock:
        sim_t = s.sim_t_s

        def place(t: np.ndarray) -> np.ndarray:
            return t
    else:
        sim_t = s.sim_t_s - s.sim_t_s[0]

        def place(t: np.ndarray) -> np.ndarray:
            return np.interp(t, s.t_s, sim_t)

    monitor = None
    if m is not None and len(m) and "level" in m.columns:
        monitor = (place(m.t_s), m.columns["level"])
    modes = run.damper_modes()
    damper = (place(modes.t_s), modes.mode) if modes is not None else None
    return phase_summary(scenario, sim_t, s.angle_rad, monitor=monitor, damper=damper)


def summarize(run: RunData) -> dict[str, Any]:
    """Return the summary numbers of ``run`` (without the panel list)."""
    cfg = run.run_config
    params = cfg.get("parameters") or {}
    start_speed, start_speed_source = run.start_towing_speed()
    summary: dict[str, Any] = {
        "run": {
            "scenario_name": cfg.get("scenario_name"),
            "model": cfg.get("model"),
            "parameter_set": cfg.get("parameter_set"),
            "package_version": cfg.get("package_version"),
            "towing_speed_mps": _num(start_speed),  # at the start of the run
            "towing_speed_source": start_speed_source or None,
            "caster_length_m": _num(params.get("caster_length")),
        },
        "bag": {
            "directory": str(run.bag_dir),
            "start_utc": _utc(run.start_ns),
            "end_utc": _utc(run.end_ns),
            "start_ns": run.start_ns,
            "end_ns": run.end_ns,
            "duration_s": run.duration_s,
            "message_count": sum(run.topic_counts.values()),
        },
        # t = 0 of every time here: the sim's time 0 (clock_origin_ns), else the bag's first message
        "time_origin": {
            "ns": run.time_origin_ns,
            "source": "clock_origin_ns" if run.scenario_clock else "first_message",
        },
        "topics": {
            name: {
                "type": run.topic_types.get(name, ""),
                "count": run.topic_counts[name],
                "rate_hz": _num(run.topic_rate_hz(name)),
            }
            for name in sorted(run.topic_counts)
        },
        "topic_roles": dict(run.roles),
        "caster": None,
        "towing_speed_mps": None,
        "kicks": [],
        "diagnostics": {},
    }
    s = run.state
    if s is not None and len(s):
        ok = np.isfinite(s.angle_rad)
        t, angle = s.sim_t_s[ok], s.angle_rad[ok]
        summary["caster"] = {
            "samples": int(len(s)),
            "peak_abs_angle_rad": _num(np.max(np.abs(angle))) if angle.size else None,
            "peak_abs_rate_rad_s": _num(np.nanmax(np.abs(s.rate_rad_s)))
            if np.any(np.isfinite(s.rate_rad_s))
            else None,
            "tail_fraction": TAIL_FRACTION,
            "final_amplitude_rad": _num(steady_amplitude(angle, TAIL_FRACTION)),
            "dominant_frequency_hz": _num(dominant_frequency(t, angle, tail_fraction=TAIL_FRACTION)),
        }
    if run.towing_speed is not None and len(run.towing_speed):
        v = run.towing_speed.value
        summary["towing_speed_mps"] = {"min": _num(v.min()), "max": _num(v.max()), "last": _num(v[-1])}
    if run.kicks is not None:
        summary["kicks"] = [
            {"t_s": float(t), "kick_rad_s": float(k)}
            for t, k in zip(run.kicks.t_s, run.kicks.value, strict=True)
        ]
    summary["phases"] = _phases(run)
    modes = run.damper_modes()
    summary["damper_modes"] = (
        None
        if modes is None
        else {
            "status": modes.status,
            "reports": len(modes),
            "transitions": [{"t_s": t, "mode": mode} for t, mode in modes.transitions()],
        }
    )
    for name, d in run.diagnostics.items():
        top = int(d.level.max())
        first = int(np.argmax(d.level == top))
        summary["diagnostics"][name] = {
            "reports": len(d),
            "max_level": top,
            "max_level_name": level_name(top),
            "first_max_t_s": float(d.t_s[first]),
            "first_max_message": d.messages[first],
            "last_level": int(d.level[-1]),
        }
    return summary


def _fmt(x: Any, spec: str = ".4g") -> str:
    return "—" if x is None else format(x, spec) if isinstance(x, float) else str(x)


def summary_markdown(summary: dict[str, Any]) -> str:
    """Return the markdown text of ``summary``."""
    run, bag = summary["run"], summary["bag"]
    lines = [
        f"# Run report: {run['scenario_name'] or bag['directory']}",
        "",
        "## Run configuration",
        "",
        f"- scenario: {_fmt(run['scenario_name'])}",
        f"- model: {_fmt(run['model'])}, parameter set: {_fmt(run['parameter_set'])}",
        f"- towing speed at start: {_fmt(run['towing_speed_mps'])} m/s"
        + (f" ({run['towing_speed_source']})" if run.get("towing_speed_source") else "")
        + f", caster length: {_fmt(run['caster_length_m'])} m",
        f"- shimmy_ros version: {_fmt(run['package_version'])}",
        "",
        "## Bag",
        "",
        f"- directory: `{bag['directory']}`",
        f"- start: {_fmt(bag['start_utc'])}, end: {_fmt(bag['end_utc'])}, "
        f"duration: {bag['duration_s']:.3f} s",
        f"- messages: {bag['message_count']}",
        "- times from the sim's time 0 (the run configuration's clock_origin_ns), as in the scenario summary"
        if summary["time_origin"]["source"] == "clock_origin_ns"
        else "- times from the bag's first message: the bag has no clock origin",
        "",
        "| topic | type | messages | mean rate [Hz] |",
        "|---|---|---:|---:|",
    ]
    for name, t in summary["topics"].items():
        lines.append(f"| `{name}` | {t['type']} | {t['count']} | {_fmt(t['rate_hz'], '.2f')} |")
    lines += ["", "## Caster oscillation", ""]
    c = summary["caster"]
    if c is None:
        lines.append("No caster state in the bag.")
    else:
        tail = f"last {c['tail_fraction']:.0%} of the run"
        lines += [
            f"- peak |caster angle|: {_fmt(c['peak_abs_angle_rad'])} rad",
            f"- final amplitude ({tail}): {_fmt(c['final_amplitude_rad'])} rad",
            f"- dominant frequency ({tail}): {_fmt(c['dominant_frequency_hz'])} Hz",
        ]
    if summary["kicks"]:
        kicks = ", ".join(f"{k['kick_rad_s']:+g} rad/s at {k['t_s']:.3f} s" for k in summary["kicks"])
        lines.append(f"- kicks: {kicks}")
    if summary["towing_speed_mps"]:
        v = summary["towing_speed_mps"]
        lines.append(f"- towing speed: {_fmt(v['min'])} .. {_fmt(v['max'])} m/s (last {_fmt(v['last'])})")
    if summary.get("damper_modes"):
        d = summary["damper_modes"]
        steps = ", ".join(f"{e['mode']} from {e['t_s']:.3f} s" for e in d["transitions"])
        lines.append(f"- damper mode ({d['status']}): {steps}")
    if summary["phases"]:
        lines += [
            "",
            "## Phases of the scenario",
            "",
            "| from [s] | to [s] | peak angle [rad] | final amplitude [rad] | monitor: OK / WARN / ERROR [s] "
            "| at end | damper: time per mode [s] | at end |",
            "|---:|---:|---:|---:|---|---|---|---|",
        ]
        for ph in summary["phases"]:
            spent = ph.get("monitor_time_at_level_s")
            levels = " / ".join(f"{spent[k]:.2f}" for k in ("OK", "WARN", "ERROR")) if spent else "—"
            in_mode = ph.get("damper_time_in_mode_s")
            modes = ", ".join(f"{k} {v:.2f}" for k, v in in_mode.items()) if in_mode else "—"
            lines.append(
                f"| {ph['start_s']:.2f} | {ph['end_s']:.2f} | {ph['peak_abs_caster_angle_rad']:.3g} | "
                f"{ph['final_amplitude_rad']:.3g} | {levels} | {_fmt(ph.get('monitor_level_at_end'))} | "
                f"{modes} | {_fmt(ph.get('damper_mode_at_end'))} |"
            )
    lines += ["", "## Diagnostics", ""]
    if not summary["diagnostics"]:
        lines.append("No diagnostics in the bag.")
    else:
        lines += ["| status | reports | max level | first at max [s] | message |", "|---|---:|---|---:|---|"]
        for name, d in summary["diagnostics"].items():
            msg = d["first_max_message"].replace("|", "\\|")
            lines.append(
                f"| {name} | {d['reports']} | {d['max_level']} {d['max_level_name']} | "
                f"{d['first_max_t_s']:.3f} | {msg} |"
            )
    chart = summary.get("panel_values", {}).get("stability_chart")
    if chart:
        lines += ["", "## Linear stability at the operating points (model without damper)", ""]
        for p in chart["operating_points"]:
            verdict = "stable" if p["stable"] else "UNSTABLE"
            lines.append(
                f"- t = {p['t_s']:.3f} s: V = {p['towing_speed_mps']:.4g} m/s, "
                f"l = {p['caster_length_m']:.4g} m: max Re = {p['max_real_part_1_s']:+.4g} 1/s ({verdict})"
            )
    risk = summary.get("panel_values", {}).get("risk_map")
    if risk:
        lines += [
            "",
            f"## Risk map at the operating points (`{Path(risk['map_file']).name}`, kicks up to "
            f"{risk['kick_max_rad_s']:g} rad/s)",
            "",
            "| point | t [s] | towing speed [m/s] | caster length [m] | region | kick threshold [rad/s] "
            "| monitor |",
            "|---|---:|---:|---:|---|---:|---|",
        ]
        for p in risk["operating_points"]:
            what = f"kick {p['kick_rad_s']:+g} rad/s" if p["what"] == "kick" else p["what"]
            threshold = _fmt(p["kick_threshold_rad_s"], ".3g")
            lines.append(
                f"| {what} | {p['t_s']:.3f} | {p['towing_speed_mps']:.4g} | {p['caster_length_m']:.4g} | "
                f"{_fmt(p['region'])} | {threshold} | {_fmt(p['monitor_level'])} |"
            )
    panels = summary["panels"]
    lines += ["", "## Figures", ""]
    lines += [f"- [{name}]({file})" for name, file in panels["figures"].items()] or ["None."]
    if panels["skipped"]:
        lines += ["", "Skipped panels:", ""]
        lines += [f"- {name}: {reason}" for name, reason in panels["skipped"].items()]
    if panels["failed"]:
        lines += ["", "Failed panels:", ""]
        lines += [f"- {name}: {error}" for name, error in panels["failed"].items()]
    return "\n".join(lines) + "\n"


def build_report(
    bag_dir: Bag | str | os.PathLike[str],
    out_dir: str | os.PathLike[str],
    panels: Sequence[Panel] = DEFAULT_PANELS,
    dpi: int = DPI,
    namespace: str = "",
) -> ReportResult:
    """Write the report of the bag in ``bag_dir`` (a directory or an opened Bag) into ``out_dir``.

    ``namespace`` reports one wheel group of a bag of several (:func:`load_run_data`).

    ``out_dir`` is created. A missing or unfinished bag raises :class:`~shimmy_ros.bag.writer.BagError`.
    """
    run = load_run_data(bag_dir, namespace)
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    summary = summarize(run)
    result = ReportResult(out, out / SUMMARY_MD, out / SUMMARY_JSON, summary)
    values: dict[str, Any] = {}
    for panel in panels:
        reason = panel.skip_reason(run)
        if reason is not None:
            result.skipped[panel.name] = reason
            continue
        try:
            fig, numbers = panel.render(run)
            path = out / panel.file_name
            fig.savefig(path, dpi=dpi)
        except Exception as exc:  # one broken panel must not cost the rest of the report
            last = traceback.extract_tb(exc.__traceback__)[-1]
            where = f"{Path(last.filename).name}:{last.lineno}"
            result.failed[panel.name] = f"{type(exc).__name__}: {exc} ({where})"
            continue
        result.figures[panel.name] = path
        if numbers:
            values[panel.name] = numbers
    summary["panel_values"] = values
    summary["panels"] = {
        "figures": {name: p.name for name, p in result.figures.items()},
        "skipped": dict(result.skipped),
        "failed": dict(result.failed),
    }
    result.summary_md.write_text(summary_markdown(summary))
    result.summary_json.write_text(json.dumps(summary, indent=2) + "\n")
    return result
