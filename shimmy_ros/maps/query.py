"""Answer "what does the map say here?" in microseconds (the monitor asks at its input rate).

The grid is regular, so the cell of a point is found by arithmetic, not search. Amplitudes,
thresholds, dampings and the frequency are interpolated multilinearly between the cell's corners
where all corners have a value, else taken from the nearest grid point; the region and linear
stability are those of the nearest grid point. Outside the grid the answer says so
(``inside_grid`` false) and holds no values: a map never extrapolates.
"""

from __future__ import annotations

import math

import numpy as np

from shimmy_ros.errors import ParameterError
from shimmy_ros.maps.compute import REGIONS
from shimmy_ros.maps.risk_map import RiskMap

__all__ = ["MapQuery"]

_INTERPOLATED = (
    "stable_cycle_amplitude",
    "stable_cycle_rate_amplitude",
    "unstable_cycle_amplitude",
    "kick_threshold",
    "shimmy_frequency_hz",
    "required_damping",
    "required_damping_linear",
)


class MapQuery:
    """Fast point queries of a :class:`~shimmy_ros.maps.risk_map.RiskMap`."""

    def __init__(self, risk_map: RiskMap):
        """Precompute plain-Python tables of the map."""
        self.map = risk_map
        self.names = [a.name for a in risk_map.axes]
        self._lo = [a.lo for a in risk_map.axes]
        self._n = [a.n for a in risk_map.axes]
        self._step = [(a.hi - a.lo) / (a.n - 1) if a.n > 1 else 0.0 for a in risk_map.axes]
        self._hi = [a.hi for a in risk_map.axes]
        self._flat = {k: np.asarray(risk_map.fields[k], dtype=float).ravel().tolist() for k in _INTERPOLATED}
        self._region = np.asarray(risk_map.fields["region"]).ravel().astype(int).tolist()
        self._stable = np.asarray(risk_map.fields["linearly_stable"]).ravel().astype(int).tolist()
        self._strides = [int(np.prod(self._n[i + 1 :])) for i in range(len(self._n))]
        self._speed_axis = self.names.index("towing_speed") if "towing_speed" in self.names else None

    def _cell(self, values: list[float]):
        corners = [[]]
        weights = [1.0]
        nearest = 0
        for i, v in enumerate(values):
            if self._n[i] == 1:
                corners = [c + [0] for c in corners]
                continue
            u = (v - self._lo[i]) / self._step[i]
            j = min(max(int(math.floor(u)), 0), self._n[i] - 2)
            f = u - j
            nearest += (j + (1 if f >= 0.5 else 0)) * self._strides[i]
            corners = [c + [j] for c in corners] + [c + [j + 1] for c in corners]
            weights = [w * (1 - f) for w in weights] + [w * f for w in weights]
        flat = [sum(idx * s for idx, s in zip(c, self._strides, strict=True)) for c in corners]
        return flat, weights, nearest

    def at(self, **values: float) -> dict:
        """Return the map's answer at the operating point ``values`` (every axis parameter, SI units)."""
        missing = [n for n in self.names if n not in values]
        if missing:
            raise ParameterError(f"the map's axes need values for {', '.join(missing)}")
        point = [float(values[n]) for n in self.names]
        inside = all(
            lo - 1e-12 * max(1.0, abs(lo)) <= v <= hi + 1e-12 * max(1.0, abs(hi))
            for v, lo, hi in zip(point, self._lo, self._hi, strict=True)
        )
        answer: dict = {"inside_grid": inside}
        if not inside:
            answer.update({"region": None, "linearly_stable": None, "speed_margin": None})
            answer.update({k: None for k in _INTERPOLATED})
            return answer
        flat, weights, nearest = self._cell(point)
        answer["region"] = REGIONS[self._region[nearest]]
        answer["linearly_stable"] = bool(self._stable[nearest])
        for key in _INTERPOLATED:
            table = self._flat[key]
            corner_values = [table[c] for c in flat]
            if all(not math.isnan(x) for x in corner_values):
                value = sum(w * x for w, x in zip(weights, corner_values, strict=True))
            else:
                value = table[nearest]
            answer[key] = None if math.isnan(value) else value
        answer["speed_margin"] = self._speed_margin(nearest)
        return answer

    def _speed_margin(self, nearest: int) -> float | None:
        """Signed distance [m/s] along towing_speed to the nearest grid point of another region."""
        axis = self._speed_axis
        if axis is None or self._n[axis] == 1:
            return None
        stride = self._strides[axis]
        index = (nearest // stride) % self._n[axis]
        base = nearest - index * stride
        here = self._region[nearest]
        best = None
        for j in range(self._n[axis]):
            if self._region[base + j * stride] != here:
                # the boundary lies half a cell from the first point of the other region
                distance = (j - index) * self._step[axis]
                distance -= math.copysign(0.5 * self._step[axis], distance)
                if best is None or abs(distance) < abs(best):
                    best = distance
        return best
