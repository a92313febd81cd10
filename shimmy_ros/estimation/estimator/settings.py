"""The estimator's settings and its records: the :class:`Estimate` and the sample counts.

:class:`EstimatorSettings` refuses what cannot work; :func:`seconds_to_ns` converts float seconds to
the integer-nanosecond stamps the estimator takes.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field, fields

import numpy as np

from shimmy_ros.errors import ParameterError

_NS = 1_000_000_000


def seconds_to_ns(seconds) -> np.ndarray | int:
    """Return float seconds as integer nanoseconds (an int for a scalar, an int64 array otherwise)."""
    if np.ndim(seconds) == 0:
        return int(round(float(seconds) * _NS))
    return np.round(np.asarray(seconds, dtype=float) * _NS).astype(np.int64)


def _setting(default: float, unit: str, doc: str):
    # The one source of a setting's meaning: the monitor's ``estimator.*`` parameter descriptions
    # (``ros2 param describe``) and docs/nodes.md are made from it.
    return field(default=default, metadata={"unit": unit, "doc": doc})


@dataclass(frozen=True)
class EstimatorSettings:
    """Settings of :class:`.OscillationEstimator` (SI units; amplitudes in the channel's unit).

    The defaults suit caster shimmy (0.2-30 Hz, sampled at 100-1000 Hz); wheelset rumbling
    harmonics take e.g. ``band_low_hz=20, band_high_hz=150, sample_rate_hz=2000``. Each field's
    meaning and unit: :meth:`descriptions`.
    """

    sample_rate_hz: float = _setting(
        1000.0, "Hz", "the estimator's uniform sample grid; set it to the channel's nominal rate"
    )
    band_low_hz: float = _setting(0.2, "Hz", "lower edge of the band of interest")
    band_high_hz: float = _setting(
        30.0, "Hz", "upper edge of the band of interest, at most 0.4 sample_rate_hz"
    )
    window_periods: float = _setting(
        3.0, "periods", "the fit window in periods of the slowest mode tracked, 1.5 to 50"
    )
    min_periods: float = _setting(
        2.0,
        "periods",
        "periods seen since the (re)start (a kick, a gap) before an estimate counts as valid, 0 to 100",
    )
    noise_floor: float = _setting(
        1e-4, "channel unit, rad on the monitor", "amplitudes below it are never valid"
    )
    detection_snr_db: float = _setting(20.0, "dB", "least matched-filter SNR of a valid mode")
    max_damping_ratio: float = _setting(
        0.3, "1", "modes more damped than this are transients, not oscillations; between 0 and 1"
    )
    points_per_period: float = _setting(
        16.0, "1", "samples per period of the fastest mode in the fit window, 4 to 64"
    )
    rms_window_s: float = _setting(2.0, "s", "the sliding RMS window")
    refit_interval_s: float = _setting(0.05, "s", "time between two refits (the estimate's update interval)")
    max_gap_s: float = _setting(0.05, "s", "a longer gap between two samples restarts the estimate")

    @classmethod
    def descriptions(cls) -> dict[str, tuple[float, str]]:
        """Return field name -> (default, one-line description ending in its unit in brackets)."""
        return {f.name: (f.default, f"{f.metadata['doc']} [{f.metadata['unit']}]") for f in fields(cls)}

    def __post_init__(self) -> None:
        """Refuse settings that cannot work, naming the setting."""
        for f in fields(self):
            value = getattr(self, f.name)
            if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value):
                raise ParameterError(f"estimator setting {f.name} must be a finite number, got {value!r}")
        positive = ("sample_rate_hz", "band_low_hz", "rms_window_s", "refit_interval_s", "max_gap_s")
        for name in positive:
            if getattr(self, name) <= 0:
                raise ParameterError(f"estimator setting {name} must be > 0, got {getattr(self, name)}")
        if not self.band_low_hz < self.band_high_hz <= 0.4 * self.sample_rate_hz:
            raise ParameterError(
                "estimator settings need band_low_hz < band_high_hz <= 0.4 * sample_rate_hz, got "
                f"{self.band_low_hz}, {self.band_high_hz}, {self.sample_rate_hz}"
            )
        if not 1.5 <= self.window_periods <= 50:
            raise ParameterError(
                f"estimator setting window_periods must be in [1.5, 50], got {self.window_periods}"
            )
        if not 0 <= self.min_periods <= 100:
            raise ParameterError(f"estimator setting min_periods must be in [0, 100], got {self.min_periods}")
        if self.noise_floor < 0:
            raise ParameterError(f"estimator setting noise_floor must be >= 0, got {self.noise_floor}")
        if not 0 < self.max_damping_ratio < 1:
            raise ParameterError(
                f"estimator setting max_damping_ratio must be in (0, 1), got {self.max_damping_ratio}"
            )
        if not 4 <= self.points_per_period <= 64:
            raise ParameterError(
                f"estimator setting points_per_period must be in [4, 64], got {self.points_per_period}"
            )


@dataclass(frozen=True)
class Estimate:
    """What the estimator makes of its channel at ``stamp_ns`` (values are meaningless when not valid).

    ``frequency_hz`` [Hz], ``amplitude`` [channel unit, zero to peak], ``growth_rate_1_s`` [1/s] (the
    envelope's, positive when growing) with ``growth_rate_std_1_s``, ``damping_ratio`` (-) and
    ``snr_db`` describe the dominant (largest) mode; ``second_*`` the next mode when two are present;
    ``cycle_amplitude`` is the quadrature amplitude over the last period; ``rms`` the band-passed
    signal's sliding RMS; ``periods_seen`` the dominant mode's periods since the (re)start and
    ``window_s`` [s] the fit window.
    """

    stamp_ns: int = 0
    reference_ns: int = 0
    frequency_hz: float = math.nan
    amplitude: float = math.nan
    growth_rate_1_s: float = math.nan
    growth_rate_std_1_s: float = math.nan
    damping_ratio: float = math.nan
    snr_db: float = math.nan
    frequency_valid: bool = False
    amplitude_valid: bool = False
    growth_valid: bool = False
    second_frequency_hz: float = math.nan
    second_amplitude: float = math.nan
    second_growth_rate_1_s: float = math.nan
    second_valid: bool = False
    cycle_amplitude: float = math.nan
    cycle_amplitude_valid: bool = False
    rms: float = math.nan
    rms_valid: bool = False
    periods_seen: float = 0.0
    window_s: float = 0.0

    def as_dict(self) -> dict:
        """Return the fields as a plain dict (e.g. for diagnostic key-values)."""
        return asdict(self)


@dataclass(frozen=True)
class EstimatorStats:
    """Counts of what happened to the samples fed in since construction (a snapshot).

    ``gaps`` counts restarts after a gap longer than ``max_gap_s``; ``grid_samples`` the samples
    produced on the uniform grid; ``refits`` the window fits.
    """

    accepted: int = 0
    dropped_nonfinite: int = 0
    dropped_repeated: int = 0
    dropped_out_of_order: int = 0
    gaps: int = 0
    grid_samples: int = 0
    refits: int = 0

    @property
    def dropped(self) -> int:
        """Return the number of samples dropped for any reason."""
        return self.dropped_nonfinite + self.dropped_repeated + self.dropped_out_of_order
