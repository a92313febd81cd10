"""The risk map of an identified parameter set, its provenance the identification (``--build-map``)."""

from __future__ import annotations

import math
from collections.abc import Sequence

from shimmy_ros.analysis.sweep import GridAxis
from shimmy_ros.identify.fit import Identification
from shimmy_ros.identify.output import fitted_values, identification_source
from shimmy_ros.maps.build import build_map
from shimmy_ros.maps.risk_map import RiskMap

__all__ = ["build_fitted_map", "map_fixed_parameters"]


def map_fixed_parameters(fit: Identification, axes: Sequence[GridAxis]) -> dict[str, float]:
    """Return the fitted set's parameters off the grid's axes: the fitted values and the set's others."""
    names = {a.name for a in axes}
    return {k: v for k, v in fitted_values(fit).items() if k not in names}


def _json_safe(value):
    """Return ``value`` with non-finite floats as None: the provenance is JSON for any reader."""
    if isinstance(value, dict):
        return {k: _json_safe(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_json_safe(v) for v in value]
    if isinstance(value, float) and not math.isfinite(value):
        return None
    return value


def build_fitted_map(
    fit: Identification,
    axes: Sequence[GridAxis],
    *,
    name: str,
    bags: Sequence[tuple[str, str]] = (),
    command: str = "",
    **build_options,
) -> RiskMap:
    """Build the risk map of ``fit``'s parameter set over ``axes`` (:func:`~shimmy_ros.maps.build.build_map`).

    Every parameter off the axes is given (:func:`map_fixed_parameters`), so the map is the
    identified wheel's whatever its base set says; ``name`` is the fitted set's name (the map's
    ``parameter_set``). ``bags`` ((path, SHA-256) each) and ``command`` (the identify command line)
    go with the fit into the map's ``provenance``; ``build_options`` to ``build_map`` (settings,
    workers, checkpoint_dir, refine_depth, ...).
    """
    risk_map = build_map(
        fit.model,
        axes,
        parameter_set=fit.parameter_set,
        fixed=map_fixed_parameters(fit, axes),
        command=command,
        **build_options,
    )
    risk_map.parameter_set = name
    risk_map.provenance = _json_safe(identification_source(fit, bags, command) | {"parameter_set": name})
    return risk_map
