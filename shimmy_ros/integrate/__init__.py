"""Fixed-step integration shared by all models: RK4, compiled stepping, runs, real-time pacing, settings.

Step a model with :func:`simulate` (headless run) or :class:`RealTimeStepper` (paced by a clock);
:func:`rk4_step` is the one RK4 (its stage and combination are compiled with numba where available).
"""

from shimmy_ros.integrate.compiled import HAVE_NUMBA, linear_steps, rk4_combine, rk4_stage
from shimmy_ros.integrate.fixed_step import SteppedModel, Trajectory, rk4_step, simulate
from shimmy_ros.integrate.kernel_marches import compiled_rk4
from shimmy_ros.integrate.realtime import MAX_PERIODS_PER_CALL, PacingHealth, RealTimeModel, RealTimeStepper
from shimmy_ros.integrate.settings import RUN_TIME_SETTINGS, SimSettings

__all__ = [
    "HAVE_NUMBA",
    "MAX_PERIODS_PER_CALL",
    "RUN_TIME_SETTINGS",
    "PacingHealth",
    "RealTimeModel",
    "RealTimeStepper",
    "SimSettings",
    "SteppedModel",
    "Trajectory",
    "compiled_rk4",
    "linear_steps",
    "rk4_combine",
    "rk4_stage",
    "rk4_step",
    "simulate",
]
