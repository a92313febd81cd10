"""Wall-clock pacing of a fixed-step simulation: no drift, late callbacks caught up and counted.

Simulated time advances in publish periods of ``steps_per_period`` fixed steps. A caller converts
its clock to a target simulated time and calls :meth:`RealTimeStepper.catch_up`, which integrates
the periods that are due and calls ``on_period`` after each one, so a late timer callback loses
neither time nor samples: the missed periods are integrated and published, and counted. One call
integrates at most :data:`MAX_PERIODS_PER_CALL` of them; the rest stay due for the next call (the
next timer callback, one period later), so a long stall is caught up in bursts between which the
executor serves the other callbacks.
Simulated time never goes backwards: a reset re-initialises the state, not the clock.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Protocol

import numpy as np

from shimmy_ros.integrate.fixed_step import SteppedModel


class RealTimeModel(SteppedModel, Protocol):
    """What :class:`RealTimeStepper` needs of a model (:class:`shimmy_ros.models.base.Model` has it)."""

    state_size: int

    def initial_state(self, **public: float) -> np.ndarray:
        """Return straight rolling with some public states set."""

    def apply_yaw_rate_kick(self, x: np.ndarray, delta_rate: float) -> np.ndarray:
        """Return the state after an impulsive caster-rate change [rad/s]."""

    def public_state(self, x: np.ndarray) -> np.ndarray:
        """Return the public part of a state."""


# Periods one catch_up call integrates at most, unless its caller says otherwise. Everything missed
# at once starved the nodes sharing the executor: with the graph at 1 kHz on a loaded 2-core machine
# one call published 4424-9714 states in a row, more than the recorder's 1000-deep queue holds, and
# the recorder lost states in blocks of 1000 (in bursts of at most 100 it lost none, the sim lagged
# instead). 50 periods = 0.1 s at 500 Hz, half the sim's default publisher history (100), and more
# than a 50 ms stall at 500 Hz (25 periods) or one call of the as-fast-as-possible mode (50).
MAX_PERIODS_PER_CALL = 50


@dataclass
class PacingHealth:
    """Counters for diagnostics; reset only with the stepper's clock."""

    periods: int = 0  # publish periods integrated
    late_calls: int = 0  # catch_up calls that found more than one period due
    caught_up_periods: int = 0  # periods integrated beyond the first in late calls
    max_burst: int = 0  # most periods due in one call


class RealTimeStepper:
    """Own a model's state and advance it period by period to a requested simulated time.

    ``time_step`` [s] is the fixed integration step and ``steps_per_period`` the number of steps
    between two published samples. When the state becomes invalid (non-finite, past a model
    singularity) the state is frozen until :meth:`reset_state`, while the clock keeps running.
    """

    def __init__(
        self, model: RealTimeModel, time_step: float, steps_per_period: int, initial: dict | None = None
    ):
        """Start at simulated time 0 in straight rolling with ``initial`` public states set."""
        if not time_step > 0 or not math.isfinite(time_step):
            raise ValueError(f"time_step must be a finite number > 0 s, got {time_step}")
        if steps_per_period < 1:
            raise ValueError(f"steps_per_period must be >= 1, got {steps_per_period}")
        self.model = model
        self.time_step = float(time_step)
        self.steps_per_period = int(steps_per_period)
        self.initial = dict(initial or {})
        self.yaw_torque = 0.0  # N m, held until changed
        self.period_count = 0
        self.health = PacingHealth()
        self.reset_state()

    @property
    def period(self) -> float:
        """Publish period [s] = steps_per_period * time_step."""
        return self.steps_per_period * self.time_step

    @property
    def sim_time(self) -> float:
        """Simulated time [s], an exact multiple of the period."""
        return self.period_count * self.period

    @property
    def running(self) -> bool:
        """False while the state is frozen after becoming invalid."""
        return not self.stopped_reason

    def reset_state(self) -> None:
        """Re-initialise the state and clear a stop; simulated time continues."""
        self.state = self.model.initial_state(**self.initial)
        self.stopped_reason = ""

    def set_model(self, model: RealTimeModel) -> None:
        """Swap in the same model with new parameters, keeping the state."""
        if model.state_size != self.model.state_size:
            raise ValueError("a new model must keep the state size")
        self.model = model

    def kick(self, delta_rate: float) -> None:
        """Apply an impulsive yaw-rate change [rad/s] to the current state."""
        if self.running:
            self.state = self.model.apply_yaw_rate_kick(self.state, delta_rate)

    def periods_due(self, target_time: float) -> int:
        """Return how many whole periods lie between the simulated time and ``target_time`` [s]."""
        return max(0, int(math.floor(target_time / self.period + 1e-9)) - self.period_count)

    def advance_period(self, yaw_torque: float | None = None) -> None:
        """Integrate one period (the state stays frozen while stopped; the clock advances).

        Only finiteness is checked here; the model's full validity check (which can cost as much
        as the step) runs once per :meth:`catch_up` call, through :meth:`check_validity`.
        """
        if self.running:
            torque = self.yaw_torque if yaw_torque is None else yaw_torque
            new = self.model.advance(self.state, self.time_step, self.steps_per_period, torque)
            if np.all(np.isfinite(new)):
                self.state = new
            else:
                self.stopped_reason = "state is not finite (the integration diverged)"
        self.period_count += 1
        self.health.periods += 1

    def check_validity(self) -> bool:
        """Run the model's validity check on the current state; stop if invalid. Return running."""
        if self.running:
            ok, reason = self.model.validity(self.state)
            if not ok:
                self.stopped_reason = reason
        return self.running

    def catch_up(
        self,
        target_time: float,
        on_period: Callable[[], None] | None = None,
        max_periods: int | None = None,
        torque_for_period: Callable[[], float] | None = None,
    ) -> int:
        """Integrate the periods due up to ``target_time`` [s]; return how many were integrated.

        ``on_period`` runs after each period (publish there); ``torque_for_period`` may supply a
        per-period torque (command plus noise); ``max_periods`` bounds one call (default
        :data:`MAX_PERIODS_PER_CALL`); periods beyond it stay due for the next call.
        """
        due = min(self.periods_due(target_time), MAX_PERIODS_PER_CALL if max_periods is None else max_periods)
        if due > 1:
            self.health.late_calls += 1
            self.health.caught_up_periods += due - 1
        self.health.max_burst = max(self.health.max_burst, due)
        for _ in range(due):
            self.advance_period(None if torque_for_period is None else torque_for_period())
            if on_period is not None:
                on_period()
        if due:
            self.check_validity()
        return due

    def public_state(self) -> np.ndarray:
        """Return the public states of the current state."""
        return self.model.public_state(self.state)
