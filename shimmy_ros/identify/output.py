"""The fitted parameter set as YAML in the config/models format, with the identification's provenance."""

from __future__ import annotations

from collections.abc import Sequence

import yaml

from shimmy_ros.identify.fit import Identification
from shimmy_ros.models import model_class

__all__ = ["fitted_values", "identification_source", "parameter_set_yaml"]


def identification_source(
    fit: Identification, bags: Sequence[tuple[str, str]] = (), command: str = ""
) -> dict:
    """Return the identification's provenance: the command, each bag's path and SHA-256, the fit.

    The fit: each fitted parameter's value, unit, std dev and 95 % interval, the number of responses,
    the reduced chi-square and the verdict (a parameter set's ``source``, a risk map's ``provenance``).
    """
    return {
        "identified": "shimmy identify: the matched characteristic roots fitted to kick responses",
        "fixed_parameters_from": fit.parameter_set or "the model's defaults",
        "command": command,
        "bags": [{"path": path, "sha256": sha} for path, sha in bags],
        "fit": {
            **{
                p.name: {"value": p.value, "unit": p.unit, "std": p.std, "ci95": [p.ci95[0], p.ci95[1]]}
                for p in fit.parameters
            },
            "responses": len(fit.points),
            "chi2_reduced": fit.chi2_reduced,
            "intervals_scaled": fit.intervals_scaled,
            "verdict": fit.verdict(),
        },
    }


def fitted_values(fit: Identification) -> dict[str, float]:
    """Return every parameter of the fitted set: the fixed ones and the fitted values [SI]."""
    return dict(fit.fixed) | fit.values()


def parameter_set_yaml(
    fit: Identification, name: str, *, bags: Sequence[tuple[str, str]] = (), command: str = ""
) -> str:
    """Return ``fit`` as a parameter set file named ``name`` (its file stem), every parameter of the model.

    ``bags``: (path, SHA-256) of each bag identified from; ``command``: the command line. ``source``
    holds them with the fit's values, intervals, reduced chi-square and verdict; each fitted
    parameter's line carries its interval as a comment, the others their unit.
    """
    fitted = {p.name: p for p in fit.parameters}
    source = identification_source(fit, bags, command)
    notes = (
        f"{', '.join(fitted)} identified from {len(fit.points)} kick responses at towing speeds "
        f"{', '.join(f'{pt.speed_m_s:.3g}' for pt in fit.points)} m/s (95 % intervals in the comments and "
        f"under source.fit); every other parameter is {fit.parameter_set or 'the default'}'s or was set "
        f"on the command line. {fit.verdict()}." + "".join(f" {note}." for note in fit.notes)
    )
    lines = [
        yaml.safe_dump({"name": name, "model": fit.model}, sort_keys=False).rstrip(),
        yaml.safe_dump({"source": source}, sort_keys=False, width=110).rstrip(),
        yaml.safe_dump({"notes": notes}, sort_keys=False, width=110).rstrip(),
        "parameters:",
    ]
    values = fitted_values(fit)
    specs = [spec for spec in model_class(fit.model).parameters if spec.name in values]
    width = max(len(spec.name) for spec in specs) + 2
    for spec in specs:
        if spec.name in fitted:
            p = fitted[spec.name]
            text = f"{p.value:.6g}"
            comment = f"{spec.unit}  fitted, 95 % interval [{p.ci95[0]:.6g}, {p.ci95[1]:.6g}]"
        else:
            text, comment = repr(float(values[spec.name])), spec.unit
        lines.append(f"  {(spec.name + ':').ljust(width)}{text.ljust(14)}# {comment}")
    return "\n".join(lines) + "\n"
