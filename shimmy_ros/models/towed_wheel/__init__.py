"""Towed wheel with dry friction: slipping-rolling transitions of a rigid caster (antali_towed).

System (25) with the Coulomb law (15)-(17) or the creep laws (18), (21), plus an optional laterally
elastic king pin; see :class:`TowedWheel`. Modules: ``kernels`` (the physics, elementwise),
``events`` (Coulomb transitions inside a step), ``compiled`` (one system as machine code), ``model``
(the class: contact law, stepping, states), ``tables`` (its parameters, states and outputs),
``outputs`` (the outputs of a state), ``paper_quantities`` (thresholds, limit directions, roots of
straight rolling), ``formulas`` (the paper's closed-form results), ``run`` (:func:`run_with_modes`).
"""

# _MAX_SUBSTEPS is re-exported (alias form) for the tests, which size event buffers by it.
from shimmy_ros.models.towed_wheel.events import _MAX_SUBSTEPS as _MAX_SUBSTEPS
from shimmy_ros.models.towed_wheel.events import StepReport
from shimmy_ros.models.towed_wheel.kernels import (
    ROLLING,
    SLIPPING,
    towed_wheel_creep_kernel,
    towed_wheel_rolling_kernel,
    towed_wheel_slipping_kernel,
)
from shimmy_ros.models.towed_wheel.model import TowedWheel
from shimmy_ros.models.towed_wheel.run import run_with_modes
from shimmy_ros.models.towed_wheel.tables import CONTACT_LAWS

__all__ = [
    "CONTACT_LAWS",
    "ROLLING",
    "SLIPPING",
    "StepReport",
    "TowedWheel",
    "run_with_modes",
    "towed_wheel_creep_kernel",
    "towed_wheel_rolling_kernel",
    "towed_wheel_slipping_kernel",
]
