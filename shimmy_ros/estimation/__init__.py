"""Online estimation of oscillations and the monitor's alarm rules (pure core: numpy and scipy only).

:class:`OscillationEstimator` turns one channel's samples (integer-nanosecond stamps) into an
:class:`Estimate` under :class:`EstimatorSettings`: dominant and second mode (frequency, amplitude,
growth rate, damping ratio), cycle amplitude and band-limited RMS, each with a validity flag;
:class:`EstimatorStats` counts what was dropped. :class:`AlarmRules` turns estimates and risk-map
answers into a :class:`Verdict` (:class:`Level` OK/WARN/ERROR, a message, the :class:`Reason` list)
under :class:`RuleSettings`; :func:`rules_table` renders the rules (:data:`RULES`) as Markdown.
:mod:`~shimmy_ros.estimation.pencil` is the matrix pencil fit underneath.
"""

from shimmy_ros.estimation.estimator import (
    Estimate,
    EstimatorSettings,
    EstimatorStats,
    OscillationEstimator,
    seconds_to_ns,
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
    "Estimate",
    "EstimatorSettings",
    "EstimatorStats",
    "Level",
    "MatrixPencil",
    "OscillationEstimator",
    "Reason",
    "RuleInfo",
    "RuleSettings",
    "Verdict",
    "least_squares_amplitudes",
    "rules_table",
    "seconds_to_ns",
]
