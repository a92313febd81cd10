"""The estimator's input side: samples onto the uniform grid, filtered block by block into the buffers.

Method 1 of :mod:`shimmy_ros.estimation.estimator` (linear interpolation onto the grid of
``sample_rate_hz``, a restart after a gap longer than ``max_gap_s``), and each grid block run
through the filter chain (:mod:`.filters`) into the ring buffers the fit reads.
"""

from __future__ import annotations

import math

import numpy as np

from shimmy_ros.estimation.estimator.filters import _block_mean


class _Resampling:
    """Resampling, gaps and filtering of the samples held since the last refit (state: the estimator's)."""

    def _drain(self) -> None:
        """Resample and filter the samples held since the last refit."""
        self._flush_scalars()
        if self._pending_blocks:
            stamps = np.concatenate([b[0] for b in self._pending_blocks])
            x = np.concatenate([b[1] for b in self._pending_blocks])
            self._pending_blocks = []
            self._n_pending = 0
            self._ingest(stamps, x)

    def _flush_scalars(self) -> None:
        if self._pending_ns:
            self._pending_blocks.append(
                (np.array(self._pending_ns, dtype=np.int64), np.array(self._pending_x))
            )
            self._pending_ns = []
            self._pending_x = []

    def _restart(self, t: float, x: float) -> None:
        """Start a new continuous record at time ``t`` [s since origin] with value ``x``."""
        self._t_prev, self._x_prev = t, x
        self._k_next = math.ceil(t * self._fs - 1e-9)
        self._t_start = t
        # steady states: a constant start (an offset) sets off no filter transient
        self._alias.settle(x)
        self._high.settle(x)
        self._band.settle(0.0)
        self._carry = np.empty(0)
        self._ring.clear()
        self._low_ring.clear()
        self._rms_ring.clear()
        self._refits_since_search = 0
        self._t_last_c = t
        self._tracked = ()
        self._largest_hz = math.nan  # the last fit's largest mode that the signal can hold

    def _ingest(self, stamps: np.ndarray, x: np.ndarray) -> None:
        if self._origin is None:
            self._origin = int(stamps[0])
            self._restart(0.0, float(x[0]))
        t = (stamps - self._origin) * 1e-9
        dt = np.diff(np.concatenate(([self._t_prev], t)))
        breaks = np.flatnonzero(dt > self._max_gap)
        start = 0
        for b in [*breaks.tolist(), t.size]:
            if b > start:
                self._resample(t[start:b], x[start:b])
            if b < t.size:
                self._counts["gaps"] += 1
                self._restart(float(t[b]), float(x[b]))
                start = b + 1

    def _resample(self, t: np.ndarray, x: np.ndarray) -> None:
        k_last = math.floor(float(t[-1]) * self._fs + 1e-9)
        if k_last >= self._k_next:
            grid = np.arange(self._k_next, k_last + 1) / self._fs
            values = np.interp(grid, np.concatenate(([self._t_prev], t)), np.concatenate(([self._x_prev], x)))
            self._k_next = k_last + 1
            self._counts["grid_samples"] += values.size
            self._filter(values)
        self._t_prev, self._x_prev = float(t[-1]), float(x[-1])

    def _filter(self, values: np.ndarray) -> None:
        low = self._alias.filter(values)
        d = self._decimation
        if d > 1:
            low = np.concatenate((self._carry, low))
            n = low.size // d * d
            self._carry = low[n:]
            low = _block_mean(low[:n], d)
        if low.size == 0:
            return
        wide = self._high.filter(low)
        self._ring.extend(wide)
        self._low_ring.extend(low)
        band = self._band.filter(wide)
        self._rms_ring.extend(band)
        # time of the newest band-passed sample: the last grid sample of its block
        self._t_last_c = (self._k_next - 1 - self._carry.size) / self._fs
