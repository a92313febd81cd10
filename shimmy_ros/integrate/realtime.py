"""Wall-clock pacing of a fixed-step simulation: no drift, late callbacks caught up and counted.

The simulated time is always an integer number of fixed steps. Each call to
:meth:`RealTimeStepper.advance_to` integrates exactly the steps needed to reach the requested
simulated time, so a late timer callback does not lose time: the missed steps are integrated at
once and counted as caught up. The node layer only converts the wall clock to a target time.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from shimmy_ros.models.base import Model


@dataclass
class StepperHealth:
    """Counters of a stepper for diagnostics."""

    steps: int = 0  # fixed steps integrated since the last reset
    caught_up_steps: int = 0  # steps integrated beyond one publish period's worth in one call
    late_calls: int = 0  # calls that had to catch up
    max_catch_up_steps: int = 0


class RealTimeStepper:
    """Own a model's state and advance it in fixed steps to a requested simulated time.

    ``time_step`` [s] is the fixed integration step; ``steps_per_period`` the number of steps a
    punctual call integrates (publish period / time_step). When the state becomes invalid
    (non-finite, past a model singularity) integration stops until :meth:`reset`.
    """

    def __init__(self, model: Model, time_step: float, steps_per_period: int, initial: dict | None = None):
        """Start at straight rolling with ``initial`` public states (e.g. caster_angle) set."""
        if not time_step > 0 or not math.isfinite(time_step):
            raise ValueError(f"time_step must be a finite number > 0 s, got {time_step}")
        if steps_per_period < 1:
            raise ValueError(f"steps_per_period must be >= 1, got {steps_per_period}")
        self.model = model
        self.time_step = float(time_step)
        self.steps_per_period = int(steps_per_period)
        self.initial = dict(initial or {})
        self.yaw_torque = 0.0  # N m, held between commands
        self.reset()

    def reset(self) -> None:
        """Return to the initial state at simulated time 0 and clear the stop and the counters."""
        self.state = self.model.initial_state(**self.initial)
        self.step_count = 0
        self.health = StepperHealth()
        self.stopped_reason = ""

    @property
    def sim_time(self) -> float:
        """Simulated time [s] (an exact multiple of the step)."""
        return self.step_count * self.time_step

    @property
    def running(self) -> bool:
        """False once the state became invalid (until reset)."""
        return not self.stopped_reason

    def set_model(self, model: Model) -> None:
        """Swap in a model with new parameters, keeping the state (same model type and state size)."""
        if model.state_size != self.model.state_size:
            raise ValueError("a new model must keep the state size")
        self.model = model

    def kick(self, delta_rate: float) -> None:
        """Apply an impulsive yaw-rate change [rad/s] to the current state."""
        self.state = self.model.apply_yaw_rate_kick(self.state, delta_rate)

    def advance_to(self, target_time: float) -> int:
        """Integrate up to ``target_time`` [s]; return the number of steps taken (0 when stopped)."""
        if not self.running:
            return 0
        n = int(math.floor(target_time / self.time_step + 1e-9)) - self.step_count
        if n <= 0:
            return 0
        self.state = self.model.advance(self.state, self.time_step, n, self.yaw_torque)
        self.step_count += n
        self.health.steps += n
        extra = n - self.steps_per_period
        if extra > 0:
            self.health.late_calls += 1
            self.health.caught_up_steps += extra
            self.health.max_catch_up_steps = max(self.health.max_catch_up_steps, extra)
        ok, reason = self.model.validity(self.state)
        if not ok:
            self.stopped_reason = reason
        return n

    def public_state(self) -> np.ndarray:
        """Return the public states of the current state."""
        return self.model.public_state(self.state)
