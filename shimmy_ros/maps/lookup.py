"""The map of a running model: found, checked against the model's parameters, asked at an operating point.

A monitor follows one model and parameter set whose parameters may change at run time (a caster
length set on the sim). :class:`MapLookup` keeps the map file that fits, or the reason why none does
(no file, a corrupt file, a map built for other parameters): a monitor keeps estimating without a map
and says why. The parameters on the map's axes are the operating point; all others must equal the
map's (:meth:`~shimmy_ros.maps.risk_map.RiskMap.check_parameters`).
"""

from __future__ import annotations

import os
from collections.abc import Mapping
from pathlib import Path

from shimmy_ros.config_paths import config_dir
from shimmy_ros.errors import ShimmyError
from shimmy_ros.maps.query import MapQuery
from shimmy_ros.maps.risk_map import RiskMap, read_map

__all__ = ["MapLookup", "shipped_map_path"]


def shipped_map_path(model: str, parameter_set: str) -> Path:
    """Return the path of the shipped map of ``model`` and ``parameter_set`` (it may not exist)."""
    return config_dir() / "maps" / f"{model}_{parameter_set}.nc"


class MapLookup:
    """A risk map for one model, parameter set and parameter values, or the reason there is none.

    ``map_file`` empty means the shipped map of the model and set. :attr:`reason` is empty when
    :attr:`map` is usable; :meth:`answer` then returns the query's answer, else None.
    """

    def __init__(
        self,
        model: str,
        parameter_set: str,
        parameters: Mapping[str, float],
        map_file: str | os.PathLike[str] = "",
    ):
        self.model = model
        self.parameter_set = parameter_set
        self.path = Path(map_file) if str(map_file) else shipped_map_path(model, parameter_set)
        self.map: RiskMap | None = None
        self.query: MapQuery | None = None
        self.reason = ""
        self.parameters: dict[str, float] = {}
        try:
            risk_map = read_map(self.path)
        except ShimmyError as exc:
            self.reason = f"no valid map: {exc}"
            return
        if risk_map.model != model:
            self.reason = f"no valid map: {self.path} is a map of {risk_map.model}, not {model}"
            return
        self.map = risk_map
        self.query = MapQuery(risk_map)
        self.update_parameters(parameters)

    @property
    def axis_names(self) -> list[str]:
        """Names of the map's axes (empty without a map)."""
        return [a.name for a in self.map.axes] if self.map is not None else []

    def update_parameters(self, parameters: Mapping[str, float]) -> None:
        """Take the model's current parameter values; the map stays valid only if they match it."""
        self.parameters.update({k: float(v) for k, v in parameters.items()})
        if self.map is None:
            return
        try:
            self.map.check_parameters(self.parameters)
        except ShimmyError as exc:
            self.reason = f"no valid map: {exc}"
        else:
            self.reason = ""

    def answer(self, **operating_point: float) -> dict | None:
        """Return the map's answer at the operating point, or None without a valid map.

        Axis values not given are the model's current parameters (e.g. the caster length).
        """
        if self.query is None or self.reason:
            return None
        values = {}
        for axis in self.map.axes:
            if axis.name in operating_point:
                values[axis.name] = float(operating_point[axis.name])
            elif axis.name in self.parameters:
                values[axis.name] = self.parameters[axis.name]
            else:
                values[axis.name] = axis.lo
        return self.query.at(**values)
