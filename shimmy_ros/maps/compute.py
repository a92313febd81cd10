"""What a risk map holds at each operating point, from the model's own stepping over an ensemble.

For every grid point of a chunk (one model ensemble) this runs the treadmill experiment of
beregi2019brush (section 1) for many disturbances at once: straight rolling, disturbed by an impulsive
caster-rate kick or by an initial caster angle, the model's own fixed-step integration, and a verdict
per run (the motion died out, or it is sustained or growing). Grid points x disturbances form one
ensemble (numpy vectorises over both; a model stepped by the RK4 of its kernel runs it as compiled
code); bisection rounds bracket the smallest kick and the smallest angle that end in shimmy to a stated
relative width. The angles reach cycles no kick up to ``kick_max`` does (the trolley's, near 90
degrees: thesis ch. 4), so the region says whether a cycle exists, the thresholds how large a
disturbance finds it. The largest sustained run is run on until its amplitude settles, then Newton on
the model's stepping (:func:`~shimmy_ros.analysis.shooting.periodic_orbit_by_shooting`) gives the
stable cycle; the runs either side of the threshold linger near the unstable cycle and seed Newton for
it (the run estimate stays where Newton fails). The linear stability of straight rolling comes from
the characteristic roots, as in the stability charts. The same for the smooth, delay and non-smooth
models; for the smooth trolley test/test_maps.py checks both cycles against the collocation branch of
:mod:`shimmy_ros.analysis.continuation`.

Verdict of one run, from the caster-angle amplitude (half peak-to-peak) over windows of two periods of
the point's own linear mode (:mod:`shimmy_ros.maps.runs`: no point is timed by another, so a point's
fields do not depend on its chunk): *sustained* when the last window is at least 85 % of the window
half-way through the run (a slow decay loses more than that over half the run; a window need not hold
whole periods of the cycle, which makes the amplitude of a settled cycle jitter by a few per cent),
*divergent* when the caster angle reaches 0.98 * 90 degrees (every caster model is singular there) or
the state stops being finite, *decayed* otherwise. A run that leaves validity within its first window
(the disturbance itself is outside the model, e.g. a tyre model at 80 degrees) counts as no shimmy: only
motions that grew there are shimmy beyond the model.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass

import numpy as np

from shimmy_ros.analysis.charts import rightmost_root
from shimmy_ros.errors import ParameterError, ShimmyError
from shimmy_ros.maps.runs import DECAYED, DIVERGENT, INVALID, SINGULAR_ANGLE, SUSTAINED, Timing, runs, subset
from shimmy_ros.models import Model

__all__ = ["REGIONS", "MapSettings", "risk_fields"]

# Region codes stored in map files (index into this tuple).
REGIONS = ("stable", "bistable", "shimmy", "micro_shimmy", "divergent")

_SUSTAINED, _DECAYED, _DIVERGENT, _INVALID = SUSTAINED, DECAYED, DIVERGENT, INVALID
_SINGULAR_ANGLE = SINGULAR_ANGLE


@dataclass(frozen=True)
class MapSettings:
    """How a map point is computed (all stored in the map file).

    ``kick_max`` [rad/s] is the largest caster-rate kick considered (a kerb strike, a hammer blow);
    ``kick_tolerance`` the relative width the threshold is bracketed to; ``micro_amplitude`` [rad] the
    caster-angle amplitude below which shimmy counts as micro-shimmy (beregi2019brush: 5e-3 rad);
    ``periods`` the simulated time in periods of the linear frequency, clipped to
    [``min_duration``, ``max_duration``] s; ``angle_max`` [rad] the largest initial caster angle
    considered (below the 90 degree singularity of every caster model), so a cycle that no kick up to
    ``kick_max`` reaches still makes the point bistable; a sustained motion is run on until its amplitude
    changes by less than ``settle_tolerance`` (relative) between two windows, then Newton (shooting)
    refines the orbit; the required yaw damping [N m s/rad] is bisected on
    [0, ``damping_max``] in ``damping_steps`` halvings (NaN where even ``damping_max`` is not enough).
    """

    kick_max: float = 1.0
    kick_tolerance: float = 0.05
    micro_amplitude: float = 5e-3
    periods: float = 40.0
    min_duration: float = 4.0
    max_duration: float = 60.0
    first_kicks: int = 8
    refine_kicks: int = 7
    amplitude_floor: float = 1e-7
    angle_max: float = 1.4
    settle_tolerance: float = 2e-3
    damping_max: float = 5.0
    damping_steps: int = 10

    def __post_init__(self) -> None:
        """Refuse settings that cannot work."""
        if not (self.kick_max > 0 and 0 < self.kick_tolerance < 1 and self.micro_amplitude >= 0):
            raise ParameterError(
                "map settings need kick_max > 0, 0 < kick_tolerance < 1, micro_amplitude >= 0"
            )
        if not (self.periods > 2 and 0 < self.min_duration <= self.max_duration):
            raise ParameterError("map settings need periods > 2 and 0 < min_duration <= max_duration")
        if not (0 < self.angle_max < _SINGULAR_ANGLE and 0 < self.settle_tolerance < 1):
            raise ParameterError(
                f"map settings need 0 < angle_max < {_SINGULAR_ANGLE:.4f} rad, 0 < settle_tolerance < 1"
            )
        if self.first_kicks < 2 or self.refine_kicks < 1:
            raise ParameterError("map settings need first_kicks >= 2 and refine_kicks >= 1")

    def as_dict(self) -> dict:
        """Return the settings as plain numbers (map file attributes)."""
        return {k: float(v) for k, v in asdict(self).items()}


def _rightmost(model: Model) -> tuple[np.ndarray, np.ndarray]:
    """Rightmost root's real part [1/s] and frequency [rad/s] of every member of a flat ensemble."""
    if type(model).roots_take_ensembles:
        roots = rightmost_root(model)
        return np.asarray(roots["max_real"], dtype=float).ravel(), np.asarray(
            roots["omega"], dtype=float
        ).ravel()
    first = [complex(np.asarray(m.characteristic_roots())[0]) for m in _members(model)]
    return np.array([r.real for r in first]), np.array([abs(r.imag) for r in first])


def _roots_and_timing(model: Model, settings: MapSettings) -> tuple[np.ndarray, np.ndarray, Timing]:
    """Rightmost root's real part [1/s] and frequency [rad/s], and each member's own run timing.

    A member's runs are timed by the period of its rightmost oscillatory root (a real root can be
    rightmost while the shimmy mode is the next one), from the same roots.
    """
    if type(model).roots_take_ensembles:
        roots = np.asarray(model.characteristic_roots()).reshape(model.ensemble_shape[0], -1)
    else:
        each = [np.asarray(m.characteristic_roots()).ravel() for m in _members(model)]
        width = max(r.size for r in each)
        roots = np.array([np.pad(r, (0, width - r.size), constant_values=np.nan) for r in each])
    oscillatory = np.abs(roots.imag) > 1e-9
    first = roots[np.arange(roots.shape[0]), np.argmax(oscillatory, axis=1)]
    with np.errstate(divide="ignore"):
        period = np.where(oscillatory.any(axis=1), 2 * math.pi / np.abs(first.imag), np.nan)
    timing = Timing.of_periods(
        period, float(model.default_time_step), settings.periods, settings.min_duration, settings.max_duration
    )
    return roots[:, 0].real.copy(), np.abs(roots[:, 0].imag), timing


def _members(model: Model) -> list[Model]:
    size = model.ensemble_shape[0]
    return [
        model.with_params(**{n: np.asarray(v).ravel()[i] for n, v in model.p.items()}) for i in range(size)
    ]


def _required_damping(model, settings, stable, any_grows, timing):
    """Least yaw damping [N m s/rad] for linear stability, and for no shimmy from kicks up to kick_max.

    Bisection over all points at once: each step is one ensemble of characteristic roots (linear) or
    one of runs kicked by ``kick_max`` (global; safe means linearly stable and the run decays).
    """
    k = stable.size
    if "yaw_damping" not in model.p:
        return np.full(k, np.nan), np.full(k, np.nan)
    base = np.asarray(model.p["yaw_damping"], dtype=float).ravel()
    others = {n: np.asarray(v).ravel() for n, v in model.p.items() if n != "yaw_damping"}

    def at(damping, idx):
        return model.with_params(**{n: v[idx] for n, v in others.items()}, yaw_damping=damping)

    def bisect(needs, is_safe):
        # Rounds of `refine` candidates per point in one ensemble: the stepping costs per call, not per
        # member, so a round narrows the bracket by (refine + 1) for about the price of one bisection step.
        out = np.where(needs, np.nan, base)
        idx = np.flatnonzero(needs)
        if idx.size == 0:
            return out
        lo, hi = base[idx].copy(), base[idx] + settings.damping_max
        ok_top = is_safe(hi, idx)
        refine = settings.refine_kicks
        rounds = max(1, int(math.ceil(settings.damping_steps * math.log(2) / math.log(refine + 1))))
        for _ in range(rounds):
            trial = lo[:, None] + (hi - lo)[:, None] * np.arange(1, refine + 1)[None, :] / (refine + 1)
            ok = is_safe(trial.ravel(), np.repeat(idx, refine)).reshape(idx.size, refine)
            first_ok = np.where(ok.any(axis=1), np.argmax(ok, axis=1), refine)
            rows = np.arange(idx.size)
            new_hi = np.where(first_ok < refine, trial[rows, np.minimum(first_ok, refine - 1)], hi)
            new_lo = np.where(first_ok > 0, trial[rows, np.maximum(first_ok - 1, 0)], lo)
            lo, hi = new_lo, new_hi
        out[idx] = np.where(ok_top, hi, np.nan)
        return out

    known: dict[tuple[int, float], bool] = {}

    def linear_safe(damping, idx):
        # Both bisections start from the same bracket (and share it while their answers agree): each
        # (point, damping) pair's roots are computed once.
        keys = list(zip(idx.tolist(), damping.tolist(), strict=True))
        todo = np.array([j for j, key in enumerate(keys) if key not in known], dtype=np.int64)
        if todo.size:
            decays = _rightmost(at(damping[todo], idx[todo]))[0] < 0
            known.update(zip((keys[j] for j in todo), decays.tolist(), strict=True))
        return np.array([known[key] for key in keys], dtype=bool)

    def globally_safe(damping, idx):
        # Only linearly safe candidates are run: a run cannot make the others safe (each run is its
        # own member, so the ones run give the numbers they would among all).
        safe = linear_safe(damping, idx)
        run = np.flatnonzero(safe)
        if run.size:
            kicks = np.full(run.size, settings.kick_max)
            r = _kick_runs(at(damping[run], idx[run]), kicks, timing.take(idx[run]))
            safe[run] = (r["verdict"] == _DECAYED) | (r["verdict"] == _INVALID)
        return safe

    return bisect(~stable, linear_safe), bisect(~stable | any_grows, globally_safe)


def _repeat(model: Model, times: int) -> Model:
    """Return the ensemble with each member repeated ``times`` times (member-major)."""
    return model.with_params(**{k: np.repeat(np.asarray(v).ravel(), times) for k, v in model.p.items()})


def _kicked(model: Model, kicks: np.ndarray) -> np.ndarray:
    return model.apply_yaw_rate_kick(model.initial_state(), kicks)


def _tilted(model: Model, angles: np.ndarray) -> np.ndarray:
    return model.initial_state(caster_angle=angles)


def _kick_runs(model: Model, kicks: np.ndarray, timing: Timing) -> dict[str, np.ndarray]:
    """Run every member of ``model`` (flat ensemble) from straight rolling kicked by ``kicks`` [rad/s]."""
    return runs(model, _kicked(model, kicks), timing)


def _probe(model: Model, start, size_max: float, settings: MapSettings, timing: Timing):
    """Bracket the smallest disturbance that does not die out, for every member at once.

    ``start(model, sizes)`` gives the disturbed start states (a caster-rate kick, an initial caster
    angle); sizes are spread geometrically up to ``size_max``, then bisection rounds of
    ``refine_kicks`` sizes per point narrow the bracket to ``kick_tolerance`` (relative).
    """
    k = model.ensemble_shape[0]
    sizes = size_max * np.geomspace(1.0 / 256.0, 1.0, settings.first_kicks)
    many = _repeat(model, sizes.size)
    first_runs = runs(many, start(many, np.tile(sizes, k)), timing.repeat(sizes.size))
    verdict = first_runs["verdict"].reshape(k, -1)
    grows = (verdict == _SUSTAINED) | (verdict == _DIVERGENT)
    any_grows = grows.any(axis=1)
    first = np.where(any_grows, np.argmax(grows, axis=1), sizes.size)
    hi = np.where(any_grows, sizes[np.minimum(first, sizes.size - 1)], np.nan)
    lo = np.where(any_grows & (first > 0), sizes[np.maximum(first - 1, 0)], np.nan)
    # The cycle shimmy settles on: the largest disturbance whose run is sustained within validity.
    sustained = verdict == _SUSTAINED
    big = sizes.size - 1 - np.argmax(sustained[:, ::-1], axis=1)
    rows = np.arange(k)
    flat = rows * sizes.size + big
    out = {
        "any_grows": any_grows,
        "smallest_grows": grows[:, 0],
        "smallest_diverges": verdict[:, 0] == _DIVERGENT,
        "any_diverges": (verdict == _DIVERGENT).any(axis=1),
        "any_cycle": sustained.any(axis=1),
        "cycle_amp": first_runs["amp_last"][flat],
        "cycle_rate_amp": first_runs["rate_amp"][flat],
        "cycle_frequency_hz": first_runs["frequency_hz"][flat],
        "cycle_state": first_runs["x"][flat],
    }
    active = any_grows & (lo > 0)
    while True:
        with np.errstate(invalid="ignore"):
            idx = np.flatnonzero(active & (hi / lo > 1 + settings.kick_tolerance))
        if idx.size == 0:
            break
        fractions = np.arange(1, settings.refine_kicks + 1) / (settings.refine_kicks + 1)
        trial = lo[idx, None] * (hi[idx, None] / lo[idx, None]) ** fractions[None, :]
        sub = _repeat(subset(model, idx), fractions.size)
        r = runs(sub, start(sub, trial.ravel()), timing.take(idx).repeat(fractions.size))
        verdicts = r["verdict"].reshape(idx.size, -1)
        v = (verdicts == _SUSTAINED) | (verdicts == _DIVERGENT)
        below = np.where(v.any(axis=1), np.argmax(v, axis=1), fractions.size)
        rows = np.arange(idx.size)
        lo[idx] = np.where(below > 0, trial[rows, np.maximum(below - 1, 0)], lo[idx])
        hi[idx] = np.where(
            below < fractions.size, trial[rows, np.minimum(below, fractions.size - 1)], hi[idx]
        )
    threshold = np.where(any_grows, np.sqrt(lo * hi), np.nan)
    out["threshold"] = np.where(any_grows & ~(lo > 0), 0.0, threshold)  # the smallest one grows
    out["lo"], out["hi"] = lo, hi
    return out


def _settle(model: Model, x: np.ndarray, timing: Timing, settings: MapSettings):
    """Run sustained motions on until their amplitude stops changing (slowly attracting cycles).

    Rounds of four windows (each member's own) until the amplitudes of two successive rounds differ by
    less than ``settle_tolerance`` (relative), at most ``max_duration``; a motion that dies out meanwhile (the
    slow passage by the ghost of a fold looks sustained over one run) ends with amplitude 0. Returns
    amplitude [rad], rate amplitude [rad/s], frequency [Hz] and the final state, per member (amplitude
    NaN where the motion left validity).
    """
    dt = float(model.default_time_step)
    rounds = np.maximum(3, settings.max_duration // (4 * timing.per_window * dt)).astype(int)
    n = x.shape[0]
    previous = np.full(n, np.nan)
    amp, rate_amp, freq = np.full(n, np.nan), np.full(n, np.nan), np.full(n, np.nan)
    done = np.zeros(n, dtype=bool)
    shrinking = np.zeros(n, dtype=bool)
    final = x.copy()
    for round_ in range(int(rounds.max(initial=0))):
        todo = np.flatnonzero(~done & (round_ < rounds))
        if todo.size == 0:
            break
        # Four windows a round, frequency counted over all of them: a large cycle can be slower than
        # the linear mode the window is sized by.
        r = runs(subset(model, todo), final[todo], timing.take(todo).with_windows(4), count_from=0)
        final[todo] = r["x"]
        a = r["amp"][:, 2:].max(axis=1)
        amp[todo], rate_amp[todo], freq[todo] = a, r["rate_amp"], r["frequency_hz"]
        left = r["verdict"] >= _DIVERGENT
        amp[todo[left]] = np.nan
        with np.errstate(invalid="ignore"):
            settled = np.abs(a - previous[todo]) <= settings.settle_tolerance * a
        done[todo[settled | left]] = True
        with np.errstate(invalid="ignore"):
            shrinking[todo] = a < previous[todo]
        previous[todo] = a
    # Still shrinking at max_duration: a decay (by a fold's ghost), not a cycle approached from above,
    # which the largest sustained disturbance would have reached from outside.
    amp[~done & shrinking] = 0.0
    return amp, rate_amp, freq, final


def _polish(model: Model, idx: np.ndarray, guesses: np.ndarray, periods: np.ndarray, want_stable: bool):
    """Newton (shooting on the model's stepping) from run states onto the periodic orbit, per point.

    ``guesses`` has shape (points, candidates, state) and ``periods`` (points, candidates): the
    candidates are tried in turn until one converges onto an orbit of the wanted stability. Returns
    amplitude [rad], rate amplitude [rad/s] and frequency [Hz] per point of ``idx`` (NaN where none did:
    the caller keeps its run estimate).
    """
    from shimmy_ros.analysis.shooting import periodic_orbit_by_shooting

    out = np.full((3, idx.size), np.nan)
    for j, point in enumerate(idx):
        one = model.with_params(**{n: float(np.asarray(v).ravel()[point]) for n, v in model.p.items()})
        for guess, period in zip(guesses[j], periods[j], strict=True):
            if not (np.all(np.isfinite(guess)) and np.isfinite(period) and period > 0):
                continue
            try:
                with np.errstate(all="ignore"):  # Newton's trial states may leave the model's domain
                    orbit = periodic_orbit_by_shooting(one, guess, float(period), tol=1e-7, max_iter=12)
            except ShimmyError:  # no convergence from here, an unsupported model
                continue
            if orbit.stable == want_stable and orbit.amplitudes["caster_angle"] > 0:
                out[:, j] = (
                    orbit.amplitudes["caster_angle"],
                    orbit.amplitudes["caster_rate"],
                    1 / orbit.period,
                )
                break
    return out


def _unstable_guesses(model, idx, probe, start, timing):
    """Estimate the unstable cycle from the runs just below and above the threshold; states near it.

    Both runs start close to the cycle's stable manifold and linger near it; the estimate is their mean
    amplitude at the last window where the two agree within 10 % (else the first window). The states of
    both runs at that window and the ones either side are the candidates for Newton, each with the
    period of a short run from it (a large cycle is slower than the linear mode).
    """
    sub = _repeat(subset(model, idx), 2)
    sizes = np.column_stack([probe["lo"][idx], probe["hi"][idx]]).ravel()
    own = timing.take(idx)
    r = runs(sub, start(sub, sizes), own.repeat(2), keep_states=True)
    amp = r["amp"].reshape(idx.size, 2, -1)
    states = r["states"].reshape((idx.size, 2) + r["states"].shape[1:])
    longest = amp.shape[2]
    with np.errstate(invalid="ignore"):  # NaN past a member's own windows: no agreement there
        agree = np.abs(amp[:, 1] - amp[:, 0]) < 0.1 * np.maximum(amp[:, 0], 1e-300)
    last = np.where(agree.any(axis=1), longest - 1 - np.argmax(agree[:, ::-1], axis=1), 0)
    rows = np.arange(idx.size)
    estimate = 0.5 * (amp[rows, 0, last] + amp[rows, 1, last])
    picks = [(run, np.clip(last + shift, 0, own.windows - 1)) for shift in (0, -1, 1) for run in (0, 1)]
    guesses = np.stack([states[rows, run, at] for run, at in picks], axis=1)
    flat = guesses.reshape((-1,) + guesses.shape[2:])
    near = runs(
        _repeat(subset(model, idx), len(picks)), flat, own.repeat(len(picks)).with_windows(2), count_from=0
    )
    return estimate, guesses, (1.0 / near["frequency_hz"]).reshape(idx.size, len(picks))


def risk_fields(model: Model, settings: MapSettings | None = None) -> dict[str, np.ndarray]:
    """Return the risk-map fields of every member of ``model`` (an ensemble of shape (k,)).

    Keys (arrays of shape (k,), NaN where a value does not exist): ``max_real`` [1/s], ``omega``
    [rad/s] of the rightmost root; ``linearly_stable`` (0/1); ``kick_threshold`` [rad/s] (0 where
    straight rolling is unstable, NaN where no kick up to ``kick_max`` starts shimmy);
    (``linearly_stable`` is from the roots; the region and the threshold follow the model's runs: where
    the two differ, at a boundary, the smallest kick decides);
    ``stable_cycle_amplitude`` [rad], ``stable_cycle_rate_amplitude`` [rad/s] and
    ``shimmy_frequency_hz`` [Hz] of the cycle shimmy settles on; ``unstable_cycle_amplitude`` [rad]
    between the basins (bistable points); ``region`` (index into :data:`REGIONS`);
    ``required_damping_linear`` and ``required_damping`` [N m s/rad]: the least yaw damping (total,
    the model's own included) that makes straight rolling linearly stable, and that also lets a
    ``kick_max`` kick decay.
    """
    settings = settings or MapSettings()
    if len(model.ensemble_shape) != 1:
        raise ParameterError("risk_fields needs a flat ensemble of parameter points, shape (k,)")
    k = model.ensemble_shape[0]
    max_real, omega, timing = _roots_and_timing(model, settings)
    stable = max_real < 0

    kick = _probe(model, _kicked, settings.kick_max, settings, timing)
    angle = _probe(model, _tilted, settings.angle_max, settings, timing)
    # stable: nothing up to kick_max or angle_max starts shimmy; bistable: something does (to a cycle or past
    # validity); divergent: even the smallest kick leaves the model's validity. Whether
    # straight rolling shimmies from the smallest kick is decided by the model's own runs, not by the
    # roots: at a boundary (and where a coarse patch moves it slightly) the two can differ, and the map
    # must match a simulation.
    unstable = kick["smallest_grows"]
    bistable = ~unstable & (kick["any_grows"] | angle["any_grows"])
    from_kick = kick["any_cycle"]
    has_cycle = (unstable | bistable) & (from_kick | angle["any_cycle"])
    cyc_amp = np.full(k, np.nan)
    cyc_rate = np.full(k, np.nan)
    cyc_freq = np.full(k, np.nan)
    idx = np.flatnonzero(has_cycle)
    if idx.size:
        start = np.where(from_kick[idx, None], kick["cycle_state"][idx], angle["cycle_state"][idx])
        a, r, f, final = _settle(subset(model, idx), start, timing.take(idx), settings)
        exact = _polish(model, idx, final[:, None], (1.0 / f)[:, None], want_stable=True)
        cyc_amp[idx] = np.where(np.isfinite(exact[0]), exact[0], a)
        cyc_rate[idx] = np.where(np.isfinite(exact[0]), exact[1], r)
        cyc_freq[idx] = np.where(np.isfinite(exact[0]), exact[2], f)
        # A motion that died out while settling was no cycle: bistable only if something else grows.
        vanished = has_cycle & (cyc_amp <= settings.amplitude_floor)  # NaN: it left validity instead
        no_cycle = vanished & ~unstable & ~kick["any_grows"] & ~angle["any_diverges"]
        bistable &= ~no_cycle
        angle["threshold"] = np.where(no_cycle, np.nan, angle["threshold"])
        has_cycle &= cyc_amp > settings.amplitude_floor
    linger = np.full(k, np.nan)
    for probe, start_fn in ((kick, _kicked), (angle, _tilted)):
        idx = np.flatnonzero(bistable & np.isnan(linger) & probe["any_grows"] & (probe["lo"] > 0))
        if idx.size:
            estimate, guess, guess_period = _unstable_guesses(model, idx, probe, start_fn, timing)
            exact = _polish(model, idx, guess, guess_period, want_stable=False)
            linger[idx] = np.where(np.isfinite(exact[0]), exact[0], estimate)
    region = np.zeros(k, dtype=int)
    region[bistable] = REGIONS.index("bistable")
    region[unstable] = REGIONS.index("shimmy")
    region[unstable & (cyc_amp < settings.micro_amplitude)] = REGIONS.index("micro_shimmy")
    region[unstable & kick["smallest_diverges"]] = REGIONS.index("divergent")
    linear_need, global_need = _required_damping(model, settings, stable, kick["any_grows"], timing)
    return {
        "required_damping_linear": linear_need,
        "required_damping": global_need,
        "max_real": max_real,
        "omega": omega,
        "linearly_stable": stable.astype(np.int8),
        "kick_threshold": np.where(unstable, 0.0, kick["threshold"]),
        "angle_threshold": np.where(unstable, 0.0, angle["threshold"]),
        "stable_cycle_amplitude": np.where(has_cycle, cyc_amp, np.nan),
        "stable_cycle_rate_amplitude": np.where(has_cycle, cyc_rate, np.nan),
        "shimmy_frequency_hz": np.where(has_cycle, cyc_freq, np.nan),
        "unstable_cycle_amplitude": np.where(bistable, linger, np.nan),
        "region": region.astype(np.int8),
    }
