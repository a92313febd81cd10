"""The online estimator is never confidently wrong when the motion stops at once.

An oscillation switched off within a period (a damper catching the wheel) restarts the estimator's
window (``change_detection.drop_index``), and no mode larger than the band-passed signal's last
period can hold counts as valid (``change_detection.amplitudes_held``). Tones with seeded white
noise switched off in three ways check the restart; steady, decaying, square and two-mode motions
that go on check that nothing restarts them; the main job's scenario, played offline and judged as
``shimmy monitor BAG`` judges a bag, checks both on the run that showed the fault (a fundamental of
0.03 rad for an angle of 1e-4 rad, seconds after the active damper had stopped the shimmy). Since the
monitor's committed-shimmy rule makes the main job's damper act within 0.1 s of the kick, the play
here keeps the damper off until the shimmy is on its cycle and switches it to the active law at
8.2 s, when the monitor's estimator alone used to call the ERROR.
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from shimmy_ros.estimation import EstimatorSettings, OscillationEstimator, seconds_to_ns
from shimmy_ros.estimation.change_detection import amplitudes_held, drop_index
from shimmy_ros.estimation.monitor import ESTIMATE_FIELDS, JointMonitor
from shimmy_ros.scenario import load_scenario, play_offline

A = 0.05  # rad
F = 0.7  # Hz: near the band's low edge, where the high-pass filter's transient after a stop is largest
NOISE = 1e-4  # rad, white
T_OFF = 12.0  # s: the switch-off, after 8 periods
SMALL = 0.1  # of the old amplitude: what an estimate after the stop may still say


def switched_off(style: str, phase: float):
    """Return the tone ``A sin(2 pi F t + phase)`` switched off from T_OFF as ``style`` says."""
    period = 1.0 / F

    def x(t):
        tone = A * np.sin(2 * np.pi * F * t + phase)
        after = np.maximum(t - T_OFF, 0.0)
        if style == "at_once":  # to rest at the centre within a sample
            return np.where(t < T_OFF, tone, 0.0)
        if style == "damper":  # caught with a time constant of 0.1 s
            return tone * np.exp(-after / 0.1)
        return tone * 0.5 * (1.0 + np.cos(np.pi * np.minimum(after / (0.5 * period), 1.0)))  # "half_period"

    return x


def feed(estimator, t, x, block_s=0.05):
    """Feed the samples in blocks of ``block_s`` of stamps; return each new estimate."""
    stamps = seconds_to_ns(t)
    n = max(1, int(round(block_s / (t[1] - t[0]))))
    out = []
    for i in range(0, t.size, n):
        e = estimator.update_block(stamps[i : i + n], x[i : i + n])
        if not out or e is not out[-1]:
            out.append(e)
    return out


@pytest.mark.parametrize("phase", [0.3, 1.9])
@pytest.mark.parametrize("style", ["at_once", "damper", "half_period"])
@pytest.mark.parametrize("fs", [100.0, 250.0, 500.0])
def test_a_tone_switched_off_within_a_period_is_invalid_or_small_one_period_later(fs, style, phase):
    rng = np.random.default_rng(7)
    t = np.arange(int((T_OFF + 6.0) * fs)) / fs
    x = switched_off(style, phase)(t) + rng.normal(0.0, NOISE, t.size)
    settings = EstimatorSettings(sample_rate_hz=fs)
    seen = feed(OscillationEstimator(settings), t, x)
    before = [e for e in seen if T_OFF - 2.0 <= e.stamp_ns * 1e-9 < T_OFF]
    # the tone was estimated right up to the switch-off (a test that could not fail would be none)
    assert before and all(e.amplitude_valid and e.amplitude == pytest.approx(A, rel=0.05) for e in before)
    limit = max(SMALL * A, settings.noise_floor)
    after = [e for e in seen if e.stamp_ns * 1e-9 >= T_OFF + 1.0 / F]
    assert after
    for e in after:
        at = f"at {e.stamp_ns * 1e-9:.2f} s: {e}"
        assert not e.amplitude_valid or e.amplitude < limit, at
        assert not e.second_valid or e.second_amplitude < limit, at
        assert not e.cycle_amplitude_valid or e.cycle_amplitude < limit, at


def seconds_seen(estimates) -> np.ndarray:
    """Return the seconds since the estimator's (re)start at each estimate with a mode."""
    return np.array([e.periods_seen / e.frequency_hz for e in estimates if e.frequency_hz > 0])


@pytest.mark.parametrize(
    ("name", "signal", "duration_s"),
    [
        ("steady 0.7 Hz", lambda t: 0.1 * np.sin(2 * np.pi * 0.7 * t), 60.0),
        ("steady 8 Hz", lambda t: 0.1 * np.sin(2 * np.pi * 8.0 * t), 30.0),
        (
            "decay 2 Hz zeta 0.28",
            lambda t: 0.1 * np.exp(-3.52 * np.maximum(t - 10, 0)) * np.sin(4 * np.pi * t),  # 2 pi 2 0.28
            13.0,
        ),
        ("square 1 Hz", lambda t: 0.1 * np.sign(np.sin(2 * np.pi * t)), 30.0),
        (
            "two modes 2 and 4.4 Hz",
            lambda t: 0.1 * np.sin(4 * np.pi * t) + 0.05 * np.sin(8.8 * np.pi * t + 2),
            30.0,
        ),
    ],
)
def test_motion_that_goes_on_never_restarts_the_window(name, signal, duration_s):
    fs = 500.0
    rng = np.random.default_rng(3)
    t = np.arange(int(duration_s * fs)) / fs
    x = signal(t) + rng.normal(0.0, 0.1 / math.sqrt(2) / 10, t.size)  # 20 dB below a 0.1 tone
    seen = feed(OscillationEstimator(EstimatorSettings(sample_rate_hz=fs)), t, x)
    since = seconds_seen([e for e in seen if e.stamp_ns * 1e-9 > 3.0])
    assert since.size > 10
    # one refit later, a restart would have set the clock back by seconds
    assert np.all(np.diff(since) > -0.5), f"{name}: restarted at {np.flatnonzero(np.diff(since) <= -0.5)}"
    valid = [e.amplitude_valid for e in seen if 5.0 < e.stamp_ns * 1e-9 < 10.0]
    assert np.mean(valid) > 0.9, name


def test_the_drop_detector_fires_on_a_stop_and_not_on_white_noise():
    half = 16  # the least block (the estimator's _ONSET_MIN_BLOCK)
    rng = np.random.default_rng(11)
    # white noise without any floor: its RMS over 16 samples falls fourfold in about 1e-6 of the blocks
    fired = [drop_index(x, x, half, 0.0) for x in rng.normal(size=(2000, 9 * half))]
    assert all(f is None for f in fired)
    k = np.arange(9 * half)
    tone = np.sin(np.pi * k / half + 0.4)  # half a period per block
    stop = 6 * half + 5
    x = np.where(k < stop, tone, 0.0) + rng.normal(0.0, 1e-3, k.size)
    at = drop_index(x, x - np.mean(x), half, 1e-3)
    assert at is not None and stop - half // 2 <= at <= stop + 1
    # with the floor above the motion, nothing stops
    assert drop_index(x, x, half, 1.0) is None


def test_a_record_holds_its_own_modes_up_to_a_square_wave_and_not_more():
    fs = 500.0
    t = np.arange(int(4 * fs)) / fs
    tone = 0.1 * np.sin(2 * np.pi * 2.0 * t)
    assert amplitudes_held(tone, fs, [(2.0, 0.1, 0.0)]) == [True]
    assert amplitudes_held(tone, fs, [(2.0, 0.15, 0.0)]) == [False]  # over 4/pi times the peak
    square = 0.1 * np.sign(tone)
    assert amplitudes_held(square, fs, [(2.0, 0.4 / math.pi, 0.0)]) == [True]  # its fundamental
    # two modes at a beat null: each is held, though their sum is near nothing for a period
    pair = 0.1 * np.sin(2 * np.pi * 2.0 * t) - 0.1 * np.sin(2 * np.pi * 2.5 * t)
    null = int(round(2.0 * fs))  # both in phase at 2 s: the sum is zero there
    assert amplitudes_held(pair[: null + 1], fs, [(2.0, 0.1, 0.0), (2.5, 0.1, 0.0)]) == [True, True]
    # a large mode after the record fell quiet is none of it (the fault seen after the damper's stop)
    quiet = np.concatenate((tone, 1e-6 * np.sin(2 * np.pi * 2.0 * t)))
    assert amplitudes_held(quiet, fs, [(2.0, 0.05, -0.1)]) == [False]


@pytest.fixture(scope="module")
def main_job():
    """Play the main job's scenario offline; return it, the play, the monitor's rows and noise floor.

    The rows are made as ``shimmy monitor BAG`` makes them: default settings, judged every 1/20 s
    of stamps.
    """
    scenario = load_scenario("brush_bistable_kick")  # `shimmy run`'s default
    gains = scenario.damper[0][1]["gains_file"]
    scenario = replace(
        scenario, damper=((0.0, {"mode": "off"}), (8.2, {"mode": "active", "gains_file": gains}))
    )
    played = play_offline(scenario)
    assert not played.stopped_reason
    monitor = JointMonitor()
    stamps = played.stamps_ns
    ends = np.arange(stamps[0] + 50_000_000, stamps[-1] + 50_000_000, 50_000_000)
    cuts = np.searchsorted(stamps, ends, side="left")
    rows, start = [], 0
    for cut in [*cuts.tolist(), stamps.size]:
        if cut > start:
            monitor.feed(stamps[start:cut], played.position[start:cut], played.velocity[start:cut])
            state = monitor.judge(None, "no valid map: offline", float(played.towing_speed[cut - 1]))
            rows.append((state.stamp_ns * 1e-9, dict(zip(ESTIMATE_FIELDS, state.row(), strict=True))))
            start = cut
    return scenario, played, rows, monitor.estimator_settings.noise_floor


def test_the_main_jobs_fundamental_agrees_with_its_half_peak_to_peak(main_job):
    scenario, _, rows, floor = main_job
    valid = [(t, r) for t, r in rows if r["estimate_valid"] == 1.0]
    assert len(valid) >= 20 and max(r["amplitude_rad"] for _, r in valid) > 0.1  # the shimmy was seen
    kicks = [t for t, _ in scenario.impulses]
    for t, r in valid:
        # A kick is seen once half a period of its motion is in (the onset detector's block): until
        # then the estimate is the motion's before it, while the last period's angle holds the kick.
        if any(0.0 <= t - k <= 0.5 / r["frequency_hz"] + 0.05 for k in kicks):
            continue
        peak, fundamental = r["amplitude_rad"], r["fundamental_amplitude_rad"]
        assert 0.5 * peak <= fundamental <= 2.0 * peak or max(peak, fundamental) < floor, (t, r)


def test_after_the_damper_stops_the_shimmy_the_estimate_is_invalid_or_small_within_a_period(main_job):
    _, played, rows, floor = main_job
    shimmy = [(t, r) for t, r in rows if r["estimate_valid"] == 1.0 and r["amplitude_rad"] > 0.1]
    assert shimmy, "the shimmy was seen"
    old = np.median([r["fundamental_amplitude_rad"] for _, r in shimmy])
    period_s = 1.0 / np.median([r["frequency_hz"] for _, r in shimmy])
    # the motion stopped where the angle last reached half the cycle's amplitude
    stopped_s = float(played.t[np.flatnonzero(np.abs(played.position) >= 0.5 * old)[-1]])
    assert stopped_s < played.t[-1] - 5.0
    for t, r in rows:
        if t >= stopped_s + period_s and r["estimate_valid"] == 1.0:
            assert r["fundamental_amplitude_rad"] < max(SMALL * old, floor), (t, r)
