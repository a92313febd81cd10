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
from shimmy_ros.maps.risk_map import RiskMap
from shimmy_ros.models import create_model

__all__ = ["build_map"]


def build_map(
    model_name: str,
    axes: Sequence[GridAxis],
    *,
    parameter_set: str | None = None,
    fixed: Mapping[str, float] | None = None,
    options: Mapping[str, str] | None = None,
    settings: MapSettings | None = None,
    workers: int = 1,
    scheduler: str | None = None,
    checkpoint_dir: str | os.PathLike[str] | None = None,
    chunk_points: int | None = None,
    quiet: bool = False,
    command: str = "",
    log: Callable[[str], None] | None = None,
) -> RiskMap:
    """Compute :func:`~shimmy_ros.maps.compute.risk_fields` over the grid of ``axes`` (1 to 3 of them).

    ``checkpoint_dir`` keeps every finished chunk (keyed by a hash of model, parameters, grid and
    settings), so the same call after an interruption computes only the missing chunks;
    ``scheduler`` (``tcp://host:port``) runs the chunks on an existing Dask cluster. ``chunk_points``
    (default: one chunk per worker, at most 64 points) sets the size of one ensemble.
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
    if chunk_points is None:
        # A chunk pays per bisection round, not per point (numpy's call overhead, compiled loops'
        # start-up), so as few chunks as keep every worker busy, at most 64 points each (resume
        # granularity, load balance).
        chunk_points = int(np.clip(np.ceil(total / max(workers, 1)), 1, 64))
    # The chunk size fixes which points a checkpoint file holds: part of the key.
    what = f"risk_fields {__version__} chunks of {chunk_points} " + json.dumps(
        settings.as_dict(), sort_keys=True
    )
    fields = run_sweep(
        spec,
        functools.partial(risk_fields, settings=settings),
        what,
        chunk_points=chunk_points,
        workers=workers,
        checkpoint_dir=checkpoint_dir,
        quiet=quiet,
        scheduler=scheduler,
        log=log,
    )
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
        units=units,
        package_version=__version__,
        command=command,
        created=datetime.datetime.now(datetime.UTC).isoformat(timespec="seconds"),
    )
