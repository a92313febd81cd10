"""The damper's laws from its parameter values: settings, damping schedule and gain table in one place.

``damper_node`` and the offline play (:func:`shimmy_ros.scenario.play_offline`) both build their
:class:`~shimmy_ros.control.damper.DamperController` from the values of the node's parameters
(:data:`SETTING_PARAMETERS` and :data:`SCHEDULE_PARAMETERS`) through :func:`damper_laws`, so a
scenario entry means offline what it means on the graph:

- ``schedule_source`` ``table``: ``schedule_file``, a YAML of ``shimmy schedule`` (relative paths
  under config/damping/; empty: none);
- ``schedule_source`` ``map``: :class:`~shimmy_ros.control.schedules.MapDampingSchedule` of the
  map of the model being followed (a :class:`~shimmy_ros.maps.lookup.MapLookup`, ``map_field``,
  ``safety_factor``); before the model is known a schedule that cannot answer (:class:`NoMapYet`:
  the controller falls back to ``auto_fallback_damping``);
- ``gains_file``: a :class:`~shimmy_ros.control.schedules.GainTable` for the active law (relative
  paths under config/damping/; empty: the fixed ``angle_gain``, ``rate_gain``).

Bad values raise :class:`~shimmy_ros.errors.ShimmyError`, ValueError or OSError naming them.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, fields
from pathlib import Path

from shimmy_ros.config_paths import config_dir
from shimmy_ros.control.damper import DamperSettings, TableSchedule
from shimmy_ros.errors import ParameterError

__all__ = [
    "SCHEDULE_PARAMETERS",
    "SCHEDULE_SOURCES",
    "SETTING_PARAMETERS",
    "DamperLaws",
    "NoMapYet",
    "damper_laws",
    "load_gains",
    "load_schedule",
    "mode_name",
]

# (name, default, description) of the damper's settings (DamperSettings), as damper_node declares them
SETTING_PARAMETERS = (
    ("mode", "off", "off, passive, scheduled, active or auto (the monitor's level chooses the law)"),
    ("passive_damping", 0.0, "passive: T = -c psi' with this c [N m s/rad]"),
    ("angle_gain", 0.0, "active: k_p of T = -k_p psi - k_d psi' [N m/rad]"),
    ("rate_gain", 0.0, "active: k_d of T = -k_p psi - k_d psi' [N m s/rad]"),
    ("torque_limit", 10.0, "saturation of the commanded torque, every law [N m]"),
    ("torque_rate_limit", 1000.0, "slew limit of the commanded torque, every law [N m/s]"),
    ("watchdog_timeout", 0.1, "no state this long [s]: the command ramps to 0"),
    ("auto_floor_damping", 0.0, "auto: the law where the monitor says OK, T = -c psi' [N m s/rad]"),
    (
        "auto_release_amplitude",
        2e-3,
        "auto: active is released once the amplitude stayed below this for auto_release_hold [rad]",
    ),
    (
        "auto_release_hold",
        2.0,
        "auto: how long a step down's reason must last (amplitude below auto_release_amplitude; OK "
        "before floor), in estimate arrival times [s]",
    ),
    ("auto_monitor_timeout", 0.5, "auto: no monitor estimate this long [s]: the scheduled law"),
    (
        "auto_fallback_damping",
        0.0,
        "the scheduled law when the schedule cannot answer (no valid map) [N m s/rad]",
    ),
)
# (name, default, description) of where the schedule and gains come from
SCHEDULE_PARAMETERS = (
    (
        "schedule_file",
        "",
        "scheduled, table: damping schedule YAML from shimmy schedule (relative to config/damping/)",
    ),
    (
        "schedule_source",
        "table",
        "scheduled: table (schedule_file) or map (the risk map's required damping of the sim's model "
        "and set)",
    ),
    (
        "map_field",
        "required_damping",
        "map schedule: the map's field, required_damping or required_damping_linear",
    ),
    (
        "safety_factor",
        1.5,
        "map schedule: c = factor x the map's field - the model's own yaw damping [1]",
    ),
    (
        "gains_file",
        "",
        "active: gains over speed instead, YAML of speeds, angle_gains, rate_gains (relative to "
        "config/damping/); modes active and auto need it or angle_gain, rate_gain not both 0: else the "
        "configure fails (a set at run time is refused)",
    ),
)
SCHEDULE_SOURCES = ("table", "map")


def mode_name(value) -> str:
    """Return the mode's name; YAML reads an unquoted ``mode: off`` as the boolean false: 'off'."""
    return "off" if value is False else str(value)


def _damping_path(path_text: str) -> Path:
    path = Path(path_text)
    return path if path.is_absolute() else config_dir() / "damping" / path


def load_schedule(path_text: str) -> TableSchedule | None:
    """Load a damping schedule; relative paths are under config/damping/. Empty text: none."""
    if not path_text:
        return None
    from shimmy_ros.analysis.damping_schedule import ScheduleTable

    table = ScheduleTable.from_yaml(_damping_path(path_text))
    return TableSchedule(table.speeds, table.dampings)


def load_gains(path_text: str):
    """Load a gain table (GainTable); relative paths are under config/damping/. Empty text: none."""
    if not path_text:
        return None
    from shimmy_ros.control.schedules import GainTable

    return GainTable.from_yaml(_damping_path(path_text))


class NoMapYet:
    """The map schedule before the followed model is known: cannot answer (the controller falls back)."""

    def __init__(self, reason: str):
        """Keep ``reason``, the answer to every question."""
        self.reason = reason

    def damping_at(self, speed: float) -> float:
        """Refuse, with the reason (ParameterError)."""
        raise ParameterError(f"map schedule: {self.reason}")


def map_schedule(lookup, field: str, safety_factor: float, no_map_reason: str = "no model to follow yet"):
    """Return the map schedule of ``lookup`` (None: :class:`NoMapYet`; a bad field or factor is refused)."""
    from shimmy_ros.control.schedules import MapDampingSchedule

    if lookup is None:
        MapDampingSchedule(None, field, safety_factor)  # refuses a bad field or factor now
        return NoMapYet(no_map_reason)
    return MapDampingSchedule(lookup, field, safety_factor)


@dataclass(frozen=True)
class DamperLaws:
    """What a damper's parameter values make: the settings, the damping schedule, the gain table.

    The source values are kept, so :func:`damper_laws` can reuse a schedule or table whose inputs
    did not change (a map schedule keeps its cache, a file is not read again).
    """

    settings: DamperSettings
    schedule: object | None  # a DampingSchedule
    gain_schedule: object | None  # a GainSchedule
    schedule_source: str = "table"
    schedule_file: str = ""
    map_field: str = "required_damping"
    safety_factor: float = 1.5
    gains_file: str = ""

    def values(self) -> dict:
        """Return the parameter values these laws were built from (names of damper_node)."""
        out = {f.name: getattr(self.settings, f.name) for f in fields(DamperSettings)}
        out.update(
            schedule_source=self.schedule_source,
            schedule_file=self.schedule_file,
            map_field=self.map_field,
            safety_factor=self.safety_factor,
            gains_file=self.gains_file,
        )
        return out

    def with_map(self, lookup, no_map_reason: str = "") -> DamperLaws:
        """Return these laws with the map schedule of ``lookup`` (the followed model became known)."""
        if self.schedule_source != "map":
            return self
        schedule = map_schedule(lookup, self.map_field, self.safety_factor, no_map_reason)
        return DamperLaws(**{**self._fields(), "schedule": schedule})

    def _fields(self) -> dict:
        return {f.name: getattr(self, f.name) for f in fields(self)}


PARAMETER_NAMES = frozenset(n for n, _, _ in SETTING_PARAMETERS + SCHEDULE_PARAMETERS)


def damper_laws(
    values: Mapping,
    lookup=None,
    previous: DamperLaws | None = None,
    no_map_reason: str = "no model to follow yet",
) -> DamperLaws:
    """Build the damper's laws from parameter values (damper_node's names; missing: ``previous``'s, defaults).

    ``lookup`` is the :class:`~shimmy_ros.maps.lookup.MapLookup` of the followed model for
    ``schedule_source: map`` (None: not known yet, :class:`NoMapYet` with ``no_map_reason``).
    A schedule or gain table of ``previous`` whose inputs are unchanged is reused. Unknown names are
    refused (ParameterError); so are bad values, mode ``scheduled`` without a schedule, and modes
    ``active`` and ``auto`` without an active law (no gain table, both fixed gains 0: ValueError).
    """
    unknown = sorted(set(values) - PARAMETER_NAMES)
    if unknown:
        raise ParameterError(
            f"unknown damper parameter {', '.join(unknown)}; "
            f"the damper takes {', '.join(sorted(PARAMETER_NAMES))}"
        )
    base = (
        previous.values()
        if previous is not None
        else {n: d for n, d, _ in SETTING_PARAMETERS + SCHEDULE_PARAMETERS}
    )
    v = {**base, **values}
    try:
        settings = DamperSettings(
            **{n: mode_name(v[n]) if n == "mode" else float(v[n]) for n, _, _ in SETTING_PARAMETERS}
        )
    except (TypeError, ValueError) as exc:
        raise ParameterError(f"damper settings {dict(values)}: {exc}") from exc
    settings.validate()
    source, schedule_file = str(v["schedule_source"]), str(v["schedule_file"])
    field, factor, gains_file = str(v["map_field"]), v["safety_factor"], str(v["gains_file"])
    if isinstance(factor, int) and not isinstance(factor, bool):
        factor = float(factor)
    if source not in SCHEDULE_SOURCES:
        raise ParameterError(f"schedule_source must be one of {', '.join(SCHEDULE_SOURCES)}, not {source!r}")
    same = previous is not None and (source, field, factor, schedule_file) == (
        previous.schedule_source,
        previous.map_field,
        previous.safety_factor,
        previous.schedule_file,
    )
    if same:
        schedule = previous.schedule
    elif source == "table":
        schedule = load_schedule(schedule_file)
    else:
        schedule = map_schedule(lookup, field, factor, no_map_reason)
    if previous is not None and gains_file == previous.gains_file:
        gain_schedule = previous.gain_schedule
    else:
        gain_schedule = load_gains(gains_file)
    if settings.mode == "scheduled" and schedule is None:
        raise ValueError("mode 'scheduled' needs a damping schedule (schedule_file, or schedule_source map)")
    no_gains = gain_schedule is None and not (settings.angle_gain or settings.rate_gain)
    if settings.mode in ("active", "auto") and no_gains:
        # an active law of gains (0, 0) would command 0 N m exactly when shimmy is there
        raise ValueError(
            f"mode '{settings.mode}' needs an active law: gains_file (a gain table, config/damping/), or "
            "angle_gain [N m/rad] and rate_gain [N m s/rad] not both 0"
        )
    return DamperLaws(settings, schedule, gain_schedule, source, schedule_file, field, factor, gains_file)
