"""Benchmark: the online monitor (estimator, rules, monitor_node) against a scipy sliding-window peer.

One run (about 4 min) measures, prints and writes bench/results/monitor.json:

1. Estimator cost per sample, one channel, at 1 kHz and 500 Hz: :class:`OscillationEstimator` fed
   in 50 ms blocks (``update_block``, as monitor_node does) and sample by sample (``update``),
   against the peer (:class:`ScipyWindowPeer`) refitting at the same 50 ms. CPU time
   (``time.process_time``) of a 20 s record after a 16 s warm-up (the buffers full: the long-run
   cost), best of 2; records: noise only, steady tones at 2, 8 and 25 Hz at 20 dB SNR.
2. monitor_node CPU at 1 kHz JointState input: a publisher process (this script, ``--publisher``)
   sends six joints, the caster among them, at 1 kHz and a TwistStamped speed at 50 Hz; the monitor
   (``python -m shimmy_ros.nodes.monitor_node``) and the peer, a plain rclpy node that only
   subscribes to the same topic and counts (this script, ``--receiver``, what receiving costs in
   rclpy), run at once as separate processes on the package's executor (runner.make_executor,
   EventsExecutor). CPU = utime + stime from /proc over a 30 s window after a 17 s warm-up, as a
   fraction of one core; two caster signals: quiet (noise only) and 8 Hz shimmy. Every node process
   runs with OPENBLAS_NUM_THREADS=1 (the estimator's docstring asks for it); so does this process.
   Then a cProfile of the monitor's core (JointMonitor.feed + judge + the map lookup, no ROS) on
   the same signals at 20 ticks per second: where the time goes; the same parts timed without the
   profiler; and the CPU per call of the node's JointState callback (``_on_state``, in this process).
3. Detection latency: exponentially growing oscillations (2, 8 and 25 Hz, growth rate f / 4 per
   second, i.e. a quarter neper per period) from white noise of 1e-4 rad at 500 Hz (the acceptance
   test's sampling), five seeds each; the noise floor is the amplitude at 20 dB SNR (A^2/2 over the
   noise variance = 100, 1.41e-3 rad), reached at t = 10 s, and is the estimator's ``noise_floor``.
   Latency = (first ERROR verdict with the ``growing`` rule - crossing) in periods. Ours: JointMonitor
   (angle and rate) fed 50 ms blocks, judged after each with no map (AlarmRules via
   JointMonitor.judge). The peer's estimate goes through the same AlarmRules (same significance
   logic: growth rate >= max(growth_rate_limit_1_s, 3 standard deviations) for one cycle). The
   other side: ERROR onsets and valid estimates of both on 120 s of the noise alone with the
   estimator's defaults (noise_floor 1e-4 rad, the noise's own level).
4. Accuracy on the same records (the growing ones and the steady tones of 1.): both against the
   offline reference computed on the whole record with scipy.signal: frequency from a zero-padded
   (8x) periodogram peak (rectangular window, parabolic on log power), amplitude from the Hilbert
   envelope of the record band-passed around that frequency (``butter(2)`` f/1.5-1.5 f,
   ``sosfiltfilt``, zero phase), read at each estimate's stamp at least two periods away from the
   record's ends; growth rate from the log-envelope's slope from two periods after the crossing to
   two before the end. Errors in % (median and 95th percentile of |error| over the valid estimates
   from three periods after the crossing, or after the warm-up); also against the known truth.

The peer, "the obvious way with scipy", every 50 ms:

- frequency: the zero-padded (8x) ``periodogram`` peak (parabolic on log power) of the last
  ``window_periods`` (3) periods of its previous frequency estimate, linearly detrended; the last
  3 / band_low_hz = 15 s while it has none. Hann window while it tracks (rectangular was biased by
  1.3 % over three periods, from the negative-frequency lobe); rectangular on the long search window
  (a Hann taper there hid an oscillation grown in its last half second).
- envelope: ``hilbert`` of the last 3 periods of the frequency just found, less their mean (a
  linear detrend takes part of the sine and ripples the envelope; a ``butter`` + ``sosfiltfilt``
  band-pass over so short a window bent it with edge transients: tried, 41 % low on a steady tone).
- growth rate: a least-squares line through the log-envelope's middle 80 %; its standard deviation
  the line's, the residuals counted as one independent value per two samples (the analytic
  signal's white noise spans half the sampling rate). Amplitude: the line's at the window's end
  when the slope is significant (3 standard deviations), else the mean log-envelope's.
- valid (all flags alike) when the peak's power over the noise level (median / ln 2 of the whole
  spectrum but DC; the band's median was tried: over three periods of 25 Hz a Hann main lobe
  covers half the band and the peer dropped every other estimate),
  times 2 (rectangular) or 3 (Hann), is at least 10^(detection_snr_db / 10): a periodogram's
  peak-to-noise is that fraction of a steady tone's matched-filter SNR, the estimator's criterion;
  and the amplitude is at least ``noise_floor``, ``min_periods`` (2) have been seen since the start
  and the window holds 1.5 periods. It has no RMS (rms_valid False) and assumes regular sampling.

Run: ``python bench/bench_monitor.py``. Isolation: ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST,
ROS_DOMAIN_ID (default 87), ROS_LOG_DIR (default a temp dir).
"""

from __future__ import annotations

import cProfile
import math
import os
import signal as os_signal
import sys
import tempfile
import time
from pathlib import Path

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")  # before numpy is imported, here and in the nodes
REPO = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(REPO))
sys.path.insert(0, str(REPO / "bench"))
os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
os.environ.pop("ROS_LOCALHOST_ONLY", None)
os.environ.setdefault("ROS_DOMAIN_ID", "87")
os.environ.setdefault("ROS_LOG_DIR", tempfile.mkdtemp(prefix="shimmy_bench_log_"))

import numpy as np  # noqa: E402
from scipy import signal  # noqa: E402

from shimmy_ros.estimation.estimator import (  # noqa: E402
    Estimate,
    EstimatorSettings,
    OscillationEstimator,
    seconds_to_ns,
)
from shimmy_ros.estimation.monitor import JointMonitor  # noqa: E402
from shimmy_ros.estimation.rules import AlarmRules, Level, RuleSettings  # noqa: E402

BLOCK_S = 0.05  # the node's default estimate_rate (20 Hz): one block per tick
NOISE_RAD = 1e-4
SNR_DB = 20.0
COST_RATES_HZ = (1000.0, 500.0)
COST_WARMUP_S = 16.0  # fills the estimator's 1.1 * 15 s buffer
COST_RECORD_S = 20.0
TONE_FREQUENCIES_HZ = (2.0, 8.0, 25.0)
TONE_AMPLITUDE_RAD = 0.01
DETECTION_FS_HZ = 500.0
DETECTION_SEEDS = (11, 12, 13, 14, 15)
CROSSING_S = 10.0
AFTER_CROSSING_PERIODS = 12.0
FALSE_ALARM_S = 120.0
NODE_RATE_HZ = 1000.0
NODE_WARMUP_S = 17.0
NODE_WINDOW_S = 30.0
NODE_SHIMMY = (8.0, 0.02)  # Hz, rad
CPU_TARGET = 0.05
JOINTS = (
    "front_left_wheel",
    "front_right_wheel",
    "rear_left_wheel",
    "rear_right_wheel",
    "steering",
    "caster",
)
SPEED_M_S = 5.0
NS = 1_000_000_000


# ---------------------------------------------------------------------------- the peer
class ScipyWindowPeer:
    """Refit frequency, amplitude and growth rate on a sliding window with scipy.signal (see module)."""

    def __init__(self, settings: EstimatorSettings):
        self.s = settings
        self.fs = settings.sample_rate_hz
        self.n_max = int(math.ceil(settings.window_periods / settings.band_low_hz * self.fs))
        self._data = np.zeros(2 * self.n_max)
        self._end = 0
        self._count = 0
        self._t0: int | None = None
        self._last_ns = 0
        self._next_ns = 0
        self._f_prev: float | None = None
        self._snr_min = 10.0 ** (settings.detection_snr_db / 10.0)
        self.estimate = Estimate()

    def update_block(self, stamps: np.ndarray, x: np.ndarray) -> Estimate:
        """Append a block (regular stamps assumed) and refit when the refit interval has passed."""
        if self._t0 is None:
            self._t0 = int(stamps[0])
        n = x.size
        if self._end + n > self._data.size:
            keep = self._data[self._end - self.n_max + n : self._end] if self._end else self._data[:0]
            self._data[: keep.size] = keep
            self._end = keep.size
        self._data[self._end : self._end + n] = x
        self._end += n
        self._count += n
        self._last_ns = int(stamps[-1])
        if self._last_ns >= self._next_ns:
            self._next_ns = self._last_ns + int(round(self.s.refit_interval_s * NS))
            self.estimate = self._fit()
        return self.estimate

    def _fit(self) -> Estimate:
        s, fs = self.s, self.fs
        base = {"stamp_ns": self._last_ns, "reference_ns": self._last_ns}
        periods = s.window_periods / self._f_prev if self._f_prev else s.window_periods / s.band_low_hz
        n = min(int(round(periods * fs)), self._count, self.n_max)
        if n < 32:
            return Estimate(**base)
        y = signal.detrend(self._data[self._end - n : self._end])
        nfft = 1 << int(math.ceil(math.log2(8 * n)))
        # Hann while tracking (rectangular: a 1.3 % bias from the negative-frequency lobe over three
        # periods); no taper on the long search window, where Hann hid an oscillation grown in its
        # last half second
        taper = "hann" if self._f_prev else "boxcar"
        freqs, power = signal.periodogram(y, fs, window=taper, nfft=nfft, detrend=False)
        band = np.flatnonzero((freqs >= s.band_low_hz) & (freqs <= s.band_high_hz))
        i = int(band[np.argmax(power[band])])
        a, b, c = np.log(power[i - 1 : i + 2] + 1e-300)
        curvature = a - 2 * b + c
        f = (i + (0.5 * (a - c) / curvature if curvature < 0 else 0.0)) * (freqs[1] - freqs[0])
        # peak-to-noise of a steady tone: half (rectangular) or a third (Hann) of its matched-filter SNR
        # The noise level from the whole spectrum but DC (white noise assumed, as the estimator does):
        # over three periods of 25 Hz a Hann main lobe covers half of the 0.2-30 Hz band.
        noise = float(np.median(power[1:])) / math.log(2.0)
        snr = float(power[i]) / noise * (3.0 if self._f_prev else 2.0)
        # the envelope on the last window_periods of the frequency just found
        n = min(max(int(round(s.window_periods / f * fs)), 32), n) if f > 0 else n
        # the mean only: a line fitted to three periods takes part of the sine and ripples the envelope
        y = signal.detrend(self._data[self._end - n : self._end], type="constant")
        # Hilbert envelope of the detrended window itself: a band-pass (butter + sosfiltfilt) over a
        # window of three periods bent the envelope by its own edge transients (41 % low, 2 1/s
        # spurious growth on a steady 8 Hz tone), and trimming the ends takes the leakage ripple.
        envelope = np.abs(signal.hilbert(y))
        trim = n // 10
        t = np.arange(n) / fs
        tm, le = t[trim : n - trim], np.log(envelope[trim : n - trim] + 1e-300)
        tc = tm - tm.mean()
        sxx = float(tc @ tc)
        g = float(tc @ (le - le.mean())) / sxx
        intercept = float(le.mean()) - g * float(tm.mean())
        residual = le - (intercept + g * tm)
        # the analytic signal's white noise spans half the sampling rate: one independent value per 2 samples
        per_value = 2.0
        m_eff = tm.size / per_value
        variance = float(residual @ residual) / tm.size * m_eff / max(m_eff - 2.0, 1.0)
        g_std = math.sqrt(variance * per_value / sxx)
        # at the window's end along the line when the slope is significant, else the mean envelope
        significant = abs(g) >= 3.0 * g_std
        amplitude = math.exp(intercept + g * t[-1]) if significant else float(np.exp(le.mean()))
        seen = (self._last_ns - self._t0) / NS * f
        valid = bool(
            snr >= self._snr_min
            and amplitude >= s.noise_floor
            and seen >= s.min_periods
            and n / fs * f >= 1.5
            and f > 0
        )
        self._f_prev = f if valid else None
        w = 2 * math.pi * f
        return Estimate(
            **base,
            frequency_hz=f,
            amplitude=amplitude,
            growth_rate_1_s=g,
            growth_rate_std_1_s=g_std,
            damping_ratio=-g / math.hypot(g, w),
            snr_db=10 * math.log10(snr) if snr > 0 else -math.inf,
            frequency_valid=valid,
            amplitude_valid=valid,
            growth_valid=valid,
            periods_seen=seen,
            window_s=n / fs,
        )


# ---------------------------------------------------------------------------- records
def tone_record(fs: float, f: float | None, duration: float, seed: int):
    """Return stamps [ns], samples and truth of a steady tone (``f`` None: noise only) at 20 dB SNR."""
    rng = np.random.default_rng(seed)
    t = np.arange(int(round(duration * fs))) / fs
    if f is None:
        return seconds_to_ns(t), rng.normal(0.0, NOISE_RAD, t.size), None
    noise = math.sqrt(TONE_AMPLITUDE_RAD**2 / 2 / 10 ** (SNR_DB / 10))
    x = TONE_AMPLITUDE_RAD * np.sin(2 * np.pi * f * t + 0.7) + rng.normal(0.0, noise, t.size)
    return seconds_to_ns(t), x, {"frequency_hz": f, "amplitude": TONE_AMPLITUDE_RAD, "growth_rate_1_s": 0.0}


def floor_amplitude() -> float:
    """Return the amplitude at 20 dB SNR over the noise (A^2 / 2 = 100 noise variances)."""
    return math.sqrt(2.0 * 10 ** (SNR_DB / 10)) * NOISE_RAD


def growing_record(f: float, seed: int):
    """Return t [s], stamps, samples of a growth rate f/4 oscillation crossing the noise floor at 10 s."""
    rate = f / 4.0
    rng = np.random.default_rng(seed)
    t = np.arange(int(round((CROSSING_S + AFTER_CROSSING_PERIODS / f) * DETECTION_FS_HZ))) / DETECTION_FS_HZ
    truth = floor_amplitude() * np.exp(rate * (t - CROSSING_S))
    x = truth * np.sin(2 * np.pi * f * t) + rng.normal(0.0, NOISE_RAD, t.size)
    return t, seconds_to_ns(t), x, rate


# ---------------------------------------------------------------------------- offline reference
def reference(t: np.ndarray, x: np.ndarray, fs: float, band=(0.2, 30.0)) -> dict:
    """Offline scipy.signal reference of the whole record: frequency, envelope(t), in-band peak."""
    n = x.size
    nfft = 1 << int(math.ceil(math.log2(8 * n)))
    # no taper: a Hann window would weigh down the growing record's end, where the signal is
    freqs, power = signal.periodogram(x, fs, window="boxcar", nfft=nfft, detrend="linear")
    sel = np.flatnonzero((freqs >= band[0]) & (freqs <= band[1]))
    i = int(sel[np.argmax(power[sel])])
    a, b, c = np.log(power[i - 1 : i + 2])
    f = (i + 0.5 * (a - c) / (a - 2 * b + c)) * (freqs[1] - freqs[0])
    sos = signal.butter(2, [f / 1.5, min(1.5 * f, 0.45 * fs)], btype="bandpass", fs=fs, output="sos")
    envelope = np.abs(signal.hilbert(signal.sosfiltfilt(sos, x)))
    return {"frequency_hz": float(f), "t": t, "envelope": envelope}


def pct(values) -> dict:
    """Return median and 95th percentile of |values| in % (n and None when empty)."""
    v = np.abs(np.asarray(values, float)) * 100
    if v.size == 0:
        return {"n": 0, "median_pct": None, "p95_pct": None}
    return {
        "n": int(v.size),
        "median_pct": round(float(np.median(v)), 3),
        "p95_pct": round(float(np.percentile(v, 95)), 3),
    }


def accuracy(estimates, ref, t_from: float, t_to: float, truth) -> dict:
    """Errors of the valid estimates with stamps in [t_from, t_to] against ``ref`` and ``truth``.

    ``truth(t)`` returns (frequency, amplitude, growth rate); growth errors are relative to the
    reference's and the truth's rate, or absolute [1/s] for a steady tone (reported as such).
    """
    rows = [e for e in estimates if e.amplitude_valid and t_from <= e.stamp_ns / NS <= t_to]
    ts = np.array([e.stamp_ns / NS for e in rows])
    f = np.array([e.frequency_hz for e in rows])
    a = np.array([e.amplitude for e in rows])
    g = np.array([e.growth_rate_1_s for e in rows])
    env = np.interp(ts, ref["t"], ref["envelope"]) if rows else np.array([])
    tr = [truth(tt) for tt in ts]
    tf = np.array([v[0] for v in tr])
    ta = np.array([v[1] for v in tr])
    tg = np.array([v[2] for v in tr])
    out = {
        "valid_estimates": len(rows),
        "frequency_vs_reference": pct(f / ref["frequency_hz"] - 1),
        "amplitude_vs_reference": pct(a / env - 1),
        "frequency_vs_truth": pct(f / tf - 1) if rows else pct([]),
        "amplitude_vs_truth": pct(a / ta - 1) if rows else pct([]),
    }
    if "growth_rate_1_s" in ref and ref["growth_rate_1_s"] is not None:
        out["growth_vs_reference"] = pct(g / ref["growth_rate_1_s"] - 1)
        out["growth_vs_truth"] = pct(g / tg - 1) if rows else pct([])
    else:
        gv = np.abs(g)
        out["growth_abs_1_s"] = {
            "median": round(float(np.median(gv)), 4) if rows else None,
            "p95": round(float(np.percentile(gv, 95)), 4) if rows else None,
        }
    return out


# ---------------------------------------------------------------------------- 1. cost per sample
def feed_blocks(est, stamps, x, block: int, collect: bool = False):
    """Feed ``est`` block by block; return the CPU time [s] and (when ``collect``) each new estimate."""
    seen, last = [], None
    c0 = time.process_time()
    for i in range(0, x.size, block):
        e = est.update_block(stamps[i : i + block], x[i : i + block])
        if collect and e is not last:
            seen.append(e)
            last = e
    return time.process_time() - c0, seen


def feed_samples(est, stamps, x) -> float:
    """Feed ``est`` one sample at a time with ``update``; return the CPU time [s]."""
    st, xs = stamps.tolist(), x.tolist()
    c0 = time.process_time()
    for s, v in zip(st, xs, strict=True):
        est.update(s, v)
    return time.process_time() - c0


def cost_case(fs: float, f: float | None) -> dict:
    """us/sample of ours (blocks, samples) and the peer after a warm-up, best of 2; accuracy too."""
    settings = EstimatorSettings(sample_rate_hz=fs)
    stamps, x, truth = tone_record(fs, f, COST_WARMUP_S + COST_RECORD_S, seed=int(fs) + int(f or 0))
    w = int(round(COST_WARMUP_S * fs))
    block = int(round(BLOCK_S * fs))
    n = x.size - w
    out: dict = {"sample_rate_hz": fs, "signal": f"{f} Hz tone" if f else "noise only", "samples": n}
    results = {}
    for name, make, mode in (
        ("ours_blocks", lambda: OscillationEstimator(settings), "blocks"),
        ("ours_samples", lambda: OscillationEstimator(settings), "samples"),
        ("peer", lambda: ScipyWindowPeer(settings), "blocks"),
    ):
        best, estimates = math.inf, []
        for _ in range(2):
            est = make()
            feed_blocks(est, stamps[:w], x[:w], block)
            if mode == "samples":
                cpu = feed_samples(est, stamps[w:], x[w:])
            else:
                cpu, estimates = feed_blocks(est, stamps[w:], x[w:], block, collect=True)
            best = min(best, cpu)
        out[f"{name}_us_per_sample"] = round(best / n * 1e6, 2)
        if mode == "blocks":
            results[name] = estimates
    out["peer_over_ours_blocks"] = round(out["peer_us_per_sample"] / out["ours_blocks_us_per_sample"], 3)
    out["ours_core_fraction_one_channel"] = round(out["ours_blocks_us_per_sample"] * fs / 1e6, 4)
    if truth is not None:
        t = stamps / NS
        ref = reference(t, x, fs)
        ref["growth_rate_1_s"] = None
        edge = 2.0 / f
        out["reference_frequency_hz"] = round(ref["frequency_hz"], 5)
        out["accuracy"] = {
            k: accuracy(
                v, ref, t[w], t[-1] - edge, lambda _t: (truth["frequency_hz"], truth["amplitude"], 0.0)
            )
            for k, v in results.items()
        }
    else:
        out["false_valid"] = {k: sum(1 for e in v if e.amplitude_valid) for k, v in results.items()}
        out["estimates"] = {k: len(v) for k, v in results.items()}
    return out


# ---------------------------------------------------------------------------- 3./4. detection, accuracy
def detection_case(f: float, seed: int) -> dict:
    """Latency in periods from the noise-floor crossing to the growing ERROR, ours and peer; accuracy."""
    t, stamps, x, rate = growing_record(f, seed)
    fs = DETECTION_FS_HZ
    settings = EstimatorSettings(sample_rate_hz=fs, noise_floor=floor_amplitude())
    rate_signal = np.gradient(x) * fs
    ours = JointMonitor(settings, RuleSettings())
    peer, peer_rules = ScipyWindowPeer(settings), AlarmRules(RuleSettings())
    reason = "bench: no map"
    block = int(round(BLOCK_S * fs))
    seen: dict[str, list] = {"ours": [], "peer": []}
    first_error: dict[str, dict | None] = {"ours": None, "peer": None}
    false_error = {"ours": False, "peer": False}
    cpu = {"ours": 0.0, "peer": 0.0}
    for i in range(0, x.size, block):
        sl = slice(i, i + block)
        c0 = time.process_time()
        ours.feed(stamps[sl], x[sl], rate_signal[sl])
        state = ours.judge(None, reason, SPEED_M_S)
        c1 = time.process_time()
        pe = peer.update_block(stamps[sl], x[sl])
        pv = peer_rules.evaluate(int(stamps[sl][-1]), pe, None, reason)
        c2 = time.process_time()
        cpu["ours"] += c1 - c0
        cpu["peer"] += c2 - c1
        for name, est, verdict in (("ours", state.angle, state.verdict), ("peer", pe, pv)):
            if not seen[name] or seen[name][-1] is not est:
                seen[name].append(est)
            now = int(stamps[sl][-1]) / NS
            if verdict.level == Level.ERROR and first_error[name] is None:
                rules = [r.rule for r in verdict.reasons if r.level == Level.ERROR]
                if now < CROSSING_S:
                    false_error[name] = True
                if "growing" in rules:
                    first_error[name] = {"t_s": now, "rules": rules}
    ref = reference(t, x, fs)
    edge = 2.0 / f
    up = (t >= CROSSING_S + edge) & (t <= t[-1] - edge)
    ref["growth_rate_1_s"] = float(np.polyfit(t[up], np.log(ref["envelope"][up]), 1)[0])
    out = {"frequency_hz": f, "growth_rate_1_s": rate, "seed": seed, "samples": int(x.size)}
    for name in ("ours", "peer"):
        fe = first_error[name]
        out[name] = {
            "error_latency_periods": round((fe["t_s"] - CROSSING_S) * f, 2) if fe else None,
            "error_rules": fe["rules"] if fe else None,
            "error_before_crossing": false_error[name],
            "first_right_growth_periods": first_right_growth(seen[name], f, rate),
            "cpu_s": round(cpu[name], 3),
            "accuracy": accuracy(
                seen[name],
                ref,
                CROSSING_S + 3.0 / f,
                t[-1] - edge,
                lambda tt: (f, floor_amplitude() * math.exp(rate * (tt - CROSSING_S)), rate),
            ),
        }
    out["reference"] = {
        "frequency_hz": round(ref["frequency_hz"], 5),
        "growth_rate_1_s": round(ref["growth_rate_1_s"], 4),
    }
    return out


def false_alarms(seconds: float = FALSE_ALARM_S) -> dict:
    """ERROR onsets and valid estimates of ours and the peer on white noise, the estimator's defaults.

    With the defaults (``noise_floor`` 1e-4 rad, the noise's own standard deviation) only the
    detection SNR keeps noise from being valid, so this is the other side of the latency: a
    detector that calls growth sooner must not call it on noise.
    """
    fs = DETECTION_FS_HZ
    rng = np.random.default_rng(21)
    t = np.arange(int(seconds * fs)) / fs
    stamps, x = seconds_to_ns(t), rng.normal(0.0, NOISE_RAD, t.size)
    settings = EstimatorSettings(sample_rate_hz=fs)
    ours, peer, peer_rules = JointMonitor(settings), ScipyWindowPeer(settings), AlarmRules(RuleSettings())
    block = int(round(BLOCK_S * fs))
    rate_signal = np.gradient(x) * fs
    out = {name: {"error_onsets": 0, "valid_estimates": 0, "estimates": 0} for name in ("ours", "peer")}
    previous = {"ours": Level.OK, "peer": Level.OK}
    last = {"ours": None, "peer": None}
    for i in range(0, x.size, block):
        sl = slice(i, i + block)
        ours.feed(stamps[sl], x[sl], rate_signal[sl])
        state = ours.judge(None, "bench: no map", SPEED_M_S)
        pe = peer.update_block(stamps[sl], x[sl])
        pv = peer_rules.evaluate(int(stamps[sl][-1]), pe, None, "bench: no map")
        for name, est, verdict in (("ours", state.angle, state.verdict), ("peer", pe, pv)):
            if est is not last[name]:
                last[name] = est
                out[name]["estimates"] += 1
                out[name]["valid_estimates"] += int(est.amplitude_valid)
            if verdict.level == Level.ERROR and previous[name] != Level.ERROR:
                out[name]["error_onsets"] += 1
            previous[name] = verdict.level
    return {"seconds": seconds, "sample_rate_hz": fs, "noise_rad": NOISE_RAD, **out}


def first_right_growth(estimates, f: float, rate: float):
    """Return periods after the crossing to the first valid growth rate within 10 % of the truth."""
    for e in estimates:
        t = e.stamp_ns / NS
        if t >= CROSSING_S and e.growth_valid and abs(e.growth_rate_1_s / rate - 1) <= 0.1:
            return round((t - CROSSING_S) * f, 2)
    return None


def summarise_detection(cases: list[dict]) -> dict:
    """Per frequency: median and max latency, misses, false ERRORs, pooled accuracy medians."""
    out = {}
    for f in TONE_FREQUENCIES_HZ:
        rows = [c for c in cases if c["frequency_hz"] == f]
        entry = {}
        for name in ("ours", "peer"):
            lat = [c[name]["error_latency_periods"] for c in rows]
            got = [v for v in lat if v is not None]
            right = [c[name]["first_right_growth_periods"] for c in rows]
            acc = [c[name]["accuracy"] for c in rows]

            def med(key, acc=acc):
                vals = [a[key]["median_pct"] for a in acc if a[key]["median_pct"] is not None]
                return round(float(np.median(vals)), 3) if vals else None

            entry[name] = {
                "error_latency_periods_median": round(float(np.median(got)), 2) if got else None,
                "error_latency_periods_max": max(got) if got else None,
                "missed": len(lat) - len(got),
                "false_error_before_crossing": sum(c[name]["error_before_crossing"] for c in rows),
                "first_right_growth_periods_median": (
                    round(float(np.median([v for v in right if v is not None])), 2)
                    if any(v is not None for v in right)
                    else None
                ),
                "frequency_vs_reference_median_pct": med("frequency_vs_reference"),
                "amplitude_vs_reference_median_pct": med("amplitude_vs_reference"),
                "growth_vs_reference_median_pct": med("growth_vs_reference"),
                "amplitude_vs_truth_median_pct": med("amplitude_vs_truth"),
                "growth_vs_truth_median_pct": med("growth_vs_truth"),
            }
        ours, peer = (
            entry["ours"]["error_latency_periods_median"],
            entry["peer"]["error_latency_periods_median"],
        )
        entry["latency_peer_over_ours"] = round(peer / ours, 3) if ours and peer else None
        out[f"{f:g}hz"] = entry
    return out


# ---------------------------------------------------------------------------- 2. monitor_node CPU
def caster_signal(kind: str, t: np.ndarray, rng) -> tuple[np.ndarray, np.ndarray]:
    """Return caster angle [rad] and rate [rad/s] at ``t``: quiet (noise) or an 8 Hz shimmy."""
    noise = rng.normal(0.0, NOISE_RAD, t.size)
    if kind == "quiet":
        return noise, rng.normal(0.0, NOISE_RAD * 2 * math.pi * NODE_SHIMMY[0], t.size)
    f, a = NODE_SHIMMY
    w = 2 * math.pi * f
    return a * np.sin(w * t) + noise, a * w * np.cos(w * t) + noise * w


def run_publisher(kind: str, rate_hz: float) -> None:
    """Publish JointState (six joints) at ``rate_hz`` and TwistStamped at 50 Hz until SIGINT."""
    import rclpy
    from geometry_msgs.msg import TwistStamped
    from rclpy.context import Context
    from rclpy.node import Node
    from rclpy.qos import QoSProfile
    from rclpy.signals import SignalHandlerOptions
    from sensor_msgs.msg import JointState

    stop = []
    os_signal.signal(os_signal.SIGINT, lambda *_: stop.append(1))
    context = Context()
    rclpy.init(args=sys.argv, context=context, signal_handler_options=SignalHandlerOptions.NO)
    node = Node("bench_joint_publisher", context=context)
    pub = node.create_publisher(JointState, "joint_states", QoSProfile(depth=1000))
    speed_pub = node.create_publisher(TwistStamped, "towing/velocity", 10)
    rng = np.random.default_rng(5)
    period_ns = int(round(1e9 / rate_hz))
    chunk = int(rate_hz)  # signal precomputed a second at a time
    t0 = (time.time_ns() // period_ns + 1) * period_ns
    msg, speed = JointState(), TwistStamped()
    msg.name = list(JOINTS)
    speed.twist.linear.x = SPEED_M_S
    k = 0
    late = 0
    while not stop:
        if k % chunk == 0:
            t = (k + np.arange(chunk)) / rate_hz
            angle, rate = caster_signal(kind, t, rng)
            angle, rate = angle.tolist(), rate.tolist()
        due = t0 + k * period_ns
        wait = due - time.time_ns()
        if wait > 0:
            time.sleep(wait / 1e9)
        elif wait < -5 * period_ns:
            late += 1
        j = k % chunk
        wheel = SPEED_M_S / 0.1 * (due - t0) / 1e9
        msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(due, NS)
        msg.position = [wheel, wheel, wheel, wheel, 0.0, angle[j]]
        msg.velocity = [SPEED_M_S / 0.1] * 4 + [0.0, rate[j]]
        pub.publish(msg)
        if k % 20 == 0:
            speed.header.stamp = msg.header.stamp
            speed_pub.publish(speed)
        k += 1
    print(f"published {k} late_over_5_periods {late}", flush=True)
    node.destroy_node()
    rclpy.try_shutdown(context=context)


class _Receiver:
    """Factory of the peer node (rclpy imported only in the subprocess)."""

    raw = False  # True: take the serialized bytes (no deserialization): the floor of receiving in rclpy

    @classmethod
    def make(cls, context):
        from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
        from rclpy.node import Node
        from sensor_msgs.msg import JointState

        class ReceiveOnlyNode(Node):
            """Subscribe to the monitor's topic with its QoS (depth 1000) and count; 1 Hz diagnostics."""

            def __init__(self):
                super().__init__("bench_receiver_raw" if cls.raw else "bench_receiver", context=context)
                self.received = 0
                self.create_subscription(JointState, "caster/state", self._on, 1000, raw=cls.raw)
                self.pub = self.create_publisher(DiagnosticArray, "/diagnostics", 10)
                self.create_timer(1.0, self._diag)

            def _on(self, msg) -> None:
                self.received += 1

            def _diag(self) -> None:
                status = DiagnosticStatus(
                    name=f"{self.get_fully_qualified_name()}: receive",
                    values=[KeyValue(key="states_received", value=str(self.received))],
                )
                out = DiagnosticArray(status=[status])
                out.header.stamp = self.get_clock().now().to_msg()
                self.pub.publish(out)

        return ReceiveOnlyNode()


def run_receiver(raw: bool = False) -> None:
    """Run the receive-only peer node until SIGINT (the package's runner and executor)."""
    from shimmy_ros.nodes.runner import main_for

    _Receiver.raw = raw
    main_for(_Receiver.make)


def node_cpu(kind: str) -> dict:
    """CPU of monitor_node and of the receive-only peer at 1 kHz JointState input, one caster signal."""
    from bench_node_graph import DiagnosticsProbe, Window, node_processes, ros_session, spin_for, spin_until
    from rclpy.node import Node
    from rclpy.qos import QoSProfile
    from std_msgs.msg import Float64MultiArray

    ns = f"/bm_{kind}"
    remap = ["-r", f"__ns:={ns}", "-r", f"caster/state:={ns}/joint_states"]
    script = str(Path(__file__).resolve())
    commands = {
        "publisher": [
            sys.executable,
            script,
            "--publisher",
            kind,
            str(NODE_RATE_HZ),
            "--ros-args",
            "-r",
            f"__ns:={ns}",
        ],
        "monitor": [sys.executable, "-m", "shimmy_ros.nodes.monitor_node", "--ros-args", *remap],
        "receiver": [sys.executable, script, "--receiver", "--ros-args", *remap],
        "receiver_raw": [sys.executable, script, "--receiver-raw", "--ros-args", *remap],
    }
    codes: dict = {}
    with (
        node_processes(commands, codes, "events") as procs,
        ros_session("events") as (context, executor, add),
    ):
        probe = add(Node("bench_monitor_probe", context=context))
        names = {
            "monitor": f"{ns}/shimmy_monitor",
            "receiver": f"{ns}/bench_receiver",
            "receiver_raw": f"{ns}/bench_receiver_raw",
        }
        diag = DiagnosticsProbe(probe, list(names.values()))
        estimates = []
        probe.create_subscription(
            Float64MultiArray,
            f"{ns}/monitor/estimate",
            lambda m: estimates.append(list(m.data)),
            QoSProfile(depth=100),
        )

        def counting() -> bool:
            return all(
                diag.samples[n] and float(diag.samples[n][-1][2].get("states_received", 0)) > 0
                for n in names.values()
            )

        if not spin_until(executor, counting, timeout=60.0):
            raise RuntimeError(f"node cpu {kind}: monitor or receiver not receiving ({codes})")
        spin_for(executor, NODE_WARMUP_S)
        before = len(estimates)
        with Window({n: p.pid for n, p in procs.items()}, lambda: spin_for(executor, 0.2)) as win:
            spin_for(executor, NODE_WINDOW_S)
        window_estimates = estimates[before:]
        cpu = {n: win.fraction(n) for n in procs}
        out = {
            "caster_signal": "noise 1e-4 rad"
            if kind == "quiet"
            else f"{NODE_SHIMMY[1]} rad at {NODE_SHIMMY[0]} Hz + noise",
            **win.summary(),
            "cpu_fraction_of_one_core": cpu,
            "monitor_over_receiver": round(cpu["monitor"] / cpu["receiver"], 3) if cpu["receiver"] else None,
            "monitor_minus_receiver": round(cpu["monitor"] - cpu["receiver"], 4),
            "raw_receiver_over_receiver": round(cpu["receiver_raw"] / cpu["receiver"], 3)
            if cpu["receiver"]
            else None,
            "monitor_states_per_s": diag.rate(names["monitor"], "states_received", win),
            "receiver_states_per_s": diag.rate(names["receiver"], "states_received", win),
            "monitor_samples_dropped_in_window": diag.delta(names["monitor"], "samples_dropped", win),
            "estimates_per_s": round(len(window_estimates) / win.wall, 2),
            "bench_process_cpu_fraction": win.fraction(),
            "target_met": bool(cpu["monitor"] < CPU_TARGET),
        }
        if window_estimates:
            last = window_estimates[-1]
            out["last_estimate"] = {"level": last[0], "frequency_hz": last[1], "amplitude_rad": last[2]}
    out["returncodes"] = codes
    return out


def on_state_cost(calls: int = 20000) -> dict:
    """CPU per call [us] of MonitorNode._on_state (joint look-up, stamp, appends) on a six-joint message.

    In this process, the node not spun: the per-message Python work of the monitor on top of what
    rclpy's receiving costs (the peer's callback only counts).
    """
    from bench_node_graph import ros_session
    from sensor_msgs.msg import JointState

    from shimmy_ros.nodes.monitor_node import MonitorNode

    with ros_session("events") as (context, _executor, add):
        node = add(MonitorNode(context=context, namespace="/bm_on_state"))
        msg = JointState()
        msg.name = list(JOINTS)
        msg.position = [0.0] * len(JOINTS)
        msg.velocity = [0.0] * len(JOINTS)
        best = math.inf
        for _ in range(3):
            node._pending = ([], [], [])
            c0 = time.process_time()
            for k in range(calls):
                msg.header.stamp.nanosec = k * 1000
                node._on_state(msg)
            best = min(best, time.process_time() - c0)
    us = best / calls * 1e6
    return {"us_per_call": round(us, 3), "core_fraction_at_1khz": round(us * NODE_RATE_HZ / 1e6, 5)}


def core_profile(kind: str, seconds: float = 30.0) -> dict:
    """Profile JointMonitor.feed + judge + the map lookup at 20 ticks/s on 1 kHz data (no ROS)."""
    from bench_node_graph import profile_rows

    from shimmy_ros.maps.lookup import MapLookup
    from shimmy_ros.models import create_model

    fs = NODE_RATE_HZ
    rng = np.random.default_rng(9)
    warm = NODE_WARMUP_S
    t = np.arange(int((warm + seconds) * fs)) / fs
    angle, rate = caster_signal(kind, t, rng)
    stamps = seconds_to_ns(t)
    params = {n: float(v) for n, v in create_model("rigid_caster", "takacs2005_trolley").p.items()}
    lookup = MapLookup("rigid_caster", "takacs2005_trolley", params, "")
    monitor = JointMonitor(EstimatorSettings(sample_rate_hz=fs), RuleSettings())
    block = int(BLOCK_S * fs)

    def tick(i):
        monitor.feed(stamps[i : i + block], angle[i : i + block], rate[i : i + block])
        answer = lookup.answer(towing_speed=SPEED_M_S)
        monitor.judge(answer, lookup.reason, SPEED_M_S).row()

    w = int(warm * fs)
    for i in range(0, w, block):
        tick(i)
    profiler = cProfile.Profile()
    c0 = time.process_time()
    profiler.enable()
    for i in range(w, t.size, block):
        tick(i)
    profiler.disable()
    cpu = time.process_time() - c0
    rows = profile_rows(profiler, seconds)
    # without the profiler: the same ticks timed plainly, split into the parts
    monitor = JointMonitor(EstimatorSettings(sample_rate_hz=fs), RuleSettings())
    parts = {
        "feed_angle": 0.0,
        "feed_rate": 0.0,
        "feed_peak_buffer": 0.0,
        "lookup": 0.0,
        "judge_and_row": 0.0,
    }
    for i in range(0, t.size, block):
        sl = slice(i, i + block)
        timed = i >= w
        c = [time.process_time()]
        monitor.angle.update_block(stamps[sl], angle[sl])
        c.append(time.process_time())
        monitor.rate.update_block(stamps[sl], rate[sl])
        c.append(time.process_time())
        monitor.last_stamp_ns = int(stamps[sl][-1])
        monitor._recent_ns.extend(stamps[sl])  # what feed() adds for the peak amplitude
        monitor._recent.extend(angle[sl])
        c.append(time.process_time())
        answer = lookup.answer(towing_speed=SPEED_M_S)
        c.append(time.process_time())
        monitor.judge(answer, lookup.reason, SPEED_M_S).row()
        c.append(time.process_time())
        if timed:
            for key, a, b in zip(parts, c[:-1], c[1:], strict=True):
                parts[key] += b - a
    return {
        "caster_signal": kind,
        "seconds_of_data": seconds,
        "cpu_fraction_with_profiler": round(cpu / seconds, 4),
        "cpu_fraction_by_part_no_profiler": {k: round(v / seconds, 4) for k, v in parts.items()},
        "cpu_fraction_core_no_profiler": round(sum(parts.values()) / seconds, 4),
        "angle_refits_per_s": round(monitor.angle.stats.refits / (warm + seconds), 2),
        "top_tottime": sorted(rows, key=lambda r: -r["tottime_ms_per_s"])[:12],
        "top_cumtime": sorted(rows, key=lambda r: -r["cumtime_ms_per_s"])[:12],
    }


# ---------------------------------------------------------------------------- main
def main() -> None:
    """Run every measurement once, print the tables and write bench/results/monitor.json."""
    from peer_compare import write_result

    start = time.monotonic()
    load0 = os.getloadavg()
    print("1. estimator cost per sample ...", flush=True)
    cost = [cost_case(fs, f) for fs in COST_RATES_HZ for f in (None, *TONE_FREQUENCIES_HZ)]
    print("3./4. detection latency and accuracy ...", flush=True)
    detection = [detection_case(f, seed) for f in TONE_FREQUENCIES_HZ for seed in DETECTION_SEEDS]
    print("   false alarms on noise ...", flush=True)
    noise_alarms = false_alarms()
    print("2. monitor_node CPU at 1 kHz (two windows of 30 s) ...", flush=True)
    nodes = {kind: node_cpu(kind) for kind in ("quiet", "shimmy")}
    print("   core profile ...", flush=True)
    profiles = {kind: core_profile(kind) for kind in ("quiet", "shimmy")}
    on_state = on_state_cost()
    result = {
        "peer": "ScipyWindowPeer (this script): periodogram peak + hilbert log-envelope line on the "
        "last 3 periods, refit every 50 ms; node CPU peer: a receive-only rclpy node",
        "openblas_num_threads": os.environ["OPENBLAS_NUM_THREADS"],
        "ros_domain_id": os.environ["ROS_DOMAIN_ID"],
        "estimator_settings": EstimatorSettings().__dict__,
        "rule_settings": RuleSettings().__dict__,
        "cost_per_sample": cost,
        "node_cpu_1khz": nodes,
        "node_cpu_target_fraction": CPU_TARGET,
        "core_profile_1khz": profiles,
        "monitor_on_state_callback": on_state,
        "detection": {
            "sample_rate_hz": DETECTION_FS_HZ,
            "noise_rad": NOISE_RAD,
            "noise_floor_rad": round(floor_amplitude(), 6),
            "crossing_s": CROSSING_S,
            "growth_rate": "f / 4 [1/s]",
            "summary": summarise_detection(detection),
            "noise_only_estimator_defaults": noise_alarms,
            "cases": detection,
        },
        "load_average_1min_start_end": [round(load0[0], 2), round(os.getloadavg()[0], 2)],
        "total_run_s": round(time.monotonic() - start, 1),
    }
    path = write_result("monitor", result)
    print_summary(result)
    print(f"written {path.relative_to(REPO)} in {result['total_run_s']} s")


def print_summary(r: dict) -> None:
    """Print the tables."""
    print("\nestimator cost per sample [us], one channel, after a 16 s warm-up (ratio = peer / ours):")
    print(f"  {'fs':>6} {'signal':>14} {'ours blocks':>12} {'ours update()':>14} {'peer':>9} {'ratio':>7}")
    for c in r["cost_per_sample"]:
        print(
            f"  {c['sample_rate_hz']:6.0f} {c['signal']:>14} {c['ours_blocks_us_per_sample']:12.2f} "
            f"{c['ours_samples_us_per_sample']:14.2f} {c['peer_us_per_sample']:9.2f} "
            f"{c['peer_over_ours_blocks']:7.2f}"
        )
    print("\naccuracy on the steady tones (median / p95 |error| %, valid estimates after the warm-up):")
    for c in r["cost_per_sample"]:
        for name, a in c.get("accuracy", {}).items():
            fr, am, g = a["frequency_vs_reference"], a["amplitude_vs_reference"], a["growth_abs_1_s"]
            print(
                f"  {c['sample_rate_hz']:6.0f} {c['signal']:>14} {name:12s} valid {a['valid_estimates']:4d}  "
                f"f {fr['median_pct']} / {fr['p95_pct']}  A {am['median_pct']} / {am['p95_pct']}  "
                f"|g| {g['median']} / {g['p95']} 1/s"
            )
    print("\nmonitor_node CPU at 1 kHz (fraction of one core, 30 s window):")
    for kind, n in r["node_cpu_1khz"].items():
        c = n["cpu_fraction_of_one_core"]
        print(
            f"  {kind:7s} monitor {c['monitor']:.4f}  receiver {c['receiver']:.4f}  "
            f"raw receiver {c['receiver_raw']:.4f}  "
            f"ratio {n['monitor_over_receiver']}  publisher {c['publisher']:.4f}  "
            f"states/s {n['monitor_states_per_s']} / {n['receiver_states_per_s']}  "
            f"target met {n['target_met']}  others {n['other_processes_cores']} cores"
        )
    for kind, p in r["core_profile_1khz"].items():
        parts = p["cpu_fraction_by_part_no_profiler"]
        print(f"  core only ({kind}): {p['cpu_fraction_core_no_profiler']} of a core, {parts}")
        for row in p["top_tottime"][:6]:
            print(f"      {row['tottime_ms_per_s']:8.3f} ms/s {row['calls_per_s']:6d}/s  {row['function']}")
    cb = r["monitor_on_state_callback"]
    print(
        f"  MonitorNode._on_state: {cb['us_per_call']} us per message "
        f"({cb['core_fraction_at_1khz']} of a core at 1 kHz)"
    )
    print("\ndetection (periods from the noise-floor crossing to the growing ERROR; median |error| %):")
    for key, e in r["detection"]["summary"].items():
        for name in ("ours", "peer"):
            d = e[name]
            print(
                f"  {key:5s} {name:4s} latency median {d['error_latency_periods_median']} "
                f"max {d['error_latency_periods_max']} missed {d['missed']} "
                f"false {d['false_error_before_crossing']}  "
                f"right growth {d['first_right_growth_periods_median']}  "
                f"f {d['frequency_vs_reference_median_pct']}  A {d['amplitude_vs_reference_median_pct']}  "
                f"g {d['growth_vs_reference_median_pct']}"
            )
        print(f"        latency peer / ours {e['latency_peer_over_ours']}")
    fa = r["detection"]["noise_only_estimator_defaults"]
    print(f"  {fa['seconds']:.0f} s of noise, estimator defaults: ours {fa['ours']}, peer {fa['peer']}")


if __name__ == "__main__":
    if len(sys.argv) > 1 and sys.argv[1] == "--publisher":
        run_publisher(sys.argv[2], float(sys.argv[3]))
    elif len(sys.argv) > 1 and sys.argv[1] == "--receiver":
        run_receiver()
    elif len(sys.argv) > 1 and sys.argv[1] == "--receiver-raw":
        run_receiver(raw=True)
    else:
        main()
