"""The report's time axis: receive times and header stamps of a bag on one clock.

Time axes. Every series has ``t_s`` [s], the one axis all panels share. When the run configuration
names the sim's ``clock_origin_ns`` (the ROS time of simulated time 0; the sim stamps its messages
``clock_origin_ns + sim_time``), ``t_s`` is the scenario's clock, that of ``shimmy run``'s summary:
messages the sim's clock stamps (caster state, tyre wrench, the damper's command, which carries the
stamp of the state it answers) are at their header stamp; the others (kicks and the monitor's
estimates have no header, towing speed and diagnostics are stamped on their node's clock, which runs
apart from simulated time whenever the sim lags) at the stamp of the last caster state received
before them, the simulated time the run had reached, as the scenario driver times them. A bag without
that origin has ``t_s`` = receive (log) time since its first message. The caster state also has
``sim_t_s``: its header stamps (simulated time), on the scenario's clock, or without an origin
shifted to start at the first state's ``t_s``; spectra and frequencies use it because it is free of
receive jitter and counts simulated seconds (equal to wall seconds only at a real-time factor of 1).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np

__all__ = ["Clock", "clock_origin_ns", "usable_stamps"]


def clock_origin_ns(run_config: Mapping[str, Any]) -> int | None:
    """Return the ROS time [ns] of the sim's simulated time 0 named in ``run_config``, or None.

    A bag of several groups has it at the top level, a one-group bag in the sim's entry.
    """
    sim = run_config.get("sim")
    for value in (
        run_config.get("clock_origin_ns"),
        sim.get("clock_origin_ns") if isinstance(sim, Mapping) else None,
    ):
        if isinstance(value, int) and not isinstance(value, bool) and value > 0:
            return value
    return None


def usable_stamps(stamp: np.ndarray) -> bool:
    """Whether header stamps [ns] are set and run forward, so they can place the states in time."""
    return stamp.size >= 2 and stamp[0] > 0 and bool(np.all(np.diff(stamp) >= 0)) and stamp[-1] > stamp[0]


@dataclass(frozen=True)
class Clock:
    """Puts receive times and header stamps [ns] on the report's time axis [s]."""

    origin_ns: int
    scenario: bool
    # Receive times and simulated times [ns since origin] of the caster states: empty unless
    # ``scenario`` and the states have usable stamps.
    state_log_ns: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=np.int64))
    state_sim_ns: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=np.int64))

    def received(self, log_ns: Any) -> np.ndarray:
        """Return the time [s] of messages received at ``log_ns``."""
        log = np.asarray(log_ns, dtype=np.int64)
        since = log - self.origin_ns
        if not self.state_log_ns.size:
            return since * 1e-9
        i = np.searchsorted(self.state_log_ns, log, side="right") - 1
        # Before the first state: that state's offset between receive and simulated time.
        before = since + (self.state_sim_ns[0] - (self.state_log_ns[0] - self.origin_ns))
        return np.where(i >= 0, self.state_sim_ns[np.maximum(i, 0)], before) * 1e-9

    def stamped(self, stamp_ns: Any, log_ns: Any) -> np.ndarray:
        """Return the time [s] of messages stamped on the sim's clock (an unset stamp: when received)."""
        received = self.received(log_ns)
        if not self.scenario:
            return received
        stamp = np.asarray(stamp_ns, dtype=np.int64)
        return np.where(stamp > 0, (stamp - self.origin_ns) * 1e-9, received)
