"""The package's one error family: every error a user can cause derives from :class:`ShimmyError`.

The command line catches :class:`ShimmyError` once and exits with status 2 and its message; a node
ends the same way at start-up. The standard base each subclass also has (ValueError, OSError...)
keeps ``except ValueError`` in callers working.
"""

from __future__ import annotations

import difflib

__all__ = [
    "BagError",
    "BagWriteError",
    "ModelValidityError",
    "ParameterError",
    "ShimmyError",
    "did_you_mean",
]


class ShimmyError(Exception):
    """Base of every error of this package that bad input or a bad file can cause."""


class ParameterError(ShimmyError, ValueError):
    """A model parameter, option or setting is unknown, missing, non-finite or out of its range."""


class ModelValidityError(ShimmyError, RuntimeError):
    """A state lies outside the domain where the model's equations hold (e.g. a 90 degree singularity)."""


class BagError(ShimmyError):
    """A bag cannot be written, read or recovered."""


class BagWriteError(BagError, OSError):
    """Writing a bag failed; ``messages_on_disk`` and ``messages_lost`` say what it cost."""

    def __init__(
        self, message: str, *, err: int | None = None, messages_on_disk: int = 0, messages_lost: int = 0
    ):
        """Keep the errno of the cause (if any) and the message counts for diagnostics."""
        super().__init__(message)
        self.errno = err
        self.messages_on_disk = messages_on_disk
        self.messages_lost = messages_lost

    def __str__(self) -> str:
        """Return the message (OSError would format it from errno)."""
        return str(self.args[0])


def did_you_mean(name: str, names) -> str:
    """Return `` (did you mean 'x'?)`` for the closest of ``names`` to ``name``, or "" if none is close."""
    close = difflib.get_close_matches(name, sorted(names), n=1, cutoff=0.75)
    return f" (did you mean '{close[0]}'?)" if close else ""
