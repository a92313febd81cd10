"""Periodic orbits of the delay and non-smooth caster models by shooting, their continuation, the treadmill.

Why shooting
------------
The brush tyre with partial sliding (beregi2019brush, eqs (2)-(12), (6)) is non-smooth: bristles stick
and slide along the contact line, the sliding zones open and close during one period, and the
deformation has kinks where they end. The patch carries the delay 2a/V as a discretised transport
equation. Collocation of the periodic orbit would need a mesh that follows the moving stick/slip
points and a second discretisation of the delay; shooting needs neither: the period map is the
model's *own* discretised stepping (``model.step``), the one every simulation, chart and node uses,
so a cycle found here is exactly the cycle a simulation settles on (stable) or lingers near
(unstable).

Modules: :mod:`.base` (errors, the orbit record, the model checks), :mod:`.period_map` (the map and its
Jacobian from one ensemble run, Floquet multipliers), :mod:`.newton` (Newton on the map with the
phase condition), :mod:`.orbit` (one orbit, starting guesses), :mod:`.arclength` (the
pseudo-arclength driver) with :mod:`.special_points` (stability changes, folds), :mod:`.treadmill`
(the kick bisection).
"""

from shimmy_ros.analysis.shooting.arclength import continue_by_shooting
from shimmy_ros.analysis.shooting.base import ConvergenceError, PeriodicOrbit, UnsupportedModelError
from shimmy_ros.analysis.shooting.orbit import cycle_guess_from_run, periodic_orbit_by_shooting
from shimmy_ros.analysis.shooting.treadmill import TreadmillResult, treadmill_threshold

__all__ = [
    "ConvergenceError",
    "PeriodicOrbit",
    "TreadmillResult",
    "UnsupportedModelError",
    "continue_by_shooting",
    "cycle_guess_from_run",
    "periodic_orbit_by_shooting",
    "treadmill_threshold",
]
