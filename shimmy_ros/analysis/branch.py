"""Branches of periodic orbits: one row per computed orbit, written as CSV or JSON that any tool reads.

Columns follow AUTO-07p's conventions where they exist (``point_type`` labels HB, LP, PD, TR, BP, EP;
DDE-BIFTOOL's count of unstable Floquet multipliers without the trivial one):

``param``
    value of the continued parameter (its name and unit are in the file's metadata)
``amplitude_<state>``
    half the peak-to-peak excursion of each public state over the orbit, in the state's unit
    (``amplitude_caster_angle`` [rad], ``amplitude_caster_rate`` [rad/s] for every caster model)
``period`` [s], ``frequency_hz`` [Hz]
``stable``
    true when every Floquet multiplier but the trivial one lies inside the unit circle
``unstable_multipliers``
    how many lie outside (trivial one excluded); ``max_multiplier`` is the largest modulus of the others
``point_type``
    empty for a regular point; HB (Hopf point, zero amplitude), LP (fold: two multipliers at 1),
    PD (period doubling: one at -1), TR (torus: a complex pair on the unit circle), BP (branch point),
    EP (end point: the range ended or the continuation stopped)

A CSV file starts with ``#`` comment lines holding the metadata as ``# key: value`` (JSON values); the
JSON file holds ``{"meta": {...}, "rows": [...]}``.
"""

from __future__ import annotations

import csv
import json
import math
import os
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from shimmy_ros.errors import ParameterError

__all__ = [
    "POINT_TYPES",
    "Branch",
    "OrbitPoint",
    "count_unstable",
    "plot_branches",
    "read_branch",
    "write_branch",
    "write_table",
]

POINT_TYPES = ("", "HB", "LP", "PD", "TR", "BP", "EP")


UNIT_CIRCLE_TOLERANCE = 1e-6  # |mu| within this of 1 counts as on the circle (discretisation error)


def count_unstable(multipliers: np.ndarray, trivial: bool = True) -> tuple[int, float]:
    """Return (number outside the unit circle, largest modulus) of Floquet multipliers.

    With ``trivial`` the multiplier nearest 1 (the autonomous system's phase shift) is left out first.
    Moduli up to 1 + ``UNIT_CIRCLE_TOLERANCE`` count as inside.
    """
    mu = np.asarray(multipliers, dtype=complex).ravel()
    if trivial and mu.size:
        mu = np.delete(mu, int(np.argmin(np.abs(mu - 1.0))))
    if mu.size == 0:
        return 0, 0.0
    modulus = np.abs(mu)
    return int(np.count_nonzero(modulus > 1.0 + UNIT_CIRCLE_TOLERANCE)), float(modulus.max())


@dataclass
class OrbitPoint:
    """One periodic orbit on a branch.

    ``state`` is the orbit's state at phase 0 (the full model state, internal states included) and
    ``profile`` (optional) the public states sampled over one period, shape (samples, public states);
    ``solution`` the discretised orbit the method solved for (to restart from, not written to files).
    """

    param: float
    period: float
    amplitudes: dict[str, float]
    multipliers: np.ndarray
    point_type: str = ""
    state: np.ndarray | None = None
    profile: np.ndarray | None = None
    solution: np.ndarray | None = field(default=None, repr=False)  # the method's unknowns (not written)

    def __post_init__(self) -> None:
        """Check the point type."""
        if self.point_type not in POINT_TYPES:
            raise ValueError(f"point_type must be one of {POINT_TYPES}, not {self.point_type!r}")

    @property
    def unstable_multipliers(self) -> int:
        """Number of Floquet multipliers outside the unit circle, the trivial one excluded."""
        return count_unstable(self.multipliers)[0]

    @property
    def stable(self) -> bool:
        """True when no multiplier other than the trivial one lies outside the unit circle."""
        return self.unstable_multipliers == 0

    def row(self, state_names: list[str]) -> dict:
        """Return the point as a flat row of the branch table."""
        nunst, max_mod = count_unstable(self.multipliers)
        out: dict = {"param": float(self.param)}
        for name in state_names:
            out[f"amplitude_{name}"] = float(self.amplitudes.get(name, math.nan))
        out["period"] = float(self.period)
        out["frequency_hz"] = float(1.0 / self.period) if self.period > 0 else math.nan
        out["stable"] = nunst == 0
        out["unstable_multipliers"] = nunst
        out["max_multiplier"] = max_mod
        out["point_type"] = self.point_type
        return out


@dataclass
class Branch:
    """A branch of periodic orbits over one parameter, in the order continuation found them.

    ``fixed`` holds the other parameter values, ``status`` is ``"complete"`` or the reason the
    continuation stopped (the points computed until then are kept; ``failed`` when it stopped for lack
    of convergence), ``notes`` anything a reader of the file should know (method, mesh, tolerances).
    """

    model: str
    param_name: str
    param_unit: str
    state_names: list[str]
    points: list[OrbitPoint] = field(default_factory=list)
    fixed: dict[str, float] = field(default_factory=dict)
    parameter_set: str = ""
    method: str = ""
    status: str = "complete"
    notes: list[str] = field(default_factory=list)
    failed: bool = False  # True when the continuation stopped because it could not converge

    def rows(self) -> list[dict]:
        """Return one flat dict per orbit (the file's rows)."""
        return [point.row(self.state_names) for point in self.points]

    def column(self, name: str) -> np.ndarray:
        """Return one column of the table as an array."""
        return np.array([row[name] for row in self.rows()])

    def special(self, point_type: str) -> list[OrbitPoint]:
        """Return the points of one type (e.g. ``"LP"``)."""
        return [p for p in self.points if p.point_type == point_type]

    def meta(self) -> dict:
        """Return the metadata written with the table."""
        return {
            "model": self.model,
            "parameter_set": self.parameter_set,
            "param_name": self.param_name,
            "param_unit": self.param_unit,
            "fixed": {k: float(v) for k, v in self.fixed.items()},
            "method": self.method,
            "status": self.status,
            "failed": self.failed,
            "notes": list(self.notes),
            "amplitude_units": "half peak-to-peak of each state, in its unit (SI)",
        }


def write_branch(branch: Branch, path: str | os.PathLike[str]) -> Path:
    """Write ``branch`` as ``.csv`` or ``.json`` (by suffix); return the path."""
    path = Path(path)
    suffix = path.suffix.lower()
    rows = branch.rows()
    if suffix == ".json":
        path.write_text(json.dumps({"meta": branch.meta(), "rows": rows}, indent=1) + "\n")
    elif suffix == ".csv":
        write_table(path, branch.meta(), rows, empty_columns=["param"])
    else:
        raise ParameterError(f"branch file must end in .csv or .json, not '{path.name}'")
    return path


def write_table(path: Path, meta: dict, rows: list[dict], empty_columns: list[str]) -> None:
    """Write ``rows`` as CSV after ``# key: value`` (JSON) metadata lines; booleans as true/false."""
    with path.open("w", newline="") as handle:
        for key, value in meta.items():
            handle.write(f"# {key}: {json.dumps(value)}\n")
        writer = csv.DictWriter(handle, fieldnames=list(rows[0]) if rows else empty_columns)
        writer.writeheader()
        for row in rows:
            writer.writerow({k: (str(v).lower() if isinstance(v, bool) else v) for k, v in row.items()})


def _cell(text: str):
    if text in ("true", "false"):
        return text == "true"
    try:
        number = float(text)
    except ValueError:
        return text
    return int(number) if text.lstrip("-").isdigit() else number


def read_branch(path: str | os.PathLike[str]) -> tuple[dict, list[dict]]:
    """Read a branch file written by :func:`write_branch`; return (metadata, rows)."""
    path = Path(path)
    if path.suffix.lower() == ".json":
        data = json.loads(path.read_text())
        return data["meta"], data["rows"]
    meta: dict = {}
    lines = path.read_text().splitlines()
    body = []
    for line in lines:
        if line.startswith("# ") and ": " in line and not body:
            key, value = line[2:].split(": ", 1)
            meta[key] = json.loads(value)
        else:
            body.append(line)
    rows = [{k: _cell(v) for k, v in row.items()} for row in csv.DictReader(body)]
    return meta, rows


STABLE_STYLE = {"color": "tab:green", "linestyle": "-"}
UNSTABLE_STYLE = {"color": "tab:red", "linestyle": "--"}


def plot_branches(
    branches: list[Branch],
    path: str | os.PathLike[str],
    states: list[str] | None = None,
    title: str = "",
    extra: list[tuple[np.ndarray, dict[str, np.ndarray], str]] | None = None,
    dpi: int = 120,
) -> Path:
    """Draw amplitude against parameter as the thesis does: stable solid green, unstable dashed red.

    One panel per state in ``states`` (default: every public state of the first branch); special
    points are marked with their labels. ``extra`` adds curves (x, {state: y}, label), e.g. the
    normal-form approximation.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from shimmy_ros.models import model_class

    states = states or branches[0].state_names
    units = {s.name: s.unit for s in model_class(branches[0].model).states}
    fig, axes = plt.subplots(
        len(states), 1, figsize=(6.4, 2.6 * len(states)), sharex=True, layout="constrained"
    )
    axes = np.atleast_1d(axes)
    for ax, name in zip(axes, states, strict=True):
        for branch in branches:
            x = branch.column("param")
            y = branch.column(f"amplitude_{name}")
            stable = branch.column("stable").astype(bool)
            for start in range(len(x) - 1):
                style = STABLE_STYLE if stable[start + 1] else UNSTABLE_STYLE
                ax.plot(x[start : start + 2], y[start : start + 2], linewidth=1.4, **style)
            for point, xv, yv in zip(branch.points, x, y, strict=True):
                if point.point_type in ("HB", "LP", "PD", "TR", "BP"):
                    ax.plot(xv, yv, "ko", markersize=4)
                    ax.annotate(
                        point.point_type, (xv, yv), textcoords="offset points", xytext=(4, 4), fontsize=7
                    )
        for xs, ys, label in extra or []:
            if name in ys:
                ax.plot(xs, ys[name], color="0.4", linewidth=1.0, linestyle=":", label=label)
        ax.set_ylabel(f"A {name} [{units.get(name, '')}]", fontsize=8)
        ax.grid(alpha=0.3)
    axes[0].plot([], [], label="stable", **STABLE_STYLE)
    axes[0].plot([], [], label="unstable", **UNSTABLE_STYLE)
    axes[0].legend(fontsize=7, loc="best")
    first = branches[0]
    axes[-1].set_xlabel(f"{first.param_name} [{first.param_unit}]")
    axes[0].set_title(title or f"{first.model}: periodic orbits over {first.param_name}", fontsize=9)
    path = Path(path)
    fig.savefig(path, dpi=dpi)
    plt.close(fig)
    return path
