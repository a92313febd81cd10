"""Wheelset modes by their characteristic roots, and the resonance band each one has.

Resonance band of a mode with characteristic root lambda = -sigma + j omega_d (the model's own
linearisation, :meth:`WheelsetRumbling.vertical_mode_roots`): the mode's pole term
1/(j omega - lambda) of the frequency response falls to 1/sqrt(2) of its peak (half power) at
omega = omega_d +- sigma, so the band is f_d +- sigma/(2 pi), f_d = omega_d/(2 pi). It equals the
half-power band f_n (1 +- zeta) of a single-degree-of-freedom oscillator to first order in
zeta = sigma/|lambda| (f_n = |lambda|/(2 pi)). On the stiff track (paper's lambda_4, lambda_5):
in phase 100.35 +- 7.11 Hz, anti-phase 114.43 +- 9.99 Hz. An order *sits in a band* in a window when
n f_rot of that window lies in it; the detuning (n f_rot - f_d)/(sigma/(2 pi)) is in half-bandwidths
(|detuning| <= 1 inside). A present order is *resonant* when it sits in a band in at least one
window; its ``mode`` is the mode it sits in for the most windows.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from shimmy_ros.errors import ParameterError


@dataclass(frozen=True)
class WheelsetMode:
    """A mode by its characteristic root ``root`` [1/s] (lambda = -sigma + j omega_d, omega_d > 0)."""

    name: str
    root: complex

    @classmethod
    def from_frequency(cls, name: str, natural_frequency_hz: float, damping_ratio: float) -> WheelsetMode:
        """Return the mode of natural frequency f_n [Hz] and damping ratio zeta (0 <= zeta < 1)."""
        if not (natural_frequency_hz > 0 and 0 <= damping_ratio < 1):
            raise ParameterError(
                f"mode {name}: need natural frequency > 0 Hz and 0 <= damping ratio < 1, "
                f"got {natural_frequency_hz}, {damping_ratio}"
            )
        w = 2.0 * math.pi * natural_frequency_hz
        return cls(name, complex(-damping_ratio * w, w * math.sqrt(1.0 - damping_ratio**2)))

    @property
    def natural_frequency_hz(self) -> float:
        """Return f_n = |lambda| / (2 pi) [Hz]."""
        return abs(self.root) / (2.0 * math.pi)

    @property
    def damped_frequency_hz(self) -> float:
        """Return f_d = Im lambda / (2 pi) [Hz], the band's centre."""
        return abs(self.root.imag) / (2.0 * math.pi)

    @property
    def damping_ratio(self) -> float:
        """Return the damping ratio zeta = -Re lambda / |lambda|."""
        return -self.root.real / abs(self.root)

    @property
    def half_bandwidth_hz(self) -> float:
        """Return sigma / (2 pi) [Hz], half the width of the half-power band."""
        return abs(self.root.real) / (2.0 * math.pi)

    @property
    def band_hz(self) -> tuple[float, float]:
        """Return the resonance (half-power) band f_d +- sigma/(2 pi) [Hz] (see the module docstring)."""
        return (
            self.damped_frequency_hz - self.half_bandwidth_hz,
            self.damped_frequency_hz + self.half_bandwidth_hz,
        )

    def detuning(self, frequency_hz):
        """Return (f - f_d) / (sigma / (2 pi)): in half-bandwidths, |detuning| <= 1 inside the band."""
        return (np.asarray(frequency_hz, dtype=float) - self.damped_frequency_hz) / self.half_bandwidth_hz

    def as_dict(self) -> dict:
        """Return the mode as plain numbers (JSON)."""
        return {
            "name": self.name,
            "root_1_s": [self.root.real, self.root.imag],
            "natural_frequency_hz": self.natural_frequency_hz,
            "damped_frequency_hz": self.damped_frequency_hz,
            "damping_ratio": self.damping_ratio,
            "band_hz": list(self.band_hz),
        }


def modes_of_model(model) -> tuple[WheelsetMode, ...]:
    """Return the wheelset modes of a single-point ``model`` from its own linearisation.

    Uses ``vertical_mode_roots()`` (wheelset_rumbling: the lowest oscillatory root of the in-phase and
    of the anti-phase pattern, the paper's lambda_4 and lambda_5); a model without it has none.
    """
    picker = getattr(model, "vertical_mode_roots", None)
    if picker is None:
        return ()
    in_phase, anti_phase = (complex(np.asarray(r).reshape(-1)[0]) for r in picker())
    return (WheelsetMode("in_phase", in_phase), WheelsetMode("anti_phase", anti_phase))


def _band_text(mode: WheelsetMode) -> str:
    lo, hi = mode.band_hz
    return f"{lo:.1f}-{hi:.1f} Hz"
