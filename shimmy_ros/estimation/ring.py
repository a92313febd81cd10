"""A ring buffer of the last samples of a stream, read as one contiguous view (no copy per read)."""

from __future__ import annotations

import numpy as np

__all__ = ["RingBuffer"]


class RingBuffer:
    """The last ``size`` samples of a stream, readable as one contiguous view.

    Storage is twice the size: a write that would run past the end first moves the live tail to the
    front, so every read is a slice. ``dtype`` int64 keeps integer-nanosecond stamps exact.
    """

    def __init__(self, size: int, dtype=float):
        self.size = size
        self._data = np.zeros(2 * size, dtype=dtype)
        self._end = 0
        self.count = 0  # samples written since the last clear (may exceed size)

    def clear(self) -> None:
        """Forget every sample."""
        self._end = 0
        self.count = 0

    def extend(self, values: np.ndarray) -> None:
        """Append ``values`` (oldest first)."""
        n = values.size
        if n >= self.size:
            self._data[: self.size] = values[-self.size :]
            self._end = self.size
        else:
            if self._end + n > self._data.size:
                self._data[: self.size - n] = self._data[self._end - self.size + n : self._end]
                self._end = self.size - n
            self._data[self._end : self._end + n] = values
            self._end += n
        self.count += n

    def last(self, n: int) -> np.ndarray:
        """Return a view of the last ``n`` samples (fewer if fewer are held)."""
        n = min(n, self.count, self.size)
        return self._data[self._end - n : self._end]
