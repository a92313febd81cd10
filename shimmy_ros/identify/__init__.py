"""Identify a model's parameters from recorded kick responses, with confidence intervals (pure core).

The treadmill test of beregi2019brush (sect. 2) as a tool: :func:`find_responses` splits a caster
angle into kick responses at their towing speeds, :func:`measure_response` measures each one's
dominant mode (frequency, decay or growth rate, std devs), :func:`identify` fits the named model
parameters so that the model's matched characteristic root equals each measured mode, and
:func:`parameter_set_yaml` writes the fitted set in the config/models format with its provenance;
:func:`identify_bags` does it all on recorded bags (:func:`read_series`), ``shimmy identify``.
"""

from shimmy_ros.identify.bag_input import BagSeries, read_series
from shimmy_ros.identify.fit import (
    CORRELATION_LIMIT,
    POOR_FIT_CHI2,
    FittedParameter,
    Identification,
    ModePoint,
    identify,
)
from shimmy_ros.identify.measure import MeasurementError, ModeMeasurement, measure_response
from shimmy_ros.identify.output import parameter_set_yaml
from shimmy_ros.identify.pipeline import BagIdentification, NoResponseError, identify_bags, measure_responses
from shimmy_ros.identify.responses import Response, ResponseSettings, find_responses

__all__ = [
    "CORRELATION_LIMIT",
    "POOR_FIT_CHI2",
    "BagIdentification",
    "BagSeries",
    "FittedParameter",
    "Identification",
    "MeasurementError",
    "ModeMeasurement",
    "ModePoint",
    "NoResponseError",
    "Response",
    "ResponseSettings",
    "find_responses",
    "identify",
    "identify_bags",
    "measure_response",
    "measure_responses",
    "parameter_set_yaml",
    "read_series",
]
