"""Numerical warnings of an analysis as counted notes of its result instead of lines on the terminal.

A chart or a branch evaluates its models at thousands of points; an overflow or a 0/0 at a few of
them is an event the analysis handles (a trial step rejected, a value left NaN), and a raw numpy
``RuntimeWarning`` per event tells the user neither how often it happened nor what became of the
result. :class:`CountedWarnings` records them over a block and turns them into one note per kind.
"""

from __future__ import annotations

import functools
import os
import warnings
from collections import Counter

__all__ = ["CountedWarnings", "warnings_as_notes"]


class CountedWarnings:
    """Record the ``RuntimeWarning`` s of a ``with`` block; :meth:`notes` counts them by kind and place.

    Other warning categories are re-issued at the end of the block, so the caller's filters still
    decide about them (a ``DeprecationWarning`` is no numerical event of the analysis); so is every
    warning when the block raises, as there is no result to note them in.
    """

    def __init__(self, during: str):
        self.during = during
        self.counts: Counter = Counter()
        self._catcher = None

    def __enter__(self) -> CountedWarnings:
        self._catcher = warnings.catch_warnings(record=True)
        self._log = self._catcher.__enter__()
        # "always": the default filter shows a warning once per line, which would undercount events.
        warnings.simplefilter("always")
        return self

    def __exit__(self, *exc) -> None:
        self._catcher.__exit__(*exc)
        for item in self._log:
            if issubclass(item.category, RuntimeWarning) and exc[0] is None:
                where = f"{os.path.basename(item.filename)}:{item.lineno}"
                self.counts[(str(item.message), where)] += 1
            else:
                warnings.warn_explicit(item.message, item.category, item.filename, item.lineno)
        self._log = []

    @property
    def total(self) -> int:
        """Number of RuntimeWarnings recorded."""
        return sum(self.counts.values())

    def notes(self) -> list[str]:
        """Return one note per kind of warning: how often, the message, where it arose."""
        return [
            f"{count} numpy RuntimeWarning(s) '{message}' ({where}) during {self.during}"
            for (message, where), count in sorted(self.counts.items(), key=lambda kv: -kv[1])
        ]


def warnings_as_notes(during: str):
    """Return a decorator that appends the counted RuntimeWarnings of a call to its result's ``notes``."""

    def decorate(function):
        @functools.wraps(function)
        def wrapper(*args, **kwargs):
            with CountedWarnings(during) as caught:
                result = function(*args, **kwargs)
            result.notes.extend(caught.notes())
            return result

        return wrapper

    return decorate
