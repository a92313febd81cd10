"""Calibration of the wheelset rumbling model to the paper's two vertical roots (ice_rumbling, Figs 7, 8).

The paper gives no masses, Hertz or track values: :func:`calibrate_to_paper` solves the four
values :data:`CALIBRATED` so that the two lowest roots equal lambda_4 and lambda_5 exactly.
"""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np

from shimmy_ros.models.base import ParameterError
from shimmy_ros.models.wheelset_rumbling.model import WheelsetRumbling

# Paper's eigenvalues of the two mainly vertical modes on the stiff track (Figs 7, 8) [1/s].
PAPER_LAMBDA_IN_PHASE = complex(-44.7, 630.5)
PAPER_LAMBDA_ANTI_PHASE = complex(-62.8, 719.0)


CALIBRATED = (
    "track_foundation_stiffness",
    "track_foundation_damping",
    "wheelset_stiffness",
    "wheelset_relaxation_time",
)


def calibrate_to_paper(
    fixed: Mapping[str, float] | None = None,
    target_in_phase: complex = PAPER_LAMBDA_IN_PHASE,
    target_anti_phase: complex = PAPER_LAMBDA_ANTI_PHASE,
) -> dict[str, float]:
    """Solve k_rw, b_rw, k_w and eta so that the two vertical roots equal the targets [1/s].

    ``fixed`` overrides the physical parameters (defaults otherwise); values it gives for the four
    calibrated names are the starting guess. Returns the four calibrated values; raises ParameterError
    if the targets are not reached.
    """
    from scipy.optimize import least_squares

    base = WheelsetRumbling.defaults()
    base.update(fixed or {})
    scale = np.array([abs(target_in_phase.real), abs(target_in_phase.imag)] * 2)

    def unpack(y: np.ndarray) -> dict[str, float]:
        return {name: float(value) for name, value in zip(CALIBRATED, np.exp(y), strict=True)}

    def residual(y: np.ndarray) -> np.ndarray:
        model = WheelsetRumbling({**base, **unpack(y)})
        lin, lan = model.vertical_mode_roots()
        d = np.array([lin.real, lin.imag, lan.real, lan.imag]) - np.array(
            [target_in_phase.real, target_in_phase.imag, target_anti_phase.real, target_anti_phase.imag]
        )
        return d / scale

    start = np.log([base[name] for name in CALIBRATED])
    sol = least_squares(residual, start, xtol=1e-14, ftol=1e-14, gtol=1e-14)
    if np.max(np.abs(sol.fun)) > 1e-8:
        raise ParameterError(
            f"calibration did not reach the target roots (residual {np.max(np.abs(sol.fun)):.2e})"
        )
    return unpack(sol.x)
