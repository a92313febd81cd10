"""The harmonic analysis' settings and its answers: the orders found, per window and overall."""

from __future__ import annotations

import math
from dataclasses import dataclass, field, fields

import numpy as np

from shimmy_ros.errors import ParameterError
from shimmy_ros.estimation.harmonics.modes import WheelsetMode, _band_text


@dataclass(frozen=True)
class HarmonicSettings:
    """Settings of :func:`.analyse_harmonics` (see :mod:`.order_tracking` for their role).

    - ``max_order``: highest order n looked for (the wheelset model has rim harmonics 1..10).
    - ``window_revolutions``: revolutions per DFT window; the order resolution is its inverse.
    - ``min_significance_db`` [dB]: least amplitude over floor of a present order.
    - ``noise_floor`` [channel unit]: amplitudes below it are never present.
    - ``dynamic_range_db`` [dB]: orders further below the strongest one are never present.
    - ``max_gap_s`` [s]: a longer gap between two samples splits the record.
    - ``min_rotation_hz`` [Hz]: slower rotation (standstill) splits the record.
    """

    max_order: int = 10
    window_revolutions: int = 16
    min_significance_db: float = 10.0
    noise_floor: float = 0.0
    dynamic_range_db: float = 60.0
    max_gap_s: float = 0.05
    min_rotation_hz: float = 0.1

    def __post_init__(self) -> None:
        """Refuse settings that cannot work, naming the setting."""
        for f in fields(self):
            value = getattr(self, f.name)
            if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value):
                raise ParameterError(f"harmonic setting {f.name} must be a finite number, got {value!r}")
        for name in ("max_order", "window_revolutions"):
            value = getattr(self, name)
            if int(value) != value or not 1 <= value <= 1000:
                raise ParameterError(f"harmonic setting {name} must be an integer in [1, 1000], got {value}")
        if self.window_revolutions < 4:
            raise ParameterError(
                f"harmonic setting window_revolutions must be >= 4 (the floor needs bins between orders), "
                f"got {self.window_revolutions}"
            )
        for name in ("max_gap_s", "min_rotation_hz", "dynamic_range_db"):
            if getattr(self, name) <= 0:
                raise ParameterError(f"harmonic setting {name} must be > 0, got {getattr(self, name)}")
        if self.noise_floor < 0:
            raise ParameterError(f"harmonic setting noise_floor must be >= 0, got {self.noise_floor}")

    @property
    def samples_per_revolution(self) -> int:
        """Return the angle-grid points per revolution: 8 per period of the highest order."""
        return 8 * int(self.max_order)


@dataclass(frozen=True)
class HarmonicOrder:
    """One order n of the rotation frequency in the channel (amplitudes zero to peak, channel unit).

    ``frequency_hz`` is n times the mean rotation frequency over the windows used, ``frequency_min_hz``
    / ``frequency_max_hz`` its extremes over them; ``mode`` names the mode band it sits in (None if
    none), ``band_fraction`` the share of windows in that band, ``nearest_mode`` and ``detuning`` the
    mode whose band centre is nearest to ``frequency_hz`` and the distance in half-bandwidths.
    """

    order: int
    frequency_hz: float
    frequency_min_hz: float
    frequency_max_hz: float
    amplitude: float
    floor: float
    significance_db: float
    present: bool
    windows: int
    resonant: bool = False
    mode: str | None = None
    band_fraction: float = 0.0
    nearest_mode: str | None = None
    detuning: float = math.nan

    def as_dict(self) -> dict:
        """Return the order as plain values (JSON: NaN as None)."""
        return {f.name: _plain(getattr(self, f.name)) for f in fields(self)}


@dataclass
class HarmonicAnalysis:
    """Orders found in a channel, the modes judged against, and the order track per window.

    ``track_amplitude`` has one row per window (``track_t_s`` [s] from the first sample, the window's
    mean ``track_rotation_hz``) and one column per order 1..max_order, NaN where an order was left out.
    """

    orders: list[HarmonicOrder]
    modes: tuple[WheelsetMode, ...]
    samples: int
    dropped: int
    revolutions: float
    track_t_s: np.ndarray
    track_rotation_hz: np.ndarray
    track_amplitude: np.ndarray
    settings: HarmonicSettings = field(default_factory=HarmonicSettings)

    def present(self) -> list[HarmonicOrder]:
        """Return the present orders, most significant first."""
        return sorted((o for o in self.orders if o.present), key=lambda o: -o.significance_db)

    def left_out(self) -> list[int]:
        """Return the orders up to ``max_order`` not analysed: no window, or above 0.25 of the sample rate."""
        done = {o.order for o in self.orders}
        return [n for n in range(1, int(self.settings.max_order) + 1) if n not in done]

    def resonant(self) -> list[HarmonicOrder]:
        """Return the present orders that sit in a mode's band."""
        return [o for o in self.present() if o.resonant]

    def verdict(self) -> str:
        """Return one line a person understands: the orders found and which is resonant with which mode."""
        found = self.present()
        if self.track_t_s.size == 0:
            return f"no window of {self.settings.window_revolutions} revolutions without a gap in the record"
        if not found:
            return "no harmonic of the wheel rotation above the floor"
        names = ", ".join(
            f"{o.order} ({o.frequency_hz:.1f} Hz)" for o in sorted(found, key=lambda o: o.order)
        )
        hot = self.resonant()
        if not self.modes:
            tail = "no modes given: resonance not judged"
        elif not hot:
            tail = "none in a mode's resonance band"
        else:
            tail = "; ".join(
                f"order {o.order} in the {o.mode} band ({_band_text(self._mode(o.mode))})" for o in hot
            )
        return f"orders {names}; {tail}"

    def _mode(self, name: str | None) -> WheelsetMode:
        return next(m for m in self.modes if m.name == name)

    def as_dict(self) -> dict:
        """Return everything as plain values (JSON)."""
        rotation = self.track_rotation_hz
        return {
            "verdict": self.verdict(),
            "orders": [o.as_dict() for o in self.orders],
            "present": [o.order for o in self.present()],
            "left_out": self.left_out(),
            "resonant": [{"order": o.order, "mode": o.mode} for o in self.resonant()],
            "modes": [m.as_dict() for m in self.modes],
            "samples": self.samples,
            "dropped": self.dropped,
            "revolutions": self.revolutions,
            "windows": int(rotation.size),
            "rotation_hz": {
                "mean": _plain(float(rotation.mean())) if rotation.size else None,
                "min": _plain(float(rotation.min())) if rotation.size else None,
                "max": _plain(float(rotation.max())) if rotation.size else None,
            },
            "settings": {f.name: getattr(self.settings, f.name) for f in fields(self.settings)},
        }


def _plain(value):
    if isinstance(value, float | np.floating):
        return float(value) if math.isfinite(value) else None
    if isinstance(value, np.integer | np.bool_):
        return value.item()
    return value
