"""What a risk map holds at each operating point, from the model's own stepping over an ensemble.

For every grid point of a chunk (one model ensemble) this runs the treadmill experiment of
beregi2019brush (section 1) for many kicks at once: straight rolling, an impulsive caster-rate kick,
the model's own fixed-step integration, and a verdict per run (the motion died out, or it is sustained
or growing). Grid points x kicks form one ensemble, so numpy vectorises over both; bisection rounds on
the kick bracket the smallest kick that ends in shimmy to a stated relative width. The same runs give
the amplitude and frequency of the cycle that shimmy settles on; the runs either side of the
threshold linger near the unstable cycle (they start close to its stable manifold), whose amplitude is
read where the two still agree. The linear stability of straight rolling comes from the characteristic
roots, as in the stability charts. This works the same for the smooth, delay and non-smooth models,
which is why it is the map builder's method; for the smooth models test/test_maps.py checks the
unstable cycle against the collocation branch of :mod:`shimmy_ros.analysis.continuation`.

Verdict of one run, from the caster-angle amplitude (half peak-to-peak) over windows of two linear
periods: *sustained* when the last window is at least 85 % of the window half-way through the run (a
slow decay loses more than that over half the run; a window need not hold whole periods of the cycle,
which makes the amplitude of a settled cycle jitter by a few per cent), *divergent* when the caster
angle reaches 0.98 * 90 degrees (every caster model is singular there), *decayed* otherwise.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass

import numpy as np

from shimmy_ros.analysis.charts import rightmost_root
from shimmy_ros.errors import ParameterError
from shimmy_ros.models import Model

__all__ = ["REGIONS", "MapSettings", "risk_fields"]

# Region codes stored in map files (index into this tuple).
REGIONS = ("stable", "bistable", "shimmy", "micro_shimmy", "divergent")

_SUSTAINED, _DECAYED, _DIVERGENT = 1, 0, 2
_SINGULAR_ANGLE = 0.98 * 0.5 * math.pi


@dataclass(frozen=True)
class MapSettings:
    """How a map point is computed (all stored in the map file).

    ``kick_max`` [rad/s] is the largest caster-rate kick considered (a kerb strike, a hammer blow);
    ``kick_tolerance`` the relative width the threshold is bracketed to; ``micro_amplitude`` [rad] the
    caster-angle amplitude below which shimmy counts as micro-shimmy (beregi2019brush: 5e-3 rad);
    ``periods`` the simulated time in periods of the linear frequency, clipped to
    [``min_duration``, ``max_duration``] s; the required yaw damping [N m s/rad] is bisected on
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
    members = [
        model.with_params(**{n: np.asarray(v)[i] for n, v in model.p.items()})
        for i in range(len(model.p[next(iter(model.p))]))
    ]
    first = [complex(np.asarray(m.characteristic_roots())[0]) for m in members]
    return np.array([r.real for r in first]), np.array([abs(r.imag) for r in first])


def _required_damping(model, settings, stable, any_grows, duration, window):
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

    def linear_safe(damping, idx):
        return _rightmost(at(damping, idx))[0] < 0

    def globally_safe(damping, idx):
        runs = _kick_runs(at(damping, idx), np.full(idx.size, settings.kick_max), duration, window)
        return linear_safe(damping, idx) & (runs["verdict"] == _DECAYED)

    return bisect(~stable, linear_safe), bisect(~stable | any_grows, globally_safe)


def _repeat(model: Model, times: int) -> Model:
    """Return the ensemble with each member repeated ``times`` times (member-major)."""
    return model.with_params(**{k: np.repeat(np.asarray(v).ravel(), times) for k, v in model.p.items()})


def _kick_runs(model: Model, kicks: np.ndarray, duration: float, window: float) -> dict[str, np.ndarray]:
    """Run every member of ``model`` (flat ensemble) from straight rolling kicked by ``kicks`` [rad/s]."""
    dt = float(model.default_time_step)
    per_window = max(2, int(round(window / dt)))
    windows = max(3, int(math.ceil(duration / (per_window * dt))))
    i_angle, i_rate = model.state_index("caster_angle"), model.state_index("caster_rate")
    x = model.apply_yaw_rate_kick(model.initial_state(), kicks)
    n = kicks.size
    with np.errstate(over="ignore", invalid="ignore"):  # runs that blow up are flagged divergent below
        return _march(model, x, n, windows, per_window, dt, i_angle, i_rate)


def _march(model, x, n, windows, per_window, dt, i_angle, i_rate):
    """Step the kicked ensemble window by window, keeping amplitudes, crossings and divergence."""
    amp = np.zeros((n, windows))
    rate_amp = np.zeros(n)
    divergent = np.zeros(n, dtype=bool)
    ups = np.zeros(n)
    first_up = np.full(n, -1.0)
    last_up = np.full(n, -1.0)
    for w in range(windows):
        lo = np.full(n, np.inf)
        hi = np.full(n, -np.inf)
        rlo, rhi = lo.copy(), hi.copy()
        previous = x[:, i_angle].copy()
        for s in range(per_window):
            x = model.step(x, dt)
            bad = ~np.all(np.isfinite(x), axis=-1) | (np.abs(x[:, i_angle]) > _SINGULAR_ANGLE)
            if np.any(bad):
                divergent |= bad
                x[bad] = 0.0  # frozen at straight rolling; the verdict is kept in `divergent`
            angle = x[:, i_angle]
            np.minimum(lo, angle, out=lo)
            np.maximum(hi, angle, out=hi)
            if w == windows - 1:
                np.minimum(rlo, x[:, i_rate], out=rlo)
                np.maximum(rhi, x[:, i_rate], out=rhi)
            if w >= windows // 2:  # frequency from the upward zero crossings of the second half
                up = (previous < 0) & (angle >= 0)
                t = (w * per_window + s + 1) * dt
                first_up = np.where(up & (first_up < 0), t, first_up)
                last_up = np.where(up, t, last_up)
                ups += up
            previous = angle.copy()
        amp[:, w] = 0.5 * (hi - lo)
        if w == windows - 1:
            rate_amp = 0.5 * (rhi - rlo)
    verdict = np.where(
        divergent,
        _DIVERGENT,
        np.where((amp[:, -1] >= 0.85 * amp[:, windows // 2]) & (amp[:, -1] > 0), _SUSTAINED, _DECAYED),
    )
    with np.errstate(divide="ignore", invalid="ignore"):
        freq = np.where(ups >= 2, (ups - 1) / (last_up - first_up), np.nan)
    return {"verdict": verdict, "amp": amp, "rate_amp": rate_amp, "frequency_hz": freq}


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
    max_real, omega = _rightmost(model)
    period = 2 * math.pi / np.where(omega > 1e-9, omega, np.nan)
    slowest = np.nanmax(period) if np.any(np.isfinite(period)) else settings.min_duration / settings.periods
    duration = float(np.clip(settings.periods * slowest, settings.min_duration, settings.max_duration))
    window = float(2 * (np.nanmax(period) if np.any(np.isfinite(period)) else duration / 10))
    stable = max_real < 0

    # Round 1: kicks spread geometrically up to kick_max for every point.
    kicks = settings.kick_max * np.geomspace(1.0 / 256.0, 1.0, settings.first_kicks)
    runs = _kick_runs(_repeat(model, kicks.size), np.tile(kicks, k), duration, window)
    verdict = runs["verdict"].reshape(k, -1)
    grows = verdict != _DECAYED
    any_grows = grows.any(axis=1)
    first = np.where(any_grows, np.argmax(grows, axis=1), kicks.size)
    hi_kick = np.where(any_grows, kicks[np.minimum(first, kicks.size - 1)], np.nan)
    lo_kick = np.where(first > 0, kicks[np.maximum(first - 1, 0)], 0.0)
    lo_kick = np.where(any_grows, lo_kick, np.nan)
    take = np.where(any_grows, np.minimum(first, kicks.size - 1), kicks.size - 1)
    amp = runs["amp"].reshape(k, kicks.size, -1)
    # The cycle shimmy settles on: the largest kick whose run is sustained within validity.
    sustained = verdict == _SUSTAINED
    any_cycle = sustained.any(axis=1)
    big = kicks.size - 1 - np.argmax(sustained[:, ::-1], axis=1)
    rows = np.arange(k)
    cyc_amp = amp[rows, big, -1]
    cyc_rate = runs["rate_amp"].reshape(k, -1)[rows, big]
    cyc_freq = runs["frequency_hz"].reshape(k, -1)[rows, big]
    small_div = verdict[:, 0] == _DIVERGENT
    lo_amp = amp[np.arange(k), np.maximum(take - 1, 0)]
    hi_amp = amp[np.arange(k), take]

    # Bisection rounds on the bracket [lo_kick, hi_kick] (geometric) where one exists above 0.
    active = any_grows & (lo_kick > 0)
    while np.any(active) and np.any(hi_kick[active] / lo_kick[active] > 1 + settings.kick_tolerance):
        idx = np.flatnonzero(
            active & (hi_kick / np.where(lo_kick > 0, lo_kick, 1.0) > 1 + settings.kick_tolerance)
        )
        if idx.size == 0:
            break
        fractions = np.arange(1, settings.refine_kicks + 1) / (settings.refine_kicks + 1)
        trial = lo_kick[idx, None] * (hi_kick[idx, None] / lo_kick[idx, None]) ** fractions[None, :]
        sub = model.with_params(**{n: np.asarray(v).ravel()[idx] for n, v in model.p.items()})
        r = _kick_runs(_repeat(sub, fractions.size), trial.ravel(), duration, window)
        v = r["verdict"].reshape(idx.size, -1) != _DECAYED
        a = r["amp"].reshape(idx.size, fractions.size, -1)
        for j, point in enumerate(idx):
            grows_at = np.flatnonzero(v[j])
            below = fractions.size if grows_at.size == 0 else grows_at[0]
            if below > 0:
                lo_kick[point] = trial[j, below - 1]
                lo_amp[point] = a[j, below - 1]
            if below < fractions.size:
                hi_kick[point] = trial[j, below]
                hi_amp[point] = a[j, below]

    threshold = np.where(any_grows, np.sqrt(np.where(lo_kick > 0, lo_kick, np.nan) * hi_kick), np.nan)
    threshold = np.where(any_grows & ~(lo_kick > 0), 0.0, threshold)  # the smallest kick grows: unstable
    # Lingering: where the runs either side of the threshold still agree, both sit near the unstable cycle.
    agree = np.abs(hi_amp - lo_amp) < 0.1 * np.maximum(lo_amp, 1e-300)
    last_agree = np.where(agree.any(axis=1), agree.shape[1] - 1 - np.argmax(agree[:, ::-1], axis=1), -1)
    # Without lingering (the kick lands far from the cycle's stable manifold) the first window, where the
    # decaying run starts below and the growing one above the unstable cycle, brackets it.
    at = np.maximum(last_agree, 0)
    linger = 0.5 * (lo_amp + hi_amp)[np.arange(k), at]
    # stable: no kick up to kick_max starts shimmy; bistable: some do (to a cycle or past validity);
    # divergent: even the smallest kick leaves the model's validity. Whether straight rolling shimmies
    # from the smallest kick is decided by the model's own runs, not by the roots: at a boundary (and
    # where a coarse patch moves it slightly) the two can differ, and the map must match a simulation.
    unstable = verdict[:, 0] != _DECAYED
    bistable = ~unstable & any_grows
    region = np.zeros(k, dtype=int)
    region[bistable] = REGIONS.index("bistable")
    region[unstable] = REGIONS.index("shimmy")
    region[unstable & (cyc_amp < settings.micro_amplitude)] = REGIONS.index("micro_shimmy")
    region[unstable & small_div] = REGIONS.index("divergent")
    has_cycle = (unstable | bistable) & any_cycle
    linear_need, global_need = _required_damping(model, settings, stable, any_grows, duration, window)
    return {
        "required_damping_linear": linear_need,
        "required_damping": global_need,
        "max_real": max_real,
        "omega": omega,
        "linearly_stable": stable.astype(np.int8),
        "kick_threshold": np.where(unstable, 0.0, threshold),
        "stable_cycle_amplitude": np.where(has_cycle, cyc_amp, np.nan),
        "stable_cycle_rate_amplitude": np.where(has_cycle, cyc_rate, np.nan),
        "shimmy_frequency_hz": np.where(has_cycle, cyc_freq, np.nan),
        "unstable_cycle_amplitude": np.where(bistable, linger, np.nan),
        "region": region.astype(np.int8),
    }
