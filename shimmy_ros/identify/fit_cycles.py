"""The fit's cycle residuals: the model's stable cycle against each response's settled one.

Issue 26 item 1: where a response settled on a cycle, the model's cycle at the response's speed
(:class:`~shimmy_ros.identify.model_cycles.CycleSolver`, shooting on the model's stepping) must have
its half peak-to-peak amplitude and frequency; the residuals ``(model - measured) / std`` join the
roots' in :func:`~shimmy_ros.identify.fit.identify`'s least squares and their Jacobian is taken by
the same finite differences. Each response keeps one solver, so every evaluation starts Newton from
the orbit of the one before (the fit's parameters change little between them).

Where the model has no cycle at the trial parameters (its settling run died out) the amplitude
residual is that of amplitude 0 and the frequency's 0 (nothing to compare); where the run left the
model's validity the amplitude is taken as 90 degrees: both push the fit back towards parameters
that hold the cycle, and both are noted.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence

import numpy as np

from shimmy_ros.identify.model_cycles import CycleSolver, ModelCycle
from shimmy_ros.models import create_model

__all__ = ["CycleResiduals"]


class CycleResiduals:
    """Normalised cycle residuals of the points that settled on a cycle, as a function of the parameters."""

    def __init__(
        self,
        model: str,
        parameter_set: str | None,
        base: Mapping[str, float],
        names: Sequence[str],
        points: Sequence,
    ):
        """Keep one warm-started solver per point with a measured cycle (``ModePoint.has_cycle``)."""
        self.model, self.parameter_set = model, parameter_set
        self.base, self.names = dict(base), list(names)
        self.indices = [i for i, p in enumerate(points) if p.has_cycle]
        self.points = [points[i] for i in self.indices]
        self.solvers = [CycleSolver(p.cycle_amplitude_rad, p.cycle_frequency_hz) for p in self.points]
        self.last: list[ModelCycle | None] = [None] * len(self.points)
        self.missing: dict[str, int] = {}

    def __call__(self, x: np.ndarray) -> np.ndarray:
        """Return (amplitude, frequency) residuals per cycle point, flattened, at parameters ``x``."""
        params = self.base | {n: float(v) for n, v in zip(self.names, x, strict=True)}
        out = np.empty(2 * len(self.points))
        for j, (point, solver) in enumerate(zip(self.points, self.solvers, strict=True)):
            m = create_model(self.model, self.parameter_set, params | {"towing_speed": point.speed_m_s})
            cycle = solver.solve(m)
            self.last[j] = cycle
            amplitude, frequency = cycle.amplitude_rad, cycle.frequency_hz
            if not math.isfinite(amplitude):
                amplitude = 0.5 * math.pi
            if cycle.source in ("decayed", "left validity"):
                self.missing[cycle.source] = self.missing.get(cycle.source, 0) + 1
                frequency = point.cycle_frequency_hz
            out[2 * j] = (amplitude - point.cycle_amplitude_rad) / point.cycle_amplitude_std_rad
            out[2 * j + 1] = (frequency - point.cycle_frequency_hz) / point.cycle_frequency_std_hz
        return out

    def notes(self) -> list[str]:
        """Return notes on trial parameters without a cycle and on cycles only estimated by a run."""
        notes = [
            f"{count} trial evaluations of a response's cycle found none ({source}): its residual pushed the "
            "fit back"
            for source, count in sorted(self.missing.items())
        ]
        for point, cycle in zip(self.points, self.last, strict=True):
            if cycle is not None and cycle.source != "shooting":
                notes.append(
                    f"response {point.label or point.speed_m_s}: the model's cycle at the solution is "
                    f"{cycle.source}, not a converged orbit"
                )
        return notes
