"""The estimator's restarts within a record: a kick's onset and a stop, where the fit window starts anew.

Method 7 of :mod:`shimmy_ros.estimation.estimator`: any exponential model fits a window reaching
back across a kick as growth, and across a stop as the old amplitude slowly decaying, so the window
and the periods seen restart there.
"""

from __future__ import annotations

import math

import numpy as np

from shimmy_ros.estimation.change_detection import drop_index

# A mode damped or growing within max_damping_ratio (0.3 at most) changes its RMS over half a period
# by e^(pi * 0.3 / sqrt(1 - 0.09)) = 2.7 times at most: a rise of 4 times is a kick, not growth.
_ONSET_RATIO = 4.0
_ONSET_MIN_BLOCK = 16  # samples: the RMS of 16 samples of noise rises 4 times in about 1e-6 of the blocks
_ONSET_LEVEL = 0.25  # the onset is the first sample above this fraction of the peak after the rise


class _Restarts:
    """Onset and stop detection on the fit's samples (state: the estimator's)."""

    def _onset(self, wide: np.ndarray, f_hz: float) -> int | None:
        """Return the index in ``wide`` where an oscillation set in at once (a kick), or None.

        The RMS over a half period of the mode rising ``_ONSET_RATIO`` times above every half
        period of the last half period of ``band_low_hz`` is more than any oscillating mode does
        (see the constant): a kick or a kerb. (The look back that long keeps a slower oscillation's
        zero crossings, seen in blocks of a faster mode or of noise, from counting as quiet.) The
        periods seen then restart there (validity needs ``min_periods`` after it) and the fit
        window starts there too: a window reaching back into the quiet before a kick is fitted as
        growth by any exponential model (a decaying kick response read +0.5 1/s).
        """
        half = max(_ONSET_MIN_BLOCK, int(round(0.5 * self._fs_c / f_hz)))
        n_blocks = wide.size // half
        if n_blocks < 2:
            return None
        seg = wide[wide.size - n_blocks * half :].reshape(n_blocks, half)
        rms = np.sqrt(np.einsum("ij,ij->i", seg, seg) / half)
        look = max(1, int(math.ceil(0.5 * self._fs_c / self.settings.band_low_hz / half)))
        before = np.maximum.accumulate(rms[:-1])  # the loudest block before each, from the start...
        if n_blocks - 1 >= look:  # ...or within the look back
            before[look - 1 :] = np.lib.stride_tricks.sliding_window_view(rms[:-1], look).max(axis=1)
        floor = self.settings.noise_floor / math.sqrt(2.0)  # the RMS of a sinusoid at the floor
        loud = rms[1:]
        risen = (loud >= _ONSET_RATIO * np.maximum(before, floor)) & (loud >= floor) & (loud > 0)
        rises = np.flatnonzero(risen)
        if rises.size == 0:
            return None
        j = int(rises[-1])  # the last quiet block; the rise is in block j + 1
        start = wide.size - (n_blocks - j) * half
        pair = np.abs(wide[start : start + 2 * half])
        onset = start + int(np.argmax(pair >= _ONSET_LEVEL * pair[half:].max()))
        t_onset = self._t_last_c - (wide.size - 1 - onset) / self._fs_c
        if t_onset > self._t_start:
            self._t_start = t_onset
        return onset

    def _stop(self, low: np.ndarray, wide: np.ndarray) -> int | None:
        """Return the index in ``low`` (the fit's samples before the high-pass) where the motion stopped.

        :func:`.drop_index` in half periods of the tracked mode, when it is alone and the last fit's
        largest: a larger motion looks stopped near its peaks in shorter blocks, and two modes'
        RMS about a half period's mean can fall fourfold from one to the next (0.1 at 2 Hz with
        0.05 at 4.4 Hz). A second mode growing twofold across the window is no mode but the fit's
        answer to a stop (a 0.7 Hz tone quenched in 0.1 s read as a 1 Hz mode growing in
        antiphase). As after a kick, the periods seen and the window restart there, the modes
        tracked forgotten. None: no stop.
        """
        mode, *second = self._tracked
        if not abs(self._largest_hz / mode.frequency_hz - 1.0) <= 0.1:  # also for NaN
            return None
        if second and second[0].growth_rate_1_s * self._estimate.window_s < math.log(2.0):
            return None
        half = max(_ONSET_MIN_BLOCK, int(round(0.5 * self._fs_c / mode.frequency_hz)))
        floor_rms = self.settings.noise_floor / math.sqrt(2.0)  # a sinusoid's at the floor
        stop = drop_index(low, wide, half, floor_rms)
        if stop is None:
            return None
        t_stop = self._t_last_c - (low.size - 1 - stop) / self._fs_c
        self._t_start = max(self._t_start, min(t_stop, self._t_last_c))
        self._tracked = ()
        return stop
