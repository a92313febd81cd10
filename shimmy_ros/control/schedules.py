"""Damper schedules from offline analysis: damping from a risk map, PD gains from the active design.

:class:`MapDampingSchedule` is a :class:`~shimmy_ros.control.damper.DampingSchedule`: at a towing
speed it applies what the map says the wheel needs there, the map's ``required_damping`` (least
total yaw damping with which a kick of the map's ``kick_max`` also dies out: globally safe up to
that kick size) or ``required_damping_linear`` (linear stability only), minus the damping the
model already has, times a safety factor. :class:`GainTable` (a
:class:`~shimmy_ros.control.damper.GainSchedule`) holds the active law's PD gains over speed, as
:func:`shimmy_ros.analysis.active_design.design_gains` designs them; it is defined there, beside its
design, as :class:`~shimmy_ros.analysis.damping_schedule.ScheduleTable` is beside its own.
"""

from __future__ import annotations

import math

from shimmy_ros.analysis.active_design import GainTable
from shimmy_ros.errors import ParameterError
from shimmy_ros.maps.lookup import MapLookup

__all__ = ["DAMPING_FIELDS", "GainTable", "MapDampingSchedule"]

# The map fields that are a yaw damping [N m s/rad] a damper can apply.
DAMPING_FIELDS = ("required_damping", "required_damping_linear")


class MapDampingSchedule:
    """Yaw damping [N m s/rad] over towing speed from a risk map: ``safety_factor * max(field - own, 0)``.

    ``own`` is the model's own ``yaw_damping`` (the value in ``lookup.parameters``, else the map's),
    which the damper adds to: the map's dampings are totals. The other axes of the map (e.g. the
    caster length) take the model's current values from ``lookup.parameters``.

    - Speeds outside the map's speed axis are clamped to its ends (|speed| is used, as in
      :class:`~shimmy_ros.control.damper.TableSchedule`): below the lowest speed the damping of the
      lowest, above the highest that of the highest; a map never extrapolates.
    - Where the field is empty at a point (``required_damping`` is empty where the map's
      ``damping_max`` was not enough), the largest finite value of that field along the map's speed
      axis at the other axes' values stands in: conservative within what the map knows, though such
      a point may need more than any value the map holds.

    Refused at once with :class:`~shimmy_ros.errors.ParameterError`: a field that is not a damping, a
    safety factor that is not a finite number > 0, a map without a ``towing_speed`` axis. What depends on
    the lookup's current parameters is refused when asked, by :meth:`damping_at` with the reason: a
    lookup without a valid map (none, or ``None``: the damper node builds the schedule before it knows
    the sim's model, and a map built for other parameters becomes valid once the sim's parameters
    arrive), and a line of the map (the other axes' values) without any finite value of the field.
    """

    def __init__(self, lookup: MapLookup | None, field: str = "required_damping", safety_factor: float = 1.5):
        """Check the field, factor and the map's axes; see the class docstring for what is refused."""
        if field not in DAMPING_FIELDS:
            raise ParameterError(f"field must be one of {', '.join(DAMPING_FIELDS)}, got '{field}'")
        number = isinstance(safety_factor, int | float) and not isinstance(safety_factor, bool)
        if not (number and math.isfinite(safety_factor) and safety_factor > 0):
            raise ParameterError(f"safety_factor must be a finite number > 0, got {safety_factor!r}")
        self.lookup = lookup
        self.field = field
        self.safety_factor = float(safety_factor)
        self.speed_range: tuple[float, float] | None = None  # m/s, the clamping ends (None without a map)
        self._grid_speeds: list[float] = []
        self._fallback: dict[tuple, float] = {}  # largest finite value per line of the other axes
        risk_map = None if lookup is None else lookup.map
        if risk_map is not None:
            axes = {a.name: a for a in risk_map.axes}
            if "towing_speed" not in axes:
                raise ParameterError(
                    f"{lookup.path} has no towing_speed axis (axes: {', '.join(axes)}): no speed to follow"
                )
            speed_axis = axes["towing_speed"]
            self.speed_range = (float(speed_axis.lo), float(speed_axis.hi))
            self._grid_speeds = [float(v) for v in speed_axis.values]

    @property
    def own_damping(self) -> float:
        """The model's own yaw damping [N m s/rad], which the damper adds to (0 without a lookup)."""
        if self.lookup is None:
            return 0.0
        mapped = self.lookup.map.parameters.get("yaw_damping", 0.0) if self.lookup.map is not None else 0.0
        return float(self.lookup.parameters.get("yaw_damping", mapped))

    def _line_key(self) -> tuple:
        return tuple(
            (a.name, self.lookup.parameters.get(a.name))
            for a in self.lookup.map.axes
            if a.name != "towing_speed"
        )

    def _answer(self, speed: float) -> dict:
        valid = self.lookup is not None and self.speed_range is not None
        answer = self.lookup.answer(towing_speed=speed) if valid else None
        if answer is None:
            reason = "no lookup" if self.lookup is None else self.lookup.reason or "no map"
            raise ParameterError(f"map schedule: no map to schedule the damping from: {reason}")
        return answer

    def _line_fallback(self) -> float:
        """Return the largest finite value of the field along the speed axis at the other axes' values."""
        key = self._line_key()
        if key not in self._fallback:
            values = [self._answer(v)[self.field] for v in self._grid_speeds]
            finite = [x for x in values if x is not None and math.isfinite(x)]
            if not finite:
                where = ", ".join(f"{name} = {value}" for name, value in key) or "its only line"
                raise ParameterError(
                    f"map schedule: {self.lookup.path} has no value of {self.field} at any speed at {where} "
                    "(outside its grid, or more than its damping_max everywhere)"
                )
            self._fallback[key] = max(finite)
        return self._fallback[key]

    def total_damping_at(self, speed: float) -> float:
        """Return the map's field [N m s/rad] at ``speed`` [m/s] (clamped to the speed axis), own included."""
        lo, hi = self.speed_range or (0.0, math.inf)
        v = min(max(abs(float(speed)), lo), hi)
        value = self._answer(v)[self.field]
        if value is None or not math.isfinite(value):
            return self._line_fallback()
        return float(value)

    def damping_at(self, speed: float) -> float:
        """Return the damper's yaw damping [N m s/rad] at ``speed`` [m/s]."""
        return self.safety_factor * max(self.total_damping_at(speed) - self.own_damping, 0.0)
