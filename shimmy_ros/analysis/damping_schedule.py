"""Yaw-damper schedules from linear stability: the damping each towing speed needs, as a table.

For every speed v the minimal king-pin yaw damping c_min(v) [N m s/rad] is found by bisection
such that the rightmost characteristic root of straight rolling has real part <= -decay_rate;
the schedule applies ``safety_factor * c_min``. It answers linear stability only: in a bistable
speed range a large disturbance can still reach a limit cycle, which is why the factor is > 1
and why bistability maps are the better source where they exist.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
import yaml

from shimmy_ros.models.base import Model


@dataclass(frozen=True)
class ScheduleTable:
    """A damping schedule with its provenance."""

    speeds: tuple[float, ...]  # m/s
    dampings: tuple[float, ...]  # N m s/rad, as applied (safety factor included)
    provenance: dict

    def to_yaml(self, path: Path) -> None:
        """Write the table and its provenance to ``path``."""
        data = {
            "provenance": self.provenance,
            "speeds": [float(v) for v in self.speeds],
            "dampings": [float(c) for c in self.dampings],
        }
        path.write_text(yaml.safe_dump(data, sort_keys=False))

    @classmethod
    def from_yaml(cls, path: Path) -> ScheduleTable:
        """Read a table written by :meth:`to_yaml`."""
        data = yaml.safe_load(Path(path).read_text())
        return cls(tuple(data["speeds"]), tuple(data["dampings"]), dict(data.get("provenance", {})))


def rightmost_real_part(model: Model) -> float:
    """Return the largest real part [1/s] of the model's characteristic roots."""
    return float(np.max(model.characteristic_roots().real))


def minimal_damping(model: Model, decay_rate: float, upper: float, tolerance: float = 1e-4) -> float:
    """Return the least ``yaw_damping`` [N m s/rad] with max Re(lambda) <= -decay_rate (inf if > upper).

    Damping is not monotone in its effect (too much of it locks the caster to the slow king-pin
    mode), so the least sufficient value is bracketed on a logarithmic grid from below, then bisected.
    """

    def ok(c: float) -> bool:
        return rightmost_real_part(model.with_params(yaw_damping=c)) <= -decay_rate

    if ok(0.0):
        return 0.0
    grid = np.geomspace(upper * 1e-7, upper, 71)
    first = next((i for i, c in enumerate(grid) if ok(c)), None)
    if first is None:
        return float("inf")
    lo, hi = (0.0 if first == 0 else grid[first - 1]), grid[first]
    while hi - lo > tolerance * hi:
        mid = 0.5 * (lo + hi)
        lo, hi = (lo, mid) if ok(mid) else (mid, hi)
    return float(hi)


def build_schedule(
    model: Model,
    speeds: np.ndarray,
    decay_rate: float = 0.5,
    safety_factor: float = 2.0,
    upper: float = 10.0,
    provenance: dict | None = None,
) -> ScheduleTable:
    """Return the schedule ``safety_factor * c_min(v)`` over ``speeds`` [m/s] for ``model``."""
    if "yaw_damping" not in model.p:
        raise ValueError(f"model '{model.name}' has no yaw_damping parameter to schedule")
    if not safety_factor >= 1.0:
        raise ValueError(f"safety_factor must be >= 1, got {safety_factor}")
    needed = [minimal_damping(model.with_params(towing_speed=float(v)), decay_rate, upper) for v in speeds]
    if not np.all(np.isfinite(needed)):
        bad = [float(v) for v, c in zip(speeds, needed, strict=True) if not np.isfinite(c)]
        raise ValueError(f"no yaw damping up to {upper} N m s/rad stabilises the speeds {bad} m/s")
    info = {
        "model": model.name,
        "method": "min yaw_damping with max Re(lambda) <= -decay_rate, times safety_factor",
        "decay_rate_per_s": decay_rate,
        "safety_factor": safety_factor,
        "minimal_dampings": [float(c) for c in needed],
        **(provenance or {}),
    }
    return ScheduleTable(tuple(float(v) for v in speeds), tuple(safety_factor * c for c in needed), info)
