"""Every shipped map, at 200 random operating points and more inside boundary cells, against the model.

For each point the map's answer is checked against the model itself, not against the map's own
machinery: the characteristic roots (``shimmy stability``) and runs of the model's stepping from
straight rolling, kicked or tilted by the stated threshold's 0.8 and 1.2 times. What is checked:

- never safer than the model (everywhere): an answer that says linearly stable is; a disturbance 20 %
  below the stated threshold dies out; a point whose answer has no threshold (``stable``) lets a
  kick of the map's ``kick_max`` die out;
- accurate where the answer is not a boundary cell: straight rolling is linearly unstable where the
  answer says so (but for rare stable pockets narrower than a cell, :data:`POCKETS`); 20 % above the
  threshold the run settles on the stated cycle within 10 %; a ``shimmy`` answer's cycle is where a
  small kick ends (where it states none, the run still grows into shimmy).

In a boundary cell the answer is the worst corner's (a smaller threshold, a worse region), so only
the safety claims hold there.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from shimmy_ros.analysis.charts import rightmost_root
from shimmy_ros.maps import MapQuery, read_map
from shimmy_ros.models import create_model

MAPS = Path(__file__).resolve().parent.parent / "config" / "maps"
SHIPPED = sorted(MAPS.glob("*.nc"))
RANDOM_POINTS = 200
BOUNDARY_POINTS = 40
FROM_REST = ("shimmy", "micro_shimmy", "divergent")
_SINGULAR = 0.98 * 0.5 * math.pi  # [rad] where the maps' runs stop: every caster model is singular at 90 deg


def _points(query: MapQuery, seed: int) -> list[dict[str, float]]:
    """200 uniform points of the grid's box, then points drawn until 40 lie in boundary cells."""
    rng = np.random.default_rng(seed)
    axes = query.map.axes

    def draw():
        return {a.name: float(rng.uniform(a.lo, a.hi)) if a.n > 1 else a.lo for a in axes}

    points = [draw() for _ in range(RANDOM_POINTS)]
    inside = 0
    for _ in range(200 * BOUNDARY_POINTS):
        if inside == BOUNDARY_POINTS:
            break
        point = draw()
        if query.at(**point)["boundary_cell"]:
            points.append(point)
            inside += 1
    return points


def _ensemble(risk_map, points):
    values = {name: np.array([p[name] for p in points]) for name in points[0]}
    return create_model(risk_map.model, risk_map.parameter_set, {**risk_map.parameters, **values},
                        dict(risk_map.options))  # fmt: skip


def _tails(model, x0: np.ndarray, duration: float) -> tuple[np.ndarray, np.ndarray]:
    """Run every member from ``x0``; return the caster-angle amplitude of the first and the last 10 %.

    A member that leaves the model's validity (non-finite, past 0.98 x 90 degrees) reads +inf.
    """
    dt = float(model.default_time_step)
    steps = int(math.ceil(duration / dt))
    k = model.state_index("caster_angle")
    n = x0.shape[0]
    fast = model.compiled_march()
    if fast is not None:  # a kernel model's compiled RK4 (the same arithmetic), ten windows of the run
        march, members = fast
        per_window = max(1, steps // 10)
        lo_a, hi_a, *_, bad, _x, _states = march(
            np.ascontiguousarray(x0, dtype=float), members, dt, per_window, 10, k,
            model.state_index("caster_rate"), _SINGULAR, 0, False,
        )  # fmt: skip
        return 0.5 * (hi_a[:, 0] - lo_a[:, 0]), np.where(bad >= 0, np.inf, 0.5 * (hi_a[:, -1] - lo_a[:, -1]))
    first_lo, first_hi = np.full(n, np.inf), np.full(n, -np.inf)
    lo, hi = np.full(n, np.inf), np.full(n, -np.inf)
    gone = np.zeros(n, dtype=bool)
    x = x0.copy()
    with np.errstate(all="ignore"):
        for i in range(steps):
            x = model.step(x, dt)
            bad = ~np.all(np.isfinite(x), axis=-1) | (np.abs(x[:, k]) > _SINGULAR)
            if bad.any():
                gone |= bad
                x[bad] = 0.0
            angle = x[:, k]
            if i < steps // 10:
                np.minimum(first_lo, angle, out=first_lo)
                np.maximum(first_hi, angle, out=first_hi)
            elif i >= steps - steps // 10:
                np.minimum(lo, angle, out=lo)
                np.maximum(hi, angle, out=hi)
    last = np.where(gone, np.inf, 0.5 * (hi - lo))
    return 0.5 * (first_hi - first_lo), last


def _on(amplitude: float, cycle: float | None) -> bool:
    """Return whether a run's final amplitude [rad] is the stated cycle's within 10 %.

    A run that left validity (inf) is at the bound, as the map counts it; a stated cycle of None is
    one past validity, at the bound too.
    """
    target = _SINGULAR if cycle is None else cycle
    return abs(min(amplitude, _SINGULAR) - target) <= 0.1 * target


def _duration(answers, risk_map) -> float:
    """Return twice the longest of the map's own run lengths among the points (40 periods, 4 to 60 s)."""
    s = risk_map.settings
    freq = [a["shimmy_frequency_hz"] for a in answers if a["shimmy_frequency_hz"]]
    slowest = 1.0 / min(freq) if freq else s.max_duration / s.periods
    return float(np.clip(2 * s.periods * slowest, 2 * s.min_duration, 2 * s.max_duration))


@pytest.fixture(scope="module", params=SHIPPED, ids=[p.stem for p in SHIPPED])
def checked(request):
    risk_map = read_map(request.param)
    query = MapQuery(risk_map)
    points = _points(query, seed=len(request.param.stem))
    answers = [query.at(**p) for p in points]
    return risk_map, points, answers


def test_an_answer_never_contradicts_itself(checked):
    _, points, answers = checked
    for point, a in zip(points, answers, strict=True):
        assert a["inside_grid"], point
        if not a["linearly_stable"] or a["region"] in FROM_REST:
            assert a["kick_threshold"] == pytest.approx(0.0, abs=1e-15), point
            assert a["angle_threshold"] == pytest.approx(0.0, abs=1e-15), point
        if a["region"] == "stable":
            assert a["stable_cycle_amplitude"] is None or a["boundary_cell"], point


# The brush tyre's linear stability has lobes narrower than its map's finest cells at low speeds (at
# l = 0.1447 m the rightmost root goes +0.16, -0.84, +0.21 1/s between 0.100 and 0.125 m/s): a stable
# pocket between four unstable corners is invisible to the corners. Pessimistic, so allowed, but rare.
POCKETS = 0.05


def test_linear_stability_is_never_safer_than_the_roots(checked):
    risk_map, points, answers = checked
    max_real = np.asarray(rightmost_root(_ensemble(risk_map, points))["max_real"]).ravel()
    pessimistic = []
    for point, a, re in zip(points, answers, max_real, strict=True):
        if a["linearly_stable"]:
            assert re < 1e-9, (point, re)
        elif not a["boundary_cell"] and re < -1e-9:
            pessimistic.append((point, float(re)))
    assert len(pessimistic) <= POCKETS * len(points), pessimistic


def _disturbed(model, kick=None, angle=None):
    x = model.initial_state()
    if angle is not None:
        x = model.initial_state(caster_angle=angle)
    if kick is not None:
        x = model.apply_yaw_rate_kick(x, kick)
    return x


def test_below_the_threshold_dies_out_and_above_it_reaches_the_stated_cycle(checked):
    risk_map, points, answers = checked
    chosen = [i for i, a in enumerate(answers) if a["region"] == "bistable"]
    if not chosen:
        pytest.skip("no bistable answer among the points")
    # by kick where the answer has a kick threshold, else by initial angle
    # a threshold of 0 (linearly unstable in the worst corner) has nothing below it to try
    chosen = [i for i in chosen if (answers[i]["kick_threshold"] or answers[i]["angle_threshold"] or 0) > 0]
    by_kick = [answers[i]["kick_threshold"] is not None for i in chosen]
    size = np.array([answers[i]["kick_threshold"] if k else answers[i]["angle_threshold"]
                     for i, k in zip(chosen, by_kick, strict=True)])  # fmt: skip
    model = _ensemble(risk_map, [points[i] for i in chosen])
    duration = _duration([answers[i] for i in chosen], risk_map)
    kicks = np.where(by_kick, 1.0, 0.0)
    for factor in (0.8, 1.2):
        x0 = model.apply_yaw_rate_kick(
            model.initial_state(caster_angle=np.where(by_kick, 0.0, factor * size)), kicks * factor * size
        )
        first, last = _tails(model, x0, duration)
        for j, i in enumerate(chosen):
            a = answers[i]
            if factor < 1:  # safety: everywhere, boundary cells included
                assert last[j] < 0.5 * first[j], ("below the threshold it did not die out", points[i], a)
            elif not a["boundary_cell"]:
                cycle = a["stable_cycle_amplitude"]
                assert _on(last[j], cycle), ("above the threshold", points[i], a, last[j])


def test_where_the_map_sees_no_shimmy_the_largest_kick_dies_out(checked):
    risk_map, points, answers = checked
    # a linearly unstable answer (a boundary cell's worst corner, a pocket) promises nothing of the kind
    chosen = [i for i, a in enumerate(answers) if a["region"] == "stable" and a["linearly_stable"]]
    if not chosen:
        pytest.skip("no stable answer among the points")
    model = _ensemble(risk_map, [points[i] for i in chosen])
    first, last = _tails(model, _disturbed(model, kick=risk_map.settings.kick_max), _duration([], risk_map))
    for j, i in enumerate(chosen):
        assert last[j] < 0.5 * first[j], ("a kick of kick_max did not die out", points[i], answers[i])


def test_where_the_map_says_shimmy_a_small_kick_ends_on_the_stated_cycle(checked):
    risk_map, points, answers = checked
    chosen = [i for i, a in enumerate(answers) if a["region"] == "shimmy" and not a["boundary_cell"]]
    if not chosen:
        pytest.skip("no shimmy answer away from boundaries among the points")
    model = _ensemble(risk_map, [points[i] for i in chosen])
    growth = np.asarray(rightmost_root(model)["max_real"]).ravel()
    duration = _duration([answers[i] for i in chosen], risk_map)
    # from 1 % of the cycle's rate amplitude: small, and near enough to reach the cycle within the run
    rates = np.array([0.01 * (answers[i]["stable_cycle_rate_amplitude"] or 1.0) for i in chosen])
    _, last = _tails(model, _disturbed(model, kick=rates), duration)
    for j, i in enumerate(chosen):
        a = answers[i]
        if growth[j] * duration < 20:  # too slow a growth to settle within the run: not judged
            continue
        if a["stable_cycle_amplitude"] is None:  # no cycle within validity found: it still shimmies
            assert last[j] >= risk_map.settings.micro_amplitude, (points[i], a, last[j])
        else:
            assert _on(last[j], a["stable_cycle_amplitude"]), (points[i], a, last[j])
