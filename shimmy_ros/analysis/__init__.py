"""Offline analysis of the models: charts, Hopf points, periodic orbits, damping schedules (pure core).

- :mod:`~shimmy_ros.analysis.charts`: linear stability charts over two parameters, boundaries traced.
- :mod:`~shimmy_ros.analysis.hopf_points` and :mod:`~shimmy_ros.analysis.criticality`: Hopf points of
  straight rolling over one parameter and whether they are sub- or supercritical.
- :mod:`~shimmy_ros.analysis.continuation` (on :mod:`~shimmy_ros.analysis.collocation`): branches of
  periodic orbits of smooth ODE models, their folds and Hopf curves in two parameters;
  :mod:`~shimmy_ros.analysis.shooting`: the same for the delay and non-smooth models, and the treadmill
  experiment; both write :class:`~shimmy_ros.analysis.branch.Branch` tables.

- :mod:`~shimmy_ros.analysis.hopf_boundaries`: the brush tyre's analytic stability boundaries, critical
  speeds and non-smooth normal form (beregi2019brush, eqs (52)-(57), (99)-(103)).
- :mod:`~shimmy_ros.analysis.damping_schedule`: the least yaw damping for a target decay rate over
  speed, as a table the damper schedules from.
- :mod:`~shimmy_ros.analysis.oscillation`: steady amplitude and dominant frequency of a run.
"""

from shimmy_ros.analysis.damping_schedule import (
    ScheduleTable,
    build_schedule,
    minimal_damping,
    rightmost_real_part,
)
from shimmy_ros.analysis.hopf_boundaries import (
    asymptotic_speed,
    caster_length_on_boundary,
    critical_speed,
    equal_length_frequency,
    friction_parameter,
    hopf_curve,
    normal_form,
)
from shimmy_ros.analysis.oscillation import dominant_frequency, steady_amplitude

__all__ = [
    "ScheduleTable",
    "asymptotic_speed",
    "build_schedule",
    "caster_length_on_boundary",
    "critical_speed",
    "dominant_frequency",
    "equal_length_frequency",
    "friction_parameter",
    "hopf_curve",
    "minimal_damping",
    "normal_form",
    "rightmost_real_part",
    "steady_amplitude",
]
