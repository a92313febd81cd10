"""Online estimation of oscillations and the monitor's alarm rules (pure core: numpy and scipy only).

:class:`OscillationEstimator` turns one channel's samples (integer-nanosecond stamps) into an
:class:`Estimate` under :class:`EstimatorSettings`: dominant and second mode (frequency, amplitude,
growth rate, damping ratio), cycle amplitude and band-limited RMS, each with a validity flag;
:class:`EstimatorStats` counts what was dropped. :class:`AlarmRules` turns estimates and risk-map
answers into a :class:`Verdict` (:class:`Level` OK/WARN/ERROR, a message, the :class:`Reason` list)
under :class:`RuleSettings`; :func:`rules_table` renders the rules (:data:`RULES`) as Markdown.
:mod:`~shimmy_ros.estimation.pencil` is the matrix pencil fit underneath. :func:`analyse_harmonics`
finds the orders of a wheel's rotation frequency in a channel by order tracking and judges each
against the resonance bands of :class:`WheelsetMode` s (:func:`modes_of_model`), under
:class:`HarmonicSettings`; :func:`harmonics_of_bag` does it on a recorded bag.
"""

from shimmy_ros.estimation.estimator import (
    Estimate,
    EstimatorSettings,
    EstimatorStats,
    OscillationEstimator,
    seconds_to_ns,
)
from shimmy_ros.estimation.harmonics import (
    BagHarmonics,
    HarmonicAnalysis,
    HarmonicOrder,
    HarmonicSettings,
    WheelsetMode,
    analyse_harmonics,
    harmonics_of_bag,
    modes_of_model,
    rotation_frequency_hz,
)
from shimmy_ros.estimation.pencil import MatrixPencil, least_squares_amplitudes
from shimmy_ros.estimation.rules import (
    RULES,
    AlarmRules,
    Level,
    Reason,
    RuleInfo,
    RuleSettings,
    Verdict,
    rules_table,
)

__all__ = [
    "RULES",
    "AlarmRules",
    "BagHarmonics",
    "Estimate",
    "EstimatorSettings",
    "EstimatorStats",
    "HarmonicAnalysis",
    "HarmonicOrder",
    "HarmonicSettings",
    "Level",
    "MatrixPencil",
    "OscillationEstimator",
    "Reason",
    "RuleInfo",
    "RuleSettings",
    "Verdict",
    "WheelsetMode",
    "analyse_harmonics",
    "harmonics_of_bag",
    "least_squares_amplitudes",
    "modes_of_model",
    "rotation_frequency_hz",
    "rules_table",
    "seconds_to_ns",
]
