"""Answer "what does the map say here?" in microseconds (the monitor asks at its input rate).

The grid is regular, so the cell of a point is found by arithmetic, not search. Amplitudes,
thresholds, dampings and the frequency are interpolated multilinearly between the cell's corners
where all corners have a value, else taken from the nearest grid point; the region and linear
stability are those of the nearest grid point. Outside the grid the answer says so
(``inside_grid`` false) and holds no values: a map never extrapolates.
"""

from __future__ import annotations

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
    "angle_threshold",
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
        columns = [np.asarray(risk_map.fields[k], dtype=float).ravel().tolist() for k in _INTERPOLATED]
        self._rows = list(zip(*columns, strict=True))  # one tuple of every interpolated field per grid point
        self._region = np.asarray(risk_map.fields["region"]).ravel().astype(int).tolist()
        self._stable = np.asarray(risk_map.fields["linearly_stable"]).ravel().astype(int).tolist()
        self._strides = [int(np.prod(self._n[i + 1 :])) for i in range(len(self._n))]
        self._speed_axis = self.names.index("towing_speed") if "towing_speed" in self.names else None
        # Corners of a cell: bit a of corner k says whether active axis a takes the upper node.
        self._active = [i for i, n in enumerate(self._n) if n > 1]
        self._bits = [[(k >> a) & 1 for a in range(len(self._active))] for k in range(2 ** len(self._active))]
        self._offsets = [
            sum(bit * self._strides[i] for bit, i in zip(bits, self._active, strict=True))
            for bits in self._bits
        ]
        self._lo_tol = [lo - 1e-12 * max(1.0, abs(lo)) for lo in self._lo]
        self._hi_tol = [hi + 1e-12 * max(1.0, abs(hi)) for hi in self._hi]
        self._outside = {"inside_grid": False, "region": None, "linearly_stable": None, "speed_margin": None}
        self._outside.update({k: None for k in _INTERPOLATED})
        self._max_real = np.asarray(risk_map.fields["max_real"], dtype=float).ravel().tolist()
        self._boundaries = self._speed_boundaries()  # once, not per query

    def _cell(self, point: list[float]):
        """Flat indices and weights of the cell's corners, and the nearest grid point's index."""
        base = 0
        nearest = 0
        fs = []
        for i in self._active:
            n = self._n[i]
            u = (point[i] - self._lo[i]) / self._step[i]
            j = int(u)
            j = 0 if j < 0 else n - 2 if j > n - 2 else j
            f = u - j
            stride = self._strides[i]
            base += j * stride
            nearest += (j + 1 if f >= 0.5 else j) * stride
            fs.append(f)
        flat = [base + offset for offset in self._offsets]
        if len(fs) == 2:  # the usual (speed, caster length) map
            f0, f1 = fs
            g0, g1 = 1.0 - f0, 1.0 - f1
            return flat, (g0 * g1, f0 * g1, g0 * f1, f0 * f1), nearest
        weights = []
        for bits in self._bits:
            w = 1.0
            for f, bit in zip(fs, bits):  # noqa: B905 - equal lengths by construction
                w *= f if bit else 1.0 - f
            weights.append(w)
        return flat, weights, nearest

    def at(self, **values: float) -> dict:
        """Return the map's answer at the operating point ``values`` (every axis parameter, SI units)."""
        try:
            point = [float(values[n]) for n in self.names]
        except KeyError:
            missing = [n for n in self.names if n not in values]
            raise ParameterError(f"the map's axes need values for {', '.join(missing)}") from None
        for v, lo, hi in zip(point, self._lo_tol, self._hi_tol, strict=True):
            if not lo <= v <= hi:
                return dict(self._outside)
        flat, weights, nearest = self._cell(point)
        answer = {
            "inside_grid": True,
            "region": REGIONS[self._region[nearest]],
            "linearly_stable": self._stable[nearest] == 1,
        }
        rows = [self._rows[c] for c in flat]
        near = self._rows[nearest]
        for k, key in enumerate(_INTERPOLATED):
            total = 0.0
            for row, w in zip(rows, weights):  # noqa: B905 - equal lengths by construction
                x = row[k]
                if x != x:  # NaN at a corner: the nearest grid point's value instead
                    total = near[k]
                    break
                total += w * x
            answer[key] = None if total != total else total
        answer["speed_margin"] = self._speed_margin(point, nearest)
        return answer

    def _speed_boundaries(self) -> dict[int, list[float]]:
        """Towing speeds [m/s] of the region boundaries along every grid line of the speed axis.

        Keyed by the line's first grid point. Between two neighbouring points of different regions the
        boundary is where the rightmost root's real part, interpolated linearly, crosses zero when
        linear stability differs between them (the Hopf boundary, to the accuracy of the roots, not of
        the grid); otherwise (a nonlinear boundary, e.g. stable/bistable) half-way between them.
        """
        axis = self._speed_axis
        if axis is None or self._n[axis] == 1:
            return {}
        stride, n, step = self._strides[axis], self._n[axis], self._step[axis]
        lines: dict[int, list[float]] = {}
        for start in range(len(self._region)):
            if (start // stride) % n != 0:
                continue
            speeds = []
            for j in range(n - 1):
                a, b = start + j * stride, start + (j + 1) * stride
                if self._region[a] == self._region[b]:
                    continue
                fraction = 0.5
                ra, rb = self._max_real[a], self._max_real[b]
                if self._stable[a] != self._stable[b] and ra == ra and rb == rb and ra != rb:
                    fraction = min(1.0, max(0.0, ra / (ra - rb)))
                speeds.append(self._lo[axis] + (j + fraction) * step)
            lines[start] = speeds
        return lines

    def _speed_margin(self, point: list[float], nearest: int) -> float | None:
        """Signed distance [m/s] from the queried speed to the nearest region boundary (positive: above).

        Along the grid line of towing speed through the nearest grid point in the other axes; None
        where that line has no boundary or the map has no speed axis.
        """
        axis = self._speed_axis
        if axis is None or self._n[axis] == 1:
            return None
        stride = self._strides[axis]
        start = nearest - ((nearest // stride) % self._n[axis]) * stride
        speed = point[axis]
        best = None
        for boundary in self._boundaries[start]:
            distance = boundary - speed
            if best is None or abs(distance) < abs(best):
                best = distance
        return best
