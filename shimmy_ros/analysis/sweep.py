"""Grids of parameter points evaluated in chunks: progress on a terminal, resume after an interruption.

A sweep evaluates a function of a model ensemble (e.g. the rightmost characteristic roots) over the
Cartesian grid of up to three parameter axes. The grid is cut into chunks of points; each chunk is
one ensemble (numpy vectorises over it), one task for a process pool or a Dask cluster, and one file
in the optional checkpoint directory, keyed by a hash of what it computes, so a sweep that was
interrupted continues where it stopped and a changed sweep never reuses stale chunks.
"""

from __future__ import annotations

import hashlib
import json
import math
import os
import sys
from collections.abc import Callable, Mapping, Sequence
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from shimmy_ros.errors import ParameterError
from shimmy_ros.models import create_model

__all__ = ["GridAxis", "SweepSpec", "parse_axis", "run_sweep"]


@dataclass(frozen=True)
class GridAxis:
    """One axis of a grid: ``n`` equally spaced values of parameter ``name`` from ``lo`` to ``hi``."""

    name: str
    lo: float
    hi: float
    n: int

    def __post_init__(self) -> None:
        """Refuse a grid that cannot be built."""
        if not (math.isfinite(self.lo) and math.isfinite(self.hi)):
            raise ParameterError(f"axis {self.name}: bounds must be finite, got {self.lo:g}:{self.hi:g}")
        if self.n < 1 or (self.n > 1 and not self.hi > self.lo):
            raise ParameterError(
                f"axis {self.name}: need N >= 1 points and HI > LO (or N = 1), "
                f"got {self.lo:g}:{self.hi:g}:{self.n}"
            )

    @property
    def values(self) -> np.ndarray:
        """The axis values (SI units of the parameter)."""
        return np.linspace(self.lo, self.hi, self.n) if self.n > 1 else np.array([self.lo])


def parse_axis(text: str) -> GridAxis:
    """Parse ``NAME=LO:HI:N`` (e.g. ``towing_speed=0.1:2:200``) into a :class:`GridAxis`."""
    name, sep, spec = text.partition("=")
    parts = spec.split(":")
    if not sep or not name.strip() or len(parts) != 3:
        raise ParameterError(f"a grid axis is NAME=LO:HI:N, got '{text}'")
    try:
        lo, hi, n = float(parts[0]), float(parts[1]), int(parts[2])
    except ValueError:
        raise ParameterError(f"a grid axis is NAME=LO:HI:N with numbers, got '{text}'") from None
    return GridAxis(name.strip(), lo, hi, n)


@dataclass(frozen=True)
class SweepSpec:
    """What a sweep evaluates: a model (name, set, fixed parameters, options) over grid axes."""

    model: str
    parameter_set: str | None
    fixed: Mapping[str, float]
    options: Mapping[str, str]
    axes: tuple[GridAxis, ...]

    def check(self) -> None:
        """Raise ParameterError for an unknown or repeated axis parameter, or a bad model/point."""
        names = [a.name for a in self.axes]
        if len(set(names)) != len(names):
            raise ParameterError(f"grid axes repeat a parameter: {', '.join(names)}")
        base = create_model(self.model, self.parameter_set, dict(self.fixed), dict(self.options))
        known = {p.name for p in base.parameters}
        unknown = [n for n in names if n not in known]
        if unknown:
            raise ParameterError(
                f"model {self.model} has no parameter {', '.join(unknown)}; "
                f"its parameters: {', '.join(sorted(known))}"
            )
        # Every corner of the grid must be a valid parameter point (the model's ranges).
        corners = {a.name: np.array([a.lo, a.hi]) for a in self.axes}
        mesh = np.meshgrid(*corners.values(), indexing="ij")
        create_model(
            self.model,
            self.parameter_set,
            {**self.fixed, **dict(zip(corners, mesh, strict=True))},
            dict(self.options),
        )

    @property
    def shape(self) -> tuple[int, ...]:
        """Grid shape, one dimension per axis in order."""
        return tuple(a.n for a in self.axes)

    def points(self) -> dict[str, np.ndarray]:
        """Return each axis parameter at every grid point, flattened in C order."""
        mesh = np.meshgrid(*(a.values for a in self.axes), indexing="ij")
        return {a.name: m.ravel() for a, m in zip(self.axes, mesh, strict=True)}

    def key(self, what: str) -> str:
        """Return a hash of the sweep and ``what`` it computes (checkpoint file names)."""
        payload = json.dumps(
            {
                "model": self.model,
                "set": self.parameter_set,
                "fixed": {k: float(v) for k, v in sorted(self.fixed.items())},
                "options": dict(sorted(self.options.items())),
                "axes": [[a.name, a.lo, a.hi, a.n] for a in self.axes],
                "what": what,
            },
            sort_keys=True,
        )
        return hashlib.sha256(payload.encode()).hexdigest()[:16]


ChunkFunction = Callable[[object], dict[str, np.ndarray]]


def _evaluate(args) -> dict[str, np.ndarray]:
    spec, fn, chunk = args
    model = create_model(spec.model, spec.parameter_set, {**spec.fixed, **chunk}, dict(spec.options))
    return fn(model)


def _progress(total: int, quiet: bool):
    """Return a tqdm bar on a terminal (stderr), or None."""
    if quiet or not sys.stderr.isatty():
        return None
    try:
        from tqdm import tqdm
    except ImportError:  # progress is a convenience; the sweep runs without it
        return None
    return tqdm(total=total, unit="pt", file=sys.stderr, smoothing=0.1)


def run_sweep(
    spec: SweepSpec,
    fn: ChunkFunction,
    what: str,
    chunk_points: int = 500,
    workers: int = 1,
    checkpoint_dir: str | os.PathLike[str] | None = None,
    quiet: bool = False,
    scheduler: str | None = None,
    log: Callable[[str], None] | None = None,
) -> dict[str, np.ndarray]:
    """Evaluate ``fn(model_ensemble)`` over the grid of ``spec``; return its arrays shaped like the grid.

    Parameters
    ----------
    spec : SweepSpec
        Model and grid.
    fn : callable
        Picklable function of a model ensemble of shape ``(k,)`` returning arrays of shape ``(k, ...)``.
    what : str
        Name of what ``fn`` computes (part of the checkpoint key: change it when ``fn`` changes).
    chunk_points : int
        Grid points per ensemble (one task, one checkpoint file).
    workers : int
        Processes on this machine (1 = in this process).
    checkpoint_dir : path, optional
        Directory for finished chunks; a rerun with the same spec skips them (resume).
    quiet : bool
        No progress bar (``--json`` mode).
    scheduler : str, optional
        Address of a Dask scheduler (``tcp://host:8786``): the chunks run there instead.
    log : callable, optional
        Called with a line saying how many chunks came from the checkpoint and how many are computed.

    Returns
    -------
    dict of numpy.ndarray
        Each key of ``fn``'s result with shape ``spec.shape + trailing``.
    """
    points = spec.points()
    total = int(np.prod(spec.shape))
    bounds = [(i, min(i + chunk_points, total)) for i in range(0, total, chunk_points)]
    store = Path(checkpoint_dir) / spec.key(what) if checkpoint_dir else None
    if store is not None:
        store.mkdir(parents=True, exist_ok=True)
    results: dict[int, dict[str, np.ndarray]] = {}
    todo = []
    for index, (lo, hi) in enumerate(bounds):
        path = store / f"chunk_{index:06d}.npz" if store is not None else None
        if path is not None and path.exists():
            with np.load(path) as data:
                results[index] = {k: data[k] for k in data.files}
        else:
            todo.append((index, {k: v[lo:hi] for k, v in points.items()}))
    if log is not None:
        log(f"{len(bounds) - len(todo)} of {len(bounds)} chunks from the checkpoint, {len(todo)} to compute")
    bar = _progress(total, quiet)
    if bar is not None:
        bar.update(sum(hi - lo for i, (lo, hi) in enumerate(bounds) if i in results))

    def finished(index: int, out: dict[str, np.ndarray]) -> None:
        results[index] = out
        if store is not None:
            tmp = store / f"chunk_{index:06d}.tmp.npz"
            np.savez(tmp, **out)
            tmp.replace(store / f"chunk_{index:06d}.npz")  # a chunk file is complete or absent
        if bar is not None:
            lo, hi = bounds[index]
            bar.update(hi - lo)

    try:
        if scheduler:
            _run_on_dask(scheduler, spec, fn, todo, finished)
        elif workers > 1 and len(todo) > 1:
            with ProcessPoolExecutor(max_workers=workers) as pool:
                futures = {pool.submit(_evaluate, (spec, fn, chunk)): i for i, chunk in todo}
                # In completion order: a chunk is stored as soon as it is done, so a kill loses only
                # the chunks still running.
                for future in as_completed(futures):
                    finished(futures[future], future.result())
        else:
            for index, chunk in todo:
                finished(index, _evaluate((spec, fn, chunk)))
    finally:
        if bar is not None:
            bar.close()
    ordered = [results[i] for i in range(len(bounds))]
    return {
        k: np.concatenate([r[k] for r in ordered]).reshape(spec.shape + ordered[0][k].shape[1:])
        for k in ordered[0]
    }


def _run_on_dask(address: str, spec: SweepSpec, fn: ChunkFunction, todo: Sequence, finished) -> None:
    """Run the chunks on the Dask scheduler at ``address``, a bounded number in flight."""
    try:
        from dask.distributed import Client, as_completed
    except ImportError:
        raise ParameterError("--scheduler needs dask.distributed (pip install 'dask[distributed]')") from None
    with Client(address) as client:
        futures = {client.submit(_evaluate, (spec, fn, chunk), pure=False): index for index, chunk in todo}
        for future in as_completed(futures):
            finished(futures[future], future.result())
