"""The online estimator on each caster model's default scenario agrees with an offline scipy.signal reference.

Each model's default scenario (config/scenarios/) is played without ROS (``scenario.play_offline``:
the sim's own stepping at its publishing rate) and fed to a :class:`JointMonitor` as monitor_node
feeds it: every state, judged at the node's estimate rate, with the node's default settings. At the
end of each phase (just before the next kick or damper switch, or at the end of the run) its
estimate of the caster angle is compared with a reference computed from the record up to that
instant with scipy.signal, which knows nothing of the estimator's filters, window or pencil: the
frequency at the peak of a zero-padded Hann periodogram of the last periods; the fundamental's
amplitude at that instant and its growth rate from an exponential fitted to the quadrature envelope
(the record demodulated at that peak and averaged over a period, which needs no band-pass filter
and so has no filter transient at the record's end); the half peak-to-peak angle over the last
period.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from functools import cache

import numpy as np
import pytest
from scipy import signal

from shimmy_ros.config_paths import config_dir
from shimmy_ros.errors import ParameterError
from shimmy_ros.estimation.monitor import JointMonitor, MonitorState
from shimmy_ros.models import model_names
from shimmy_ros.scenario import PlayedScenario, graph_parameters, load_scenario, play_offline

# Each model's default scenario. wheelset_rumbling has none: the scenario driver of `shimmy run`
# records the joint `caster`, which the wheelset does not have, and the monitor's band is the caster's.
DEFAULT_SCENARIOS = {
    "brush_sliding": "brush_bistable_kick",
    "rigid_caster": "rigid_caster_bistable_kick",
    "creep_tyre": "creep_tyre_decaying_kick",
    "delayed_tyre": "delayed_tyre_decaying_kick",
    "towed_wheel": "towed_wheel_kick_restick",
}
WITHOUT_SCENARIO = {"wheelset_rumbling"}

ESTIMATE_RATE_HZ = 20.0  # monitor_node's default estimate_rate
SETTLE_S = 1.0  # the reference leaves out this long after an event (the kick's own transient)
REFERENCE_PERIODS = 4.0  # periodogram of the last periods of a phase
ENVELOPE_S = 3.0  # the envelope fit spans at least this long (or REFERENCE_PERIODS), within the phase
OSCILLATING_RAD = 3e-4  # half peak-to-peak above this is an oscillation to compare (3 x noise floor)
QUIET_RAD = 1e-4  # below this (the estimator's default noise floor) there is none to report

# Tolerances. Measured on these scenarios (pytest -s prints them), on 9 phase ends: frequency within
# 0.9 % (brush's slow decay at 1.1 Hz: the estimator's window lags the reference's), the fundamental's
# amplitude within 3.1 % (brush at 12 s, its cycle still settling), its growth rate within 0.018 1/s,
# the half peak-to-peak angle exactly (both take it from the same samples). Each tolerance is at
# least twice the error seen and below what a wrong scale of 10 % gives, which the test checks fails;
# the growth rate is allowed three of the estimator's own standard deviations more.
FREQUENCY_TOL = 0.03
FUNDAMENTAL_TOL = 0.07
PEAK_TOL = 0.02
GROWTH_TOL_1_S = 0.06


def test_every_caster_model_has_a_default_scenario():
    assert set(DEFAULT_SCENARIOS) | WITHOUT_SCENARIO == set(model_names())
    files = {p.stem for p in (config_dir() / "scenarios").glob("*.yaml")}
    for model, name in DEFAULT_SCENARIOS.items():
        assert name in files
        scenario = load_scenario(name)
        assert (scenario.model, scenario.name) == (model, name)
        assert scenario.impulses and scenario.speed_profile and scenario.description


def test_play_offline_publishes_at_the_sims_rate_with_the_scenarios_kicks_speeds_and_damper():
    c = 0.002  # N m s/rad
    scenario = dataclasses.replace(
        load_scenario("rigid_caster_bistable_kick").scaled(2.0),
        damper=((0.0, {"mode": "off"}), (1.0, {"mode": "passive", "passive_damping": c})),
    )
    played = play_offline(scenario)
    period_ns = round(1e9 / graph_parameters("shimmy_sim")["publish_rate"])
    assert played.stamps_ns.dtype == np.int64
    assert played.stamps_ns[0] == period_ns
    assert set(np.diff(played.stamps_ns).tolist()) == {period_ns}
    assert played.stamps_ns[-1] == round(2e9)
    first_kick_ns = round(scenario.impulses[0][0] * 1e9)
    assert np.abs(played.position[played.stamps_ns <= first_kick_ns]).max() < 1e-12
    after = played.stamps_ns == first_kick_ns + period_ns
    # the kick lands at the start of the period: at its end the caster has turned, at less than the kick
    kick, period_s = scenario.impulses[0][1], period_ns * 1e-9
    assert 0.5 * kick < played.velocity[after][0] < kick
    assert 0.5 * kick * period_s < played.position[after][0] < kick * period_s
    previous = played.t - played.publish_rate_hz**-1
    wanted = np.interp(previous, *zip(*scenario.speed_profile, strict=True))
    assert np.abs(played.towing_speed - wanted).max() <= 1e-3 + 1e-9
    damped = played.t > 1.0 + 1.5 / played.publish_rate_hz
    assert np.abs(played.yaw_torque[played.t <= 1.0]).max() < 1e-15
    # passive: each period's torque answers the state published at its start
    answered = played.velocity[np.roll(damped, -1)]
    np.testing.assert_allclose(played.yaw_torque[damped], -c * answered, rtol=1e-12)
    with pytest.raises(ParameterError):
        play_offline(dataclasses.replace(scenario, damper=((0.0, {"mode": "scheduled"}),)))


@dataclass(frozen=True)
class Reference:
    """What scipy.signal makes of the record up to the end of a phase (NaN: no oscillation to fit)."""

    frequency_hz: float
    fundamental: float  # rad, the envelope fit at the phase's end
    growth_rate_1_s: float
    half_peak_to_peak: float  # rad, over the last period


def _peak_hz(x: np.ndarray, fs: float) -> float:
    nfft = 1 << (int(math.ceil(math.log2(x.size))) + 6)
    f, p = signal.periodogram(x, fs, window="hann", nfft=nfft, detrend="linear")
    band = (f >= 0.2) & (f <= 30.0)
    return float(f[band][np.argmax(p[band])])


def reference(played: PlayedScenario, start_s: float, end_s: float) -> Reference | None:
    """Return the reference over the last periods of [start_s, end_s]; None if too short for a fit."""
    fs = played.publish_rate_hz
    upto = played.t <= end_s + 1e-9
    t, x = played.t[upto], played.position[upto]
    coarse = _peak_hz(x[t > start_s], fs)
    half = 0.5 * float(np.ptp(x[t > end_s - 1.0 / coarse]))
    if half < OSCILLATING_RAD:
        return Reference(math.nan, math.nan, math.nan, half)
    f0 = _peak_hz(x[t > max(start_s, end_s - REFERENCE_PERIODS / coarse)], fs)
    half = 0.5 * float(np.ptp(x[t > end_s - 1.0 / f0]))
    # Quadrature envelope: the record demodulated at f0 and averaged over one period, which nulls
    # the mean, the image at -f0 and every harmonic of a periodic motion, so it is the fundamental's.
    n = int(round(fs / f0))
    inside = t > max(start_s, end_s - max(REFERENCE_PERIODS / f0, ENVELOPE_S))
    tt, xx = t[inside], x[inside]
    demodulated = signal.lfilter(np.ones(n) / n, 1.0, xx * np.exp(-2j * np.pi * f0 * tt))[n - 1 :]
    centres = tt[n - 1 :] - 0.5 * (n - 1) / fs
    if centres.size < n:
        return None
    slope, intercept = np.polyfit(centres, np.log(2.0 * np.abs(demodulated)), 1)
    return Reference(f0, math.exp(intercept + slope * end_s), float(slope), half)


def monitor_run(played: PlayedScenario) -> list[MonitorState]:
    """Feed every state to a JointMonitor, judged at the node's estimate rate as monitor_node does."""
    monitor = JointMonitor()
    block = int(round(played.publish_rate_hz / ESTIMATE_RATE_HZ))
    states = []
    for i in range(0, played.stamps_ns.size, block):
        s = slice(i, i + block)
        monitor.feed(played.stamps_ns[s], played.position[s], played.velocity[s])
        states.append(monitor.judge(None, "no valid map: offline", float(played.towing_speed[s][-1])))
    return states


@cache
def phase_ends(name: str) -> tuple[tuple[float, Reference, dict], ...]:
    """Play ``name``; return per phase end (time [s], reference, the monitor's estimate of the angle)."""
    scenario = load_scenario(name)
    played = play_offline(scenario)
    assert not played.stopped_reason
    states = monitor_run(played)
    stamps = np.array([s.stamp_ns for s in states])
    bounds = scenario.phase_bounds()
    out = []
    for start, end in zip(bounds[:-1], bounds[1:], strict=True):
        if end - start < 2 * SETTLE_S:
            continue
        # the last judgement before the event at `end` (a kick lands on the period starting there)
        state = states[int(np.searchsorted(stamps, round(end * 1e9), side="right")) - 1]
        ref = reference(played, start + SETTLE_S, state.stamp_ns * 1e-9)
        if ref is None:
            continue
        a = state.angle
        estimate = {
            "valid": a.frequency_valid and a.amplitude_valid,
            "frequency_hz": a.frequency_hz,
            "fundamental": a.amplitude,
            "growth_rate_1_s": a.growth_rate_1_s if a.growth_valid else math.nan,
            "growth_rate_std_1_s": a.growth_rate_std_1_s,
            "peak": state.row()[2],  # amplitude_rad: half peak-to-peak over the last estimated period
        }
        out.append((end, ref, estimate))
    return tuple(out)


def check(end: float, ref: Reference, est: dict) -> None:
    """Assert the estimate at a phase end agrees with the reference."""
    at = f"at {end:g} s: reference {ref}, estimate {est}"
    if math.isnan(ref.frequency_hz):
        if ref.half_peak_to_peak < QUIET_RAD:
            assert not est["valid"] or est["fundamental"] < QUIET_RAD, f"oscillation where none is, {at}"
        return
    assert est["valid"], f"no valid estimate of an oscillation, {at}"
    assert est["frequency_hz"] == pytest.approx(ref.frequency_hz, rel=FREQUENCY_TOL), at
    assert est["fundamental"] == pytest.approx(ref.fundamental, rel=FUNDAMENTAL_TOL), at
    assert est["peak"] == pytest.approx(ref.half_peak_to_peak, rel=PEAK_TOL), at
    if math.isfinite(est["growth_rate_1_s"]):
        tol = GROWTH_TOL_1_S + 3.0 * est["growth_rate_std_1_s"]
        assert abs(est["growth_rate_1_s"] - ref.growth_rate_1_s) <= tol, at


@pytest.mark.parametrize("model", list(DEFAULT_SCENARIOS))
def test_online_estimates_converge_to_the_offline_reference(model):
    ends = phase_ends(DEFAULT_SCENARIOS[model])
    compared = [(end, ref, est) for end, ref, est in ends if math.isfinite(ref.frequency_hz)]
    for end, ref, est in ends:
        print(f"{model} at {end:g} s: {ref}\n    estimate {est}")
        check(end, ref, est)
    if model == "towed_wheel":  # no shimmy: it returns to straight rolling without oscillating
        assert not compared
        return
    assert compared, "the scenario shows an oscillation to compare"
    # A test that cannot fail is none: a wrong estimator fails it at every phase compared.
    for wrong in ({"frequency_hz": 1.1}, {"fundamental": 1.1}, {"peak": 1.1}, {"frequency_hz": 1 / 1.1}):
        for end, ref, est in compared:
            name, scale = next(iter(wrong.items()))
            with pytest.raises(AssertionError):
                check(end, ref, {**est, name: est[name] * scale})
