"""What every node of the package shares: parameter declaration, refusal of unknown names, graph checks.

A node of this package declares its parameters through :meth:`ShimmyNode.declare`, so a value of the
wrong type given at start-up (``-p rate:=500`` for a double) ends the node with a reason instead of an
rclpy traceback; it refuses undeclared parameters naming them (rclpy's own message lists none), when
set at run time and when given at start-up (rclpy drops those without a word); and it
reports in its diagnostics when another node in the graph has its fully qualified name, because two
such nodes mix their topics, services and parameters without any error.

The sim, monitor, damper and recorder are managed (lifecycle) nodes, :class:`ShimmyNode`: they declare
every parameter in the constructor and build what can fail or is slow in ``configure``, publish only
while ``active``, and walk configure and activate themselves when ``autostart`` is true (the default),
so a plain ``ros2 run`` works as before and a lifecycle manager sets ``autostart:=false``.
"""

from __future__ import annotations

import traceback
from collections.abc import Callable

from rcl_interfaces.msg import ParameterDescriptor
from rclpy.exceptions import (
    InvalidParameterTypeException,
    InvalidParameterValueException,
    ParameterNotDeclaredException,
)
from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy
from rclpy.lifecycle import LifecycleNode, LifecycleState, TransitionCallbackReturn
from rclpy.node import Node
from rclpy.parameter import Parameter

from shimmy_ros.errors import ShimmyError, did_you_mean
from shimmy_ros.nodes.runner import ROS_PARAMETER_PREFIXES, NodeConfigError, shares_arguments

# What a failing configure reports as its reason; anything else is a bug and keeps its traceback.
CONFIG_ERRORS = (ShimmyError, InvalidParameterTypeException, InvalidParameterValueException)


class UndeclaredParameterError(ParameterNotDeclaredException):
    """A parameter the node does not have was set; the message names it and the node."""

    def __init__(self, node: Node, names: list[str]):
        Exception.__init__(
            self,
            f"{node.get_fully_qualified_name()} has no parameter {', '.join(repr(n) for n in names)}; "
            "it declares: " + ", ".join(sorted(node.list_parameters([], 0).names)),
        )


def fully_qualified(name: str, namespace: str) -> str:
    """Return ``/namespace/name`` as ROS spells it (no double slash in the root namespace)."""
    return f"{namespace.rstrip('/')}/{name}"


class _ShimmyParameters:
    """Parameter handling and graph warnings, shared by managed and unmanaged nodes (mixin on a Node)."""

    # Prefixes of parameters the node checks itself at configure (the sim's params.*: their names
    # depend on the model), left out of the start-up check of :meth:`refuse_unknown_overrides`.
    CHECKED_AT_CONFIGURE: tuple[str, ...] = ()

    def _init_shimmy(self) -> None:
        self.add_pre_set_parameters_callback(self._refuse_undeclared)
        self._logged_graph_warnings: set[str] = set()
        self.unknown_overrides: list[str] = []  # given at start-up, not taken (shared arguments only)
        # What each parameter was declared with, before any override: the value rclpy keeps is the
        # start-up one, and the documentation (parameter_docs) states the default.
        self.declared_defaults: dict[str, object] = {}

    def refuse_unknown_overrides(self, names: list[str] | None = None, reason: str = "") -> None:
        """Refuse start-up parameters the node does not take (NodeConfigError: one line, naming them).

        ``names`` None: every override neither declared, nor ROS's own, nor checked at configure.
        Where several nodes share the process's arguments (the in-process graph) the names are only
        recorded in :attr:`unknown_overrides`: the runner refuses those no node of the process takes.
        """
        if names is None:
            skipped = ROS_PARAMETER_PREFIXES + self.CHECKED_AT_CONFIGURE
            given = self._parameter_overrides
            names = sorted(n for n in given if not (self.has_parameter(n) or n.startswith(skipped)))
        if not names:
            return
        if shares_arguments(self.context):
            self.unknown_overrides += [n for n in names if n not in self.unknown_overrides]
            return
        declared = self.list_parameters([], 0).names
        named = ", ".join(f"'{n}'{did_you_mean(n, declared)}" for n in names)
        if reason:
            raise NodeConfigError(f"{self.get_fully_qualified_name()}: {named}: {reason}")
        close = any(did_you_mean(n, declared) for n in names)
        listed = "" if close else "; it takes: " + ", ".join(sorted(declared))
        raise NodeConfigError(f"{self.get_fully_qualified_name()} has no parameter {named}{listed}")

    def _refuse_undeclared(self, params: list[Parameter]) -> list[Parameter]:
        # Runs before rclpy's own check, whose exception lists no names (its generator is consumed).
        unknown = [p.name for p in params if not self.has_parameter(p.name)]
        if unknown:
            raise UndeclaredParameterError(self, unknown)
        return params

    def declare(self, name: str, default, description: str, **descriptor_fields):
        """Declare parameter ``name`` and return its start-up value (default, params file or ``-p``)."""
        descriptor = ParameterDescriptor(description=description, **descriptor_fields)
        try:
            value = self.declare_parameter(name, default, descriptor).value
        except InvalidParameterTypeException as exc:
            hint = " (write a double with a decimal point, e.g. 500.0)" if isinstance(default, float) else ""
            raise NodeConfigError(
                f"parameter '{name}' must be of type {type(default).__name__}{hint}: {exc}"
            ) from exc
        except InvalidParameterValueException as exc:  # outside the descriptor's range
            raise NodeConfigError(f"parameter '{name}' refused: {exc}") from exc
        self.declared_defaults[name] = default
        return value

    def undeclare_parameter(self, name: str) -> None:
        """Undeclare parameter ``name`` (a model's ``params.*`` when the model changes)."""
        super().undeclare_parameter(name)
        self.declared_defaults.pop(name, None)

    def value(self, name: str):
        """Return the current value of the declared parameter ``name``."""
        return self.get_parameter(name).value

    def graph_warnings(self) -> list[str]:
        """Return warnings about this node's place in the graph (another node with the same name).

        Each new warning is also logged once, so it shows on the console as well as on /diagnostics.
        """
        me = (self.get_name(), self.get_namespace())
        same = sum(1 for entry in self.get_node_names_and_namespaces() if entry == me)
        warnings = []
        if same > 1:
            warnings.append(
                f"{same} nodes are named '{me[0]}' in namespace '{me[1]}' "
                f"({fully_qualified(*me)}): their topics, services and parameters collide; "
                "give each its own name (-r __node:=NAME) or namespace (-r __ns:=/NS)"
            )
        warnings += self.extra_graph_warnings()
        for text in warnings:
            if text not in self._logged_graph_warnings:
                self.get_logger().warning(text)
                self._logged_graph_warnings.add(text)
        return warnings

    def extra_graph_warnings(self) -> list[str]:
        """Return node-specific graph warnings (subclass hook; the sim checks /clock)."""
        return []


class UnmanagedShimmyNode(_ShimmyParameters, Node):
    """rclpy Node with the package's parameter handling and graph warnings (the replay node)."""

    def __init__(self, node_name: str, **kwargs):
        super().__init__(node_name, **kwargs)
        self._init_shimmy()

    def start(self) -> None:
        """End the subclass's constructor: refuse start-up parameters it does not take."""
        try:
            self.refuse_unknown_overrides()
        except NodeConfigError:
            self.destroy_node()
            raise


class ShimmyNode(_ShimmyParameters, LifecycleNode):
    """Managed node with the package's parameter handling; subclasses fill the ``_configure`` etc. hooks.

    The subclass declares its parameters in its constructor and ends it with :meth:`start`. Its
    ``_configure`` builds everything from the parameters' current values, creating publishers,
    subscriptions, services and clients through :meth:`managed_publisher` and its siblings, so
    cleanup, shutdown and a failed configure release them all; ``_activate`` creates its timers with
    :meth:`activation_timer` (cancelled on deactivate). A configure that raises returns FAILURE: the
    node stays unconfigured, logs the reason and keeps it in :attr:`configure_error`.
    """

    def __init__(self, node_name: str, **kwargs):
        super().__init__(node_name, **kwargs)
        self._init_shimmy()
        self.configure_error: str | None = None
        self._configure_exception: BaseException | None = None
        self.active = False  # read per message: cheaper than asking the state machine
        self.configured = False
        self._owned: list[tuple[Callable, object]] = []  # (destroy, entity) made by _configure
        self._timers: list = []
        self.autostart = self.declare(
            "autostart",
            True,
            "configure and activate at start-up; false: stay unconfigured for a lifecycle manager",
        )

    def start(self) -> None:
        """End the constructor: with ``autostart`` walk configure and activate, raising a failed configure.

        A configure refused for a reason (ShimmyError, a parameter refused) raises NodeConfigError with
        it; any other exception is raised as it was (a bug keeps its traceback). The node is destroyed
        first.
        """
        try:
            self.refuse_unknown_overrides()
        except NodeConfigError:
            self.destroy_node()  # as for a failed configure: it must not stay in the graph
            raise
        if not self.autostart:
            self.get_logger().info("unconfigured, waiting for a lifecycle manager (autostart false)")
            return
        if self.trigger_configure() != TransitionCallbackReturn.SUCCESS:
            exc = self._configure_exception
            self.destroy_node()  # the caller never gets it: it must not stay in the graph
            if exc is None or isinstance(exc, CONFIG_ERRORS):
                raise NodeConfigError(self.configure_error or "configure failed") from exc
            raise exc
        if self.trigger_activate() != TransitionCallbackReturn.SUCCESS:
            raise NodeConfigError(f"{self.get_fully_qualified_name()}: activate failed")

    # ----------------------------------------------------------------- what the hooks create
    def managed_publisher(self, msg_type, topic: str, qos):
        """Create a lifecycle publisher (publishes only while active), destroyed on cleanup."""
        pub = self.create_lifecycle_publisher(msg_type, topic, qos)
        self._owned.append((self.destroy_lifecycle_publisher, pub))
        return pub

    def managed_subscription(self, msg_type, topic: str, callback, qos, **kwargs):
        """Create a subscription destroyed on cleanup."""
        sub = self.create_subscription(msg_type, topic, callback, qos, **kwargs)
        self._owned.append((self.destroy_subscription, sub))
        return sub

    def managed_service(self, srv_type, name: str, callback):
        """Create a service destroyed on cleanup."""
        srv = self.create_service(srv_type, name, callback)
        self._owned.append((self.destroy_service, srv))
        return srv

    def managed_client(self, srv_type, name: str):
        """Create a service client destroyed on cleanup."""
        client = self.create_client(srv_type, name)
        self._owned.append((self.destroy_client, client))
        return client

    def destroy_managed(self, entity) -> None:
        """Destroy one entity made by a ``managed_*`` method before cleanup (a re-made subscription)."""
        for i, (destroy, owned) in enumerate(self._owned):
            if owned is entity:
                del self._owned[i]
                destroy(entity)
                return

    def activation_timer(self, period_s: float, callback, clock=None):
        """Create a timer that runs while active (destroyed on deactivate)."""
        timer = self.create_timer(period_s, callback, clock=clock)
        self._timers.append(timer)
        return timer

    # ----------------------------------------------------------------- subclass hooks
    def _configure(self) -> None:
        """Build the node from its parameters' current values; raise ShimmyError with the reason."""

    def _activate(self) -> None:
        """Start stepping, publishing or recording (create the activation timers)."""

    def _deactivate(self) -> None:
        """Stop what ``_activate`` started, beyond the timers (e.g. flush)."""

    def _cleanup(self) -> None:
        """Release what ``_configure`` built beyond the managed entities (e.g. close a bag, drop a model)."""

    def _shutdown(self) -> None:
        """Finish what must not be lost (close a bag); the Python state stays for inspection (counters)."""

    # ----------------------------------------------------------------- transitions
    def _release(self, hook: Callable[[], None] | None = None) -> None:
        self._stop_timers()
        try:
            (hook or self._cleanup)()
        finally:
            for destroy, entity in reversed(self._owned):
                destroy(entity)
            self._owned.clear()
            self.configured = False

    def _stop_timers(self) -> None:
        for timer in self._timers:
            self.destroy_timer(timer)
        self._timers.clear()

    def on_configure(self, state: LifecycleState) -> TransitionCallbackReturn:
        """Build the node; on failure release what was built and stay unconfigured with the reason."""
        self.configure_error, self._configure_exception = None, None
        try:
            self._configure()
            self.configured = True
        except Exception as exc:  # noqa: BLE001 - rclpy drops a callback's exception without a word
            reason = str(exc) if isinstance(exc, CONFIG_ERRORS) else traceback.format_exc()
            self.configure_error, self._configure_exception = reason, exc
            self.get_logger().error(f"configure failed, still unconfigured: {reason}")
            try:
                self._release()
            except Exception:  # noqa: BLE001 - the reason above is what matters
                self.get_logger().error(f"releasing after the failed configure: {traceback.format_exc()}")
            return TransitionCallbackReturn.FAILURE
        return super().on_configure(state)

    def on_activate(self, state: LifecycleState) -> TransitionCallbackReturn:
        """Enable the publishers, then start the timers."""
        result = super().on_activate(state)
        self.active = True
        self._activate()
        return result

    def on_deactivate(self, state: LifecycleState) -> TransitionCallbackReturn:
        """Stop the timers and ignore inputs, then disable the publishers."""
        self.active = False
        self._stop_timers()
        self._deactivate()
        return super().on_deactivate(state)

    def on_cleanup(self, state: LifecycleState) -> TransitionCallbackReturn:
        """Release everything ``_configure`` built: back to unconfigured."""
        self._release()
        return super().on_cleanup(state)

    def on_shutdown(self, state: LifecycleState) -> TransitionCallbackReturn:
        """Deactivate and release from whatever state the node is in."""
        if self.active:
            self.on_deactivate(state)
        if self.configured:
            self._release(self._shutdown)
        return super().on_shutdown(state)

    def _LifecycleNodeMixin__on_change_state(self, request, response):  # noqa: N802 - rclpy's private name
        # rclpy's ~/change_state raises inside the service callback for a transition the current state
        # does not offer, so the caller never gets an answer and a lifecycle manager hangs; answer
        # success = false instead (rclcpp's behaviour), logging what was asked and what is offered.
        offered = {t[0]: t[1] for t in self._state_machine.available_transitions}
        wanted = request.transition.label or offered.get(request.transition.id)
        if request.transition.label not in ("", *offered.values()) or (
            not request.transition.label and request.transition.id not in offered
        ):
            self.get_logger().warning(
                f"transition {wanted or request.transition.id!r} refused in state {self.state_label}: "
                f"it offers {', '.join(sorted(offered.values())) or 'none'}"
            )
            response.success = False
            return response
        return LifecycleNode._LifecycleNodeMixin__on_change_state(self, request, response)

    @property
    def state_label(self) -> str:
        """Return the lifecycle state: unconfigured, inactive, active or finalized (or a transition's)."""
        return self._state_machine.current_state[1]

    def destroy_node(self) -> None:
        """Walk the shutdown transition unless finalized (a bag is closed, nothing lost), then destroy.

        A second call does nothing: the state machine is gone after the first (reading it would crash).
        """
        if getattr(self, "_destroyed", False):
            return
        self._destroyed = True
        if self.state_label in ("unconfigured", "inactive", "active"):
            try:
                self.trigger_shutdown()
            except _rclpy.RCLError:  # the context is shut down: no state machine, but close all the same
                self.active = False
                if self.configured:
                    self._release(self._shutdown)
        super().destroy_node()
        # rclpy's LifecycleNode leaves its state machine holding the node handle: without this the node
        # stays in the graph (a namesake for the next node of that name) until garbage-collected.
        self._state_machine.destroy_when_not_in_use()

    def on_error(self, state: LifecycleState) -> TransitionCallbackReturn:
        """Log the failed transition, release everything and go back to unconfigured."""
        self.get_logger().error(f"transition from {state.label} failed; releasing, back to unconfigured")
        self.active = False
        self._release()
        return TransitionCallbackReturn.SUCCESS
