"""Damper control laws (pure core): modes off, passive, scheduled and active with limits and a watchdog.

:class:`DamperController` turns caster states into a king-pin yaw torque under :class:`DamperSettings`;
a scheduled mode looks its damping up in a :class:`DampingSchedule` such as :class:`TableSchedule` or
:class:`MapDampingSchedule` (from a risk map); :class:`GainTable` holds the active law's gains over
speed. The last two load the map and analysis code, so they are imported on first use.
:func:`shimmy_ros.control.laws.damper_laws` builds all of it from damper_node's parameter values,
for the node and the offline play alike.
"""

from shimmy_ros.control.damper import MODES, DamperController, DamperSettings, DampingSchedule, TableSchedule

__all__ = [
    "MODES",
    "DamperController",
    "DamperSettings",
    "DampingSchedule",
    "GainTable",
    "MapDampingSchedule",
    "TableSchedule",
]

_LAZY = ("GainTable", "MapDampingSchedule")


def __getattr__(name: str):
    """Import the schedules of risk maps and of the active design on first use."""
    if name in _LAZY:
        from shimmy_ros.control import schedules

        return getattr(schedules, name)
    raise AttributeError(f"module 'shimmy_ros.control' has no attribute '{name}'")
