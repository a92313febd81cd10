"""The active damper's gain table: PD gains over towing speed, read and written as YAML.

:func:`~shimmy_ros.analysis.active_design.design_gains` makes it; the damper node schedules from it
(:mod:`shimmy_ros.control.schedules`).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import yaml

from shimmy_ros.errors import ParameterError


@dataclass(frozen=True)
class GainTable:
    """PD gains of the active damper over towing speed, with their provenance.

    Linearly interpolated in |speed|, held constant beyond the table's ends (like
    :class:`~shimmy_ros.control.damper.TableSchedule`).
    """

    speeds: tuple[float, ...]  # m/s, strictly increasing
    angle_gains: tuple[float, ...]  # N m/rad
    rate_gains: tuple[float, ...]  # N m s/rad
    provenance: dict = field(default_factory=dict)

    def __post_init__(self):
        """Check the table is usable (ParameterError naming what is wrong)."""
        s, kp, kd = (np.asarray(v, dtype=float) for v in (self.speeds, self.angle_gains, self.rate_gains))
        if s.ndim != 1 or s.size < 1 or s.size != kp.size or s.size != kd.size:
            raise ParameterError("a gain table needs equally long, non-empty speed and gain lists")
        if not (np.all(np.isfinite(s)) and np.all(np.isfinite(kp)) and np.all(np.isfinite(kd))):
            raise ParameterError("gain table speeds and gains must be finite")
        if np.any(np.diff(s) <= 0):
            raise ParameterError("gain table speeds must be strictly increasing")
        if np.any(kd < 0):
            raise ParameterError("gain table rate gains must be >= 0 N m s/rad")

    def gains_at(self, speed: float) -> tuple[float, float]:
        """Return (angle gain [N m/rad], rate gain [N m s/rad]) at ``speed`` [m/s]."""
        v = abs(float(speed))
        return (
            float(np.interp(v, self.speeds, self.angle_gains)),
            float(np.interp(v, self.speeds, self.rate_gains)),
        )

    def to_yaml(self, path: str | Path) -> None:
        """Write the table and its provenance to ``path``."""
        data = {
            "provenance": self.provenance,
            "speeds": [float(v) for v in self.speeds],
            "angle_gains": [float(k) for k in self.angle_gains],
            "rate_gains": [float(k) for k in self.rate_gains],
        }
        Path(path).write_text(yaml.safe_dump(data, sort_keys=False))

    @classmethod
    def from_yaml(cls, path: str | Path) -> GainTable:
        """Read a table written by :meth:`to_yaml` (ParameterError if it is not one)."""
        try:
            data = yaml.safe_load(Path(path).read_text())
            return cls(
                tuple(float(v) for v in data["speeds"]),
                tuple(float(k) for k in data["angle_gains"]),
                tuple(float(k) for k in data["rate_gains"]),
                dict(data.get("provenance") or {}),
            )
        except (OSError, yaml.YAMLError, KeyError, TypeError, ValueError) as exc:
            if isinstance(exc, ParameterError):
                raise
            raise ParameterError(f"{path} is not a gain table: {exc}") from exc
