"""Grids of parameter points evaluated in chunks: progress on a terminal, resume after an interruption.

A sweep evaluates a function of a model ensemble (e.g. the rightmost characteristic roots) over the
Cartesian grid of up to three parameter axes. The grid is cut into chunks of points; each chunk is
one ensemble (numpy vectorises over it), one task for a process pool or a Dask cluster, and one file
in the optional checkpoint directory, keyed by a hash of what it computes, so a sweep that was
interrupted continues where it stopped and a changed sweep never reuses stale chunks.

Every chunk is written to the checkpoint as soon as it is done. A stop (SIGINT, SIGTERM, under a
:class:`~shimmy_ros.analysis.sweep_guard.SweepSession`) kills the local worker processes instead of
waiting for their chunks, or cancels the Dask tasks; a worker process or scheduler that goes away is
one :class:`~shimmy_ros.analysis.sweep_guard.SweepLostError` saying how many chunks the checkpoint keeps.
"""

from __future__ import annotations

import asyncio
import contextlib
import functools
import hashlib
import itertools
import json
import logging
import math
import os
import queue
import signal
import sys
from collections.abc import Callable, Mapping, Sequence
from concurrent.futures import FIRST_COMPLETED, CancelledError, ProcessPoolExecutor, wait
from concurrent.futures.process import BrokenProcessPool
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from shimmy_ros.analysis.sweep_guard import CheckpointLock, SweepLostError, active_session, chunk_files
from shimmy_ros.errors import ParameterError, ShimmyError
from shimmy_ros.models import create_model

__all__ = ["GridAxis", "SchedulerError", "SweepLostError", "SweepSpec", "parse_axis", "run_sweep"]


class SchedulerError(ShimmyError, ConnectionError):
    """The Dask scheduler of a sweep cannot be reached, or has no workers."""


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
    """What a sweep evaluates: a model (name, set, fixed parameters, options) over grid axes.

    ``listed`` (each axis parameter an array of one length) replaces the grid by those points: a
    map's refinement computes the points it adds this way, as one flat sweep.
    """

    model: str
    parameter_set: str | None
    fixed: Mapping[str, float]
    options: Mapping[str, str]
    axes: tuple[GridAxis, ...]
    listed: Mapping[str, np.ndarray] | None = None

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
        """Grid shape, one dimension per axis in order (listed points: their number)."""
        if self.listed is not None:
            return (int(np.asarray(next(iter(self.listed.values()))).size),)
        return tuple(a.n for a in self.axes)

    def points(self) -> dict[str, np.ndarray]:
        """Return each axis parameter at every grid point, flattened in C order (or the listed points)."""
        if self.listed is not None:
            return {a.name: np.asarray(self.listed[a.name], dtype=float).ravel() for a in self.axes}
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
                "listed": None
                if self.listed is None
                else hashlib.sha256(
                    np.stack([np.asarray(v, dtype=float) for v in self.points().values()]).tobytes()
                ).hexdigest(),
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
    chunk_points: int | Callable[[int], int] = 500,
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
    chunk_points : int or callable
        Grid points per ensemble (one task, one checkpoint file), or a function of the number of
        tasks that run at once (``workers``, or the Dask cluster's threads) returning it.
    workers : int
        Processes on this machine (1 = in this process).
    checkpoint_dir : path, optional
        Directory for finished chunks, each written as soon as it is done; a rerun with the same spec
        skips them (resume). Locked for the sweep (:class:`~shimmy_ros.analysis.sweep_guard.CheckpointLock`).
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

    Raises
    ------
    SweepLostError
        A worker process or the scheduler went away; the finished chunks stay in the checkpoint.
    SchedulerError
        The scheduler cannot be reached or has no workers (nothing is left in ``checkpoint_dir``).
    """
    session = active_session()
    points = spec.points()
    total = int(np.prod(spec.shape))
    with contextlib.ExitStack() as stack:
        if checkpoint_dir and not (session is not None and session.holds(checkpoint_dir)):
            stack.enter_context(CheckpointLock(checkpoint_dir, note=log))
        backend = stack.enter_context(_Dask(scheduler) if scheduler else _Processes(workers))
        size = int(chunk_points(backend.slots) if callable(chunk_points) else chunk_points)
        if size < 1:
            raise ParameterError(f"chunk_points must be >= 1, not {size}")
        bounds = [(i, min(i + size, total)) for i in range(0, total, size)]
        # The chunk size fixes which points a checkpoint file holds: part of the key.
        store = Path(checkpoint_dir) / spec.key(f"{what} chunks of {size}") if checkpoint_dir else None
        if store is not None and not store.exists():
            store.mkdir(parents=True)
            stack.callback(_remove_if_empty, store)  # a sweep that finished nothing leaves nothing
        if session is not None:
            session.track(store, len(bounds))
        results: dict[int, dict[str, np.ndarray]] = {}
        todo = []
        for index, (lo, hi) in enumerate(bounds):
            path = store / f"chunk_{index:06d}.npz" if store is not None else None
            if path is not None and path.exists():
                with np.load(path) as data:
                    results[index] = {k: data[k] for k in data.files}
            else:
                todo.append((index, {k: v[lo:hi] for k, v in points.items()}))
        line = f"{len(results)} of {len(bounds)} chunks from the checkpoint, {len(todo)} to compute"
        if log is not None:
            log(line)
        elif session is not None and results:  # a command that logs nothing else still says it resumed
            session.log(line)
        bar = _progress(total, quiet)
        if bar is not None:
            stack.callback(bar.close)
            bar.update(sum(hi - lo for i, (lo, hi) in enumerate(bounds) if i in results))
        writing = session.deferred_stop if session is not None else contextlib.nullcontext

        def finished(index: int, out: dict[str, np.ndarray]) -> None:
            results[index] = out
            if store is not None:
                with writing():  # a stop waits for this chunk's file: it is kept
                    tmp = store / f"chunk_{index:06d}.tmp.npz"
                    np.savez(tmp, **out)
                    tmp.replace(store / f"chunk_{index:06d}.npz")  # a chunk file is complete or absent
            if bar is not None:
                lo, hi = bounds[index]
                bar.update(hi - lo)

        try:
            backend.run(spec, fn, todo, finished, session)
        except SweepLostError as exc:
            kept = chunk_files(store)
            if store is None:
                where = "no checkpoint directory: a rerun starts over"
            elif not kept:
                where = f"no chunk had finished (0 of {len(bounds)}): a rerun starts over"
            else:
                where = f"{kept} of {len(bounds)} chunks are kept in {checkpoint_dir}: a rerun resumes"
            raise SweepLostError(f"lost {exc}; {where}") from None
    ordered = [results[i] for i in range(len(bounds))]
    return {
        k: np.concatenate([r[k] for r in ordered]).reshape(spec.shape + ordered[0][k].shape[1:])
        for k in ordered[0]
    }


def _remove_if_empty(directory: Path) -> None:
    with contextlib.suppress(OSError):
        directory.rmdir()


def _worker_init() -> None:
    """Leave the stop to the main process: it kills its workers (a Ctrl-C at a terminal reaches them too)."""
    signal.set_wakeup_fd(-1)  # inherited through fork: the main process's watchdog pipe
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, signal.SIG_DFL)


def _kill_workers(pool: ProcessPoolExecutor) -> None:
    """SIGKILL every worker process of ``pool`` without waiting for it (safe from any thread)."""
    # ProcessPoolExecutor ends busy workers only from Python 3.14 on (kill_workers); before, through
    # its process table.
    with contextlib.suppress(Exception):
        for process in list((getattr(pool, "_processes", None) or {}).values()):
            with contextlib.suppress(Exception):
                process.kill()


class _Processes:
    """Chunks in this process (1 worker) or in a pool of local processes, a bounded number queued."""

    def __init__(self, workers: int):
        self.slots = max(int(workers), 1)

    def __enter__(self) -> _Processes:
        return self

    def __exit__(self, *exc) -> None:
        pass

    def run(self, spec, fn, todo: Sequence, finished, session) -> None:
        if self.slots == 1:
            for index, chunk in todo:
                finished(index, _evaluate((spec, fn, chunk)))
            return
        if not todo:
            return
        pool = ProcessPoolExecutor(max_workers=min(self.slots, len(todo)), initializer=_worker_init)
        kill = functools.partial(_kill_workers, pool)
        pending = iter(todo)
        running: dict = {}

        def refill() -> None:
            # Two per worker: none idles between chunks, and a stop has little queued to cancel.
            for index, chunk in itertools.islice(pending, 2 * self.slots - len(running)):
                running[pool.submit(_evaluate, (spec, fn, chunk))] = index

        try:
            with session.on_stop(kill) if session is not None else contextlib.nullcontext():
                refill()
                while running:
                    done, _ = wait(running, return_when=FIRST_COMPLETED)
                    for future in done:
                        index = running.pop(future)
                        try:
                            out = future.result()
                        except BrokenProcessPool:
                            raise SweepLostError(
                                "a worker process (it ended abruptly: killed, or out of memory)"
                            ) from None
                        finished(index, out)
                    refill()
        except BaseException:
            kill()  # terminated, not waited for: a stop ends within seconds, not after the chunks running
            pool.shutdown(wait=False, cancel_futures=True)
            raise
        pool.shutdown(wait=True)


class _Dask:
    """Chunks on an existing Dask cluster, a bounded number in flight."""

    def __init__(self, address: str):
        self.address = address
        self.slots = 1
        self.client = None

    def __enter__(self) -> _Dask:
        try:
            from distributed import Client
        except ImportError:
            raise ParameterError(
                "--scheduler needs dask.distributed (pip install 'dask[distributed]')"
            ) from None
        try:
            # The connect timeout is Dask's (distributed.comm.timeouts.connect, 30 s by default).
            self.client = Client(self.address, set_as_default=False)
        except (OSError, ValueError) as exc:
            raise SchedulerError(
                f"cannot reach the Dask scheduler at {self.address}: {_first_line(exc)}"
            ) from None
        try:
            self.slots = sum(self.client.nthreads().values())
            if not self.slots:
                raise SchedulerError(f"the Dask scheduler at {self.address} has no workers")
        except BaseException:
            self._close()
            raise
        return self

    def __exit__(self, kind, exc, tb) -> None:
        self._close(quiet=kind is not None)

    def _close(self, quiet: bool = True) -> None:
        client, self.client = self.client, None
        if client is None:
            return
        # After a loss or a stop, closing cancels the client's reconnection, which distributed logs as
        # a traceback: the caller's one line says what happened.
        if quiet:
            logging.disable(logging.CRITICAL)
        try:
            with contextlib.suppress(Exception):
                client.close(timeout=2)
        finally:
            if quiet:
                logging.disable(logging.NOTSET)

    def run(self, spec, fn, todo: Sequence, finished, session) -> None:
        client = self.client
        pending = iter(todo)
        running: dict = {}
        done: queue.SimpleQueue = queue.SimpleQueue()

        def refill() -> None:
            for index, chunk in itertools.islice(pending, 2 * self.slots - len(running)):
                future = client.submit(_evaluate, (spec, fn, chunk), pure=False)
                running[future] = index
                future.add_done_callback(done.put)  # called in a thread of the client

        try:
            refill()
            while running:
                try:
                    future = done.get(timeout=1.0)
                except queue.Empty:
                    # Tasks submitted while the client reconnects wait for its 30 s timeout: a client
                    # that lost its scheduler is a loss now.
                    if client.status != "running":
                        raise SweepLostError(
                            f"the Dask scheduler at {self.address} (connection closed)"
                        ) from None
                    continue
                finished(running.pop(future), self._result(future))
                refill()
        except BaseException:
            with contextlib.suppress(Exception):
                client.cancel(list(running))
            raise

    def _result(self, future):
        from distributed.scheduler import KilledWorker

        try:
            return future.result()
        except KilledWorker as exc:
            raise SweepLostError(f"the Dask workers running a chunk ({_first_line(exc)})") from None
        except (CancelledError, asyncio.CancelledError) as exc:
            reason = getattr(exc, "reason", "") or str(exc)
            if "connection-lost" in reason or self.client.status not in ("running", "newly-created"):
                raise SweepLostError(f"the Dask scheduler at {self.address} (connection closed)") from None
            raise SweepLostError(f"a chunk's task on the Dask cluster at {self.address} ({reason})") from None
        except OSError:  # the comm to the scheduler broke while fetching the result
            raise SweepLostError(f"the Dask scheduler at {self.address} (connection closed)") from None


def _first_line(exc: BaseException) -> str:
    text = str(exc).strip()
    return text.splitlines()[0] if text else type(exc).__name__
