"""An oscillation's abrupt stop, and the amplitudes a record can hold, for the streaming estimator.

The estimator restarts its fit window where the motion changed at once: a kick (a rise,
``OscillationEstimator._onset``) or a stop (a drop, :func:`drop_index`: a damper or a stick phase
catching the wheel). A window reaching back across a stop is fitted by any exponential model as a
slow decay of the old amplitude, extrapolated to the window's end (0.056 rad read for a caster at
6e-6 rad, six seconds after an active damper stopped a 0.2 rad cycle): no mode the record's last
period can hold (:func:`amplitudes_held`).
"""

from __future__ import annotations

import math

import numpy as np

__all__ = ["DROP_RATIO", "amplitudes_held", "drop_index"]

# A mode damped within max_damping_ratio (0.3 at most) falls by e^(pi * 0.3 / sqrt(1 - 0.09)) = 2.7
# times per half period at most: a fall of 4 times is a stop, not a decay (the onset's ratio, mirrored).
DROP_RATIO = 4.0
_LEVEL = 0.25  # the motion ends after the last sample this far from rest, in loud-peak units
_WIDE_RATIO = 2.0  # and the band-passed RMS falls at least this much (see drop_index)
_RECENT_BLOCKS = 8  # a stop is looked for in the last four periods: it is seen half a period after


def drop_index(x: np.ndarray, wide: np.ndarray, half: int, floor_rms: float) -> int | None:
    """Return the index in ``x`` from which a single mode's oscillation has stopped at once, or None.

    ``x`` is the record before the high-pass filter, ``wide`` the same samples after it. Both are
    split into blocks of ``half`` samples (half a period of the mode) ending at the newest sample.
    A stop is a block followed by blocks up to the newest each with

    - at most ``1 / DROP_RATIO`` of its RMS in ``x`` about each block's own mean (where the wheel
      came to rest is no motion; two consecutive half periods of a sinusoid, steady or not, have
      the same RMS about their means whatever its phase, which the caller's one mode makes the
      motion's), the loud one at least ``DROP_RATIO * floor_rms`` (with ``half`` of 16 samples or
      more, noise falls that much as rarely as it rises that much, see the estimator's
      ``_ONSET_MIN_BLOCK``);
    - and at most ``1 / _WIDE_RATIO`` of its RMS in ``wide``: the high-pass filter's transient
      after a stop keeps up to a third of it for a period (at 0.7 Hz over a 0.2 Hz corner), which
      is why ``x`` is measured, but a square wave's half periods, flat about their means, or two
      modes beating within them keep all of it.

    The motion ends after the last sample of the loud block and the next one farther from where
    the wheel came to rest (the quiet blocks' mean) than ``_LEVEL`` of the loud block's farthest.
    """
    n_blocks = min(x.size // half, _RECENT_BLOCKS + 1)
    if n_blocks < 2:
        return None
    start = x.size - n_blocks * half
    band = _rms(wide[start:].reshape(n_blocks, half))
    dropped = band[:-1] >= _WIDE_RATIO * _loudest_after(band)
    if not dropped.any():  # the motion goes on: the usual answer, at a third of the cost
        return None
    seg = x[start:].reshape(n_blocks, half)
    seg = seg - np.add.reduce(seg, axis=1, keepdims=True) * (1.0 / half)
    own = _rms(seg)
    dropped &= (own[:-1] >= DROP_RATIO * np.maximum(_loudest_after(own), floor_rms)) & (own[:-1] > 0)
    drops = np.flatnonzero(dropped)
    if drops.size == 0:
        return None
    j = int(drops[-1])  # the last loud block; the quiet starts with the one after
    rest = np.mean(x[start + (j + 1) * half :])  # where the wheel came to rest
    pair = np.abs(x[start + j * half : start + (j + 2) * half] - rest)
    above = np.flatnonzero(pair >= _LEVEL * pair[:half].max())
    return start + j * half + int(above[-1]) + 1


def amplitudes_held(wide: np.ndarray, fs_hz: float, modes: list[tuple[float, float, float]]) -> list[bool]:
    """Tell for each mode (frequency [Hz], amplitude now, growth rate [1/s]) whether ``wide`` holds it.

    ``wide`` is the band-passed record sampled at ``fs_hz``, the amplitudes as it has them. Over a
    whole period, a signal within +-M has a fundamental of at most 4/pi M (a square wave's); ``M``
    is the largest |sample| over the mode's last period, and the other mode may have cancelled up
    to its own amplitude there (two modes' sum can be near nothing for a period of either). A
    growing mode peaked up to e^(rate * period / 2) times lower in its last half period, a
    decaying one was up to e^(-rate * period) times higher within the period.
    """
    held = []
    for j, (f_hz, amplitude, rate) in enumerate(modes):
        period_s = 1.0 / f_hz
        n = max(1, min(wide.size, int(round(period_s * fs_hz))))
        peak = 4.0 / math.pi * float(np.max(np.abs(wide[wide.size - n :])))
        other = sum(a * math.exp(max(-r, 0.0) * period_s) for k, (_, a, r) in enumerate(modes) if k != j)
        held.append(amplitude * math.exp(-0.5 * max(rate, 0.0) * period_s) <= peak + other)
    return held


def _rms(blocks: np.ndarray) -> np.ndarray:
    return np.sqrt(np.einsum("ij,ij->i", blocks, blocks) * (1.0 / blocks.shape[1]))


def _loudest_after(rms: np.ndarray) -> np.ndarray:
    """Return, for each block but the last, the largest RMS of the blocks after it."""
    return np.maximum.accumulate(rms[:0:-1])[::-1]
