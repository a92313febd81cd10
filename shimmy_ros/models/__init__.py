"""Model library: one module per model, all on the interface of :mod:`shimmy_ros.models.base`.

Use :func:`create_model` to build a validated model from a parameter set and overrides.
"""

from __future__ import annotations

import importlib
from collections.abc import Mapping

from shimmy_ros.errors import ModelValidityError, ParameterError
from shimmy_ros.models.base import Model, Parameter, Signal
from shimmy_ros.models.parameter_sets import get_parameter_set, parameter_sets, parameters_for

# Model name -> "module:Class"; imported on first use so a CLI call loads only its model.
_MODEL_CLASSES = {
    "rigid_caster": "shimmy_ros.models.rigid_caster:RigidCaster",
    "creep_tyre": "shimmy_ros.models.creep_tyre:CreepTyre",
    "towed_wheel": "shimmy_ros.models.towed_wheel:TowedWheel",
    "delayed_tyre": "shimmy_ros.models.delayed_tyre:DelayedTyre",
    "brush_sliding": "shimmy_ros.models.brush_sliding:BrushSliding",
    "wheelset_rumbling": "shimmy_ros.models.wheelset_rumbling:WheelsetRumbling",
}


def model_names() -> list[str]:
    """Return the names of all models."""
    return sorted(_MODEL_CLASSES)


def model_class(name: str) -> type[Model]:
    """Return the class of model ``name``; unknown names raise ParameterError listing the known ones."""
    if name not in _MODEL_CLASSES:
        raise ParameterError(f"unknown model '{name}'; known models: {', '.join(model_names())}")
    module_name, class_name = _MODEL_CLASSES[name].split(":")
    return getattr(importlib.import_module(module_name), class_name)


def create_model(
    name: str,
    parameter_set: str | None = None,
    overrides: Mapping[str, object] | None = None,
    options: Mapping[str, str] | None = None,
) -> Model:
    """Build model ``name`` from its defaults, then ``parameter_set``, then ``overrides``.

    ``options`` select a model variant (see the model's ``options``, e.g. the towed wheel's
    ``contact_law``); a parameter set may carry options too, which ``options`` override.
    """
    cls = model_class(name)
    params: dict[str, object] = {}
    if parameter_set:
        pset = get_parameter_set(parameter_set, model=name)
        params.update(parameters_for(pset, {p.name for p in cls.parameters}))
        chosen = {**pset.options, **(options or {})}
    else:
        chosen = dict(options or {})
    params.update(overrides or {})
    for key, value in chosen.items():
        if key not in cls.options:
            known = ", ".join(cls.options) or "none"
            raise ParameterError(f"unknown option '{key}' for model '{name}'; known options: {known}")
        if value not in cls.options[key]:
            raise ParameterError(
                f"option '{key}' = '{value}' is not allowed; choose one of {', '.join(cls.options[key])}"
            )
    return cls(params, **chosen)


__all__ = [
    "Model",
    "ModelValidityError",
    "Parameter",
    "ParameterError",
    "Signal",
    "create_model",
    "get_parameter_set",
    "model_class",
    "model_names",
    "parameter_sets",
]
