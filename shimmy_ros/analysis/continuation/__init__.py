"""Pseudo-arclength continuation of periodic orbits, their folds and the Hopf points of straight rolling.

Modules: :mod:`.branches` (branches over one parameter, started at a Hopf point or from an orbit) with
:mod:`.special_points` (labels, their location, the range's end, isolas) and :mod:`.simulated_start`
(a start orbit from a run), :mod:`.folds` (folds of cycles in two parameters), :mod:`.hopf_curves`
(Hopf points in two parameters), on :mod:`.base` (error, settings, the corrector and the norm).
"""

from shimmy_ros.analysis.continuation.base import ContinuationError, ContinuationSettings
from shimmy_ros.analysis.continuation.branches import continue_orbits
from shimmy_ros.analysis.continuation.folds import FoldCurve, continue_folds
from shimmy_ros.analysis.continuation.hopf_curves import HopfCurve, continue_hopf
from shimmy_ros.analysis.continuation.simulated_start import orbit_from_simulation

__all__ = [
    "ContinuationError",
    "ContinuationSettings",
    "FoldCurve",
    "HopfCurve",
    "continue_folds",
    "continue_hopf",
    "continue_orbits",
    "orbit_from_simulation",
]
