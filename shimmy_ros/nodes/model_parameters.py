"""A model's parameters as ``params.<name>`` node parameters: declared from its set, validated by the model.

The sim declares them for the model it steps; the monitor and the damper for the model they are given
(``model``, ``parameter_set``: a vehicle without a sim), where they are the map's operating point.
Each is declared with the set's value as default and the model's range in its descriptor, so it takes
what the command line, a params file or ``parameter_overrides`` gave. rclpy drops an override of an
undeclared name without a word, so a misspelt ``params.*`` is refused here, naming it and the likely
intended name; a value the model refuses is refused with the model's reason.
"""

from __future__ import annotations

import math

from rcl_interfaces.msg import FloatingPointRange, SetParametersResult

from shimmy_ros.errors import did_you_mean
from shimmy_ros.models import ParameterError, create_model
from shimmy_ros.nodes.runner import NodeConfigError

PREFIX = "params."


class ModelParameters:
    """The ``params.*`` of one node: declared for a (model, set, options) choice, read into a model."""

    def __init__(self, node):
        """Serve ``node`` (a node of the package: its ``declare`` names the parameter in a refusal)."""
        self.node = node
        self.given: dict[str, float] = {}  # [SI] the values given at start-up, not the set's defaults
        self.model = None  # the given model at its current params.* (monitor and damper), once configured
        self._declared_for: str | None = None  # repr of the (model, set, options) declared

    def from_set(self, model: str, parameter_set: str, options: dict[str, str]):
        """Return the model at its set's values (NodeConfigError for an unknown model, set or option)."""
        try:
            return create_model(model, parameter_set or None, None, options)
        except ParameterError as exc:
            raise NodeConfigError(str(exc)) from exc

    def declare(self, model: str, parameter_set: str, options: dict[str, str]):
        """Declare ``params.<name>`` of the model (again when the choice changed); return the set's model.

        The parameters of another model or set are undeclared first, so the defaults are always the
        set's. An override outside a parameter's range is refused here (NodeConfigError naming it).
        """
        from_set = self.from_set(model, parameter_set, options)
        choice = repr((model, parameter_set, options))
        if self._declared_for == choice:
            return from_set
        node = self.node
        for name in [n for n in node._parameters if n.startswith(PREFIX)]:
            node.undeclare_parameter(name)
        self._declared_for = None
        for spec in from_set.parameters:
            extra = {}
            if math.isfinite(spec.low) and math.isfinite(spec.high):
                extra["floating_point_range"] = [FloatingPointRange(from_value=spec.low, to_value=spec.high)]
            description = f"{spec.description} [{spec.unit}], allowed {spec.range_text()}"
            node.declare(f"{PREFIX}{spec.name}", float(from_set.p[spec.name]), description, **extra)
        self._declared_for = choice
        return from_set

    def build(self, model: str, parameter_set: str, options: dict[str, str]):
        """Return the model at its ``params.*`` values; a misspelt or refused one raises NodeConfigError.

        :attr:`given` keeps the values that differ from the set's or were given explicitly.
        """
        from_set = self.declare(model, parameter_set, options)
        node = self.node
        overrides = node._parameter_overrides
        known = {f"{PREFIX}{spec.name}" for spec in from_set.parameters}
        unknown = sorted(n for n in overrides if n.startswith(PREFIX) and n not in known)
        if unknown:
            named = ", ".join(f"{n}{did_you_mean(n, known)}" for n in unknown)
            raise NodeConfigError(
                f"{model} has no parameter {named}; its parameters: " + ", ".join(sorted(known))
            )
        self.given = {}
        for spec in from_set.parameters:
            value = node.value(f"{PREFIX}{spec.name}")
            if value != float(from_set.p[spec.name]) or f"{PREFIX}{spec.name}" in overrides:
                self.given[spec.name] = value
        if not self.given:
            return from_set
        try:
            return create_model(model, parameter_set or None, self.given, options)
        except ParameterError as exc:
            raise NodeConfigError(f"start-up model parameter refused: {exc}") from exc

    # -- the monitor and the damper: params.* of the model they are given ------------------------

    def declare_given_model(self) -> None:
        """Declare the ``params.*`` of the node's ``model`` and ``parameter_set``, if a model is given.

        So they can be set before configure; a model that cannot be built waits for the configure.
        """
        if self.node.value("model"):
            try:
                self.declare(self.node.value("model"), self.node.value("parameter_set"), {})
            except NodeConfigError:
                pass

    def given_model_values(self, model: str, parameter_set: str, sim_node: str) -> dict[str, float]:
        """Return the ``params.*`` values given for ``model`` [SI], validated by the model (configure).

        Without a model the node follows the sim ``sim_node``, whose ``params.*`` are the operating
        point: any given here are refused (NodeConfigError naming them and where to set them).
        """
        self.model = None
        if model:
            self.model = self.build(model, parameter_set, {})
            return dict(self.given)
        node = self.node
        for name in [n for n in node._parameters if n.startswith(PREFIX)]:
            node.undeclare_parameter(name)  # declared for a model given before: not taken now
        self._declared_for, self.given = None, {}
        names = sorted(n for n in node._parameter_overrides if n.startswith(PREFIX))
        node.refuse_unknown_overrides(
            names,
            f"model is empty, so the map follows the sim {node.resolve_topic_name(sim_node)} and its "
            "params.*: set them on the sim, or give model and parameter_set (no sim) to take them here",
        )
        return {}

    def on_set(self, params, follower) -> SetParametersResult:
        """Validate ``params.*`` set at run time by the model and hand them to ``follower`` (None: later).

        Unconfigured (``follower`` None) the configure validates them; other names pass.
        """
        changes = {p.name[len(PREFIX) :]: p.value for p in params if p.name.startswith(PREFIX)}
        if not changes or not follower or self.model is None:
            return SetParametersResult(successful=True)
        try:
            self.model = self.model.with_params(**changes)
        except (ParameterError, TypeError, ValueError) as exc:
            return SetParametersResult(successful=False, reason=str(exc))
        follower.own |= set(changes)  # the node's own now: a sim's value does not replace it
        follower.set_parameters({k: float(v) for k, v in changes.items()})
        return SetParametersResult(successful=True)
