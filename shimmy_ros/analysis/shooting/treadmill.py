"""The treadmill experiment: the kick that separates decay from shimmy, found by bisection.

The treadmill experiment (:func:`treadmill_threshold`, beregi2019brush, section 1, Figs 1-2):
straight rolling is kicked in caster rate; below a threshold the motion decays, above it ends in
shimmy. The paper takes the threshold kick as an approximation of the unstable cycle's amplitude;
here a trajectory started near the threshold lingers near the unstable cycle (it lies on the
cycle's stable manifold, the boundary of the two basins), so its amplitude there measures that
cycle independently of shooting. (The threshold kick itself is not the cycle's caster-rate
amplitude: the kick starts from an undeformed tyre, off the cycle; 0.334 vs 0.267 rad/s at
l = 0.02 m, V = 0.12 m/s.)
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from shimmy_ros.analysis.shooting.base import ConvergenceError, _check_model, _ensemble
from shimmy_ros.errors import ParameterError
from shimmy_ros.models import Model


@dataclass
class TreadmillResult:
    """Outcome of the treadmill bisection: threshold kick [rad/s] and the near-threshold amplitude [rad].

    ``bracket`` is the final (decays, shimmies) kick pair, ``tol`` the bracket tolerance asked for;
    ``final_amplitudes`` the pair's largest |caster angle| [rad] over the last period of the whole run;
    ``amplitude`` is the caster-angle amplitude of the near-threshold trajectories while they linger
    near the unstable cycle, ``amplitude_spread`` how far the two bracketing trajectories differ
    there, ``linger`` the (start, end) time [s] of that lingering window.
    """

    threshold: float
    bracket: tuple[float, float]
    tol: float
    amplitude: float
    amplitude_spread: float
    linger: tuple[float, float]
    rounds: int
    final_amplitudes: tuple[float, float]
    envelope_times: np.ndarray
    envelopes: np.ndarray


def _envelope(psi: np.ndarray, dt: float) -> tuple[np.ndarray, np.ndarray]:
    """Return times and values of the local maxima of |psi| (one per half period), refined by a parabola.

    Without the refinement the sampled peaks sit up to (omega dt)^2 / 8 low (5e-4 relative at 10 ms),
    more than the treadmill's own agreement with shooting.
    """
    a = np.abs(psi)
    inner = (a[1:-1] >= a[:-2]) & (a[1:-1] > a[2:]) & (a[1:-1] > 0)
    idx = np.nonzero(inner)[0] + 1
    y0, y1, y2 = a[idx - 1], a[idx], a[idx + 1]
    den = y0 - 2.0 * y1 + y2
    with np.errstate(divide="ignore", invalid="ignore"):
        shift = np.where(den < 0, 0.5 * (y0 - y2) / den, 0.0)
        peak = np.where(den < 0, y1 - 0.125 * (y2 - y0) ** 2 / den, y1)
    return (idx + shift) * dt, peak


def treadmill_threshold(
    model: Model,
    *,
    kick_lo: float,
    kick_hi: float,
    tol: float,
    duration: float,
    kicks_per_round: int = 8,
    dt: float | None = None,
    max_rounds: int = 40,
) -> TreadmillResult:
    """Bisect the caster-rate kick [rad/s] from straight rolling that separates decay from shimmy.

    The brush paper's treadmill experiment (beregi2019brush, section 1, Fig 2): the wheel rolls straight, a
    hammer blow changes the caster rate by the kick (``model.apply_yaw_rate_kick``), and the motion
    either dies out or ends in shimmy. Each round runs ``kicks_per_round`` kicks inside the bracket as
    one ensemble; the bracket shrinks to the neighbouring pair that separates the outcomes until it is
    narrower than ``tol``.

    A run is decided once its caster amplitude (largest |psi| over the last period) has grown past
    1.5 times, or fallen below half, its largest value in the first tenth of ``duration`` (near the
    threshold that is the unstable cycle's amplitude); a round ends when all its runs are decided, and
    a run still undecided after ``duration`` [s] is an error (lower ``tol`` resolution or a longer
    ``duration``). The two final bracket trajectories linger near the unstable cycle: ``amplitude`` is
    their caster-angle envelope where it changes slowest before they part.
    """
    _check_model(model)
    if not (np.isfinite(kick_lo) and np.isfinite(kick_hi)) or kick_lo >= kick_hi:
        raise ParameterError(f"kick bracket needs kick_lo < kick_hi, got {kick_lo!r}, {kick_hi!r}")
    if not tol > 0 or not duration > 0 or kicks_per_round < 1:
        raise ParameterError("tol and duration must be > 0 and kicks_per_round >= 1")
    dt = float(dt or model.default_time_step)
    steps = int(round(duration / dt))
    k_angle = model.state_index("caster_angle")
    early_steps = max(2, steps // 10)
    check_every = max(1, int(round(1.0 / dt)))
    # One period of the linear mode bounds the window of the current amplitude.
    omega = float(np.max(np.abs(np.asarray(model.characteristic_roots())[..., :2].imag)))
    window = max(2, int(math.ceil(2 * math.pi / max(omega, 1e-6) / dt)) + 1)

    def run(kicks: np.ndarray, big: float | None) -> tuple[np.ndarray, np.ndarray]:
        ens = _ensemble(model, None, kicks)
        x = ens.initial_state()
        x = np.stack([ens.apply_yaw_rate_kick(x[i], float(kick)) for i, kick in enumerate(kicks)])
        psi = np.full((steps + 1, kicks.size), np.nan)
        psi[0] = x[:, k_angle]
        outcome = np.zeros(kicks.size, dtype=int)
        for i in range(steps):
            x = ens.step(x, dt)
            psi[i + 1] = x[:, k_angle]
            last = i + 1
            if last > early_steps + window and (last % check_every == 0 or last == steps):
                if not np.all(np.isfinite(x)):
                    raise ConvergenceError("treadmill run left the model's domain (non-finite state)")
                early = np.max(np.abs(psi[1 : early_steps + 1]), axis=0)
                now = np.max(np.abs(psi[last - window : last + 1]), axis=0)
                grown = (now > 1.5 * early) | (now > 0.8 * big if big else False)
                outcome = np.where(grown, 1, np.where(now < 0.5 * early, -1, 0))
                if big and np.all(outcome != 0):
                    break
        if not big:  # the bracket ends: judged at the end only, the shimmy end by its final amplitude
            return psi[: last + 1], outcome, now
        if np.any(outcome == 0):
            undecided = ", ".join(f"{k:.8g}" for k in kicks[outcome == 0])
            raise ConvergenceError(
                f"treadmill: kick(s) {undecided} rad/s still undecided after {duration:g} s "
                "(lingering near the unstable cycle): give a longer duration or a larger tol"
            )
        return psi[: last + 1], outcome, now

    ends, outcome, end_amp = run(np.array([kick_lo, kick_hi]), None)
    if not (outcome[0] < 0 and outcome[1] >= 0 and end_amp[1] > 10.0 * end_amp[0]):
        raise ParameterError(
            f"kick bracket [{kick_lo:g}, {kick_hi:g}] rad/s does not separate decay from shimmy within "
            f"{duration:g} s (end amplitudes {end_amp[0]:.3g} and {end_amp[1]:.3g} rad)"
        )
    big = float(end_amp[1])
    lo, hi = float(kick_lo), float(kick_hi)
    psi_lo, psi_hi = ends[:, 0], ends[:, 1]
    rounds = 0
    while hi - lo > tol and rounds < max_rounds:
        rounds += 1
        kicks = np.linspace(lo, hi, kicks_per_round + 2)[1:-1]
        psi, outcome, _ = run(kicks, big)
        grow = np.nonzero(outcome > 0)[0]
        first = int(grow[0]) if grow.size else kicks.size
        if np.any(outcome[first:] < 0):
            raise ConvergenceError(f"treadmill: outcomes are not monotonic in the kick: {outcome.tolist()}")
        if first > 0:
            lo, psi_lo = float(kicks[first - 1]), psi[:, first - 1]
        if first < kicks.size:
            hi, psi_hi = float(kicks[first]), psi[:, first]
    if rounds:
        # A round stops each run once it is decided, so its last samples sit just past the decision
        # level, wherever the check fell; the final pair is run to the full duration, so the envelopes
        # and final amplitudes are those of the whole experiment, whatever the check instants.
        ends, _, _ = run(np.array([lo, hi]), None)
        psi_lo, psi_hi = ends[:, 0], ends[:, 1]
    times_lo, env_lo = _envelope(psi_lo, dt)
    _, env_hi = _envelope(psi_hi, dt)
    count = min(env_lo.size, env_hi.size)
    env = np.vstack([env_lo[:count], env_hi[:count]])
    mean = env.mean(axis=0)
    apart = np.abs(env[1] - env[0]) > 0.05 * mean
    part = int(np.argmax(apart)) if np.any(apart) else count
    if part < 8:
        raise ConvergenceError(
            "treadmill: the bracketing trajectories part before lingering near the unstable cycle; lower tol"
        )
    # Slowest change of the mean envelope over one period (two maxima of |psi|) before they part,
    # skipping the first period after the kick (the other modes still decaying).
    idx = np.arange(2, part - 2)
    change = np.abs(mean[idx + 2] - mean[idx - 2])
    best = int(idx[int(np.argmin(change))])
    lingering = np.abs(np.log(mean[:part] / mean[best])) < 0.01
    ts = times_lo[:count][:part][lingering]
    return TreadmillResult(
        threshold=0.5 * (lo + hi),
        bracket=(lo, hi),
        tol=float(tol),
        amplitude=float(mean[best]),
        amplitude_spread=float(0.5 * abs(env[1, best] - env[0, best]) + 0.25 * change.min()),
        linger=(float(ts.min()), float(ts.max())),
        rounds=rounds,
        final_amplitudes=(float(np.max(np.abs(psi_lo[-window:]))), float(np.max(np.abs(psi_hi[-window:])))),
        envelope_times=times_lo[:count],
        envelopes=env,
    )
