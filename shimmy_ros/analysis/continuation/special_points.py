"""Points along a branch of cycles: their file rows, labels, location by secant, the end and the isola test.

Used by :func:`~shimmy_ros.analysis.continuation.continue_orbits`: folds (LP) and multiplier crossings
(PD, TR, BP) are located between two computed points, the branch lands on its range's end, and a
branch that came back to its first orbit is closed.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from shimmy_ros.analysis.branch import OrbitPoint, count_unstable
from shimmy_ros.analysis.collocation import OrbitSystem
from shimmy_ros.analysis.continuation.base import ContinuationError, _Stepper


@dataclass
class _Point:
    z: np.ndarray
    tangent: np.ndarray
    multipliers: np.ndarray
    label: str = ""
    orbit: OrbitPoint | None = None


def _orbit_point(system: OrbitSystem, model_names: list[str], pt: _Point, public: int) -> OrbitPoint:
    """Return the file row of a point, on the mesh the system holds now (the point's own)."""
    u, period, params = system.split(pt.z)
    amp = system.amplitudes(pt.z, model_names)
    pt.orbit = OrbitPoint(
        param=float(params[0]),
        period=period,
        amplitudes=amp,
        multipliers=pt.multipliers,
        point_type=pt.label,
        state=u[0].copy(),
        profile=system.profile(pt.z)[:, :public],
        solution={"z": pt.z.copy(), "edges": system.mesh.edges.copy(), "ncol": system.mesh.ncol},
    )
    return pt.orbit


def _crossing_label(before: np.ndarray, after: np.ndarray) -> str:
    """Return PD, TR or BP when a nontrivial multiplier crossed the unit circle between two points."""
    n_before, _ = count_unstable(before)
    n_after, _ = count_unstable(after)
    if n_before == n_after:
        return ""
    rest = np.delete(after, int(np.argmin(np.abs(after - 1.0))))
    crossing = rest[int(np.argmin(np.abs(np.abs(rest) - 1.0)))]
    if abs(crossing.imag) > 1e-6 * abs(crossing):
        return "TR"
    return "PD" if crossing.real < 0 else "BP"


def _vanishing(point: _Point, points: list[_Point], names: list[str]) -> bool:
    """Return True when ``point``'s cycle is tiny compared with the largest on the branch so far."""
    largest = max(max(p.orbit.amplitudes[n] for n in names) for p in points)
    return max(point.orbit.amplitudes[n] for n in names) < 1e-3 * largest


def _land_on(stepper: _Stepper, system: OrbitSystem, prev: _Point, bound: float, settings) -> _Point | None:
    """Return the orbit at the range's end: from ``prev``, corrected with the parameter held at ``bound``."""
    guess = prev.z.copy()
    guess[-1] = bound
    fix = np.zeros(guess.size)
    fix[-1] = 1.0
    try:
        z, _ = stepper.correct(
            guess,
            system.phase_weights(system.split(prev.z)[0]),
            fix,
            settings.newton_tol,
            settings.newton_max_iter,
        )
    except ContinuationError:
        return None
    tangent = stepper.tangent(z, system.phase_weights(system.split(z)[0]), prev.tangent)
    return _Point(z, tangent, system.multipliers(z))


def _accept(point: _Point, system: OrbitSystem, names, public, progress) -> None:
    orbit = _orbit_point(system, names, point, public)
    if progress is not None:
        progress(orbit)


def _closed(points: list[_Point], names: list[str], param_range: float) -> bool:
    """Return True when a branch with two folds has come back to its first orbit (an isola).

    Compared in (parameter / range, amplitudes / first amplitudes): the orbits themselves differ by a
    phase shift. Back means closer to the first point than the last step was long.
    """
    if sum(p.label == "LP" for p in points) < 2 or points[0].label == "HB":
        return False

    def key(point: _Point) -> np.ndarray:
        amp = np.array([point.orbit.amplitudes[n] for n in names])
        return np.concatenate([[point.orbit.param / param_range], amp])

    scale = np.abs(key(points[0])) + 1e-12
    scale[0] = 1.0
    first, last, before = key(points[0]) / scale, key(points[-1]) / scale, key(points[-2]) / scale
    return bool(np.linalg.norm(last - first) < 1.5 * np.linalg.norm(last - before))


def _refine(stepper: _Stepper, system: OrbitSystem, prev: _Point, ds: float, settings, test) -> _Point | None:
    """Locate a zero of ``test(z, tangent)`` between ``prev`` and a step ``ds`` beyond it (secant on ds).

    Folds use the tangent's parameter component, multiplier crossings |mu| - 1 of the crossing one.
    """
    a, fa = 0.0, test(prev.z, prev.tangent)
    b = ds
    phase = system.phase_weights(system.split(prev.z)[0])
    zb = None
    fb = None
    for _ in range(12):
        if fb is None:
            trial = b
        else:
            trial = b - fb * (b - a) / (fb - fa)
            if not (min(a, b) < trial < max(a, b)):
                trial = 0.5 * (a + b)
        try:
            z, _ = stepper.correct(
                prev.z + trial * prev.tangent,
                phase,
                stepper.weights * prev.tangent,
                settings.newton_tol,
                settings.newton_max_iter,
            )
        except ContinuationError:
            return None
        t = stepper.tangent(z, system.phase_weights(system.split(z)[0]), prev.tangent)
        ft = test(z, t)
        zb = (z, t)
        if fb is None:
            b, fb = trial, ft
            continue
        if np.sign(ft) == np.sign(fa):
            a, fa = trial, ft
        else:
            b, fb = trial, ft
        if abs(ft) < 1e-8 or abs(b - a) < 1e-10 * abs(ds):
            break
    z, t = zb
    return _Point(z, t, system.multipliers(z))


def _fold_test(_z: np.ndarray, tangent: np.ndarray) -> float:
    return float(tangent[-1])


def _crossing_test(system: OrbitSystem, before: np.ndarray, after: np.ndarray):
    """Return |mu| - 1 of the multiplier that left or entered the unit circle between two points."""
    k = min(count_unstable(before)[0], count_unstable(after)[0])

    def test(z: np.ndarray, _tangent: np.ndarray) -> float:
        mu = system.multipliers(z)
        rest = np.delete(mu, int(np.argmin(np.abs(mu - 1.0))))
        return float(np.sort(np.abs(rest))[::-1][k] - 1.0)

    return test
