"""Linear stability charts over any two parameters, with the boundaries traced to full precision.

A chart is the rightmost characteristic root of straight rolling on a grid of two parameters (any
model with :meth:`~shimmy_ros.models.base.Model.characteristic_roots`; ensembles at once where the
model allows). The grid only seeds the boundaries: the zero level of the rightmost real part is cut
into curves along the grid edges (contourpy), and each vertex is then moved along its grid edge onto
the exact boundary, D(i omega) = 0 with the edge's parameter and omega as unknowns (Newton, all
vertices at once), D being the model's characteristic function (delay models, beregi2019brush,
eq. (52)), its characteristic polynomial (ODE models, e.g. takacs2005thesis, ch. 4, eq. (129)) or
det(lambda I - J) of its Jacobian. Where the crossing root is real (omega = 0) the vertex solves
D(0) = 0. Each boundary point carries its frequency and the criticality of its Hopf point
(:mod:`shimmy_ros.analysis.criticality`).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from shimmy_ros.analysis.criticality import criticality
from shimmy_ros.analysis.sweep import GridAxis, SweepSpec, run_sweep
from shimmy_ros.analysis.warning_notes import CountedWarnings
from shimmy_ros.errors import ParameterError
from shimmy_ros.models import Model, create_model, model_class

__all__ = [
    "Boundary",
    "StabilityChart",
    "characteristic_value",
    "compute_chart",
    "rightmost_at",
    "rightmost_root",
]

_NEWTON_ITERATIONS = 40
_NEWTON_TOL = 1e-13  # relative step size at which a boundary point counts as converged
# A point that does not converge from its grid cell is traced again from 1/8, then 1/64 of the cell.
_RETRY_SUBSTEPS = 8
_RETRY_LEVELS = 2


def rightmost_root(model: Model) -> dict[str, np.ndarray]:
    """Return ``max_real`` [1/s] and ``omega`` [rad/s] (>= 0) of each member's rightmost root."""
    if type(model).roots_take_ensembles:
        roots = np.asarray(model.characteristic_roots())
        first = roots[..., 0]
    else:
        raise ParameterError(f"model {model.name} computes its roots one parameter point at a time")
    return {"max_real": first.real, "omega": np.abs(first.imag)}


def _rightmost_one_point(model: Model) -> dict[str, np.ndarray]:
    """Return :func:`rightmost_root` of a model whose roots take one point, member by member."""
    shape = model.ensemble_shape
    varying = {k: np.broadcast_to(v, shape).ravel() for k, v in model.params.items() if np.ndim(v) > 0}
    members = [model.with_params(**{k: v[i] for k, v in varying.items()}) for i in range(int(np.prod(shape)))]
    first = np.array([np.asarray(m.characteristic_roots())[0] for m in members]).reshape(shape)
    return {"max_real": np.atleast_1d(first.real), "omega": np.atleast_1d(np.abs(first.imag))}


def rightmost_at(model: Model, **values: np.ndarray) -> dict[str, np.ndarray]:
    """Return the rightmost root's ``max_real`` and ``omega`` at the points ``values`` (arrays of one shape).

    The other parameters of ``model`` are kept; models whose roots take one point go point by point.
    """
    if type(model).roots_take_ensembles:
        return rightmost_root(model.with_params(**values))
    shape = np.broadcast_shapes(*(np.shape(v) for v in values.values()))
    flat = {k: np.broadcast_to(v, shape).ravel() for k, v in values.items()}
    count = int(np.prod(shape))
    points = ({k: v[i] for k, v in flat.items()} for i in range(count))
    rows = [_rightmost_one_point(model.with_params(**point)) for point in points]
    return {key: np.concatenate([r[key] for r in rows]).reshape(shape) for key in ("max_real", "omega")}


def _ensemble_jacobian(model: Model, eps: float = 1e-7) -> np.ndarray:
    """Return the Jacobian of ``rhs`` at straight rolling for every ensemble member, shape E + (n, n)."""
    n = model.state_size
    x0 = np.zeros(model.ensemble_shape + (n,))
    cols = []
    for j in range(n):
        h = np.zeros(n)
        h[j] = eps
        cols.append((model.rhs(x0 + h) - model.rhs(x0 - h)) / (2 * eps))
    return np.stack(cols, axis=-1)


def characteristic_value(model: Model, lam: np.ndarray) -> np.ndarray:
    """Return D(lambda) of straight rolling for each ensemble member (``lam`` of the ensemble's shape).

    Parameters
    ----------
    model : Model
        Model (one point or an ensemble).
    lam : numpy.ndarray
        Complex argument(s) [1/s], broadcastable to the ensemble shape.

    Returns
    -------
    numpy.ndarray
        The model's characteristic function, characteristic polynomial, or det(lambda I - J).
    """
    lam = np.asarray(lam, dtype=complex)
    if hasattr(model, "characteristic_function"):
        return model.characteristic_function(lam)
    if hasattr(model, "characteristic_polynomial"):
        coeffs = np.asarray(model.characteristic_polynomial())
        value = np.zeros(np.broadcast_shapes(coeffs.shape[:-1], lam.shape), dtype=complex)
        for k in range(coeffs.shape[-1]):
            value = value * lam + coeffs[..., k]
        return value
    if model.kernel is not None:
        jac = _ensemble_jacobian(model)
        n = jac.shape[-1]
        return np.linalg.det(lam[..., None, None] * np.eye(n) - jac)
    raise ParameterError(f"model {model.name} has no characteristic function to trace boundaries with")


@dataclass
class Boundary:
    """One traced piece of the linear stability boundary: points on it with frequency and criticality."""

    x: np.ndarray  # values of the x parameter
    y: np.ndarray  # values of the y parameter
    omega: np.ndarray  # frequency of the crossing roots [rad/s]; 0 for a real root
    criticality_value: np.ndarray  # l1 or delta (NaN where unknown)
    criticality: list[str]  # "subcritical", "supercritical", "neutral" or "unknown", per point
    method: str = ""

    @property
    def frequency_hz(self) -> np.ndarray:
        """Frequency of the crossing roots [Hz]."""
        return self.omega / (2 * np.pi)


@dataclass
class StabilityChart:
    """Rightmost root on a grid of two parameters and the traced boundaries."""

    model: str
    parameter_set: str | None
    fixed: dict[str, float]
    options: dict[str, str]
    x_axis: GridAxis
    y_axis: GridAxis
    max_real: np.ndarray  # (ny, nx) [1/s]
    omega: np.ndarray  # (ny, nx) [rad/s]
    boundaries: list[Boundary] = field(default_factory=list)
    notes: list[str] = field(default_factory=list)

    @property
    def x(self) -> np.ndarray:
        """Grid values of the x parameter."""
        return self.x_axis.values

    @property
    def y(self) -> np.ndarray:
        """Grid values of the y parameter."""
        return self.y_axis.values

    @property
    def stable(self) -> np.ndarray:
        """True where straight rolling is linearly stable (every root in the open left half-plane)."""
        return self.max_real < 0


def compute_chart(
    model_name: str,
    x_axis: GridAxis,
    y_axis: GridAxis,
    parameter_set: str | None = None,
    fixed: dict[str, float] | None = None,
    options: dict[str, str] | None = None,
    workers: int = 1,
    quiet: bool = False,
    checkpoint_dir=None,
    trace: bool = True,
) -> StabilityChart:
    """Compute the stability chart of ``model_name`` over ``x_axis`` x ``y_axis``.

    Parameters
    ----------
    model_name, parameter_set, fixed, options
        The model as for :func:`~shimmy_ros.models.create_model`; ``fixed`` overrides set values.
    x_axis, y_axis : GridAxis
        The two parameters and their grids (any model parameters, SI units).
    workers : int
        Processes for the grid (chunks of parameter points).
    quiet : bool
        No progress bar.
    checkpoint_dir : path, optional
        Where finished chunks are kept so an interrupted chart resumes.
    trace : bool
        Trace the boundaries to full precision (else only the grid).

    Returns
    -------
    StabilityChart
    """
    fixed = dict(fixed or {})
    options = dict(options or {})
    spec = SweepSpec(model_name, parameter_set, fixed, options, (y_axis, x_axis))
    spec.check()
    cls = model_class(model_name)
    fn = rightmost_root if cls.roots_take_ensembles else _rightmost_one_point
    grid = run_sweep(
        spec,
        fn,
        "rightmost_root/1",
        chunk_points=400 if cls.roots_take_ensembles else 1,
        workers=workers,
        checkpoint_dir=checkpoint_dir,
        quiet=quiet,
    )
    chart = StabilityChart(
        model_name, parameter_set, fixed, options, x_axis, y_axis, grid["max_real"], grid["omega"]
    )
    if trace and x_axis.n > 1 and y_axis.n > 1:
        chart.boundaries, chart.notes = trace_boundaries(chart)
    return chart


def _model_at(chart: StabilityChart, xs: np.ndarray, ys: np.ndarray) -> Model:
    values = {**chart.fixed, chart.x_axis.name: xs, chart.y_axis.name: ys}
    return create_model(chart.model, chart.parameter_set, values, chart.options)


def _edge_seeds(chart: StabilityChart, line: np.ndarray):
    """Return, per contour vertex, (moving axis 0=x/1=y, fixed value, bracket lo, hi, guess, omega guess)."""
    x, y = chart.x, chart.y
    dx, dy = (x[-1] - x[0]) / (x.size - 1), (y[-1] - y[0]) / (y.size - 1)
    out = []
    for vx, vy in line:
        ix, iy = int(np.argmin(np.abs(x - vx))), int(np.argmin(np.abs(y - vy)))
        if abs(x[ix] - vx) / dx <= abs(y[iy] - vy) / dy:  # on a vertical edge: x fixed, y moves
            j = int(np.clip(np.searchsorted(y, vy) - 1, 0, y.size - 2))
            om = 0.5 * (chart.omega[j, ix] + chart.omega[j + 1, ix])
            out.append((1, x[ix], y[j], y[j + 1], vy, om))
        else:
            i = int(np.clip(np.searchsorted(x, vx) - 1, 0, x.size - 2))
            om = 0.5 * (chart.omega[iy, i] + chart.omega[iy, i + 1])
            out.append((0, y[iy], x[i], x[i + 1], vx, om))
    return out


def _refine(chart: StabilityChart, seeds) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Newton on D(i omega) = 0 along each seed's grid edge; return x, y, omega, converged (all seeds)."""
    axis = np.array([s[0] for s in seeds])
    fixed_v = np.array([s[1] for s in seeds])
    lo = np.array([s[2] for s in seeds])
    hi = np.array([s[3] for s in seeds])
    t = np.array([s[4] for s in seeds], dtype=float)
    om = np.array([s[5] for s in seeds], dtype=float)
    span = hi - lo
    real = om < 1e-6 * np.maximum(1.0, np.nanmax(chart.omega))  # a real root crosses: D(0) = 0
    om[real] = 0.0

    # Newton stays within a cell of its edge and within each parameter's allowed range.
    cls = model_class(chart.model)
    floor, ceiling = lo - span, hi + span
    for k, name in enumerate((chart.x_axis.name, chart.y_axis.name)):
        spec = cls.parameter(name)
        low = spec.low + (1e-12 * max(1.0, abs(spec.low)) if spec.low_open else 0.0)
        high = spec.high - (1e-12 * max(1.0, abs(spec.high)) if spec.high_open else 0.0)
        floor = np.where(axis == k, np.maximum(floor, low), floor)
        ceiling = np.where(axis == k, np.minimum(ceiling, high), ceiling)

    def d_at(sel, tt, ww):
        # The point, the point moved along its edge, and at a shifted frequency: one ensemble.
        xs = np.where(axis[sel] == 0, tt, fixed_v[sel])
        ys = np.where(axis[sel] == 1, tt, fixed_v[sel])
        return characteristic_value(_model_at(chart, xs, ys), 1j * ww)

    converged = np.zeros(t.size, dtype=bool)
    for _ in range(_NEWTON_ITERATIONS):
        sel = np.flatnonzero(~converged)  # converged points stay where they are
        ht = 1e-7 * span[sel]
        hw = 1e-7 * np.maximum(om[sel], 1.0)
        three = d_at(np.tile(sel, 3), np.concatenate([t[sel], t[sel] + ht, t[sel]]),
                     np.concatenate([om[sel], om[sel], om[sel] + hw]))  # fmt: skip
        d0, d_t, d_w = np.split(three, 3)
        dt, dw = (d_t - d0) / ht, (d_w - d0) / hw
        real_s = real[sel]
        # Solve [Re dt Re dw; Im dt Im dw] [dT dW] = -[Re d0; Im d0]; for a real crossing only t moves.
        det = dt.real * dw.imag - dw.real * dt.imag
        with np.errstate(divide="ignore", invalid="ignore"):
            step_t = np.where(real_s, -d0.real / dt.real, (-d0.real * dw.imag + dw.real * d0.imag) / det)
            step_w = np.where(real_s, 0.0, (-dt.real * d0.imag + dt.imag * d0.real) / det)
        step_t = np.where(np.isfinite(step_t), step_t, 0.0)
        step_w = np.where(np.isfinite(step_w), step_w, 0.0)
        # Damp steps that would leave the neighbourhood of the edge.
        scale = np.minimum(1.0, 0.5 * span[sel] / np.maximum(np.abs(step_t), 1e-300))
        t[sel] = np.clip(t[sel] + scale * step_t, floor[sel], ceiling[sel])
        om[sel] = om[sel] + scale * step_w
        converged[sel] = (np.abs(step_t) <= _NEWTON_TOL * np.maximum(np.abs(t[sel]), span[sel])) & (
            np.abs(step_w) <= _NEWTON_TOL * np.maximum(np.abs(om[sel]), 1.0)
        )
        if np.all(converged):
            break
    inside = (t >= lo - span) & (t <= hi + span) & (om >= 0)
    xs = np.where(axis == 0, t, fixed_v)
    ys = np.where(axis == 1, t, fixed_v)
    return xs, ys, om, converged & inside


def _finer_seeds(chart: StabilityChart, seeds) -> list:
    """Return each seed cut down to the sub-step of its edge where the rightmost real part changes sign.

    The edge is sampled at ``_RETRY_SUBSTEPS`` steps; of the sign changes the one nearest the seed's
    guess becomes the new edge, its guess interpolated there and its frequency that of the sample
    nearest the crossing. A seed with no sign change on its edge (NaN samples) comes back as None.
    """
    frac = np.linspace(0.0, 1.0, _RETRY_SUBSTEPS + 1)
    axis = np.array([s[0] for s in seeds])[:, None]
    fixed_v = np.array([s[1] for s in seeds], dtype=float)[:, None]
    ts = np.array([s[2] + frac * (s[3] - s[2]) for s in seeds])
    xs = np.where(axis == 0, ts, fixed_v)
    ys = np.where(axis == 1, ts, fixed_v)
    probe = _model_at(chart, xs[:1, 0], ys[:1, 0])
    root = rightmost_at(probe, **{chart.x_axis.name: xs.ravel(), chart.y_axis.name: ys.ravel()})
    re, om = root["max_real"].reshape(ts.shape), root["omega"].reshape(ts.shape)
    out = []
    for k, seed in enumerate(seeds):
        change = np.flatnonzero(
            np.isfinite(re[k, :-1]) & np.isfinite(re[k, 1:]) & ((re[k, :-1] < 0) != (re[k, 1:] < 0))
        )
        if change.size == 0:
            out.append(None)
            continue
        j = int(change[np.argmin(np.abs(0.5 * (ts[k, change] + ts[k, change + 1]) - seed[4]))])
        r0, r1 = re[k, j], re[k, j + 1]
        guess = ts[k, j] + (ts[k, j + 1] - ts[k, j]) * r0 / (r0 - r1)
        # The frequency of a cell's corners can belong to different roots (a real and a complex one);
        # the sample nearest the crossing is on the crossing root.
        w = om[k, j] if abs(r0) <= abs(r1) else om[k, j + 1]
        out.append((seed[0], seed[1], ts[k, j], ts[k, j + 1], guess, w))
    return out


def _retrace(chart: StabilityChart, seeds, xs, ys, om, ok) -> int:
    """Trace the seeds that did not converge again on finer steps of their edges (arrays updated in place).

    Newton starts from the zero of the rightmost real part interpolated linearly across a grid cell,
    at the mean frequency of the cell's corners. On a coarse grid the real part is far from linear
    across the cell, or the corners carry different roots (a real one at one end, the complex pair at
    the other), and Newton from there leaves the cell (rigid_caster with lateral damping 0.3 on
    50 x 50: every point above 6.6 m/s, where the boundary is supercritical). Returns how many
    converged on a finer step.
    """
    current = list(seeds)
    recovered = 0
    for _ in range(_RETRY_LEVELS):
        bad = np.flatnonzero(~ok)
        if bad.size == 0:
            break
        finer = _finer_seeds(chart, [current[i] for i in bad])
        usable = [(i, s) for i, s in zip(bad, finer, strict=True) if s is not None]
        if not usable:
            break
        idx = np.array([i for i, _ in usable])
        for i, s in usable:
            current[i] = s
        rx, ry, rom, rok = _refine(chart, [s for _, s in usable])
        xs[idx], ys[idx], om[idx], ok[idx] = rx, ry, rom, rok
        recovered += int(np.sum(rok))
    return recovered


def _dropped_note(chart: StabilityChart, seeds, ok: np.ndarray) -> str:
    """Return the note on the boundary points that could not be traced: how many and where (their edges)."""
    bad = [seeds[i] for i in np.flatnonzero(~ok)]
    cls = model_class(chart.model)
    parts = []
    for k, axis in enumerate((chart.x_axis, chart.y_axis)):
        values = [v for s in bad for v in ((s[2], s[3]) if s[0] == k else (s[1],))]
        unit = cls.parameter(axis.name).unit
        parts.append(f"{axis.name} in [{min(values):.4g}, {max(values):.4g}] {unit}".rstrip())
    finest = _RETRY_SUBSTEPS**_RETRY_LEVELS
    return (
        f"{len(bad)} boundary points did not converge, also traced again on steps down to 1/{finest} of "
        f"a grid cell, and were dropped: {', '.join(parts)}"
    )


def trace_boundaries(chart: StabilityChart) -> tuple[list[Boundary], list[str]]:
    """Return the boundaries of ``chart`` traced onto D(i omega) = 0, and notes on what could not be.

    Numerical warnings while tracing become counted notes (:class:`CountedWarnings`).
    """
    notes: list[str] = []
    with CountedWarnings("the boundary tracing (Newton on D(i omega) = 0, criticality)") as caught:
        boundaries = _trace(chart, notes)
    return boundaries, notes + caught.notes()


def _trace(chart: StabilityChart, notes: list[str]) -> list[Boundary]:
    from contourpy import LineType, contour_generator

    z = np.where(np.isfinite(chart.max_real), chart.max_real, np.nan)
    gen = contour_generator(x=chart.x, y=chart.y, z=z, line_type=LineType.Separate)
    lines = [line for line in gen.lines(0.0) if len(line) >= 2]
    probe = _model_at(chart, np.array(chart.x[:1]), np.array(chart.y[:1]))
    try:
        characteristic_value(probe, np.array([1j]))
        exact = True
    except ParameterError as exc:
        exact = False
        notes.append(f"boundaries at grid resolution only: {exc}")
    seeds_per_line = [_edge_seeds(chart, line) for line in lines]
    if exact and lines:  # every vertex of every line in one Newton iteration (one ensemble)
        every = [seed for seeds in seeds_per_line for seed in seeds]
        all_x, all_y, all_om, all_ok = _refine(chart, every)
        first_failed = int(np.sum(~all_ok))
        recovered = _retrace(chart, every, all_x, all_y, all_om, all_ok) if first_failed else 0
        if recovered:
            notes.append(
                f"{recovered} of {first_failed} boundary points that did not converge from the grid cell "
                "converged when traced again on a finer step"
            )
        if not np.all(all_ok):
            notes.append(_dropped_note(chart, every, all_ok))
        ends = np.cumsum([0] + [len(seeds) for seeds in seeds_per_line])
    boundaries = []
    for k, (line, seeds) in enumerate(zip(lines, seeds_per_line, strict=True)):
        if exact:
            part = slice(ends[k], ends[k + 1])
            ok = all_ok[part]
            xs, ys, om = all_x[part][ok], all_y[part][ok], all_om[part][ok]
        else:
            xs, ys = line[:, 0], line[:, 1]
            om = np.array([s[5] for s in seeds])
        if xs.size == 0:
            continue
        values, kinds, method = [], [], ""
        for xv, yv, w in zip(xs, ys, om, strict=True):
            result = criticality(_model_at(chart, np.array(xv), np.array(yv)), float(w))
            values.append(result["value"])
            kinds.append(result["kind"])
            method = result["method"]
        boundaries.append(Boundary(xs, ys, om, np.array(values), kinds, method))
    return boundaries
