"""The model's stable cycle at a response's speed, started from the measured one, warm between fits.

Shooting on the model's own stepping (:func:`~shimmy_ros.analysis.shooting.periodic_orbit_by_shooting`,
as :mod:`shimmy_ros.maps.compute` refines a map's stable cycle) serves the smooth, delay and
non-smooth models alike, and its cycle is exactly the one a run of the model settles on. The first
solve of a response starts as the maps' ``_settle``: a run from the measured amplitude (caster angle
at its extreme, the other states at straight rolling) of :data:`SETTLE_PERIODS` measured periods, so
Newton starts near the stable cycle the wheel settled on; every later solve (the fit's next
parameters, its finite differences) starts from the previous orbit and its step count, and converges
in one to three iterations. A run that dies out says the model has no cycle there: amplitude 0. A
Newton that fails, or lands on an unstable cycle, is retried from a settling run once; the run's own
amplitude and frequency stand where that fails too (as the maps keep their run estimate).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from shimmy_ros.errors import ShimmyError
from shimmy_ros.models import Model

__all__ = ["ModelCycle", "CycleSolver", "SETTLE_PERIODS"]

SETTLE_PERIODS = 40
_DECAYED = 0.05  # of the measured amplitude: a settling run below it has died out
_TOL = 1e-10  # Newton's scaled residual: far below the finite-difference steps of the fit


@dataclass(frozen=True)
class ModelCycle:
    """The model's cycle: half peak-to-peak caster angle [rad], frequency [Hz], how it was found."""

    amplitude_rad: float
    frequency_hz: float
    source: str  # "shooting", "run" (Newton failed: the settled run's estimate), "decayed"


class CycleSolver:
    """The stable cycle of one response's model, each solve warm-started from the previous one."""

    def __init__(self, amplitude_rad: float, frequency_hz: float):
        """Remember the measured cycle (amplitude [rad], frequency [Hz]) the first solve starts from."""
        self.amplitude_rad = float(amplitude_rad)
        self.frequency_hz = float(frequency_hz)
        self._state: np.ndarray | None = None
        self._period = math.nan
        self._steps: int | None = None
        self.solves = 0
        self.cold_starts = 0

    def _settle(self, model: Model) -> tuple[np.ndarray, float, float]:
        """Run from the measured amplitude; return (state, amplitude [rad], period [s]) at its end."""
        self.cold_starts += 1
        dt = float(model.default_time_step)
        period = 1.0 / self.frequency_hz
        x = model.initial_state(caster_angle=self.amplitude_rad)
        x = model.advance(x, dt, int(round(SETTLE_PERIODS * period / dt)))
        k = model.state_index("caster_angle")
        n = int(round(2 * period / dt))
        angles = np.empty(n)
        for i in range(n):
            x = model.advance(x, dt, 1)
            angles[i] = x[k]
        if not np.all(np.isfinite(angles)):
            return x, math.nan, period
        ups = np.flatnonzero((angles[:-1] < 0) & (angles[1:] >= 0))
        if ups.size >= 2:
            period = float(np.mean(np.diff(ups))) * dt
        return x, 0.5 * float(np.ptp(angles)), period

    def _shoot(self, model: Model, state: np.ndarray, period: float):
        from shimmy_ros.analysis.shooting import periodic_orbit_by_shooting

        with np.errstate(all="ignore"):  # Newton's trial states may leave the model's domain
            orbit = periodic_orbit_by_shooting(model, state, period, tol=_TOL, max_iter=15, steps=self._steps)
        if not (orbit.stable and orbit.amplitudes["caster_angle"] > 0):
            raise ShimmyError("Newton found an unstable cycle")
        self._state, self._period, self._steps = orbit.state.copy(), orbit.period, orbit.steps
        return ModelCycle(orbit.amplitudes["caster_angle"], 1.0 / orbit.period, "shooting")

    def solve(self, model: Model) -> ModelCycle:
        """Return the stable cycle of ``model`` (one parameter point) near the last one found."""
        self.solves += 1
        if self._state is not None:
            try:
                return self._shoot(model, self._state, self._period)
            except ShimmyError:
                pass
        state, amplitude, period = self._settle(model)
        if not math.isfinite(amplitude):
            return ModelCycle(math.nan, math.nan, "left validity")
        if amplitude < _DECAYED * self.amplitude_rad:
            return ModelCycle(0.0, math.nan, "decayed")
        try:
            return self._shoot(model, state, period)
        except ShimmyError:
            return ModelCycle(amplitude, 1.0 / period, "run")
