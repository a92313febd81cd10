"""Main-job scenarios: a model, a towing-speed profile, impulses and damper switches over time.

The package face; its modules by concern:

* :mod:`~shimmy_ros.scenario.scenario_file`: the scenario file format, :class:`Scenario` and
  :func:`load_scenario` (what a file holds, how it is checked, scaled and split into phases);
* :mod:`~shimmy_ros.scenario.groups`: the wheel groups of one graph, :class:`WheelGroup` and
  :func:`load_groups`;
* :mod:`~shimmy_ros.scenario.play`: the offline play without ROS, :func:`play_offline` and
  :class:`PlayedScenario`;
* :mod:`~shimmy_ros.scenario.summary`: the per-phase summary of a run, :func:`phase_summary`;
* :mod:`~shimmy_ros.scenario.kick_timing`: how fast the loop answered a kick (a summary entry).
"""

from shimmy_ros.scenario.groups import (
    GROUP_KEYS,
    SHARED_SIM_SETTINGS,
    WheelGroup,
    group_namespace,
    load_groups,
    wheel_groups,
)
from shimmy_ros.scenario.play import (
    SPEED_RESOLUTION_M_S,
    VALIDITY_CHECK_PERIODS,
    MonitorSetup,
    PlayedScenario,
    graph_parameters,
    monitor_setup,
    play_offline,
)
from shimmy_ros.scenario.scenario_file import SCENARIO_GROUP_KEYS, Scenario, load_scenario
from shimmy_ros.scenario.summary import LEVEL_NAMES, phase_levels, phase_modes, phase_summary

__all__ = [
    "GROUP_KEYS",
    "LEVEL_NAMES",
    "SCENARIO_GROUP_KEYS",
    "SHARED_SIM_SETTINGS",
    "SPEED_RESOLUTION_M_S",
    "VALIDITY_CHECK_PERIODS",
    "MonitorSetup",
    "PlayedScenario",
    "Scenario",
    "WheelGroup",
    "graph_parameters",
    "group_namespace",
    "load_groups",
    "load_scenario",
    "monitor_setup",
    "phase_levels",
    "phase_modes",
    "phase_summary",
    "play_offline",
    "wheel_groups",
]
