"""The caster angle's de-noised deviation from its recent median, sample by sample (the fast path).

The estimator's amplitude is valid only two periods after a kick restarted it; the physics commits
a bistable wheel to shimmy as soon as the angle passes the unstable cycle, and the first peak past it
comes half a period later. What is needed then is the angle itself, without the noise and without a
steady offset (a steady turn holds the caster off centre): each sample's deviation from the median of
the recent raw angles, smoothed by a moving average over a sixteenth of a period of the reference
frequency and divided by that average's gain at it (``sinc(1/16)``, 0.994), so a sinusoid at that
frequency keeps its amplitude. The moving average delays the signal by a 32nd of a period; white
noise of standard deviation ``sigma`` at ``fs`` samples per second is left with
``sigma * sqrt(16 f / fs)``. A frequency below the reference is attenuated less than corrected for
(the deviation reads high, by at most 0.6 %), one above it more: 1.5 times the reference reads 0.8 %
low. The reference should be the fastest the motion may have; a bistable wheel's small swings near
the unstable cycle are faster than its shimmy cycle (the brush tyre at 0.13 m/s: 1.06 Hz against
the cycle's 0.73 Hz), hence the short average.
"""

from __future__ import annotations

import math

import numpy as np

__all__ = ["SMOOTHING_PERIODS", "smoothed_deviation"]

SMOOTHING_PERIODS = 0.0625  # moving-average length [periods of the reference frequency]
_GAIN = math.sin(math.pi * SMOOTHING_PERIODS) / (math.pi * SMOOTHING_PERIODS)  # the average's gain at f


def smoothed_deviation(
    stamps_ns: np.ndarray, angles: np.ndarray, frequency_hz: float, centre: float, since_ns: int
) -> np.ndarray:
    """Return ``|moving average(angle) - centre|`` [rad] at each sample stamped at or after ``since_ns``.

    ``stamps_ns`` (int64, increasing) and ``angles`` [rad] are the raw samples, NaN allowed (left
    out of the averages); the average at a sample is the mean of the samples in the
    ``SMOOTHING_PERIODS / frequency_hz`` seconds up to it (the samples' own spacing, however
    irregular). NaN where no finite sample is in the window.
    """
    first = int(np.searchsorted(stamps_ns, since_ns, side="left"))
    if first >= stamps_ns.size:
        return np.empty(0)
    width_ns = int(SMOOTHING_PERIODS / frequency_hz * 1e9)
    # only the samples the averages reach back to: the buffer may hold many periods more
    head = int(np.searchsorted(stamps_ns, stamps_ns[first] - width_ns, side="right"))
    stamps_ns, angles, first = stamps_ns[head:], angles[head:], first - head
    ok = np.isfinite(angles)
    values = np.where(ok, angles - centre, 0.0)
    total = np.concatenate(([0.0], np.cumsum(values)))
    count = np.concatenate(([0], np.cumsum(ok)))
    ends = np.arange(first, stamps_ns.size) + 1
    starts = np.searchsorted(stamps_ns, stamps_ns[first:] - width_ns, side="right")
    n = count[ends] - count[starts]
    with np.errstate(invalid="ignore", divide="ignore"):
        mean = (total[ends] - total[starts]) / n
    return np.abs(mean) / _GAIN
