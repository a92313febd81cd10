"""Fit model parameters to measured kick responses: the characteristic root that matches each mode.

At each response's towing speed the model's characteristic roots of straight rolling
(:meth:`~shimmy_ros.models.base.Model.characteristic_roots`) hold one root per mode; the one nearest
the measured (sigma, omega) must equal it. The named parameters are found by weighted least squares
(:func:`scipy.optimize.least_squares`, trust-region reflective within the model's parameter ranges)
on the residuals ``(Re root - sigma) / std(sigma)`` and ``(Im root - omega) / std(omega)``. A response
that settled on a cycle adds ``(model amplitude - measured) / std`` and the same for the frequency, of
the model's stable cycle at its speed (issue 26 item 1; :mod:`~shimmy_ros.identify.fit_cycles`, by
shooting on the model's stepping, warm-started between evaluations); their Jacobian by the same
finite differences. The cycles see what the roots cannot: a parameter of the nonlinear terms only
(the trolley's wheel spin inertia, takacs2005thesis eq. (127)) is singular from roots alone.

Intervals: ``cov = inv(J^T J)`` of the weighted residuals' Jacobian J at the solution. When the
reduced chi-square exceeds 1 (the scatter is larger than the measurements' std devs say) ``cov`` is
scaled by it and the 95 % interval takes Student's t of the residual degrees of freedom; otherwise
the std devs are taken as known and the normal 1.96. Two parameters with |correlation| > 0.99, or a
``J^T J`` near singular, are not separately identifiable from the data; a reduced chi-square above
10 says the data are not this model's (or their std devs far too small).
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field

import numpy as np
from scipy.optimize import least_squares
from scipy.stats import norm
from scipy.stats import t as student_t

from shimmy_ros.errors import ParameterError, ShimmyError
from shimmy_ros.identify.fit_cycles import CycleResiduals
from shimmy_ros.models import create_model, model_class

__all__ = [
    "FittedParameter",
    "Identification",
    "ModePoint",
    "identify",
    "mode_point",
    "POOR_FIT_CHI2",
    "CORRELATION_LIMIT",
]

POOR_FIT_CHI2 = 10.0  # reduced chi-square above which the model does not explain the data
CORRELATION_LIMIT = 0.99  # |correlation| above which two parameters are not separately identifiable
_CONDITION_LIMIT = 1e12  # of the correlation-scaled J^T J: near singular


@dataclass(frozen=True)
class ModePoint:
    """One measured mode at its towing speed: sigma [1/s], omega [rad/s] and their std devs."""

    speed_m_s: float
    sigma_1_s: float
    sigma_std_1_s: float
    omega_rad_s: float
    omega_std_rad_s: float
    label: str = ""
    # the cycle the response settled on (NaN: none): half peak-to-peak [rad], frequency [Hz], std devs
    cycle_amplitude_rad: float = math.nan
    cycle_amplitude_std_rad: float = math.nan
    cycle_frequency_hz: float = math.nan
    cycle_frequency_std_hz: float = math.nan

    @property
    def has_mode(self) -> bool:
        """Return True when the response's linear mode was measured (not only its cycle)."""
        return math.isfinite(self.sigma_1_s) and math.isfinite(self.omega_rad_s)

    @property
    def has_cycle(self) -> bool:
        """Return True when the response settled on a measured cycle."""
        return bool(self.cycle_amplitude_std_rad > 0 and self.cycle_frequency_std_hz > 0)


def mode_point(measurement, speed_m_s: float, label: str = "") -> ModePoint:
    """Return the :class:`ModePoint` of a measurement (:class:`~shimmy_ros.identify.measure.ModeMeasurement`).

    Its cycle, where the response settled on one, comes along; a response that sat on its cycle from
    the start has no mode (NaN sigma and omega) and fits its cycle only.
    """
    cycle = measurement.cycle
    return ModePoint(
        speed_m_s,
        measurement.sigma_1_s,
        measurement.sigma_std_1_s,
        measurement.omega_rad_s,
        measurement.omega_std_rad_s,
        label,
        *(
            (cycle.amplitude_rad, cycle.amplitude_std_rad, cycle.frequency_hz, cycle.frequency_std_hz)
            if cycle is not None
            else ()
        ),
    )


@dataclass(frozen=True)
class FittedParameter:
    """One fitted parameter: value, unit, std dev and 95 % interval (its SI unit)."""

    name: str
    unit: str
    value: float
    start: float
    std: float
    ci95: tuple[float, float]
    at_bound: bool = False

    def as_dict(self) -> dict:
        """Return a JSON-friendly description."""
        return {
            "value": self.value,
            "unit": self.unit,
            "start": self.start,
            "std": self.std,
            "ci95": list(self.ci95),
            "at_bound": self.at_bound,
        }


@dataclass
class Identification:
    """The fit's result: parameters, per-response residuals, correlations, verdicts."""

    model: str
    parameter_set: str | None
    fixed: dict[str, float]
    parameters: list[FittedParameter]
    points: list[ModePoint]
    roots: list[complex]  # the matched model root per point at the solution [1/s]
    residuals: np.ndarray  # (points, 2): normalised sigma and omega residuals (NaN: no mode measured)
    correlation: np.ndarray
    chi2_reduced: float
    dof: int
    intervals_scaled: bool
    poor_fit: bool
    notes: list[str] = field(default_factory=list)
    # (points, 2): normalised cycle amplitude and frequency residuals, NaN where no cycle was fitted
    cycle_residuals: np.ndarray | None = None
    model_cycles: list = field(default_factory=list)  # ModelCycle or None per point

    def values(self) -> dict[str, float]:
        """Return the fitted values by name."""
        return {p.name: p.value for p in self.parameters}

    def verdict(self) -> str:
        """Return the goodness-of-fit verdict as one line."""
        chi2 = self.chi2_reduced
        if not math.isfinite(chi2):
            return f"no goodness of fit: {self.dof} degrees of freedom (as many measurements as parameters)"
        if self.poor_fit:
            return (
                f"poor fit: reduced chi-square {chi2:.3g} > {POOR_FIT_CHI2:g}; the responses are not "
                f"{self.model}'s with these fixed parameters (or their std devs are far too small)"
            )
        return f"consistent: reduced chi-square {chi2:.3g} over {self.dof} degrees of freedom"

    def _row(self, i: int) -> dict:
        pt, root, res = self.points[i], self.roots[i], self.residuals[i]
        row = {
            "label": pt.label,
            "speed_m_s": pt.speed_m_s,
            "sigma_1_s": _json(pt.sigma_1_s),
            "omega_rad_s": _json(pt.omega_rad_s),
            "model_sigma_1_s": _json(root.real),
            "model_omega_rad_s": _json(root.imag),
            "residual_sigma": _json(res[0]),
            "residual_omega": _json(res[1]),
        }
        cycle = self.model_cycles[i] if i < len(self.model_cycles) else None
        if cycle is not None:
            cres = self.cycle_residuals[i]
            row |= {
                "cycle_amplitude_rad": pt.cycle_amplitude_rad,
                "cycle_frequency_hz": pt.cycle_frequency_hz,
                "model_cycle_amplitude_rad": _json(cycle.amplitude_rad),
                "model_cycle_frequency_hz": _json(cycle.frequency_hz),
                "model_cycle_source": cycle.source,
                "residual_cycle_amplitude": _json(cres[0]),
                "residual_cycle_frequency": _json(cres[1]),
            }
        return row

    def cycle_lines(self) -> list[str]:
        """Return one text line per response whose cycle was fitted: measured, model, residuals."""
        lines = []
        for i, pt in enumerate(self.points):
            cycle = self.model_cycles[i] if i < len(self.model_cycles) else None
            if cycle is None:
                continue
            res = self.cycle_residuals[i]
            lines.append(
                f"cycle {pt.label} at {pt.speed_m_s:g} m/s: {pt.cycle_amplitude_rad:.5g} rad, "
                f"{pt.cycle_frequency_hz:.6g} Hz measured; model {cycle.amplitude_rad:.5g} rad, "
                f"{cycle.frequency_hz:.6g} Hz ({cycle.source}); residuals {res[0]:+.2f} {res[1]:+.2f}"
            )
        return lines

    def as_dict(self) -> dict:
        """Return a JSON-friendly description."""
        names = [p.name for p in self.parameters]
        return {
            "model": self.model,
            "parameter_set": self.parameter_set,
            "fixed": dict(self.fixed),
            "parameters": {p.name: p.as_dict() for p in self.parameters},
            "responses": [self._row(i) for i in range(len(self.points))],
            "correlation": {
                a: {b: float(self.correlation[i, j]) for j, b in enumerate(names)}
                for i, a in enumerate(names)
            },
            "chi2_reduced": self.chi2_reduced if math.isfinite(self.chi2_reduced) else None,
            "dof": self.dof,
            "intervals_scaled": self.intervals_scaled,
            "poor_fit": self.poor_fit,
            "verdict": self.verdict(),
            "notes": list(self.notes),
        }


def _json(value: float) -> float | None:
    return float(value) if math.isfinite(value) else None


def _matched_roots(
    model: str,
    parameter_set: str | None,
    base: Mapping[str, float],
    names: Sequence[str],
    x: np.ndarray,
    points: Sequence[ModePoint],
) -> np.ndarray:
    """Return the model root nearest each point's (sigma, omega), at the point's speed [1/s]."""
    speeds = np.array([pt.speed_m_s for pt in points])
    params = dict(base) | {n: float(v) for n, v in zip(names, x, strict=True)}
    if model_class(model).roots_take_ensembles:
        roots = np.atleast_2d(
            create_model(model, parameter_set, params | {"towing_speed": speeds}).characteristic_roots()
        )
    else:
        roots = [
            create_model(model, parameter_set, params | {"towing_speed": float(v)}).characteristic_roots()
            for v in speeds
        ]
    out = np.empty(len(points), dtype=complex)
    for i, (pt, row) in enumerate(zip(points, roots, strict=True)):
        row = np.asarray(row)
        row = row[np.isfinite(row)]  # the delay models mark roots that do not exist NaN
        if not row.size:
            raise ShimmyError(
                f"{model} has no characteristic root at {pt.speed_m_s:g} m/s with these parameters"
            )
        upper = row[row.imag > 0]
        candidates = upper if upper.size else row
        out[i] = candidates[np.argmin(np.abs(candidates - complex(pt.sigma_1_s, pt.omega_rad_s)))]
    return out


def _bounds(model: str, names: Sequence[str], start: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Return the fit's bounds from the parameters' ranges (open ends nudged inside)."""
    lo, hi = [], []
    for name, x0 in zip(names, start, strict=True):
        spec = model_class(model).parameter(name)
        nudge = 1e-9 * max(abs(x0), 1e-3)
        lo.append(spec.low + nudge if spec.low_open and math.isfinite(spec.low) else spec.low)
        hi.append(spec.high - nudge if spec.high_open and math.isfinite(spec.high) else spec.high)
    return np.array(lo), np.array(hi)


def identify(
    model: str,
    parameter_set: str | None,
    overrides: Mapping[str, float] | None,
    responses: Sequence[ModePoint],
    fit_names: Sequence[str],
    *,
    use_cycles: bool = True,
) -> Identification:
    """Fit ``fit_names`` of ``model`` so its matched roots equal the measured modes (module docstring).

    The other parameters are the set's with ``overrides``; the fit starts from their values of the
    fitted names too. ``responses`` need a finite speed and positive std devs; those that settled on
    a cycle (:attr:`ModePoint.has_cycle`) also fit the model's stable cycle to it unless
    ``use_cycles`` is False, and one with only a cycle (no linear mode measured) fits only that.
    """
    names = list(dict.fromkeys(fit_names))
    if not names:
        raise ParameterError("name at least one parameter to fit")
    cls = model_class(model)
    for name in names:
        cls.parameter(name)  # an unknown name is a ParameterError naming the known ones
        if name == "towing_speed":
            raise ParameterError("towing_speed is each response's own, not a parameter to fit")
    points = [p for p in responses if math.isfinite(p.speed_m_s) and (p.has_mode or p.has_cycle)]
    if not points:
        raise ShimmyError("no usable response to fit")
    for p in points:
        if p.has_mode and not (p.sigma_std_1_s > 0 and p.omega_std_rad_s > 0):
            raise ParameterError(f"response {p.label or p.speed_m_s}: std devs must be > 0")
    base = create_model(model, parameter_set, overrides).params
    start = np.array([base[n] for n in names], dtype=float)
    lo, hi = _bounds(model, names, start)
    start = np.clip(start, lo, hi)
    modes = [p for p in points if p.has_mode]
    sigma = np.array([(p.sigma_1_s, p.omega_rad_s) for p in modes]).reshape(-1, 2)
    std = np.array([(p.sigma_std_1_s, p.omega_std_rad_s) for p in modes]).reshape(-1, 2)
    cycles = CycleResiduals(model, parameter_set, base, names, points) if use_cycles else None

    def residual(x: np.ndarray) -> np.ndarray:
        roots = _matched_roots(model, parameter_set, base, names, x, modes) if modes else np.empty(0, complex)
        out = ((np.column_stack((roots.real, roots.imag)) - sigma) / std).ravel()
        return out if cycles is None or not cycles.points else np.concatenate((out, cycles(x)))

    scale = np.where(np.abs(start) > 0, np.abs(start), 1.0)
    fit = least_squares(residual, start, bounds=(lo, hi), jac="3-point", x_scale=scale, method="trf")
    x = fit.x
    J = fit.jac
    m, p = J.shape
    dof = m - p
    chi2 = float(np.sum(fit.fun**2))
    chi2_red = chi2 / dof if dof > 0 else math.nan
    notes: list[str] = []
    jtj = J.T @ J
    d = np.sqrt(np.diag(jtj))
    singular = not np.all(d > 0)
    if not singular:
        scaled = jtj / np.outer(d, d)
        singular = np.linalg.cond(scaled) > _CONDITION_LIMIT
    cov = np.linalg.pinv(jtj)
    scaled_up = bool(math.isfinite(chi2_red) and chi2_red > 1.0)
    if scaled_up:
        cov = cov * chi2_red
        notes.append(
            f"intervals scaled by the reduced chi-square {chi2_red:.3g} (the responses scatter more than "
            "their std devs say) and taken with Student's t of the residual degrees of freedom"
        )
    quantile = float(student_t.ppf(0.975, dof)) if scaled_up else float(norm.ppf(0.975))
    stds = np.sqrt(np.maximum(np.diag(cov), 0.0))
    with np.errstate(invalid="ignore", divide="ignore"):
        corr = cov / np.outer(stds, stds)
    corr = np.where(np.isfinite(corr), corr, 0.0)
    np.fill_diagonal(corr, 1.0)
    if singular:
        notes.append(
            f"{', '.join(names)}: J^T J is near singular: these data do not determine them separately"
        )
    for i in range(p):
        for j in range(i + 1, p):
            if abs(corr[i, j]) > CORRELATION_LIMIT:
                notes.append(
                    f"{names[i]} and {names[j]} are not separately identifiable from these data "
                    f"(correlation {corr[i, j]:+.4f}): fix one (--set) or add responses at other speeds"
                )
    fitted = []
    for i, name in enumerate(names):
        spec = cls.parameter(name)
        at_bound = bool(np.isclose(x[i], lo[i], rtol=1e-6, atol=1e-12) or np.isclose(x[i], hi[i], rtol=1e-6))
        if at_bound:
            notes.append(f"{name} ended at its bound {x[i]:g} {spec.unit}: its interval is not reliable")
        fitted.append(
            FittedParameter(
                name,
                spec.unit,
                float(x[i]),
                float(start[i]),
                float(stds[i]),
                (float(x[i] - quantile * stds[i]), float(x[i] + quantile * stds[i])),
                at_bound,
            )
        )
    fixed = {k: float(v) for k, v in base.items() if k not in names}  # towing_speed: the set's
    poor = bool(math.isfinite(chi2_red) and chi2_red > POOR_FIT_CHI2)
    matched = iter(_matched_roots(model, parameter_set, base, names, x, modes) if modes else ())
    roots = [next(matched) if p.has_mode else complex(math.nan, math.nan) for p in points]
    mode_res = iter(fit.fun[: 2 * len(modes)].reshape(-1, 2))
    residuals = np.array([next(mode_res) if p.has_mode else (math.nan, math.nan) for p in points])
    cycle_res = np.full((len(points), 2), math.nan)
    model_cycles: list = [None] * len(points)
    if cycles is not None and cycles.points:
        final = cycles(x)  # at the solution, after the last finite difference
        for j, i in enumerate(cycles.indices):
            cycle_res[i] = final[2 * j : 2 * j + 2]
            model_cycles[i] = cycles.last[j]
        notes += cycles.notes()
    return Identification(
        model,
        parameter_set,
        fixed,
        fitted,
        points,
        roots,
        residuals.reshape(-1, 2),
        corr,
        chi2_red,
        dof,
        scaled_up,
        poor,
        notes,
        cycle_res,
        model_cycles,
    )
