"""Harmonic orders of the wheel's rotation in a channel and whether one sits in a wheelset mode's band.

Modules: ``order_tracking`` (:func:`analyse_harmonics`: the channel resampled on the wheel's angle,
the orders' amplitudes and significance, each judged against the modes; the method and its
references are in that module's docstring), ``modes`` (:class:`WheelsetMode` and its resonance
band, :func:`modes_of_model`), ``records`` (:class:`HarmonicSettings`, :class:`HarmonicOrder`,
:class:`HarmonicAnalysis`), ``bag_harmonics`` (:func:`harmonics_of_bag`: the analysis of a recorded
bag's channel).
"""

from shimmy_ros.estimation.harmonics.bag_harmonics import BagHarmonics, harmonics_of_bag
from shimmy_ros.estimation.harmonics.modes import WheelsetMode, modes_of_model
from shimmy_ros.estimation.harmonics.order_tracking import analyse_harmonics, rotation_frequency_hz
from shimmy_ros.estimation.harmonics.records import HarmonicAnalysis, HarmonicOrder, HarmonicSettings

__all__ = [
    "BagHarmonics",
    "HarmonicAnalysis",
    "HarmonicOrder",
    "HarmonicSettings",
    "WheelsetMode",
    "analyse_harmonics",
    "harmonics_of_bag",
    "modes_of_model",
    "rotation_frequency_hz",
]
