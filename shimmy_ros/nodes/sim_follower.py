"""Follow the sim's model, parameter set and ``params.*``: the map a monitor or damper node answers from.

A node that judges or schedules by the risk map needs the map of the model being simulated, at its
current parameters (a caster length set on the sim changes the map's operating point or makes the
map invalid). :class:`SimFollower` holds that :class:`~shimmy_ros.maps.lookup.MapLookup`: given a
model at start-up it uses it, at the parameter values the node was given (its own ``params.*``: a
vehicle without a sim); else it asks the sim node (GetParameters)
for ``model`` and ``parameter_set``, then once for the ``params.*`` of that model, and from then on
takes the sim's changes from ``/parameter_events``. A sim that does not answer (not there yet, or
gone) is asked again once its service is back. Given a model, a sim of that name, if one runs, still
gives its ``params.*`` (the speed among them), but for those the node was given itself: its own
values stay, and a sim's differing value is logged once as a warning.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable

from rcl_interfaces.msg import ParameterEvent, ParameterType
from rcl_interfaces.srv import GetParameters

from shimmy_ros.errors import ShimmyError
from shimmy_ros.maps.lookup import MapLookup
from shimmy_ros.models import create_model
from shimmy_ros.nodes.base import ShimmyNode

PARAM_PREFIX = "params."


class SimFollower:
    """The map lookup of the sim's model and parameters, for one node (see the module docstring).

    ``on_model(lookup)`` is called when the sim's model became known (``lookup``) or could not be
    used (None; :attr:`error` says why); ``on_parameters(changed)`` with every batch of the sim's
    ``params.*`` (name without the prefix -> value). ``enabled()`` False: nothing is asked or taken
    (a damper whose schedule is not the map's).
    """

    def __init__(
        self,
        node: ShimmyNode,
        sim_node: str,
        model: str = "",
        parameter_set: str = "",
        map_file: str = "",
        on_model: Callable[[MapLookup | None], None] | None = None,
        on_parameters: Callable[[dict[str, float]], None] | None = None,
        enabled: Callable[[], bool] = lambda: True,
        parameters: dict[str, float] | None = None,
    ):
        """Use ``model`` at once when given, at ``parameters`` (the node's own; others the set's).

        A bad model raises ShimmyError, ValueError or OSError.
        """
        self.node = node
        self.sim_fqn = node.resolve_topic_name(sim_node)
        self.map_file = map_file
        self.parameters: dict[str, float] = {}
        self.lookup: MapLookup | None = None
        self.error = ""  # why the sim's model could not be followed ("" while none was refused)
        self._on_model = on_model or (lambda lookup: None)
        self._on_parameters = on_parameters or (lambda changed: None)
        self._enabled = enabled
        self.own = set(parameters or {})  # names the node was given: a sim's values do not replace them
        self._warned: set[str] = set()
        if model:
            self.use_model(model, parameter_set, parameters)
        # the node's cleanup destroys both: a follower lives from configure to cleanup
        node.managed_subscription(ParameterEvent, "/parameter_events", self._on_parameter_event, 100)
        self._client = node.managed_client(GetParameters, f"{self.sim_fqn}/get_parameters")
        self._asked = False

    def use_model(self, model: str, parameter_set: str, parameters: dict[str, float] | None = None) -> None:
        """Take the model's parameter values and find its map (raises ShimmyError for a bad model)."""
        defaults = create_model(model, parameter_set or None)
        self.parameters = {n: float(v) for n, v in defaults.p.items()}
        self.parameters.update(parameters or {})
        self.lookup = MapLookup(model, parameter_set, self.parameters, self.map_file)

    def set_parameters(self, changed: dict[str, float]) -> None:
        """Take new values of the model's parameters (name without the prefix -> SI value)."""
        if changed and self.lookup is not None:
            self.parameters.update(changed)
            self.lookup.update_parameters(changed)
        if changed:
            self._on_parameters(changed)

    def take(self, named_values: Iterable) -> None:
        """Take (name, rcl_interfaces ParameterValue) pairs of the sim's parameters."""
        changed = {}
        for name, value in named_values:
            if name.startswith(PARAM_PREFIX) and value.type == ParameterType.PARAMETER_DOUBLE:
                changed[name[len(PARAM_PREFIX) :]] = value.double_value
        for name in self.own & set(changed):
            value = changed.pop(name)
            if value != self.parameters.get(name) and name not in self._warned:
                self._warned.add(name)
                self.node.get_logger().warning(
                    f"{self.sim_fqn} has {PARAM_PREFIX}{name} = {value:g}, this node "
                    f"{self.parameters.get(name):g}: keeping this node's (its own {PARAM_PREFIX}{name})"
                )
        self.set_parameters(changed)

    def _on_parameter_event(self, event: ParameterEvent) -> None:
        if event.node == self.sim_fqn and self._enabled():
            self.take((p.name, p.value) for p in [*event.new_parameters, *event.changed_parameters])

    def ask(self) -> None:
        """Ask the sim for its model and set (unless known), then once for its ``params.*``; call it often."""
        if not self._enabled() or self._asked or not self._client.service_is_ready():
            return
        self._asked = True
        if self.lookup is None:
            names = ["model", "parameter_set"]
        else:
            names = [PARAM_PREFIX + n for n in self.parameters]
        future = self._client.call_async(GetParameters.Request(names=names))
        future.add_done_callback(lambda f: self._answered(f, names))

    def _answered(self, future, names: list[str]) -> None:
        result = future.result() if future.exception() is None else None
        if result is None or len(result.values) != len(names):
            self._asked = False  # no answer (the sim went away): ask again once it is back
            return
        if self.lookup is not None:
            self.take(zip(names, result.values, strict=False))
            return
        model, parameter_set = (v.string_value for v in result.values)
        try:
            if not model:
                raise ShimmyError(f"{self.sim_fqn} names no model")
            self.use_model(model, parameter_set)
        except (ShimmyError, ValueError, OSError) as exc:
            shown = str(exc) if not model else f"the sim's model {model!r} / set {parameter_set!r}: {exc}"
            self.error = shown
            self._on_model(None)
            return
        self.error = ""
        self._asked = False  # next tick: its params.*
        self._on_model(self.lookup)

    @property
    def model_text(self) -> str:
        """Return 'model / set' of the followed model ('' before it is known)."""
        if self.lookup is None:
            return ""
        return f"{self.lookup.model} / {self.lookup.parameter_set}"
