"""Linear stability inside a map's cells: pockets the corners cannot see.

The delay models' linear stability has lobes narrower than any affordable map cell at low speeds
(beregi2019brush's brush tyre at l = 0.1447 m: the rightmost root's real part goes +0.16, -0.84,
+0.21 1/s between 0.100 and 0.125 m/s, and below 0.05 m/s the lobes are 0.5-2 mm/s wide), so a
cell whose corners agree can hold an unstable pocket. The roots cost milliseconds, the runs of a
map point seconds: every final cell of a map (:func:`leaves`) is sampled at the interior points of
a ``samples`` x ``samples`` sub-lattice, and a cell where the linear stability of a sample differs
from its corners' is *unresolved*, answered conservatively by the query (linearly unstable), as is
every cell touching such a cell: pockets narrower than the sampling crowd there (the brush tyre's
lobes below 0.05 m/s). One that hides elsewhere, narrower than the sub-lattice and away from every
pocket found, is not found.
"""

from __future__ import annotations

import itertools
from collections.abc import Callable, Sequence
from typing import TYPE_CHECKING

import numpy as np

from shimmy_ros.maps.refine import Refinement, lattice_values

if TYPE_CHECKING:
    from shimmy_ros.analysis.sweep import GridAxis

__all__ = ["DEFAULT_SAMPLES", "leaves", "root_pockets"]

DEFAULT_SAMPLES = 3
_BATCH = 4096  # roots per call: the delay models' matrices are large


def leaves(axes: Sequence[GridAxis], refinement: Refinement) -> list[tuple[tuple[int, ...], int]]:
    """Return every final cell of the map as (lowest corner's lattice index, size in lattice units).

    A cell is split where its centre is a point of the map (as the query descends).
    """
    scale = 2**refinement.depth
    shape = [a.n for a in axes]
    active = [i for i, n in enumerate(shape) if n > 1]
    points = {tuple(r) for r in refinement.index.tolist()}
    out = []
    todo = [
        (tuple(i * scale for i in lo), scale)
        for lo in itertools.product(*(range(max(n - 1, 1)) for n in shape))
    ]
    while todo:
        lo, size = todo.pop()
        half = size // 2
        centre = tuple(c + (half if i in active else 0) for i, c in enumerate(lo))
        if size > 1 and active and centre in points:
            for bits in itertools.product((0, 1), repeat=len(active)):
                child = list(lo)
                for bit, i in zip(bits, active, strict=True):
                    child[i] += bit * half
                todo.append((tuple(child), half))
        else:
            out.append((lo, size))
    return sorted(out)


def root_pockets(
    axes: Sequence[GridAxis],
    grid_stable: np.ndarray,
    refinement: Refinement,
    stable_at: Callable[[dict[str, np.ndarray]], np.ndarray],
    samples: int = DEFAULT_SAMPLES,
    log: Callable[[str], None] | None = None,
) -> np.ndarray:
    """Return the final cells (lowest corner's lattice index, size) holding a linear-stability pocket.

    ``grid_stable`` is the grid's ``linearly_stable`` field; ``stable_at(points)`` the linear
    stability (bool) of straight rolling at the points (each axis parameter an array). Shape
    (cells, axes + 1): the lattice index, then the size.
    """
    scale = 2**refinement.depth
    shape = [a.n for a in axes]
    active = [i for i, n in enumerate(shape) if n > 1]
    stable = {}
    for grid_index in itertools.product(*(range(n) for n in shape)):
        stable[tuple(i * scale for i in grid_index)] = bool(grid_stable[grid_index])
    for row, index in enumerate(refinement.index.tolist()):
        stable[tuple(index)] = bool(refinement.fields["linearly_stable"][row])
    cells = [
        (lo, size)
        for lo, size in leaves(axes, refinement)
        if len({stable[_corner(lo, size, bits, active)] for bits in _corners(active)}) == 1
    ]
    fractions = (np.arange(samples) + 0.5) / samples
    offsets = np.array(list(itertools.product(fractions, repeat=len(active))))  # (samples^d, d)
    positions = []
    for lo, size in cells:
        at = np.tile(np.asarray(lo, dtype=float), (offsets.shape[0], 1))
        at[:, active] += offsets * size
        positions.append(at)
    if not positions:
        return np.zeros((0, len(axes) + 1), dtype=np.int64)
    flat = np.concatenate(positions)
    values = lattice_values(axes, flat, refinement.depth)  # fractional lattice positions are fine
    verdict = np.concatenate(
        [
            stable_at({k: v[i : i + _BATCH] for k, v in values.items()})
            for i in range(0, flat.shape[0], _BATCH)
        ]
    ).reshape(len(cells), offsets.shape[0])
    pocket = {
        (lo, size)
        for (lo, size), row in zip(cells, verdict, strict=True)
        if np.any(row != stable[_corner(lo, size, (0,) * len(active), active)])
    }
    # A pocket narrower than the sampling hides best where lobes crowd, next to one it found: every
    # cell touching a cell with a pocket is unresolved too.
    uniform = set(cells)
    buckets: dict[tuple[int, ...], list] = {}
    for c in sorted(pocket):
        buckets.setdefault(tuple(x // scale for x in c[0]), []).append(c)
    touching = {c for c in uniform if c not in pocket and _touches_any(c, buckets, active, scale)}
    found = [list(lo) + [size] for lo, size in sorted(pocket | touching)]
    if log is not None:
        log(
            f"linear stability sampled at {flat.shape[0]} points inside {len(cells)} cells: "
            f"{len(pocket)} hold a pocket, {len(touching)} more touch one"
        )
    return np.array(found, dtype=np.int64).reshape(len(found), len(axes) + 1)


def _touches_any(cell, buckets, active, scale) -> bool:
    """Return whether the closed box of ``cell`` meets that of a cell in ``buckets`` (by grid cell)."""
    lo, size = cell
    home = [x // scale for x in lo]
    for shift in itertools.product((-1, 0, 1), repeat=len(active)):
        key = list(home)
        for d, i in zip(shift, active, strict=True):
            key[i] += d
        for other_lo, other_size in buckets.get(tuple(key), ()):
            if all(other_lo[i] <= lo[i] + size and lo[i] <= other_lo[i] + other_size for i in active):
                return True
    return False


def _corners(active: Sequence[int]):
    return itertools.product((0, 1), repeat=len(active))


def _corner(lo: tuple[int, ...], size: int, bits: Sequence[int], active: Sequence[int]) -> tuple[int, ...]:
    out = list(lo)
    for bit, i in zip(bits, active, strict=True):
        out[i] += bit * size
    return tuple(out)
