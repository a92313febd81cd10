"""A monitored joint's input from JointState messages: reading it, its rate by differencing, input checks.

The monitor node, the damper node and ``shimmy monitor BAG`` read the caster joint of a
``sensor_msgs/JointState`` alike (:func:`read_joint`); duck-typed sequences, so rclpy messages and ones
decoded from a bag without ROS are read the same way. The message allows every array to be empty,
and a simple driver sends positions only: a joint without a velocity gets its rate from
:class:`BackwardDifference` of its positions over the stamps. :class:`InputWatch` tells when the input
stopped, :class:`StampCheck` when its stamps are unusable (zero or repeating, as from a driver that
never sets ``header.stamp``), and :func:`input_counts` names what was dropped and why.
"""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Sequence

from shimmy_ros.estimation.estimator import EstimatorStats

__all__ = [
    "INPUT_COUNT_KEYS",
    "MALFORMED",
    "OTHER_JOINT",
    "BackwardDifference",
    "InputWatch",
    "StampCheck",
    "default_input_timeout",
    "input_counts",
    "read_joint",
]

OTHER_JOINT = "other_joint"  # the message has no joint of that name: normal on a shared joint_states
MALFORMED = "malformed"  # the joint is named, but its position cannot be read
_NS = 1_000_000_000

# Keys of input_counts, the monitor's diagnostic key-values and `shimmy monitor`'s summary alike.
INPUT_COUNT_KEYS = (
    "dropped_nonfinite",
    "dropped_repeated_stamp",
    "dropped_out_of_order",
    "dropped_malformed",
    "samples_dropped",
    "gap_restarts",
    "other_joint",
)


def read_joint(
    names: Sequence[str], positions: Sequence[float], velocities: Sequence[float], joint: str
) -> tuple[str, float, float | None]:
    """Return ``(problem, position, velocity)`` of ``joint`` in one JointState's arrays.

    ``problem`` is "" when the joint was read, :data:`OTHER_JOINT` when the message does not name it,
    :data:`MALFORMED` when ``positions`` is not one value per name (the message says all arrays have
    the names' length or are empty; a shorter one cannot be matched to the names). ``velocity`` is
    None when ``velocities`` is not one per name (empty, as allowed): the caller differences the
    positions instead. Values are returned as sent, NaN included.
    """
    try:
        i = list(names).index(joint)
    except ValueError:
        return OTHER_JOINT, math.nan, None
    n = len(names)
    if len(positions) != n:
        return MALFORMED, math.nan, None
    try:
        position = float(positions[i])
        velocity = float(velocities[i]) if len(velocities) == n else None
    except (TypeError, ValueError):
        return MALFORMED, math.nan, None
    return "", position, velocity


class BackwardDifference:
    """The rate of a sampled position: backward difference of consecutive accepted samples [unit/s].

    A sample is accepted when its position is finite and its stamp (integer ns) later than the last
    accepted one; the rate is ``(x_k - x_{k-1}) / (t_k - t_{k-1})``, a sample's own rate half a
    sample late (0.2 % low in amplitude at 2.5 Hz sampled at 100 Hz). There is no rate (NaN) for a
    sample that is not accepted (the previous one stays the reference), for the first one, and for
    the first after a gap longer than ``max_gap_s`` [s] (it starts afresh): a difference over a gap
    would be a chord, not a rate.
    """

    def __init__(self, max_gap_s: float):
        """Difference over at most ``max_gap_s`` [s] (> 0)."""
        if not (math.isfinite(max_gap_s) and max_gap_s > 0):
            raise ValueError(f"max_gap_s must be > 0 s, got {max_gap_s}")
        self._max_gap_ns = int(round(max_gap_s * _NS))
        self.reset()

    def reset(self) -> None:
        """Forget the previous sample: the next one has no rate."""
        self._stamp_ns: int | None = None
        self._position = math.nan

    def rate(self, stamp_ns: int, position: float) -> float:
        """Take one sample (``stamp_ns`` integer ns, ``position``); return its rate, NaN when none."""
        if not math.isfinite(position):
            return math.nan
        last = self._stamp_ns
        if last is not None and stamp_ns <= last:
            return math.nan
        self._stamp_ns, previous = stamp_ns, self._position
        self._position = position
        if last is None or stamp_ns - last > self._max_gap_ns:
            return math.nan
        return (position - previous) * _NS / (stamp_ns - last)


def default_input_timeout(estimate_rate_hz: float) -> float:
    """Return the default ``input_timeout`` [s]: three estimate periods or 0.5 s, whichever is longer."""
    return max(3.0 / estimate_rate_hz, 0.5)


class InputWatch:
    """When did the last usable sample arrive, and has the input stopped (on one monotonic clock [s])."""

    def __init__(self, timeout_s: float):
        """Count the input as stopped after ``timeout_s`` [s] (> 0) without a sample."""
        if not (math.isfinite(timeout_s) and timeout_s > 0):
            raise ValueError(f"input timeout must be > 0 s, got {timeout_s}")
        self.timeout_s = timeout_s
        self.last_s = math.nan  # arrival of the last usable sample

    def heard(self, now_s: float) -> None:
        """Note a usable sample arriving at ``now_s``."""
        self.last_s = now_s

    def silent_s(self, now_s: float) -> float:
        """Return the time [s] since the last usable sample (NaN before the first)."""
        return now_s - self.last_s

    def stopped(self, now_s: float) -> bool:
        """Tell whether samples came and then none for longer than the timeout."""
        return self.silent_s(now_s) > self.timeout_s  # NaN before the first: False


class StampCheck:
    """Whether most recent header stamps are zero or fail to increase (a driver that does not stamp).

    Over the last ``window`` samples: more than half stamped 0 (the message's default) says the
    stamps are zero; more than half not later than the sample before says they repeat. Either way the
    estimator drops almost every sample as a repeated stamp and sees nothing.
    """

    def __init__(self, window: int = 100, least: int = 20):
        """Judge over the last ``window`` samples, once there are ``least`` of them."""
        self._zero: deque[bool] = deque(maxlen=window)
        self._repeat: deque[bool] = deque(maxlen=window)
        self._least = least
        self._previous: int | None = None

    def add(self, stamp_ns: int) -> None:
        """Take one sample's header stamp (integer ns)."""
        self._zero.append(stamp_ns == 0)
        self._repeat.append(self._previous is not None and stamp_ns <= self._previous)
        self._previous = stamp_ns

    def problem(self) -> str:
        """Return what is wrong with the stamps ("" when nothing, or too few samples to tell)."""
        n = len(self._zero)
        if n < self._least:
            return ""
        if 2 * sum(self._zero) > n:
            return "caster state stamps are zero: set stamp_source to receive"
        if 2 * sum(self._repeat) > n:
            return "caster state stamps repeat or go back: set stamp_source to receive"
        return ""


def input_counts(stats: EstimatorStats, other_joint: int, malformed: int) -> dict[str, int]:
    """Return the input's counters by reason (keys :data:`INPUT_COUNT_KEYS`).

    ``stats`` is the angle estimator's (non-finite, repeated-stamp and out-of-order samples it
    dropped, gaps that restarted it); ``malformed`` the messages naming the joint whose position could
    not be read; ``other_joint`` the messages without the joint (not an error). ``samples_dropped``
    is the sum of the four ``dropped_*``.
    """
    counts = {
        "dropped_nonfinite": stats.dropped_nonfinite,
        "dropped_repeated_stamp": stats.dropped_repeated,
        "dropped_out_of_order": stats.dropped_out_of_order,
        "dropped_malformed": malformed,
    }
    counts["samples_dropped"] = sum(counts.values())
    counts["gap_restarts"] = stats.gaps
    counts["other_joint"] = other_joint
    return counts
