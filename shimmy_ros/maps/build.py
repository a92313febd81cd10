"""Build a risk map over up to three parameter axes: chunks of grid points on processes or Dask, resumable."""

from __future__ import annotations

import datetime
import functools
import json
import os
from collections.abc import Callable, Mapping, Sequence

import numpy as np

from shimmy_ros import __version__
from shimmy_ros.analysis.sweep import GridAxis, SweepSpec, run_sweep
from shimmy_ros.errors import ParameterError
from shimmy_ros.maps.compute import MapSettings, risk_fields
from shimmy_ros.maps.pockets import DEFAULT_SAMPLES, root_pockets
from shimmy_ros.maps.refine import DEFAULT_DEPTH, DEFAULT_TOLERANCE, Refinement, refine
from shimmy_ros.maps.risk_map import RiskMap
from shimmy_ros.models import create_model

__all__ = ["CHUNKS_PER_WORKER", "MAX_CHUNK_POINTS", "add_root_pockets", "build_map", "default_chunk_points"]

# Every point is computed on its own timing, so a chunk saves little beyond numpy's per-call cost
# (delayed_tyre: 1.2x from 9 points to 1; rigid_caster, creep_tyre and brush_sliding step members in
# compiled loops: nothing) and the map is the same whatever the chunking. Small chunks keep the
# progress bar moving every few points and the last chunks balanced.
CHUNKS_PER_WORKER = 4
MAX_CHUNK_POINTS = 4


def default_chunk_points(total: int, workers: int) -> int:
    """Return the default points per chunk for ``total`` grid points on ``workers`` parallel workers."""
    return int(np.clip(np.ceil(total / (CHUNKS_PER_WORKER * max(workers, 1))), 1, MAX_CHUNK_POINTS))


def build_map(
    model_name: str,
    axes: Sequence[GridAxis],
    *,
    parameter_set: str | None = None,
    fixed: Mapping[str, float] | None = None,
    options: Mapping[str, str] | None = None,
    settings: MapSettings | None = None,
    workers: int | None = None,
    scheduler: str | None = None,
    checkpoint_dir: str | os.PathLike[str] | None = None,
    chunk_points: int | None = None,
    quiet: bool = False,
    command: str = "",
    log: Callable[[str], None] | None = None,
    refine_depth: int = DEFAULT_DEPTH,
    refine_tolerance: float = DEFAULT_TOLERANCE,
) -> RiskMap:
    """Compute :func:`~shimmy_ros.maps.compute.risk_fields` over the grid of ``axes`` (1 to 3 of them).

    ``checkpoint_dir`` keeps every finished chunk (keyed by a hash of model, parameters, grid and
    settings), so the same call after an interruption computes only the missing chunks;
    ``scheduler`` (``tcp://host:port``) runs the chunks on an existing Dask cluster. ``chunk_points``
    sets the size of one ensemble; by default at least :data:`CHUNKS_PER_WORKER` chunks per worker
    (``workers``, else the cluster's worker threads, else 1) and at most :data:`MAX_CHUNK_POINTS` points,
    so the progress moves in steps of a few per cent of the grid and no worker idles at the end.
    Then cells that hold a change are split ``refine_depth`` times (:mod:`~shimmy_ros.maps.refine`,
    ``refine_tolerance`` relative), each level's new points computed as one more sweep (checkpointed
    and distributed alike).
    """
    if not 1 <= len(axes) <= 3:
        raise ParameterError(f"a map has 1 to 3 grid axes, got {len(axes)}")
    fixed = dict(fixed or {})
    options = dict(options or {})
    spec = SweepSpec(model_name, parameter_set, fixed, options, tuple(axes))
    spec.check()
    base = create_model(model_name, parameter_set, fixed, options)
    missing = [n for n in ("caster_angle", "caster_rate") if n not in base.state_names()]
    if missing:
        raise ParameterError(f"model {model_name} has no caster ({', '.join(missing)}): no risk map")
    settings = settings or MapSettings()
    total = int(np.prod(spec.shape))
    if chunk_points is not None and chunk_points < 1:
        raise ParameterError(f"chunk_points must be >= 1, not {chunk_points}")
    asked_chunk = chunk_points

    def chunking(points: int):
        """Points per chunk of a sweep over ``points`` (a function of the cluster's slots on Dask)."""
        if asked_chunk is not None:
            return asked_chunk
        size = functools.partial(default_chunk_points, points)
        return size(workers or 1) if workers is not None or not scheduler else size

    what = f"risk_fields {__version__} " + json.dumps(settings.as_dict(), sort_keys=True)
    sweep = functools.partial(
        run_sweep,
        fn=functools.partial(risk_fields, settings=settings),
        what=what,
        workers=workers or 1,
        checkpoint_dir=checkpoint_dir,
        quiet=quiet,
        scheduler=scheduler,
        log=log,
    )
    fields = sweep(spec, chunk_points=chunking(total))

    def compute(level: int, points: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
        listed = SweepSpec(model_name, parameter_set, fixed, options, tuple(axes), listed=points)
        return sweep(listed, chunk_points=chunking(listed.shape[0]))

    refinement = refine(
        axes, fields, refine_depth, refine_tolerance, settings.micro_amplitude, compute, log=log
    )
    add_root_pockets(base, axes, fields, refinement, log=log)
    names = {a.name for a in axes}
    parameters = {k: float(np.asarray(v)) for k, v in base.params.items() if k not in names}
    units = {a.name: base.parameter(a.name).unit for a in axes}
    return RiskMap(
        model=model_name,
        parameter_set=parameter_set or "",
        parameters=parameters,
        options=options,
        axes=tuple(axes),
        fields=fields,
        settings=settings,
        refinement=refinement,
        units=units,
        package_version=__version__,
        command=command,
        created=datetime.datetime.now(datetime.UTC).isoformat(timespec="seconds"),
    )


def add_root_pockets(
    model, axes, grid_fields, refinement: Refinement, samples: int = DEFAULT_SAMPLES, log=None
) -> None:
    """Find the cells of a map holding a linear-stability pocket (:mod:`~shimmy_ros.maps.pockets`).

    ``model`` is the map's model point off the axes; the result is stored in ``refinement``.
    """
    from shimmy_ros.analysis.charts import rightmost_at

    def stable_at(points):
        return np.asarray(rightmost_at(model, **points)["max_real"]).ravel() < 0

    refinement.pockets = root_pockets(
        axes, grid_fields["linearly_stable"], refinement, stable_at, samples, log
    )
    refinement.pocket_samples = samples
