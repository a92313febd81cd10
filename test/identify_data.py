"""Kicked runs of a model with known parameters, for the identification's tests (test_identify*.py).

Each speed's run starts from straight rolling kicked in caster rate (the model's own
``apply_yaw_rate_kick``) and is stepped with the model's own stepping, all speeds at once as an
ensemble; white noise 20 dB below the response's amplitude (standard deviation amplitude / sqrt(2) / 10,
as test_cycle_shape's vehicle bag) is added, seeded. A record strings the runs together, each after a
quiet stretch of noise at its speed, as a treadmill test at several speeds would be.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from shimmy_ros.models import create_model

T0_NS = 1_700_000_000_000_000_000


@dataclass
class Record:
    """A noisy kicked record: stamps [ns], angle [rad], speed series, kick stamps [ns]."""

    stamps_ns: np.ndarray
    angle_rad: np.ndarray
    speed_stamps_ns: np.ndarray
    speed_m_s: np.ndarray
    kick_stamps_ns: np.ndarray


def kicked_runs(model, parameter_set, truth, speeds, kick_rad_s, duration_s, sample_rate_hz=1000.0):
    """Return (t [s], angles [samples, speeds]) of noise-free kicked runs at each speed."""
    m = create_model(model, parameter_set, {**truth, "towing_speed": np.asarray(speeds, dtype=float)})
    dt = m.default_time_step
    per_sample = int(round(1.0 / (sample_rate_hz * dt)))
    assert abs(per_sample * dt * sample_rate_hz - 1.0) < 1e-9
    x = m.apply_yaw_rate_kick(m.initial_state(), kick_rad_s)
    index = m.state_index("caster_angle")
    n = int(round(duration_s * sample_rate_hz))
    out = np.empty((n, len(speeds)))
    for k in range(n):
        out[k] = x[..., index]
        for _ in range(per_sample):
            x = m.step(x, dt)
    return np.arange(n) / sample_rate_hz, out


def noisy(angles, rng, snr_db=20.0):
    """Return (``angles`` (samples, runs) plus white noise ``snr_db`` below each run's amplitude, its std)."""
    amplitude = np.abs(angles).max(axis=0)
    std = amplitude / math.sqrt(2.0) / 10 ** (snr_db / 20.0)
    return angles + rng.normal(0.0, 1.0, angles.shape) * std, std


def record(t, angles, noise_std, speeds, rng, quiet_s=0.5, speed_rate_hz=50.0, ramp=None):
    """Return the runs strung into one record, each after ``quiet_s`` of noise at its speed.

    ``ramp``: (run index, relative change) makes that run's speed change linearly over its response.
    """
    fs = 1.0 / (t[1] - t[0])
    quiet = int(round(quiet_s * fs))
    pieces, speed_t, speed_v, kicks = [], [], [], []
    start = 0
    for j, v in enumerate(speeds):
        pieces.append(rng.normal(0.0, noise_std[j], quiet))
        kicks.append(start + quiet)
        pieces.append(angles[:, j])
        n = quiet + angles.shape[0]
        times = np.arange(0.0, n / fs, 1.0 / speed_rate_hz)
        values = np.full(times.size, float(v))
        if ramp is not None and ramp[0] == j:
            after = times >= quiet_s
            values[after] *= 1.0 + ramp[1] * (times[after] - quiet_s) / (t[-1] - t[0])
        speed_t.append(start / fs + times)
        speed_v.append(values)
        start += n
    angle = np.concatenate(pieces)
    stamps = T0_NS + np.round(np.arange(angle.size) * 1e9 / fs).astype(np.int64)
    return Record(
        stamps,
        angle,
        T0_NS + np.round(np.concatenate(speed_t) * 1e9).astype(np.int64),
        np.concatenate(speed_v),
        stamps[np.array(kicks)],
    )
