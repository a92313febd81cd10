"""Named parameter sets from the papers, one YAML file each in config/models/.

File format::

    name: takacs2005_trolley          # must equal the file stem
    model: rigid_caster               # or a list: [delayed_tyre, brush_sliding]
    source: {paper: <seed file>, where: "eq (113)"}
    options: {contact_law: coulomb}    # optional: model variant keywords (see Model.options)
    notes: free text on derivations or garbled extraction
    parameters: {caster_length: 0.05, ...}   # SI units, names as the model declares
"""

from __future__ import annotations

from dataclasses import dataclass, field
from functools import cache
from pathlib import Path

import yaml

from shimmy_ros.config_paths import config_dir
from shimmy_ros.models.base import ParameterError


@dataclass(frozen=True)
class ParameterSet:
    """A parameter set: which model it is for, its values and where they come from."""

    name: str
    models: tuple[str, ...]
    parameters: dict
    source: dict = field(default_factory=dict)
    options: dict = field(default_factory=dict)
    notes: str = ""
    path: str = ""

    def as_dict(self) -> dict:
        """Return a JSON-friendly description."""
        return {
            "name": self.name,
            "models": list(self.models),
            "parameters": dict(self.parameters),
            "source": dict(self.source),
            "options": dict(self.options),
            "notes": self.notes,
        }


def _load(path: Path) -> ParameterSet:
    data = yaml.safe_load(path.read_text())
    for key in ("name", "model", "parameters", "source"):
        if key not in data:
            raise ParameterError(f"parameter set file {path} lacks the key '{key}'")
    if data["name"] != path.stem:
        raise ParameterError(f"parameter set file {path} names itself '{data['name']}'")
    params = {k: float(v) for k, v in (data["parameters"] or {}).items()}
    models = data["model"] if isinstance(data["model"], list) else [data["model"]]
    return ParameterSet(
        name=data["name"],
        models=tuple(models),
        parameters=params,
        source=dict(data["source"]),
        options={k: str(v) for k, v in (data.get("options") or {}).items()},
        notes=str(data.get("notes", "")).strip(),
        path=str(path),
    )


@cache
def _all_sets(directory: str) -> dict[str, ParameterSet]:
    return {p.stem: _load(p) for p in sorted(Path(directory).glob("*.yaml"))}


def parameter_sets(model: str | None = None) -> dict[str, ParameterSet]:
    """Return every parameter set in config/models/, optionally only those usable by ``model``."""
    sets = _all_sets(str(config_dir() / "models"))
    if model is None:
        return dict(sets)
    return {k: v for k, v in sets.items() if model in v.models}


def get_parameter_set(name: str, model: str | None = None) -> ParameterSet:
    """Return parameter set ``name``; with ``model`` given, check it belongs to that model."""
    sets = parameter_sets()
    if name not in sets:
        raise ParameterError(f"unknown parameter set '{name}'; known: {', '.join(sorted(sets)) or '(none)'}")
    pset = sets[name]
    if model is not None and model not in pset.models:
        raise ParameterError(
            f"parameter set '{name}' is for model(s) {', '.join(pset.models)}, not '{model}'"
        )
    return pset


def parameters_for(pset: ParameterSet, known: set[str]) -> dict[str, float]:
    """Return the values of ``pset`` that a model with parameter names ``known`` takes.

    A set shared by several models (a brush tyre with and without sliding) holds the union of
    their parameters and each model takes its own; a single-model set passes every value, so a
    misspelt name is rejected by the model.
    """
    if len(pset.models) == 1:
        return dict(pset.parameters)
    return {k: v for k, v in pset.parameters.items() if k in known}


def check_parameter_set(pset: ParameterSet, known_by_model: dict[str, set[str]]) -> None:
    """Raise ParameterError if ``pset`` holds a value that none of its models declares."""
    known = set().union(*(known_by_model[m] for m in pset.models))
    unused = sorted(set(pset.parameters) - known)
    if unused:
        raise ParameterError(
            f"parameter set '{pset.name}' holds {', '.join(unused)}, unknown to {', '.join(pset.models)}"
        )
