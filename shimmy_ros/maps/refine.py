"""Adaptive refinement of a risk map: grid cells that hold a change are split, to a stated depth.

A cell is split when its corners disagree in region or linear stability (a region or Hopf boundary
runs through it), when a threshold or the stable cycle exists at some corners and not at others (a
fold of cycles), or when the kick or angle threshold, or the stable cycle amplitude (above the
micro-shimmy size), differs between its corners by more than ``tolerance`` (relative). Splitting
halves the cell along every axis of the grid that has more than one point (a quadtree over two
axes); the new points are computed like grid points. After ``depth`` levels a cell that would still
be split is *unresolved*: a query there answers conservatively (:mod:`shimmy_ros.maps.query`).

Points are addressed on the map's finest lattice: grid index ``i`` of an axis is lattice index
``i * 2**depth``, a point half-way between two grid points at the first level ``i * 2**depth +
2**(depth - 1)``, and so on; the lattice indices are integers, so every point has one address.
"""

from __future__ import annotations

import itertools
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np

from shimmy_ros.errors import ParameterError

if TYPE_CHECKING:
    from shimmy_ros.analysis.sweep import GridAxis

__all__ = ["DEFAULT_DEPTH", "DEFAULT_TOLERANCE", "MAX_DEPTH", "Refinement", "cell_unresolved", "refine"]

DEFAULT_DEPTH = 2
DEFAULT_TOLERANCE = 0.1
MAX_DEPTH = 6
_JUMPS = ("kick_threshold", "angle_threshold")


@dataclass
class Refinement:
    """Points added by refinement: lattice indices ``index`` (m, axes) and each field's values (m,)."""

    depth: int = 0
    tolerance: float = DEFAULT_TOLERANCE
    index: np.ndarray = field(default_factory=lambda: np.zeros((0, 0), dtype=np.int64))
    fields: dict[str, np.ndarray] = field(default_factory=dict)
    # final cells whose interior holds a linear-stability pocket (maps.pockets): lattice index, size
    pockets: np.ndarray = field(default_factory=lambda: np.zeros((0, 0), dtype=np.int64))
    pocket_samples: int = 0

    @property
    def size(self) -> int:
        """Number of refined points."""
        return int(self.index.shape[0])


def lattice_values(axes: Sequence[GridAxis], index: np.ndarray, depth: int) -> dict[str, np.ndarray]:
    """Return each axis parameter [SI] at the lattice points ``index`` (m, axes)."""
    scale = 2**depth
    out = {}
    for a, axis in enumerate(axes):
        step = (axis.hi - axis.lo) / (axis.n - 1) if axis.n > 1 else 0.0
        out[axis.name] = axis.lo + (index[:, a] / scale) * step
    return out


def cell_unresolved(corners: Sequence[dict], tolerance: float, micro_amplitude: float) -> bool:
    """Whether a cell whose corners hold the field values ``corners`` holds a change to resolve."""
    first = corners[0]
    kind = (int(first["region"]), int(first["linearly_stable"]))
    if any((int(c["region"]), int(c["linearly_stable"])) != kind for c in corners[1:]):
        return True
    for name in _JUMPS + ("stable_cycle_amplitude",):
        values = [float(c[name]) for c in corners]
        finite = [v for v in values if v == v]
        if not finite:
            continue
        if len(finite) != len(values):
            return True  # a threshold or a cycle appears inside the cell: a fold of cycles
        hi, lo = max(finite), min(finite)
        if name == "stable_cycle_amplitude":
            if hi > micro_amplitude and hi - lo > tolerance * hi:
                return True
        elif hi > (1.0 + tolerance) * lo:
            return True
    return False


def refine(
    axes: Sequence[GridAxis],
    grid_fields: dict[str, np.ndarray],
    depth: int,
    tolerance: float,
    micro_amplitude: float,
    compute: Callable[[int, dict[str, np.ndarray]], dict[str, np.ndarray]],
    log: Callable[[str], None] | None = None,
) -> Refinement:
    """Split the cells of the grid that hold a change, ``depth`` times; return the points added.

    ``compute(level, points)`` returns the map fields at the points (each axis parameter an array
    of shape (m,)); the points of one level are computed together, in lattice order.
    """
    if not 0 <= depth <= MAX_DEPTH:
        raise ParameterError(f"the refinement depth must be 0 to {MAX_DEPTH}, not {depth}")
    if not tolerance > 0:
        raise ParameterError(f"the refinement tolerance must be > 0, not {tolerance}")
    shape = tuple(a.n for a in axes)
    names = list(grid_fields)
    scale = 2**depth
    active = [i for i, n in enumerate(shape) if n > 1]
    table: dict[tuple[int, ...], dict] = {}
    for flat, grid_index in enumerate(itertools.product(*(range(n) for n in shape))):
        table[tuple(i * scale for i in grid_index)] = {k: grid_fields[k].ravel()[flat] for k in names}
    leaves = [
        tuple(i * scale for i in lo) for lo in itertools.product(*(range(max(n - 1, 1)) for n in shape))
    ]
    added_index: list[tuple[int, ...]] = []
    added: dict[str, list] = {k: [] for k in names}
    size = scale
    for level in range(1, depth + 1):
        corner_offsets = [
            _offset(bits, active, len(shape), size) for bits in itertools.product((0, 1), repeat=len(active))
        ]
        split = [
            lo
            for lo in leaves
            if cell_unresolved([table[_add(lo, off)] for off in corner_offsets], tolerance, micro_amplitude)
        ]
        half = size // 2
        lattice = [
            _offset(k, active, len(shape), half) for k in itertools.product((0, 1, 2), repeat=len(active))
        ]
        new = sorted({_add(lo, off) for lo in split for off in lattice} - table.keys())
        if log is not None:
            log(f"refinement level {level} of {depth}: {len(split)} cells split, {len(new)} new points")
        if new:
            index = np.array(new, dtype=np.int64)
            values = compute(level, lattice_values(axes, index, depth))
            for row, point in enumerate(new):
                table[point] = {k: np.asarray(values[k])[row] for k in names}
                added_index.append(point)
                for k in names:
                    added[k].append(np.asarray(values[k])[row])
        children = [
            _offset(bits, active, len(shape), half) for bits in itertools.product((0, 1), repeat=len(active))
        ]
        leaves = [_add(lo, off) for lo in split for off in children]
        size = half
    index = np.array(added_index, dtype=np.int64).reshape(len(added_index), len(shape))
    fields = {k: np.array(added[k], dtype=grid_fields[k].dtype) for k in names}
    return Refinement(depth=depth, tolerance=float(tolerance), index=index, fields=fields)


def _offset(bits: Sequence[int], active: Sequence[int], dims: int, size: int) -> tuple[int, ...]:
    out = [0] * dims
    for b, axis in zip(bits, active, strict=True):
        out[axis] = b * size
    return tuple(out)


def _add(a: tuple[int, ...], b: tuple[int, ...]) -> tuple[int, ...]:
    return tuple(x + y for x, y in zip(a, b, strict=True))
