"""Risk maps: where shimmy can start, from how large a kick, over a grid of operating points (pure core).

- :mod:`~shimmy_ros.maps.compute`: the fields of one chunk of grid points (linear stability, kick
  threshold, stable and unstable cycle, region, required damping) from ensemble runs of the model's
  own stepping;
- :mod:`~shimmy_ros.maps.build`: the whole grid in resumable chunks (processes or a Dask cluster);
- :mod:`~shimmy_ros.maps.risk_map`: the map, its provenance and its NetCDF file;
- :mod:`~shimmy_ros.maps.query`: microsecond point queries; :mod:`~shimmy_ros.maps.plot`: the figure.
"""

from shimmy_ros.maps.build import build_map
from shimmy_ros.maps.compute import REGIONS, MapSettings, risk_fields
from shimmy_ros.maps.query import MapQuery
from shimmy_ros.maps.risk_map import MapFileError, RiskMap, read_map, write_map

__all__ = [
    "REGIONS",
    "MapFileError",
    "MapQuery",
    "MapSettings",
    "RiskMap",
    "build_map",
    "read_map",
    "risk_fields",
    "write_map",
]
