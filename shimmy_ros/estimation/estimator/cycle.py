"""The estimator's cycle amplitude: the quadrature envelope at the dominant frequency over the last period.

Method 5 of :mod:`shimmy_ros.estimation.estimator` (what on-board detectors compare per cycle).
"""

from __future__ import annotations

import math

import numpy as np


def quadrature_amplitude(band: np.ndarray, frequency_hz: float, fs_c: float) -> float | None:
    """Return the in-phase/quadrature amplitude at ``frequency_hz`` over the last period of ``band``.

    The amplitude as the filter chain leaves it (not divided by its gain); None when the period
    spans fewer than 4 samples or more than ``band`` holds.
    """
    n = int(round(fs_c / frequency_hz))
    if n < 4 or n > band.size:
        return None
    w = 2 * math.pi * frequency_hz
    phase = (w / fs_c) * np.arange(n)
    cos, sin = np.cos(phase), np.sin(phase)
    x = band[-n:]
    # the 2x2 normal equations of x ~ a cos + b sin, solved in closed form
    cc, ss, cs, xc, xs = (
        float(cos @ cos),
        float(sin @ sin),
        float(cos @ sin),
        float(x @ cos),
        float(x @ sin),
    )
    det = cc * ss - cs * cs
    a, b = (xc * ss - xs * cs) / det, (xs * cc - xc * cs) / det
    return math.hypot(a, b)
