"""A risk map: the fields of :mod:`shimmy_ros.maps.compute` over a grid, its provenance and its file.

File format: NetCDF-3 (classic), written and read with ``scipy.io.netcdf_file``; xarray, netCDF4,
ncdump and MATLAB read it without this package. One dimension and coordinate variable per grid axis
(named after the parameter, ``units`` attribute), one variable per field over all axes (``units``,
``long_name``); ``region`` holds an index into the global attribute ``regions``. Global attributes:
``model``, ``parameter_set``, ``parameters`` (JSON: every parameter value off the axes), ``options``
(JSON), ``parameter_hash`` (SHA-256 of model, options and parameters), ``settings`` (JSON of
:class:`~shimmy_ros.maps.compute.MapSettings`), ``package_version``, ``command``, ``created`` (UTC,
ISO 8601), ``format`` = ``shimmy_ros risk map 3``; a map of an identified parameter set also has
``provenance`` (JSON: the identification, its bags with their SHA-256, fitted values and intervals).

The points a refinement added (:mod:`shimmy_ros.maps.refine`) form a second table along the dimension
``refined_point``: ``refined_<axis>`` (the axis parameter, ``units``) and ``refined_<axis>_lattice``
(its integer index on the finest lattice) for every axis, and ``refined_<field>`` for every field (CF
``coordinates`` name the axis variables, so xarray shows them as coordinates); global attributes
``refine_depth`` and ``refine_tolerance``. Cells holding a linear-stability pocket
(:mod:`shimmy_ros.maps.pockets`) are the dimension ``pocket_cell``: ``pocket_<axis>_lattice`` (lowest
corner) and ``pocket_size``; attribute ``pocket_samples``. A map without refined points has no such
dimension. Files of format 2 (before refinement) are read as unrefined maps.
"""

from __future__ import annotations

import hashlib
import json
import math
import os
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from shimmy_ros.analysis.sweep import GridAxis
from shimmy_ros.errors import ParameterError, ShimmyError
from shimmy_ros.maps.compute import REGIONS, MapSettings
from shimmy_ros.maps.refine import Refinement

__all__ = ["FIELDS", "MapFileError", "RiskMap", "parameter_hash", "read_map", "write_map"]

FORMAT = "shimmy_ros risk map 3"  # 3: refined points; 2: angle_threshold, angle_max, settle_tolerance
_READABLE = ("shimmy_ros risk map 2", FORMAT)

# Field name -> (unit, description), in file order.
FIELDS = {
    "region": ("1", "region of the operating point (flag_meanings; also the attribute 'regions')"),
    "linearly_stable": ("1", "straight rolling linearly stable"),
    "max_real": ("1/s", "real part of the rightmost characteristic root of straight rolling"),
    "omega": ("rad/s", "its imaginary part (frequency of the linear mode)"),
    "kick_threshold": ("rad/s", "smallest caster-rate kick from straight rolling that ends in shimmy"),
    "angle_threshold": ("rad", "smallest initial caster angle (from rest) that ends in shimmy"),
    "stable_cycle_amplitude": ("rad", "caster-angle amplitude of the cycle shimmy settles on"),
    "stable_cycle_rate_amplitude": ("rad/s", "caster-rate amplitude of that cycle"),
    "unstable_cycle_amplitude": ("rad", "caster-angle amplitude of the unstable cycle between the basins"),
    "shimmy_frequency_hz": ("Hz", "frequency of the shimmy cycle"),
    "required_damping_linear": ("N m s/rad", "least yaw damping for linear stability of straight rolling"),
    "required_damping": ("N m s/rad", "least yaw damping with which a kick of kick_max also decays"),
}


class MapFileError(ShimmyError, ValueError):
    """A file is not a readable risk map (missing, truncated, corrupt or of another format)."""


def parameter_hash(model: str, options: dict, parameters: dict) -> str:
    """Return the SHA-256 hex digest identifying a model, its options and its parameter values."""
    payload = json.dumps(
        {
            "model": model,
            "options": dict(sorted(options.items())),
            "parameters": dict(sorted(parameters.items())),
        },
        sort_keys=True,
    )
    return hashlib.sha256(payload.encode()).hexdigest()


@dataclass
class RiskMap:
    """Fields over up to three grid axes, with the model point and settings they were computed for."""

    model: str
    parameter_set: str
    parameters: dict[str, float]
    options: dict[str, str]
    axes: tuple[GridAxis, ...]
    fields: dict[str, np.ndarray]
    settings: MapSettings
    units: dict[str, str] = field(default_factory=dict)
    package_version: str = ""
    command: str = ""
    created: str = ""
    refinement: Refinement = field(default_factory=Refinement)
    provenance: dict = field(default_factory=dict)  # where the parameters came from (an identification)

    @property
    def shape(self) -> tuple[int, ...]:
        """Grid shape, one dimension per axis."""
        return tuple(a.n for a in self.axes)

    @property
    def parameter_hash(self) -> str:
        """Hash of model, options and the parameters off the axes."""
        return parameter_hash(self.model, self.options, self.parameters)

    def region_names(self) -> np.ndarray:
        """Return the region of every grid point as names."""
        return np.asarray(REGIONS, dtype=object)[self.fields["region"].astype(int)]

    def check_parameters(self, asked: dict[str, float], rel: float = 1e-9) -> None:
        """Raise ParameterError naming every parameter whose value differs from ``asked`` (axes excluded)."""
        differing = []
        for name, value in sorted(asked.items()):
            if name in {a.name for a in self.axes}:
                continue
            have = self.parameters.get(name)
            if have is None or not math.isclose(float(value), have, rel_tol=rel, abs_tol=1e-300):
                differing.append(f"{name} (map {have!r}, asked {float(value)!r})")
        if differing:
            raise ParameterError(f"the map was built for other parameters: {', '.join(differing)}")


def write_map(risk_map: RiskMap, path: str | os.PathLike[str]) -> Path:
    """Write ``risk_map`` as NetCDF-3 (atomically: a partial file never has the final name)."""
    from scipy.io import netcdf_file

    path = Path(path)
    tmp = path.with_name(path.name + ".tmp")
    with netcdf_file(tmp, "w", version=2) as nc:
        nc.Conventions = "CF-1.8"
        nc.format = FORMAT
        nc.model = risk_map.model
        nc.parameter_set = risk_map.parameter_set
        nc.parameters = json.dumps(risk_map.parameters, sort_keys=True)
        nc.options = json.dumps(risk_map.options, sort_keys=True)
        nc.parameter_hash = risk_map.parameter_hash
        nc.settings = json.dumps(risk_map.settings.as_dict(), sort_keys=True)
        nc.regions = ",".join(REGIONS)
        nc.package_version = risk_map.package_version
        nc.command = risk_map.command
        nc.created = risk_map.created
        if risk_map.provenance:
            nc.provenance = json.dumps(risk_map.provenance, sort_keys=True)
        dims = []
        for axis in risk_map.axes:
            nc.createDimension(axis.name, axis.n)
            var = nc.createVariable(axis.name, "d", (axis.name,))
            var[:] = axis.values
            var.units = risk_map.units.get(axis.name, "")
            var.long_name = _description(risk_map.model, axis.name)
            dims.append(axis.name)
        for name, (unit, description) in FIELDS.items():
            data = risk_map.fields[name]
            kind = "b" if name in ("region", "linearly_stable") else "d"
            var = nc.createVariable(name, kind, tuple(dims))
            var[:] = data.astype(np.int8 if kind == "b" else float)
            var.units = unit
            var.long_name = description
            _flags(var, name)
        _write_refinement(nc, risk_map)
    tmp.replace(path)
    return path


def read_map(path: str | os.PathLike[str]) -> RiskMap:
    """Read a map file; raise :class:`MapFileError` for anything that is not a complete risk map."""
    from scipy.io import netcdf_file

    path = Path(path)
    if not path.is_file():
        raise MapFileError(f"no map file at {path}")
    try:
        with netcdf_file(path, "r", mmap=False) as nc:
            attrs = {k: (v.decode() if isinstance(v, bytes) else v) for k, v in nc._attributes.items()}
            if attrs.get("format") not in _READABLE:
                raise MapFileError(f"{path} is not a shimmy_ros risk map (format {attrs.get('format')!r})")
            axis_names = [d for d in nc.dimensions if d not in (_REFINED, _POCKETS)]
            axes, units = [], {}
            for name in axis_names:
                values = np.array(nc.variables[name][:], dtype=float)
                lo, hi = float(values[0]), float(values[-1])
                axes.append(GridAxis(name, lo, hi, values.size))
                units[name] = nc.variables[name].units.decode()
            fields = {name: np.array(nc.variables[name][:]) for name in FIELDS}
            settings = MapSettings(
                **{
                    k: (int(v) if k in ("first_kicks", "refine_kicks", "damping_steps") else v)
                    for k, v in json.loads(attrs["settings"]).items()
                }
            )
            risk_map = RiskMap(
                model=attrs["model"],
                parameter_set=attrs.get("parameter_set", ""),
                parameters={k: float(v) for k, v in json.loads(attrs["parameters"]).items()},
                options=json.loads(attrs["options"]),
                axes=tuple(axes),
                fields=fields,
                settings=settings,
                units=units,
                package_version=attrs.get("package_version", ""),
                command=attrs.get("command", ""),
                created=attrs.get("created", ""),
                refinement=_read_refinement(nc, attrs, axis_names),
                provenance=json.loads(attrs["provenance"]) if "provenance" in attrs else {},
            )
    except MapFileError:
        raise
    except (
        OSError,
        ValueError,
        TypeError,
        KeyError,
        IndexError,
        AttributeError,
        json.JSONDecodeError,
    ) as exc:
        raise MapFileError(f"{path} is not a readable risk map (truncated or corrupt): {exc}") from exc
    if attrs.get("parameter_hash") != risk_map.parameter_hash:
        raise MapFileError(f"{path}: the parameter hash does not match its parameters (edited or corrupt)")
    for name, data in fields.items():
        if data.shape != risk_map.shape:
            raise MapFileError(f"{path}: field {name} has shape {data.shape}, the grid {risk_map.shape}")
    return risk_map


_REFINED = "refined_point"
_POCKETS = "pocket_cell"


def _write_refinement(nc, risk_map: RiskMap) -> None:
    refined = risk_map.refinement
    nc.refine_depth = np.array([refined.depth], dtype=">i4")
    nc.refine_tolerance = np.array([refined.tolerance], dtype=">f8")  # a plain float is stored as float32
    nc.pocket_samples = np.array([refined.pocket_samples], dtype=">i4")
    if refined.pockets.shape[0]:
        nc.createDimension(_POCKETS, refined.pockets.shape[0])
        for a, axis in enumerate(risk_map.axes):
            var = nc.createVariable(f"pocket_{axis.name}_lattice", "i", (_POCKETS,))
            var[:] = refined.pockets[:, a].astype(np.int32)
            var.long_name = f"lattice index of {axis.name} of the lowest corner of a cell with a pocket"
            var.units = "1"
        var = nc.createVariable("pocket_size", "i", (_POCKETS,))
        var[:] = refined.pockets[:, -1].astype(np.int32)
        var.long_name = "size of that cell in lattice units"
        var.units = "1"
    if refined.size == 0:
        return
    from shimmy_ros.maps.refine import lattice_values

    nc.createDimension(_REFINED, refined.size)
    values = lattice_values(risk_map.axes, refined.index, refined.depth)
    coordinates = " ".join(f"refined_{a.name}" for a in risk_map.axes)
    for a, axis in enumerate(risk_map.axes):
        var = nc.createVariable(f"refined_{axis.name}", "d", (_REFINED,))
        var[:] = values[axis.name]
        var.units = risk_map.units.get(axis.name, "")
        var.long_name = f"{axis.name} of the point the refinement added"
        lattice = nc.createVariable(f"refined_{axis.name}_lattice", "i", (_REFINED,))
        lattice[:] = refined.index[:, a].astype(np.int32)
        lattice.units = "1"
        lattice.long_name = f"grid index of {axis.name} times 2**refine_depth (plus the offset of the point)"
    for name, (unit, description) in FIELDS.items():
        kind = "b" if name in ("region", "linearly_stable") else "d"
        var = nc.createVariable(f"refined_{name}", kind, (_REFINED,))
        var[:] = refined.fields[name].astype(np.int8 if kind == "b" else float)
        var.units = unit
        var.long_name = description
        var.coordinates = coordinates
        _flags(var, name)


def _description(model: str, parameter: str) -> str:
    """Return the model parameter's description (its name where the model does not know it)."""
    from shimmy_ros.models import model_class

    try:
        return model_class(model).parameter(parameter).description or parameter
    except (LookupError, ValueError):
        return parameter


def _flags(var, name: str) -> None:
    """Give an integer-coded field its CF ``flag_values`` and ``flag_meanings``."""
    if name == "region":
        var.flag_values = np.arange(len(REGIONS), dtype=np.int8)
        var.flag_meanings = " ".join(REGIONS)
    elif name == "linearly_stable":
        var.flag_values = np.array([0, 1], dtype=np.int8)
        var.flag_meanings = "unstable stable"


def _read_refinement(nc, attrs: dict, axis_names: list[str]) -> Refinement:
    depth = int(np.asarray(attrs.get("refine_depth", 0)).ravel()[0])
    tolerance = float(np.asarray(attrs.get("refine_tolerance", Refinement().tolerance)).ravel()[0])
    samples = int(np.asarray(attrs.get("pocket_samples", 0)).ravel()[0])
    pockets = np.zeros((0, len(axis_names) + 1), dtype=np.int64)
    if _POCKETS in nc.dimensions:
        columns = [nc.variables[f"pocket_{n}_lattice"][:] for n in axis_names]
        columns.append(nc.variables["pocket_size"][:])
        pockets = np.stack([np.array(c, dtype=np.int64) for c in columns], axis=1)
    out = Refinement(depth=depth, tolerance=tolerance, pockets=pockets, pocket_samples=samples)
    if _REFINED not in nc.dimensions:
        out.index = np.zeros((0, len(axis_names)), dtype=np.int64)
        return out
    out.index = np.stack(
        [np.array(nc.variables[f"refined_{n}_lattice"][:], dtype=np.int64) for n in axis_names], axis=1
    )
    out.fields = {name: np.array(nc.variables[f"refined_{name}"][:]) for name in FIELDS}
    return out
