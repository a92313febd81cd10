"""Answer "what does the map say here?" in microseconds (the monitor asks at its input rate).

The grid is regular, so the cell of a point is found by arithmetic, not search. A point within
roundoff (1e-9 of the axis' scale) of a grid line lies on it: only the corners of that face count,
so an answer never depends on which side of a line a rounding error put the point.

A grid cell the map's refinement split (:mod:`shimmy_ros.maps.refine`) is descended to the smallest
cell holding the point, whose corners are grid or refined points; "the cell" below is that one.

Where the cell's corners agree in region and linear stability and their thresholds and cycles agree
to the refinement tolerance, amplitudes, thresholds, dampings and the frequency are interpolated
multilinearly between them where all have a value, else taken from the nearest corner; the region
and linear stability are those of the corners. Where they disagree (``boundary_cell``: a region
boundary, the Hopf boundary or a fold of cycles runs through the cell, or a threshold changes
faster than the refinement resolved, and the point may lie on either side of it) the answer is
that of the worst corner, never safer than
the model anywhere in the cell: the most severe region (:data:`REGION_SEVERITY`), linearly
unstable if any corner is, the smallest thresholds, the largest dampings (none, i.e. more than
the map's ``damping_max``, if a corner has none) and the largest stable cycle (with its frequency),
the smallest unstable cycle. In every answer a linearly unstable point, or one of a region that
shimmies from rest, has zero kick and angle thresholds. Outside the grid the answer says so
(``inside_grid`` false) and holds no values: a map never extrapolates.
"""

from __future__ import annotations

import itertools

import numpy as np

from shimmy_ros.errors import ParameterError
from shimmy_ros.maps.compute import REGIONS
from shimmy_ros.maps.refine import cell_unresolved
from shimmy_ros.maps.risk_map import RiskMap

__all__ = ["REGION_SEVERITY", "MapQuery"]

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
_CYCLE, _CYCLE_RATE, _UNSTABLE_CYCLE, _KICK, _ANGLE, _FREQUENCY, _DAMPING, _DAMPING_LINEAR = range(8)

REGION_SEVERITY = ("stable", "micro_shimmy", "bistable", "shimmy", "divergent")
"""Regions from the safest to the most severe, ranked by the motion a vehicle can end up in.

A micro-shimmy cycle stays below 5e-3 rad (wear and noise); a bistable point has a full-size shimmy
cycle (1.5 rad on the trolley) one large enough kick (a kerb strike) away, so it ranks above
micro-shimmy: of a boundary cell between the two the answer keeps the large cycle, its unstable
cycle and the ``bistable`` warning, while the micro-shimmy corner's instability from rest still
enters through linear stability and zero thresholds. Shimmy reaches the full cycle from rest;
divergent motion leaves the model's validity (the wheel flips over).
"""
_RANK = [REGION_SEVERITY.index(name) for name in REGIONS]  # severity rank of each region code
_FROM_REST = frozenset(REGIONS.index(name) for name in ("shimmy", "micro_shimmy", "divergent"))
_SNAP = 1e-9  # [1] of max(step, |lo|, |hi|): far above the roundoff of (x - lo) / step, far below a cell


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
        refined = risk_map.refinement

        def column(name: str, kind=float) -> list:  # grid points (flat ids), then the refined points
            grid = np.asarray(risk_map.fields[name], dtype=kind).ravel()
            extra = np.asarray(refined.fields[name], dtype=kind).ravel() if refined.size else grid[:0]
            return np.concatenate([grid, extra]).tolist()

        columns = [column(k) for k in _INTERPOLATED]
        self._rows = list(zip(*columns, strict=True))  # one tuple of every interpolated field per point
        self._region = column("region", int)
        self._stable = column("linearly_stable", int)
        self._strides = [int(np.prod(self._n[i + 1 :])) for i in range(len(self._n))]
        self._tolerance = refined.tolerance
        self._micro = risk_map.settings.micro_amplitude
        self._scale = 2**refined.depth  # lattice units per grid step
        grid_index = np.indices(self._n).reshape(len(self._n), -1).T * self._scale
        self._coords = [tuple(c) for c in grid_index.tolist()]
        if refined.size:
            self._coords += [tuple(c) for c in refined.index.tolist()]
        self._lattice = {c: i for i, c in enumerate(self._coords)}
        self._speed_axis = self.names.index("towing_speed") if "towing_speed" in self.names else None
        # Corners of a cell: bit a of corner k says whether active axis a takes the upper node.
        self._active = [i for i, n in enumerate(self._n) if n > 1]
        self._bits = [[(k >> a) & 1 for a in range(len(self._active))] for k in range(2 ** len(self._active))]
        self._offsets = [
            sum(bit * self._strides[i] for bit, i in zip(bits, self._active, strict=True))
            for bits in self._bits
        ]
        # per active axis: index, lo, step, last cell, stride, and how near a grid line is on it
        self._axis_steps = [
            (
                i,
                self._lo[i],
                self._step[i],
                self._n[i] - 2,
                self._strides[i],
                _SNAP * max(self._step[i], abs(self._lo[i]), abs(self._hi[i])) / self._step[i],
            )
            for i in self._active
        ]
        self._lo_tol = [lo - 1e-12 * max(1.0, abs(lo)) for lo in self._lo]
        self._hi_tol = [hi + 1e-12 * max(1.0, abs(hi)) for hi in self._hi]
        unknown = ("region", "linearly_stable", "boundary_cell", "corner_regions", "speed_margin")
        self._outside = {"inside_grid": False, **dict.fromkeys(unknown + _INTERPOLATED)}
        self._max_real = column("max_real")
        self._kind = [r * 2 + s for r, s in zip(self._region, self._stable, strict=True)]
        self._unresolved_cells: dict[tuple[int, ...], bool] = {}
        self._pockets = self._pocket_cells()
        self._resolved, self._split = self._grid_cells()
        self._corners = 1 << len(self._active)
        self._boundary_answers: dict[tuple[int, ...], tuple] = {}
        self._tie = 0.0  # [m/s] two speed margins within roundoff of each other are equal
        if self._speed_axis is not None and self._n[self._speed_axis] > 1:
            a = self._speed_axis
            self._tie = _SNAP * max(self._step[a], abs(self._lo[a]), abs(self._hi[a]))
            self._speed_of = [self._lo[a] + (c[a] / self._scale) * self._step[a] for c in self._coords]
        else:
            self._speed_of = None
        self._boundaries, self._edges = self._speed_boundaries()  # once, not per query

    def _grid_cells(self) -> tuple[list[bool], set[int]]:
        """Per grid cell (keyed by its lowest corner): resolved as it stands, and the cells refined."""
        size = int(np.prod(self._n))
        resolved = [False] * size
        split = set()
        half = self._scale // 2
        for base in range(size):
            if any((base // self._strides[i]) % self._n[i] > self._n[i] - 2 for i in self._active):
                continue  # not the lowest corner of a cell
            corners = tuple(base + offset for offset in self._offsets)
            if half and self._active:
                centre = list(self._coords[base])
                for i in self._active:
                    centre[i] += half
                if tuple(centre) in self._lattice:
                    split.add(base)
                    continue
            resolved[base] = not self._unresolved(corners)
        return resolved, split

    def _pocket_cells(self) -> set[frozenset[int]]:
        """Return the corner sets of the cells that hold a linear-stability pocket (``maps.pockets``)."""
        cells = set()
        for row in self.map.refinement.pockets.tolist():
            corners = []
            for bits in self._bits:
                corner = list(row[:-1])
                for bit, i in zip(bits, self._active):  # noqa: B905 - equal lengths by construction
                    corner[i] += bit * row[-1]
                corners.append(self._lattice[tuple(corner)])
            cells.add(frozenset(corners))
        return cells

    def _unresolved(self, corners: tuple[int, ...]) -> bool:
        """Return whether the points ``corners`` of a cell (or face) disagree (``refine.cell_unresolved``)."""
        known = self._unresolved_cells.get(corners)
        if known is None:
            rows = [
                {
                    "region": self._region[c],
                    "linearly_stable": self._stable[c],
                    "kick_threshold": self._rows[c][_KICK],
                    "angle_threshold": self._rows[c][_ANGLE],
                    "stable_cycle_amplitude": self._rows[c][_CYCLE],
                }
                for c in corners
            ]
            known = frozenset(corners) in self._pockets or cell_unresolved(rows, self._tolerance, self._micro)
            self._unresolved_cells[corners] = known
        return known

    def _leaf(self, point: list[float], base: int):
        """Corners, weights, nearest corner and count of the smallest refined cell or face holding ``point``.

        Descends from the grid cell ``base`` while the cell's centre is a point of the map. An axis on
        which the point lies on a cell's line (within roundoff) is pinned there and the descent goes
        on in the face: the face's own midpoints decide, so a point on a face shared with a split
        neighbour (a hanging node) answers the same from either side. Only corners with a weight are
        returned.
        """
        lo = list(self._coords[base])
        u = {i: (point[i] - lo_i) / step * self._scale for i, lo_i, step, _t, _s, _n in self._axis_steps}
        snaps = {i: snap for i, _lo, _step, _t, _s, snap in self._axis_steps}
        free = list(self._active)
        size = self._scale
        while True:
            for i in list(free):  # on a line of this cell: pinned to it
                f = (u[i] - lo[i]) / size
                tol = snaps[i] * self._scale / size
                if f < tol:
                    free.remove(i)
                elif f > 1.0 - tol:
                    lo[i] += size
                    free.remove(i)
            if size == 1 or not free:
                break
            half = size // 2
            centre = list(lo)
            for i in free:
                centre[i] += half
            if tuple(centre) not in self._lattice:
                break
            for i in free:
                if u[i] - lo[i] >= half:
                    lo[i] += half
            size = half
        fs = [min(1.0, max(0.0, (u[i] - lo[i]) / size)) for i in free]
        flat, weights = [], []
        best, nearest = -1.0, 0
        for bits in itertools.product((0, 1), repeat=len(free)):
            corner = list(lo)
            w = 1.0
            for f, bit, i in zip(fs, bits, free):  # noqa: B905 - equal lengths by construction
                corner[i] += bit * size
                w *= f if bit else 1.0 - f
            c = self._lattice[tuple(corner)]
            flat.append(c)
            weights.append(w)
            if w > best:
                best, nearest = w, c
        return flat, weights, nearest, len(flat)

    def _cell(self, point: list[float]):
        """Flat indices and weights of the cell's corners, the nearest grid point, the lowest corner.

        Also the number of corners with a weight: 1 at a grid point, 2 on a grid line of a 2-axis map.
        """
        base = 0
        nearest = 0
        inner = 0
        fs = []
        for i, lo, step, top, stride, snap in self._axis_steps:
            u = (point[i] - lo) / step
            j = int(u)
            j = 0 if j < 0 else top if j > top else j
            f = u - j
            # on a grid line but for roundoff: on it, whichever cell the rounding chose
            if f < snap:
                f = 0.0
            elif f > 1.0 - snap:
                f = 1.0
            else:
                inner += 1
            base += j * stride
            nearest += (j + 1 if f >= 0.5 else j) * stride
            fs.append(f)
        flat = [base + offset for offset in self._offsets]
        if len(fs) == 2:  # the usual (speed, caster length) map
            f0, f1 = fs
            g0, g1 = 1.0 - f0, 1.0 - f1
            return flat, (g0 * g1, f0 * g1, g0 * f1, f0 * f1), nearest, base, 1 << inner
        weights = []
        for bits in self._bits:
            w = 1.0
            for f, bit in zip(fs, bits):  # noqa: B905 - equal lengths by construction
                w *= f if bit else 1.0 - f
            weights.append(w)
        return flat, weights, nearest, base, 1 << inner

    def at(self, **values: float) -> dict:
        """Return the map's answer at the operating point ``values`` (every axis parameter, SI units).

        Keys: ``inside_grid``, ``region``, ``linearly_stable``, ``boundary_cell`` (the corners the
        answer comes from disagree in region or linear stability: the answer is the worst corner's),
        ``corner_regions`` (those corners' region names, the first axis varying fastest: one at a grid
        point, two on a grid line of a two-axis map), the fields of the map named in the module
        docstring, and ``speed_margin`` [m/s] (:meth:`_speed_margin`; in a boundary cell
        :meth:`_worst_of`).
        """
        try:
            point = [float(values[n]) for n in self.names]
        except KeyError:
            missing = [n for n in self.names if n not in values]
            raise ParameterError(f"the map's axes need values for {', '.join(missing)}") from None
        for v, lo, hi in zip(point, self._lo_tol, self._hi_tol, strict=True):
            if not lo <= v <= hi:
                return dict(self._outside)
        flat, weights, nearest, base, count = self._cell(point)
        descend = self._split and (base in self._split or count < self._corners)
        if descend:  # a split cell, or a face that a split neighbour may share
            flat, weights, nearest, count = self._leaf(point, base)
        if descend or not self._resolved[base]:
            live = tuple(c for c, w in zip(flat, weights) if w)  # noqa: B905 - equal lengths by construction
            if self._unresolved(live):
                return self._worst_corner(point, list(live), nearest)
        region = self._region[nearest]
        stable = self._stable[nearest] == 1
        name = REGIONS[region]
        answer = {
            "inside_grid": True,
            "region": name,
            "linearly_stable": stable,
            "boundary_cell": False,
            "corner_regions": [name] * count,
        }
        rows = [self._rows[c] for c in flat]
        if len(rows) == 4:  # the usual (speed, caster length) map, unrolled
            (r0, r1, r2, r3), (w0, w1, w2, w3) = rows, weights
            mixed = [w0 * a + w1 * b + w2 * c + w3 * d for a, b, c, d in zip(r0, r1, r2, r3)]  # noqa: B905
        else:
            mixed = [sum(w * x for w, x in zip(weights, column)) for column in zip(*rows)]  # noqa: B905
        answer.update(zip(_INTERPOLATED, mixed))  # noqa: B905 - equal lengths by construction
        for k, total in enumerate(mixed):
            if total != total:  # NaN at a corner: the nearest grid point's value instead
                answer[_INTERPOLATED[k]] = self._without_nan(rows, weights, nearest, k)
        if not stable or region in _FROM_REST:
            # straight rolling grows from any disturbance: there is no threshold to stay below
            answer["kick_threshold"] = answer["angle_threshold"] = 0.0
        answer["speed_margin"] = self._speed_margin(point, nearest)
        return answer

    def _without_nan(self, rows: list[tuple], weights, nearest: int, k: int) -> float | None:
        """Return field ``k`` interpolated where a corner lacks it: the nearest grid point's value.

        A corner off the face the point lies on (weight 0) does not count.
        """
        total = 0.0
        for row, w in zip(rows, weights):  # noqa: B905 - equal lengths by construction
            if not w:
                continue
            x = row[k]
            if x != x:
                total = self._rows[nearest][k]
                break
            total += w * x
        return None if total != total else total

    def _worst_corner(self, point: list[float], live: list[int], nearest: int) -> dict:
        """Return the answer of a boundary cell among the points ``live``: its worst corner's.

        Where all corners are of one region and linear stability (thresholds or cycles unresolved),
        the margin is that of the speed line through ``nearest`` (:meth:`_speed_margin`).
        """
        key = tuple(live)
        known = self._boundary_answers.get(key)
        if known is None:  # all but the margin depend on the corners only: once per cell or face
            known = self._boundary_answers[key] = self._worst_of(live)
        template, corner_speeds, edges = known
        answer = dict(template)
        answer["corner_regions"] = list(template["corner_regions"])
        if corner_speeds:
            speed = point[self._speed_axis]
            tie = self._tie
            best = corner_speeds[0] - speed
            for s in corner_speeds:
                d = s - speed
                if abs(d) < abs(best) - tie or (abs(d) <= abs(best) + tie and d < best):
                    best = d
            for boundary, below_worst, above_worst in edges:
                d = boundary - speed
                if (above_worst if d <= 0.0 else below_worst) and (
                    abs(d) < abs(best) - tie or (abs(d) <= abs(best) + tie and d < best)
                ):
                    best = d
            answer["speed_margin"] = best
        else:
            answer["speed_margin"] = self._speed_margin(point, nearest)
        return answer

    def _worst_of(self, live: list[int]) -> tuple[dict, list[float], list[tuple[float, bool, bool]]]:
        """Return the worst corner's answer of the grid points ``live``, and what its margin needs.

        The margin of a boundary cell is the signed speed difference [m/s] to the nearest place where
        the answer's region is known or estimated to end: a corner of another region or linear
        stability (their speeds are returned), or a boundary on one of the cell's edges along the
        speed (as :meth:`_speed_margin` places it) with the answer's region on the point's side
        (returned as the boundary's speed and whether the region below and above it is the
        answer's). An edge's boundary with the point on its other side is no margin: the answer puts
        the point in the worst region, past that estimate. So the margin is at most one speed step
        and points to where the region differs.
        """
        regions = [self._region[c] for c in live]
        worst = max(regions, key=_RANK.__getitem__)
        # a cell with a pocket holds straight rolling of the other stability than its corners'
        stable = all(self._stable[c] for c in live) and frozenset(live) not in self._pockets
        rows = [self._rows[c] for c in live]
        answer = {
            "inside_grid": True,
            "region": REGIONS[worst],
            "linearly_stable": stable,
            "boundary_cell": True,
            "corner_regions": [REGIONS[r] for r in regions],
        }
        cycles = [row for row in rows if row[_CYCLE] == row[_CYCLE]]
        largest = max(cycles, key=lambda row: row[_CYCLE]) if cycles else None
        answer["stable_cycle_amplitude"] = largest[_CYCLE] if largest else None
        answer["stable_cycle_rate_amplitude"] = _largest(row[_CYCLE_RATE] for row in rows)
        separatrix = _smallest(row[_UNSTABLE_CYCLE] for row in rows)
        answer["unstable_cycle_amplitude"] = separatrix if REGIONS[worst] == "bistable" else None
        if not stable or worst in _FROM_REST:
            answer["kick_threshold"] = answer["angle_threshold"] = 0.0
        else:  # a corner without a threshold has none up to the map's kick_max / angle_max: larger
            answer["kick_threshold"] = _smallest(row[_KICK] for row in rows)
            answer["angle_threshold"] = _smallest(row[_ANGLE] for row in rows)
        frequency = largest[_FREQUENCY] if largest else None
        answer["shimmy_frequency_hz"] = frequency if frequency == frequency else None
        for k in (_DAMPING, _DAMPING_LINEAR):
            values = [row[k] for row in rows]
            # a corner without a damping needs more than the map's damping_max: no value is enough
            answer[_INTERPOLATED[k]] = None if any(x != x for x in values) else max(values)
        answer["speed_margin"] = None
        if self._speed_of is None:
            return answer, [], []
        others = [
            self._speed_of[c] for c in live if self._region[c] != worst or (self._stable[c] == 1) != stable
        ]
        edges = [
            (boundary, self._region[c] == worst, self._region[upper] == worst)
            for c in live
            if c in self._edges
            for boundary, upper in (self._edges[c],)
            if upper in live
        ]
        return answer, others, edges

    def _line_key(self, point_id: int) -> tuple[int, ...]:
        """Return the lattice line of towing speed through a point: its lattice indices on the other axes."""
        coords = self._coords[point_id]
        return coords[: self._speed_axis] + coords[self._speed_axis + 1 :]

    def _speed_boundaries(self) -> tuple[dict[tuple, list[float]], dict[int, tuple[float, int]]]:
        """Towing speeds [m/s] of the region boundaries along every lattice line of the speed axis.

        Keyed by the line (:meth:`_line_key`), and by the lower point of each pair of neighbours
        along the line (grid or refined points, in the order of speed) that holds one, with its upper
        neighbour. Between two neighbours of different regions the boundary is where the rightmost
        root's real part, interpolated linearly, crosses zero when linear stability differs between
        them (the Hopf boundary, to the accuracy of the roots, not of the points); otherwise (a
        nonlinear boundary, e.g. stable/bistable) half-way between them.
        """
        axis = self._speed_axis
        if axis is None or self._n[axis] == 1:
            return {}, {}
        members: dict[tuple, list[tuple[int, int]]] = {}
        for point_id, coords in enumerate(self._coords):
            members.setdefault(self._line_key(point_id), []).append((coords[axis], point_id))
        lines: dict[tuple, list[float]] = {}
        edges: dict[int, tuple[float, int]] = {}
        for key, on_line in members.items():
            on_line.sort()
            speeds = []
            for (_, a), (_, b) in zip(on_line, on_line[1:]):  # noqa: B905 - neighbours
                if self._region[a] == self._region[b]:
                    continue
                fraction = 0.5
                ra, rb = self._max_real[a], self._max_real[b]
                if self._stable[a] != self._stable[b] and ra == ra and rb == rb and ra != rb:
                    fraction = min(1.0, max(0.0, ra / (ra - rb)))
                boundary = self._speed_of[a] + fraction * (self._speed_of[b] - self._speed_of[a])
                edges[a] = (boundary, b)
                speeds.append(boundary)
            lines[key] = speeds
        return lines, edges

    def _speed_margin(self, point: list[float], nearest: int) -> float | None:
        """Signed distance [m/s] from the queried speed to the nearest region boundary (positive: above).

        Along the lattice line of towing speed through the nearest corner in the other axes; None
        where that line has no boundary or the map has no speed axis. A boundary cell's margin is
        the nearest of the cell's own (:meth:`_worst_of`).
        """
        axis = self._speed_axis
        if axis is None or self._n[axis] == 1:
            return None
        speed = point[axis]
        tie = self._tie
        best = None
        for boundary in self._boundaries[self._line_key(nearest)]:
            d = boundary - speed
            # of two equally near (within roundoff) the lower: a point on a grid line half-way between
            # two boundaries answers the same on either side of it
            if best is None or abs(d) < abs(best) - tie or (abs(d) <= abs(best) + tie and d < best):
                best = d
        return best


def _smallest(values) -> float | None:
    """Return the smallest of ``values`` that is not NaN, or None."""
    return min((x for x in values if x == x), default=None)


def _largest(values) -> float | None:
    """Return the largest of ``values`` that is not NaN, or None."""
    return max((x for x in values if x == x), default=None)
