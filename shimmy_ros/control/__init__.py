"""Damper control laws (pure core): modes off, passive, scheduled and active with limits and a watchdog.

:class:`DamperController` turns caster states into a king-pin yaw torque under :class:`DamperSettings`;
a scheduled mode looks its damping up in a :class:`DampingSchedule` such as :class:`TableSchedule`.
"""

from shimmy_ros.control.damper import MODES, DamperController, DamperSettings, DampingSchedule, TableSchedule

__all__ = ["MODES", "DamperController", "DamperSettings", "DampingSchedule", "TableSchedule"]
