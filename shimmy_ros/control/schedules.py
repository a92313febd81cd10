"""Damper schedules from risk maps and PD gains tabulated over speed (minimal implementation).

:class:`MapDampingSchedule` is a :class:`~shimmy_ros.control.damper.DampingSchedule` reading the yaw
damping a risk map requires at the operating point; :class:`GainTable` is a
:class:`~shimmy_ros.control.damper.GainSchedule` of the active law's gains over towing speed.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import yaml

from shimmy_ros.errors import ParameterError
from shimmy_ros.maps.lookup import MapLookup

__all__ = ["GainTable", "MapDampingSchedule"]


class MapDampingSchedule:
    """The map's required yaw damping at the operating point, times a safety factor.

    The map's dampings are totals, the model's own ``yaw_damping`` included, so that part is
    subtracted: what remains is what the damper must add (never below 0).
    """

    def __init__(self, lookup: MapLookup, field: str = "required_damping", safety_factor: float = 1.5):
        """Keep the lookup; ``field`` is ``required_damping`` or ``required_damping_linear``."""
        if field not in ("required_damping", "required_damping_linear"):
            raise ParameterError(
                f"map field must be required_damping or required_damping_linear, not {field!r}"
            )
        if not (math.isfinite(safety_factor) and safety_factor > 0):
            raise ParameterError(f"safety_factor must be > 0, got {safety_factor}")
        self.lookup = lookup
        self.field = field
        self.safety_factor = float(safety_factor)

    def damping_at(self, speed: float) -> float:
        """Return the damping [N m s/rad] to add at ``speed`` [m/s]; ParameterError without a valid map."""
        answer = self.lookup.answer(towing_speed=abs(speed))
        value = None if answer is None else answer.get(self.field)
        if value is None or not math.isfinite(value):
            reason = self.lookup.reason or f"no {self.field} at {speed:g} m/s"
            raise ParameterError(f"map schedule: {reason}")
        own = self.lookup.parameters.get("yaw_damping", 0.0)
        return max(0.0, self.safety_factor * float(value) - own)


@dataclass(frozen=True)
class GainTable:
    """PD gains of the active law tabulated over speed, interpolated linearly, held beyond the ends."""

    speeds: tuple[float, ...]  # m/s, strictly increasing
    angle_gains: tuple[float, ...]  # N m/rad
    rate_gains: tuple[float, ...]  # N m s/rad

    def __post_init__(self):
        """Check the table is usable."""
        s, k, d = (np.asarray(x, dtype=float) for x in (self.speeds, self.angle_gains, self.rate_gains))
        if s.ndim != 1 or s.size < 1 or not s.size == k.size == d.size:
            raise ParameterError("gain table needs equally long, non-empty speed and gain lists")
        if not all(np.all(np.isfinite(x)) for x in (s, k, d)):
            raise ParameterError("gain table speeds and gains must be finite")
        if np.any(np.diff(s) <= 0):
            raise ParameterError("gain table speeds must be strictly increasing")

    def gains_at(self, speed: float) -> tuple[float, float]:
        """Return (angle gain [N m/rad], rate gain [N m s/rad]) at ``speed`` [m/s]."""
        v = abs(speed)
        angle = float(np.interp(v, self.speeds, self.angle_gains))
        return angle, float(np.interp(v, self.speeds, self.rate_gains))

    @classmethod
    def from_yaml(cls, path: str | Path) -> GainTable:
        """Read a table with the lists ``speeds``, ``angle_gains`` and ``rate_gains``."""
        data = yaml.safe_load(Path(path).read_text()) or {}
        try:
            return cls(tuple(data["speeds"]), tuple(data["angle_gains"]), tuple(data["rate_gains"]))
        except (KeyError, TypeError) as exc:
            raise ParameterError(f"gain table {path}: needs speeds, angle_gains, rate_gains ({exc})") from exc
