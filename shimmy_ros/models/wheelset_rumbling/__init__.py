"""Rumbling of a railway wheelset: two vertical wheelset-track modes forced by out-of-round wheels.

The reduced-order model of ice_rumbling, registered as ``wheelset_rumbling``. Modules:

* :mod:`~shimmy_ros.models.wheelset_rumbling.model`: the :class:`WheelsetRumbling` model (structure,
  equations, calibration notes; right-hand side, outputs, validity);
* :mod:`~shimmy_ros.models.wheelset_rumbling.tables`: its parameters, states and outputs, and the
  names of the rim-height harmonics;
* :mod:`~shimmy_ros.models.wheelset_rumbling.linear`: state matrices, characteristic roots and the
  steady forced response;
* :mod:`~shimmy_ros.models.wheelset_rumbling.contact_track`: the Hertz contact stiffness and the
  rail's point stiffness on a Winkler foundation;
* :mod:`~shimmy_ros.models.wheelset_rumbling.calibration`: the fit of four track and wheelset values
  to the paper's roots lambda_4, lambda_5.
"""

from shimmy_ros.models.wheelset_rumbling.calibration import (
    CALIBRATED,
    PAPER_LAMBDA_ANTI_PHASE,
    PAPER_LAMBDA_IN_PHASE,
    calibrate_to_paper,
)
from shimmy_ros.models.wheelset_rumbling.contact_track import hertz_contact_stiffness, winkler_track_point
from shimmy_ros.models.wheelset_rumbling.model import WheelsetRumbling
from shimmy_ros.models.wheelset_rumbling.tables import (
    N_HARMONICS,
    SIDES,
    harmonic_amplitude_name,
    harmonic_phase_name,
)

__all__ = [
    "CALIBRATED",
    "N_HARMONICS",
    "PAPER_LAMBDA_ANTI_PHASE",
    "PAPER_LAMBDA_IN_PHASE",
    "SIDES",
    "WheelsetRumbling",
    "calibrate_to_paper",
    "harmonic_amplitude_name",
    "harmonic_phase_name",
    "hertz_contact_stiffness",
    "winkler_track_point",
]
