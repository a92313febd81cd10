"""Streaming oscillation estimator and alarm rules: synthetic signals with known truth, seeded noise.

Noise is white over the whole sampled band at 20 dB SNR (signal power over noise power) unless a
test says otherwise; "sampling" runs every estimator case on a regular grid and again with 10 %
stamp jitter and 1 % of the samples dropped.
"""

import dataclasses
import math

import numpy as np
import pytest

from shimmy_ros.errors import ParameterError, ShimmyError
from shimmy_ros.estimation import (
    RULES,
    AlarmRules,
    Estimate,
    EstimatorSettings,
    Level,
    OscillationEstimator,
    RuleSettings,
    rules_table,
    seconds_to_ns,
)

FS = 500.0  # Hz
A = 0.1  # rad
SAMPLING = [pytest.param((0.0, 0.0), id="regular"), pytest.param((0.1, 0.01), id="jitter10-drop1")]


def record(signal, duration, *, noise, fs=FS, seed=0, sampling=(0.0, 0.0)):
    """Return stamps [ns] and samples of ``signal(t) + noise`` with jittered stamps and dropped samples."""
    jitter, drop = sampling
    rng = np.random.default_rng(seed)
    n = int(duration * fs)
    t = np.arange(n) / fs + rng.uniform(-jitter, jitter, n) / fs
    keep = rng.random(n) >= drop
    x = signal(t) + rng.normal(0.0, noise, n)
    return seconds_to_ns(t[keep]), x[keep]


def estimates(estimator, stamps, x, block=10):
    """Feed ``block`` samples at a time; yield each new estimate."""
    last = None
    for i in range(0, stamps.size, block):
        e = estimator.update_block(stamps[i : i + block], x[i : i + block])
        if e is not last:
            last = e
            yield e


def noise_for(power):
    """Return the noise standard deviation for 20 dB SNR at signal ``power``."""
    return math.sqrt(power / 100.0)


# ----- estimator: accuracy -----


@pytest.mark.parametrize("sampling", SAMPLING)
@pytest.mark.parametrize("f", [0.5, 2.0, 8.0, 25.0])
def test_tone_frequency_and_amplitude_after_three_periods(f, sampling):
    stamps, x = record(
        lambda t: A * np.sin(2 * np.pi * f * t + 0.7),
        3 / f + 0.3,
        noise=noise_for(A**2 / 2),
        seed=1,
        sampling=sampling,
    )
    settings = EstimatorSettings(sample_rate_hz=FS)
    seen = list(estimates(OscillationEstimator(settings), stamps, x))
    first = next(e for e in seen if e.stamp_ns >= 3 / f * 1e9)
    assert first.frequency_valid and first.amplitude_valid
    assert first.frequency_hz == pytest.approx(f, rel=0.005)
    assert first.amplitude == pytest.approx(A, rel=0.03)
    # nothing counts as valid before min_periods of it have been seen
    assert all(e.periods_seen >= settings.min_periods for e in seen if e.frequency_valid)


@pytest.mark.parametrize("sampling", SAMPLING)
def test_linear_chirp_is_tracked_within_two_percent(sampling):
    sweep_s, f0, f1 = 180.0, 1.0, 10.0
    rate = (f1 - f0) / sweep_s

    def chirp(t):
        return A * np.sin(2 * np.pi * (f0 * t + 0.5 * rate * t**2))

    stamps, x = record(chirp, sweep_s, noise=noise_for(A**2 / 2), seed=2, sampling=sampling)
    # one refit every 0.1 s keeps the test short; the frequency is the window's, at reference_ns
    estimator = OscillationEstimator(EstimatorSettings(sample_rate_hz=FS, refit_interval_s=0.1))
    tracked = [e for e in estimates(estimator, stamps, x, block=50) if e.stamp_ns >= 3e9]
    assert tracked and all(e.frequency_valid for e in tracked)
    truth = np.array([f0 + rate * e.reference_ns * 1e-9 for e in tracked])
    error = np.array([e.frequency_hz for e in tracked]) / truth - 1
    assert np.max(np.abs(error)) < 0.02
    assert truth[-1] > 9.5


@pytest.mark.parametrize("sampling", SAMPLING)
@pytest.mark.parametrize(("f", "rate"), [(2.0, 0.5), (8.0, 2.0)])
def test_growing_oscillation_is_detected_within_two_periods_of_the_noise_floor(f, rate, sampling):
    noise = 1e-4  # rad: the growth stays below the amplitude and RMS limits of the rules
    floor = math.sqrt(200.0) * noise  # 20 dB SNR where the oscillation crosses the noise floor
    crossing = 10.0  # s

    def growing(t):
        return floor * np.exp(rate * (t - crossing)) * np.sin(2 * np.pi * f * t)

    stamps, x = record(growing, crossing + 4 / f, noise=noise, seed=3, sampling=sampling)
    estimator = OscillationEstimator(EstimatorSettings(sample_rate_hz=FS, noise_floor=floor))
    rules = AlarmRules()
    detected = error_at = None
    for e in estimates(estimator, stamps, x):
        t = e.stamp_ns * 1e-9
        verdict = rules.evaluate(e.stamp_ns, e, STABLE)
        good = e.growth_valid and e.growth_rate_1_s > 0 and abs(e.growth_rate_1_s / rate - 1) <= 0.1
        if detected is None and t >= crossing and good:
            detected = t
        if t >= crossing + 2 / f:  # from then on, every estimate is right
            assert good, f"growth rate {e.growth_rate_1_s:.3g} 1/s at {t:.3f} s, truth {rate} 1/s"
        if error_at is None and verdict.level == Level.ERROR:
            error_at = t
            assert [r.rule for r in verdict.reasons] == ["growing"]
    assert detected is not None and detected <= crossing + 2 / f
    # and the rules call it an ERROR one growth_cycles later
    assert error_at is not None and error_at <= crossing + (2 + RuleSettings().growth_cycles) / f


@pytest.mark.parametrize("sampling", SAMPLING)
@pytest.mark.parametrize("amplitudes", [(0.1, 0.05), (0.05, 0.1)], ids=["slow-stronger", "fast-stronger"])
def test_two_modes_are_both_found_after_ten_periods_of_the_slower(amplitudes, sampling):
    f1, f2 = 2.0, 4.4  # ratio 2.2: quasi-periodic, not a harmonic
    a1, a2 = amplitudes

    def two_tones(t):
        return a1 * np.sin(2 * np.pi * f1 * t + 1.0) + a2 * np.sin(2 * np.pi * f2 * t + 2.0)

    stamps, x = record(
        two_tones, 10 / f1 + 0.2, noise=noise_for((a1**2 + a2**2) / 2), seed=4, sampling=sampling
    )
    seen = list(estimates(OscillationEstimator(EstimatorSettings(sample_rate_hz=FS)), stamps, x))
    e = next(e for e in seen if e.stamp_ns >= 10 / f1 * 1e9)
    assert e.frequency_valid and e.second_valid
    found = sorted([(e.frequency_hz, e.amplitude), (e.second_frequency_hz, e.second_amplitude)])
    assert found[0][0] == pytest.approx(f1, rel=0.01)
    assert found[1][0] == pytest.approx(f2, rel=0.01)
    assert found[0][1] == pytest.approx(a1, rel=0.1)
    assert found[1][1] == pytest.approx(a2, rel=0.1)
    assert e.amplitude == pytest.approx(max(a1, a2), rel=0.1)  # the dominant is the larger


def test_rumbling_harmonic_at_80_hz_sampled_at_2_khz():
    fs, f, a = 2000.0, 80.0, 0.01
    # A wheelset's harmonics are steady: six periods (75 ms) halve the frequency's scatter, which
    # at three periods of 25 samples is a third of the 0.5 % bound.
    settings = EstimatorSettings(
        sample_rate_hz=fs,
        band_low_hz=20.0,
        band_high_hz=150.0,
        window_periods=6.0,
        noise_floor=1e-5,
        rms_window_s=0.5,
    )

    def signal(t):
        # a slow out-of-band motion under the harmonic must not disturb it
        return a * np.sin(2 * np.pi * f * t) + 0.003 * np.sin(2 * np.pi * 3.0 * t)

    stamps, x = record(signal, 1.0, noise=noise_for(a**2 / 2), fs=fs, seed=5)
    seen = list(estimates(OscillationEstimator(settings), stamps, x, block=20))
    first = next(e for e in seen if e.stamp_ns >= 6 / f * 1e9)
    assert first.frequency_valid
    assert first.frequency_hz == pytest.approx(f, rel=0.005)
    assert first.amplitude == pytest.approx(a, rel=0.03)
    last = seen[-1]
    assert last.rms_valid and last.rms == pytest.approx(a / math.sqrt(2), rel=0.03)
    assert last.cycle_amplitude_valid and last.cycle_amplitude == pytest.approx(a, rel=0.1)


def test_sliding_rms_and_cycle_amplitude_of_a_steady_tone():
    stamps, x = record(lambda t: A * np.sin(2 * np.pi * 5.0 * t), 4.0, noise=noise_for(A**2 / 2), seed=6)
    last = list(estimates(OscillationEstimator(EstimatorSettings(sample_rate_hz=FS)), stamps, x))[-1]
    # the band's in-band noise adds 12 % of the noise power (0.12 % of the signal's)
    assert last.rms_valid and last.rms == pytest.approx(A / math.sqrt(2), rel=0.02)
    assert last.cycle_amplitude_valid and last.cycle_amplitude == pytest.approx(A, rel=0.06)
    assert last.damping_ratio == pytest.approx(0.0, abs=0.01)
    assert abs(last.growth_rate_1_s) < 4 * last.growth_rate_std_1_s
    assert not last.second_valid


def test_pure_noise_is_no_oscillation_and_no_error_over_ten_minutes():
    stamps, x = record(lambda t: 0.0 * t, 600.0, noise=1e-3, seed=7)
    estimator = OscillationEstimator(EstimatorSettings(sample_rate_hz=FS, refit_interval_s=0.1))
    rules = AlarmRules()
    levels = {level: 0 for level in Level}
    valid = total = 0
    for e in estimates(estimator, stamps, x, block=50):
        levels[rules.evaluate(e.stamp_ns, e, STABLE).level] += 1
        valid += e.frequency_valid
        total += 1
    assert total > 5000
    assert levels[Level.ERROR] == 0
    assert valid <= 0.001 * total


# ----- estimator: bad input -----


def test_repeated_out_of_order_and_non_finite_samples_are_dropped_and_counted():
    f = 2.0
    stamps, x = record(lambda t: A * np.sin(2 * np.pi * f * t), 4.0, noise=noise_for(A**2 / 2), seed=8)
    n = stamps.size
    rng = np.random.default_rng(9)
    fed_t, fed_x = [], []
    repeated = out_of_order = nonfinite = 0
    for i in range(n):
        fed_t.append(int(stamps[i]))
        fed_x.append(float(x[i]))
        if i > 10 and rng.random() < 0.01:  # the same stamp again
            fed_t.append(int(stamps[i]))
            fed_x.append(float(x[i]) + 1.0)
            repeated += 1
        if i > 10 and rng.random() < 0.01:  # a stamp from the past
            fed_t.append(int(stamps[i - 5]))
            fed_x.append(0.5)
            out_of_order += 1
        if i > 10 and rng.random() < 0.01:
            fed_t.append(int(stamps[i]) + 1)
            fed_x.append(math.nan if rng.random() < 0.5 else math.inf)
            nonfinite += 1
    estimator = OscillationEstimator(EstimatorSettings(sample_rate_hz=FS))
    half = len(fed_t) // 2
    for stamp, value in zip(fed_t[:half], fed_x[:half], strict=True):  # sample by sample ...
        estimator.update(stamp, value)
    list(estimates(estimator, np.array(fed_t[half:]), np.array(fed_x[half:]), block=13))  # ... then in blocks
    estimator.update("not a stamp", 1.0)  # nonsense is counted, not raised
    estimator.update(fed_t[-1] + 10**6, None)
    assert estimator.stats.gaps == 0
    # float stamps: NaN and beyond int64 are dropped; 1e18 ns is a valid, if late, sample
    e = estimator.update_block(np.array([np.nan, 1e30, 1e18]), np.array([0.0, 0.0, 0.0]))
    stats = estimator.stats
    assert stats.dropped_repeated == repeated > 0
    assert stats.dropped_out_of_order == out_of_order > 0
    assert stats.dropped_nonfinite == nonfinite + 4
    assert stats.accepted == n + 1
    assert stats.dropped == repeated + out_of_order + nonfinite + 4
    assert stats.gaps == 1 and not e.frequency_valid  # the late sample restarted the estimate


def test_a_long_gap_restarts_the_estimate():
    f = 4.0
    stamps, x = record(lambda t: A * np.sin(2 * np.pi * f * t), 6.0, noise=noise_for(A**2 / 2), seed=10)
    t = stamps * 1e-9
    keep = (t < 2.0) | (t > 3.0)  # a 1 s hole
    estimator = OscillationEstimator(EstimatorSettings(sample_rate_hz=FS))
    seen = list(estimates(estimator, stamps[keep], x[keep]))
    assert estimator.stats.gaps == 1
    before = [e for e in seen if 1.5 < e.stamp_ns * 1e-9 < 2.0]
    just_after = [e for e in seen if 3.0 < e.stamp_ns * 1e-9 < 3.0 + 1.5 / f]
    later = [e for e in seen if e.stamp_ns * 1e-9 > 4.0]
    assert all(e.frequency_valid for e in before)
    assert just_after and not any(e.frequency_valid for e in just_after)
    assert all(e.frequency_valid and e.frequency_hz == pytest.approx(f, rel=0.005) for e in later)


def test_sample_by_sample_and_blocks_give_the_same_estimates():
    stamps, x = record(lambda t: A * np.sin(2 * np.pi * 3.0 * t), 3.0, noise=noise_for(A**2 / 2), seed=11)
    one, block = (OscillationEstimator(EstimatorSettings(sample_rate_hz=FS)) for _ in range(2))
    by_sample = [one.update(int(s), float(v)) for s, v in zip(stamps, x, strict=True)]
    by_block = [block.update_block(stamps[i : i + 1], x[i : i + 1]) for i in range(stamps.size)]
    assert one.stats == block.stats
    for a, b in zip(by_sample[::50], by_block[::50], strict=True):
        assert a.stamp_ns == b.stamp_ns
        assert a.frequency_valid == b.frequency_valid
        if a.frequency_valid:
            assert a.frequency_hz == pytest.approx(b.frequency_hz, rel=1e-9)
            assert a.amplitude == pytest.approx(b.amplitude, rel=1e-9)


def test_constant_or_empty_input_gives_no_oscillation():
    estimator = OscillationEstimator(EstimatorSettings(sample_rate_hz=FS))
    assert not estimator.estimate.frequency_valid  # before any sample
    assert estimator.update_block(np.array([], dtype=np.int64), np.array([])) is estimator.estimate
    stamps = seconds_to_ns(np.arange(2000) / FS)
    e = estimator.update_block(stamps, np.full(stamps.size, 0.3))  # an offset, no motion
    assert not e.frequency_valid and e.rms_valid and e.rms < 1e-9
    with pytest.raises(ParameterError):
        estimator.update_block(stamps[:3], np.zeros(4))


def test_samples_are_filtered_between_rare_refits():
    # the samples held between two refits stay bounded (about one buffer), whatever the interval
    estimator = OscillationEstimator(EstimatorSettings(sample_rate_hz=FS, refit_interval_s=1000.0))
    stamps = seconds_to_ns(np.arange(200_000) / FS)
    for i in range(0, stamps.size, 100):
        estimator.update_block(stamps[i : i + 100], np.sin(0.1 * np.arange(i, i + 100)))
    assert estimator.stats.refits == 1
    assert estimator.stats.grid_samples >= stamps.size - 20_000


@pytest.mark.parametrize(
    "kwargs",
    [
        {"band_high_hz": 450.0},
        {"band_low_hz": 40.0, "band_high_hz": 30.0},
        {"noise_floor": -1.0},
        {"window_periods": 1.0},
        {"sample_rate_hz": math.nan},
        {"refit_interval_s": 0.0},
        {"max_damping_ratio": 1.0},
        {"min_periods": True},
    ],
)
def test_bad_estimator_settings_are_refused(kwargs):
    with pytest.raises(ParameterError) as info:
        EstimatorSettings(**kwargs)
    assert isinstance(info.value, ValueError) and isinstance(info.value, ShimmyError)
    assert next(iter(kwargs)) in str(info.value) or "band" in str(info.value)


# ----- rules -----

STABLE = {
    "region": "stable",
    "linearly_stable": True,
    "stable_cycle_amplitude": None,
    "unstable_cycle_amplitude": None,
    "kick_threshold": None,
    "speed_margin": 3.0,
    "inside_grid": True,
}
BISTABLE = STABLE | {
    "region": "bistable",
    "stable_cycle_amplitude": 0.21,
    "unstable_cycle_amplitude": 0.04,
    "kick_threshold": 1.9,
    "speed_margin": 1.5,
}
UNSTABLE = STABLE | {"region": "shimmy", "linearly_stable": False, "stable_cycle_amplitude": 0.12}
NS = 1_000_000_000


def oscillation(amplitude=None, f=10.0, growth=0.0, growth_std=0.01, rms=0.0):
    """Return an estimate of an oscillation of ``amplitude`` (None: nothing valid)."""
    valid = amplitude is not None
    return Estimate(
        frequency_hz=f,
        amplitude=amplitude if valid else math.nan,
        growth_rate_1_s=growth,
        growth_rate_std_1_s=growth_std,
        frequency_valid=valid,
        amplitude_valid=valid,
        growth_valid=valid,
        rms=rms,
        rms_valid=True,
    )


def run(rules, estimate, answer, seconds, *, start, dt=0.1):
    """Evaluate every ``dt`` from ``start`` [s] for ``seconds``; return the verdicts."""
    steps = int(round(seconds / dt))
    return [rules.evaluate(int(round((start + k * dt) * NS)), estimate, answer) for k in range(steps)]


def test_levels_are_the_diagnostic_status_numbers():
    assert (int(Level.OK), int(Level.WARN), int(Level.ERROR)) == (0, 1, 2)


def test_a_stable_point_without_oscillation_is_ok():
    verdict = AlarmRules().evaluate(0, oscillation(), STABLE)
    assert verdict.level == Level.OK and verdict.reasons == ()
    assert "stable" in verdict.message


def test_a_bistable_point_warns_how_large_a_kick_starts_shimmy():
    verdict = AlarmRules().evaluate(0, oscillation(), BISTABLE)
    assert verdict.level == Level.WARN
    assert [r.rule for r in verdict.reasons] == ["bistable"]
    assert (
        verdict.message == "bistable: straight rolling stable, a kick above 1.9 rad/s starts 0.21 rad shimmy"
    )


def test_a_bistable_point_without_a_kick_threshold_says_which_angle_starts_shimmy():
    # the trolley's cycles near 90 degrees: no kick within the map's range reaches them
    verdict = AlarmRules().evaluate(0, None, BISTABLE | {"kick_threshold": None, "angle_threshold": 0.45})
    assert verdict.message == (
        "bistable: straight rolling stable, no kick within the map's range starts shimmy, an angle above "
        "0.45 rad starts 0.21 rad shimmy"
    )
    neither = AlarmRules().evaluate(0, None, BISTABLE | {"kick_threshold": None})
    assert neither.message.endswith("a large enough disturbance starts 0.21 rad shimmy")


def test_a_map_answer_may_be_a_dataclass():
    @dataclasses.dataclass(frozen=True)
    class Answer:
        region: str
        linearly_stable: bool
        stable_cycle_amplitude: float | None
        unstable_cycle_amplitude: float | None
        kick_threshold: float | None
        speed_margin: float | None
        inside_grid: bool

    verdict = AlarmRules().evaluate(0, None, Answer(**BISTABLE))
    assert (
        verdict.message == "bistable: straight rolling stable, a kick above 1.9 rad/s starts 0.21 rad shimmy"
    )


def test_no_valid_map_warns_with_its_reason():
    verdict = AlarmRules().evaluate(0, oscillation(), None, "no map for model rigid_caster")
    assert verdict.level == Level.WARN and verdict.reasons[0].rule == "no_map"
    assert "no map for model rigid_caster" in verdict.message
    outside = AlarmRules().evaluate(0, oscillation(), STABLE | {"inside_grid": False})
    assert outside.level == Level.WARN and "outside the map's grid" in outside.message


def test_a_linearly_unstable_point_is_an_error():
    verdict = AlarmRules().evaluate(0, oscillation(), UNSTABLE)
    assert verdict.level == Level.ERROR and verdict.reasons[0].rule == "linearly_unstable"
    assert "0.12 rad" in verdict.message


def test_near_a_boundary_warns_with_hysteresis_and_hold():
    rules = AlarmRules()
    assert rules.evaluate(0, None, STABLE | {"speed_margin": -0.4}).level == Level.WARN
    assert "below" in rules.evaluate(0, None, STABLE | {"speed_margin": -0.4}).message
    # 0.55 m/s is beyond the 0.5 m/s margin but within 0.5 / clear_ratio: still raised, not held
    held = rules.evaluate(NS, None, STABLE | {"speed_margin": 0.55})
    assert held.level == Level.WARN and not held.reasons[0].held
    verdicts = run(rules, None, STABLE | {"speed_margin": 0.7}, 4.0, start=2.0)
    hold = RuleSettings().hold_s
    assert all(
        v.level == Level.WARN and v.reasons[0].held for v in verdicts if v.stamp_ns < (2.0 + hold) * NS
    )
    assert all(v.level == Level.OK for v in verdicts if v.stamp_ns >= (2.0 + hold) * NS)


def test_sustained_shimmy_is_an_error_after_six_cycles_and_clears_with_hysteresis_and_hold():
    rules = AlarmRules()
    st = rules.settings
    # 10 Hz evaluated every 0.1 s: one cycle per evaluation
    verdicts = run(rules, oscillation(2 * st.shimmy_amplitude), STABLE, 1.0, start=0.0)
    levels = [v.level for v in verdicts]
    assert levels[:6] == [Level.OK] * 6 and levels[6:] == [Level.ERROR] * 4
    assert "sustained shimmy" in verdicts[-1].message
    # hysteresis: 90 % of the limit keeps it raised
    kept = run(rules, oscillation(0.9 * st.shimmy_amplitude), STABLE, 1.0, start=1.0)
    assert all(v.level == Level.ERROR and not v.reasons[0].held for v in kept)
    # below clear_ratio of the limit: held for hold_s, then the micro-shimmy WARN it has become
    small = run(rules, oscillation(0.5 * st.shimmy_amplitude), STABLE, 5.0, start=2.0)
    during = [v for v in small if v.stamp_ns < (2.0 + st.hold_s) * NS]
    after = [v for v in small if v.stamp_ns >= (2.0 + st.hold_s) * NS]
    assert all(v.level == Level.ERROR and v.reasons[0].held for v in during)
    assert after and all(v.level == Level.WARN for v in after)
    assert all([r.rule for r in v.reasons] == ["micro_shimmy"] for v in after)
    assert "micro-shimmy" in after[-1].message
    # nothing valid any more: micro-shimmy held, then OK
    gone = run(rules, oscillation(None), STABLE, 4.0, start=7.0)
    assert gone[0].level == Level.WARN and gone[-1].level == Level.OK


def test_micro_shimmy_needs_six_cycles():
    rules = AlarmRules()
    verdicts = run(rules, oscillation(1e-3), STABLE, 1.0, start=0.0)
    assert [v.level for v in verdicts] == [Level.OK] * 6 + [Level.WARN] * 4


def test_a_significantly_growing_oscillation_is_an_error():
    rules = AlarmRules()
    # 2 Hz: growth_cycles = 1 cycle takes 0.5 s
    growing = run(rules, oscillation(1e-3, f=2.0, growth=0.5, growth_std=0.05), STABLE, 1.0, start=0.0)
    assert growing[3].level == Level.OK and growing[6].level == Level.ERROR
    assert growing[6].reasons[0].rule == "growing" and "growing at 0.5 1/s" in growing[6].message
    # the same rate within three standard deviations of 0 is no evidence of growth
    unsure = run(AlarmRules(), oscillation(1e-3, f=2.0, growth=0.5, growth_std=0.2), STABLE, 2.0, start=0.0)
    assert all(v.level < Level.ERROR for v in unsure)
    # nor is a significant rate below growth_rate_limit_1_s
    slow = run(AlarmRules(), oscillation(1e-3, f=2.0, growth=0.03, growth_std=0.001), STABLE, 2.0, start=0.0)
    assert all(v.level < Level.ERROR for v in slow)


def test_the_band_limited_rms_above_its_limit_for_six_cycles_is_an_error():
    rules = AlarmRules()
    limit = rules.settings.rms_limit
    # a weak fundamental (micro-shimmy by amplitude) in a band whose RMS is above the limit
    verdicts = run(rules, oscillation(1e-3, rms=1.2 * limit), STABLE, 1.0, start=0.0)
    assert [v.level for v in verdicts] == [Level.OK] * 6 + [Level.ERROR] * 4
    assert verdicts[-1].reasons[0].rule == "rms" and "band-limited RMS" in verdicts[-1].message
    assert rules.evaluate(NS, oscillation(1e-3, rms=0.9 * limit), STABLE).level == Level.ERROR
    verdicts = run(rules, oscillation(1e-3, rms=0.5 * limit), STABLE, 4.0, start=2.0)
    assert verdicts[0].level == Level.ERROR and verdicts[0].reasons[0].held
    assert verdicts[-1].level < Level.ERROR
    # without a valid oscillation to count cycles of, the RMS alone raises nothing
    assert all(
        v.level == Level.OK
        for v in run(AlarmRules(), oscillation(None, rms=limit * 10), STABLE, 2.0, start=0.0)
    )


def test_a_decaying_response_raises_no_shimmy_rule():
    """A kick's response above every limit that dies out (significantly) is no shimmy."""
    st = RuleSettings()
    dying = oscillation(10 * st.shimmy_amplitude, f=10.0, growth=-0.5, growth_std=0.05, rms=10 * st.rms_limit)
    verdicts = run(AlarmRules(), dying, STABLE, 3.0, start=0.0)
    assert all(v.level == Level.OK for v in verdicts)
    # the same response decaying within its scatter is not known to die out: sustained
    unsure = oscillation(10 * st.shimmy_amplitude, f=10.0, growth=-0.5, growth_std=0.5, rms=10 * st.rms_limit)
    assert run(AlarmRules(), unsure, STABLE, 1.0, start=0.0)[-1].level == Level.ERROR


def test_past_the_unstable_cycle_of_a_bistable_point_is_an_error_unless_damped_below_the_cycle():
    rules = AlarmRules()
    # the map: unstable cycle 0.04 rad, stable 0.21 rad. Below the unstable cycle: the bistable WARN.
    below = rules.evaluate(0, oscillation(0.03, f=1.0), BISTABLE)
    assert below.level == Level.WARN
    past = rules.evaluate(NS // 10, oscillation(0.05, f=1.0), BISTABLE)
    assert past.level == Level.ERROR and past.reasons[0].rule == "past_unstable_cycle"
    assert "0.04 rad unstable cycle" in past.message and "0.21 rad shimmy cycle" in past.message
    # above the stable cycle and decaying onto it (a large kick): still shimmy
    onto = rules.evaluate(2 * NS // 10, oscillation(0.4, f=1.0, growth=-0.3), BISTABLE)
    assert "past_unstable_cycle" in [r.rule for r in onto.reasons] and not onto.reasons[0].held
    # decaying clearly below the stable cycle (a damper engaged): cleared, held, then the WARN,
    # and it stays cleared while the estimate's decay is not always significant...
    damped = run(rules, oscillation(0.1, f=1.0, growth=-0.3), BISTABLE, 1.0, start=1.0)
    assert damped[0].reasons[0].held
    wobbly = run(rules, oscillation(0.1, f=1.0, growth=-0.01), BISTABLE, 4.0, start=2.0)
    assert wobbly[-1].level == Level.WARN and [r.rule for r in wobbly[-1].reasons] == ["bistable"]
    # ...until the amplitude rises again
    rising = rules.evaluate(7 * NS, oscillation(0.13, f=1.0), BISTABLE)
    assert rising.level == Level.ERROR and rising.reasons[0].rule == "past_unstable_cycle"


def test_the_level_is_the_highest_raised_rule():
    rules = AlarmRules()
    assert rules.evaluate(0, None, BISTABLE).level == Level.WARN
    verdict = rules.evaluate(NS // 10, oscillation(0.05, f=1.0), BISTABLE)
    assert verdict.level == Level.ERROR
    assert [r.rule for r in verdict.reasons] == ["past_unstable_cycle", "bistable"]  # highest level first
    assert verdict.message.startswith("shimmy starting")


def test_bad_rule_settings_are_refused():
    for kwargs in (
        {"clear_ratio": 0.0},
        {"hold_s": -1.0},
        {"shimmy_amplitude": math.inf},
        {"rms_limit": 0.0},
    ):
        with pytest.raises(ParameterError):
            RuleSettings(**kwargs)


def test_the_rules_table_lists_every_rule_and_setting_with_its_default():
    table = rules_table()
    assert table.startswith("| rule | level | condition | settings (default) | needs, and how fast |")
    for rule in RULES:
        assert f"| `{rule.name}` | {rule.level.name} |" in table
    for f in dataclasses.fields(RuleSettings):
        assert f"`{f.name}` = {getattr(RuleSettings(), f.name):.3g}" in table
    assert "`hold_s` = 10 s" in rules_table(RuleSettings(hold_s=10.0))


def test_a_map_reason_that_says_no_valid_map_is_not_said_twice():
    verdict = AlarmRules().evaluate(0, None, None, "no valid map: no map file config/maps/x.nc")
    assert verdict.message == "no valid map: no map file config/maps/x.nc"


def test_a_bag_result_without_any_verdict_summarises_to_nothing():
    from shimmy_ros.estimation.offline import BagMonitorResult

    summary = BagMonitorResult("caster", "/joint_states", None, "").summary()
    assert summary["level_changes"] == 0 and summary["highest_level"] is None
    assert summary["time_at_level_s"] == {"OK": 0.0, "WARN": 0.0, "ERROR": 0.0}
