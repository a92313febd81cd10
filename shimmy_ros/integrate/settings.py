"""Settings of a real-time simulation run (what sim_node takes at start-up), validated in the core.

Units SI. :class:`SimSettings` is to the sim what :class:`~shimmy_ros.control.DamperSettings` is to the
damper: the node declares one ROS parameter per field (same name, same default) and builds the
settings from them, so the rules live here and a notebook or a test gets the same checks.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field

from shimmy_ros.errors import ParameterError

__all__ = ["RUN_TIME_SETTINGS", "SimSettings"]

# Settings a running sim may change; the others shape the node (publishers, step) at start-up.
RUN_TIME_SETTINGS = ("real_time_factor", "torque_noise_std", "command_timeout")


def _setting(default, doc: str):
    return field(default=default, metadata={"doc": doc})


@dataclass(frozen=True)
class SimSettings:
    """Start-up settings of a fixed-step run paced by the wall clock; bad values raise ParameterError."""

    publish_rate: float = _setting(500.0, "state publication rate [Hz]")
    time_step: float = _setting(
        0.0, "integration step [s]; 0 = the model's default; rounded to divide the publish period"
    )
    real_time_factor: float = _setting(1.0, "simulated/wall speed [1]; 0 = as fast as possible")
    publish_clock: bool = _setting(True, "publish /clock (simulated time)")
    qos_depth: int = _setting(100, "history depth of the published topics")
    initial_caster_angle: float = _setting(0.0, "caster angle at start and on reset [rad]")
    torque_noise_std: float = _setting(
        0.0, "standard deviation of the seeded white yaw-torque noise, one draw per period [N m]"
    )
    noise_seed: int = _setting(0, "seed of the torque noise")
    command_timeout: float = _setting(
        0.5, "the damper torque falls back to 0 after this long without a command [s]"
    )
    wrench_decimation: int = _setting(5, "publish the tyre wrench every N-th state (its outputs are costly)")

    def __post_init__(self) -> None:
        """Raise ParameterError naming the first setting out of its range."""
        checks = (
            ("publish_rate", self.publish_rate > 0, "a finite number > 0 Hz"),
            ("time_step", self.time_step >= 0, "a finite number >= 0 s (0 = the model's default)"),
            ("real_time_factor", self.real_time_factor >= 0, "a finite number >= 0 (0 = fast as possible)"),
            ("torque_noise_std", self.torque_noise_std >= 0, "a finite number >= 0 N m"),
            ("command_timeout", self.command_timeout > 0, "a finite number > 0 s"),
            ("initial_caster_angle", True, "a finite angle [rad]"),
            ("qos_depth", self.qos_depth >= 1, "an integer >= 1"),
            ("wrench_decimation", self.wrench_decimation >= 1, "an integer >= 1"),
        )
        for name, ok, wanted in checks:
            value = getattr(self, name)
            if not (ok and math.isfinite(value)):
                raise ParameterError(f"{name} must be {wanted}, got {value:g}")

    @classmethod
    def descriptions(cls) -> dict[str, tuple[object, str]]:
        """Return field name -> (default, description with unit), the node's parameter declarations."""
        return {f.name: (f.default, f.metadata["doc"]) for f in dataclasses.fields(cls)}

    def with_changes(self, **changes: object) -> SimSettings:
        """Return a validated copy with ``changes`` (ParameterError for an unknown name or a bad value)."""
        unknown = sorted(set(changes) - {f.name for f in dataclasses.fields(self)})
        if unknown:
            raise ParameterError(f"unknown sim setting(s) {', '.join(unknown)}")
        return dataclasses.replace(self, **changes)

    def stepping(self, default_time_step: float) -> tuple[float, int]:
        """Return (time step [s], steps per publish period): the step divides the period exactly.

        ``time_step`` (or the model's ``default_time_step`` when 0) is rounded so that a whole number
        of steps, at least one, fills 1/publish_rate.
        """
        period = 1.0 / self.publish_rate
        dt = self.time_step if self.time_step > 0 else default_time_step
        steps = max(1, round(period / dt))
        return period / steps, steps
