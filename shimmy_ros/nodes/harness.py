"""RosHarness: the package's nodes and a test's own in one process, without launch, isolated, bounded.

A harness owns a private rclpy Context on the process's test domain (see :mod:`.isolation`) and one
executor, which every node it creates is added to. Waiting is always spinning with a deadline, never
a sleep: messages are delivered and timers run while a test waits, and a wait that cannot succeed
ends at its timeout. Closing destroys the nodes, shuts the executor and the context down and checks
that no thread the test started outlives them.
"""

from __future__ import annotations

import importlib
import threading
import time
from collections.abc import Callable, Iterator, Mapping, Sequence
from typing import Any

import rclpy
from geometry_msgs.msg import Twist, TwistStamped
from nav_msgs.msg import Odometry
from rclpy.context import Context
from rclpy.executors import Executor, SingleThreadedExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import QoSProfile
from rclpy.signals import SignalHandlerOptions
from std_msgs.msg import Float64

from shimmy_ros.errors import ShimmyError
from shimmy_ros.nodes.isolation import isolated_domain_id, prepare_discovery_and_logs, process_env

__all__ = [
    "DEFAULT_TIMEOUT_S",
    "NODE_CLASSES",
    "Collector",
    "HarnessError",
    "HarnessTimeoutError",
    "LeakedThreadsError",
    "RosHarness",
    "spin_executor_until",
]

DEFAULT_TIMEOUT_S = 10.0
# The longest single wait of a spin: short, so a predicate is re-checked soon after a callback ran.
_SPIN_SLICE_S = 0.05
# A thread that ends within this time of the context's shutdown is winding down, not leaked.
_THREAD_GRACE_S = 1.0
_PROBE_NAME = "_shimmy_harness"  # leading underscore: a hidden node, left out of `ros2 node list`

# Short names of the package's nodes: module and class, imported when first asked for.
NODE_CLASSES = {
    "sim": ("shimmy_ros.nodes.sim_node", "SimNode"),
    "monitor": ("shimmy_ros.nodes.monitor_node", "MonitorNode"),
    "damper": ("shimmy_ros.nodes.damper_node", "DamperNode"),
    "recorder": ("shimmy_ros.nodes.recorder_node", "RecorderNode"),
}


class HarnessError(ShimmyError):
    """The test harness was misused or its checks failed."""


class HarnessTimeoutError(HarnessError, TimeoutError):
    """A wait the harness needs to succeed (a subscriber for a kick, a future) timed out."""


class LeakedThreadsError(HarnessError, RuntimeError):
    """Threads started while the harness was open were still running after it closed."""


def spin_executor_until(
    executor: Executor, predicate: Callable[[], Any], timeout: float = DEFAULT_TIMEOUT_S
) -> Any:
    """Spin ``executor`` until ``predicate()`` is truthy or ``timeout`` [s] passes; return the predicate."""
    deadline = time.monotonic() + timeout
    while not (value := predicate()):
        remaining = deadline - time.monotonic()
        if remaining <= 0:
            return predicate()
        executor.spin_once(timeout_sec=min(_SPIN_SLICE_S, remaining))
    return value


def _make_executor(kind: str | Callable[[Context], Executor], context: Context) -> Executor:
    if callable(kind):
        return kind(context)
    if kind == "single":
        return SingleThreadedExecutor(context=context)
    if kind == "events":
        from rclpy.experimental import EventsExecutor

        return EventsExecutor(context=context)
    # MultiThreadedExecutor is refused on purpose: on these rclpy builds its timers collapse.
    raise HarnessError(f"executor must be 'single', 'events' or a factory of a Context, got {kind!r}")


def _topic_in(namespace: str, topic: str) -> str:
    """Return ``topic`` in ``namespace`` ("" leaves it relative, resolved in the root namespace)."""
    return f"{namespace.rstrip('/')}/{topic}" if namespace else topic


class Collector(Sequence):
    """The messages received on one topic, in arrival order; it grows while the harness spins."""

    def __init__(self, harness: RosHarness, topic: str, msg_type: type, qos: QoSProfile | int):
        self._harness = harness
        self.topic = harness.probe.resolve_topic_name(topic)
        self.messages: list = []
        self.subscription = harness.probe.create_subscription(msg_type, topic, self.messages.append, qos)

    def __getitem__(self, index):
        return self.messages[index]

    def __len__(self) -> int:
        return len(self.messages)

    def __iter__(self) -> Iterator:
        return iter(self.messages)

    def __repr__(self) -> str:
        return f"Collector({self.topic!r}, {len(self.messages)} messages)"

    def clear(self) -> None:
        """Forget the messages received so far."""
        self.messages.clear()

    def wait_for(self, n: int = 1, timeout: float = DEFAULT_TIMEOUT_S) -> bool:
        """Spin until ``n`` messages (in all) arrived or ``timeout`` [s] passed; return whether they did."""
        return bool(self._harness.spin_until(lambda: len(self.messages) >= n, timeout))

    def wait_until(self, predicate: Callable[[list], Any], timeout: float = DEFAULT_TIMEOUT_S) -> Any:
        """Spin until ``predicate(messages)`` is truthy or ``timeout`` [s] passes; return the predicate."""
        return self._harness.spin_until(lambda: predicate(self.messages), timeout)


class RosHarness:
    """An isolated rclpy Context with one executor: create nodes, spin with deadlines, talk to the sim.

    ``executor`` is ``"single"`` (SingleThreadedExecutor), ``"events"`` (rclpy's EventsExecutor, what
    the package's executables spin) or a callable returning an executor for a Context. ``domain_id``
    None is the process's test domain (``$ROS_DOMAIN_ID`` if set, else one claimed free on this host).
    Use it as a context manager, or call :meth:`close`.
    """

    def __init__(
        self,
        executor: str | Callable[[Context], Executor] = "single",
        domain_id: int | None = None,
        check_threads: bool = True,
    ):
        prepare_discovery_and_logs()
        self.domain_id = isolated_domain_id() if domain_id is None else int(domain_id)
        self.check_threads = check_threads
        self._threads_before = {t.ident for t in threading.enumerate()}
        self.context = Context()
        # No rclpy signal handlers: its SIGINT handler shuts the context down under a running
        # callback; Ctrl-C in a test should raise KeyboardInterrupt and close the harness.
        rclpy.init(
            context=self.context, domain_id=self.domain_id, signal_handler_options=SignalHandlerOptions.NO
        )
        try:
            self.executor = _make_executor(executor, self.context)
        except BaseException:
            rclpy.try_shutdown(context=self.context)
            raise
        self.nodes: list[Node] = []
        self._probe: Node | None = None
        self._publishers: dict[tuple[str, type], Any] = {}
        self._closed = False

    def __enter__(self) -> RosHarness:
        return self

    def __exit__(self, exc_type, exc, tb) -> None:
        # After a failing test body, its error matters more than a thread it left behind.
        self.close(check_threads=exc_type is None)

    # ----------------------------------------------------------------- nodes
    def node(
        self,
        cls_or_name: type | str,
        *,
        namespace: str | None = None,
        name: str | None = None,
        parameters: Mapping[str, Any] | None = None,
        autostart: bool | None = None,
        **kwargs,
    ) -> Node:
        """Create a node on the harness's context, add it to the executor and return it.

        ``cls_or_name``: a short name of :data:`NODE_CLASSES` ("sim", "monitor", "damper",
        "recorder"), a node class following the package's convention (``cls(context=..., **node_kwargs)``)
        or any other string, the name of a plain rclpy Node. ``parameters`` are start-up overrides
        (``{"params.caster_length": 0.05}``), added to any ``parameter_overrides`` given. ``name``
        renames a class's node; ``autostart`` sets the parameter of that name (a lifecycle node's: False
        leaves it unconfigured, drive it with :meth:`transition`). Other keywords go to the node.
        """
        self._check_open()
        overrides = list(kwargs.pop("parameter_overrides", None) or [])
        overrides += [Parameter(k, value=v) for k, v in (parameters or {}).items()]
        if autostart is not None:
            overrides.append(Parameter("autostart", value=autostart))
        if overrides:
            kwargs["parameter_overrides"] = overrides
        if namespace is not None:
            kwargs["namespace"] = namespace
        if isinstance(cls_or_name, str) and cls_or_name not in NODE_CLASSES:
            node = Node(name or cls_or_name, context=self.context, **kwargs)
        else:
            cls = self.node_class(cls_or_name) if isinstance(cls_or_name, str) else cls_or_name
            if name is not None:
                kwargs["cli_args"] = [*kwargs.get("cli_args", []), "--ros-args", "-r", f"__node:={name}"]
            node = cls(context=self.context, **kwargs)
        self.executor.add_node(node)
        self.nodes.append(node)
        return node

    @staticmethod
    def node_class(short_name: str) -> type:
        """Return the package's node class of ``short_name`` (a key of :data:`NODE_CLASSES`)."""
        try:
            module, cls = NODE_CLASSES[short_name]
        except KeyError:
            raise HarnessError(
                f"no node named {short_name!r}; the package's nodes: {sorted(NODE_CLASSES)}"
            ) from None
        return getattr(importlib.import_module(module), cls)

    def transition(self, node: Node, *transitions: str) -> None:
        """Trigger lifecycle ``transitions`` ("configure", "activate", ...) of ``node`` in order.

        Each must succeed; a failing one raises HarnessError naming it and the node.
        """
        from rclpy.lifecycle import TransitionCallbackReturn

        for transition in transitions:
            trigger = getattr(node, f"trigger_{transition}", None)
            if trigger is None:
                raise HarnessError(
                    f"{node.get_fully_qualified_name()} has no lifecycle transition {transition!r}"
                )
            try:
                result = trigger()
            except Exception as exc:  # rclpy's error for a transition the current state lacks
                raise HarnessError(f"{node.get_fully_qualified_name()}: {transition} failed: {exc}") from exc
            if result != TransitionCallbackReturn.SUCCESS:
                raise HarnessError(f"{node.get_fully_qualified_name()}: {transition} returned {result}")

    @property
    def probe(self) -> Node:
        """The harness's own (hidden) node: it holds the collectors and the input publishers."""
        self._check_open()
        if self._probe is None:
            self._probe = Node(_PROBE_NAME, context=self.context)
            self.executor.add_node(self._probe)
        return self._probe

    # ----------------------------------------------------------------- spinning
    def spin_until(self, predicate: Callable[[], Any], timeout: float = DEFAULT_TIMEOUT_S) -> Any:
        """Spin until ``predicate()`` is truthy or ``timeout`` [s] passes; return its last value."""
        self._check_open()
        return spin_executor_until(self.executor, predicate, timeout)

    def spin_for(self, seconds: float) -> None:
        """Spin for ``seconds`` of wall time (callbacks run all along; not a sleep)."""
        deadline = time.monotonic() + seconds
        self.spin_until(lambda: time.monotonic() >= deadline, timeout=seconds)

    def spin_until_future(self, future, timeout: float = DEFAULT_TIMEOUT_S):
        """Spin until ``future`` is done; return its result (HarnessTimeoutError after ``timeout`` [s])."""
        if not self.spin_until(future.done, timeout):
            raise HarnessTimeoutError(f"future not done within {timeout} s")
        return future.result()

    # ----------------------------------------------------------------- the wire
    def collect(self, topic: str, msg_type: type, qos: QoSProfile | int = 1000) -> Collector:
        """Subscribe to ``topic`` and return the live list of messages received on it."""
        return Collector(self, topic, msg_type, qos)

    def _endpoints(self, infos) -> int:
        probe = self._probe
        mine = (probe.get_name(), probe.get_namespace()) if probe is not None else None
        return sum(1 for info in infos if (info.node_name, info.node_namespace) != mine)

    def wait_for_subscribers(self, topic: str, n: int = 1, timeout: float = DEFAULT_TIMEOUT_S) -> bool:
        """Spin until ``topic`` has ``n`` subscriptions besides the harness's own; return whether it did."""
        name = self.probe.resolve_topic_name(topic)
        return bool(
            self.spin_until(
                lambda: self._endpoints(self.probe.get_subscriptions_info_by_topic(name)) >= n, timeout
            )
        )

    def wait_for_publishers(self, topic: str, n: int = 1, timeout: float = DEFAULT_TIMEOUT_S) -> bool:
        """Spin until ``topic`` has ``n`` publishers besides the harness's own; return whether it did."""
        name = self.probe.resolve_topic_name(topic)
        return bool(
            self.spin_until(
                lambda: self._endpoints(self.probe.get_publishers_info_by_topic(name)) >= n, timeout
            )
        )

    def publish(self, topic: str, msg, timeout: float = DEFAULT_TIMEOUT_S) -> None:
        """Publish ``msg`` on ``topic`` once a subscription matched (HarnessTimeoutError after ``timeout``).

        Waiting for the match first is what makes a single message arrive: one published before
        discovery completes is lost.
        """
        key = (topic, type(msg))
        if key not in self._publishers:
            self._publishers[key] = self.probe.create_publisher(type(msg), topic, 10)
        publisher = self._publishers[key]
        if not self.spin_until(lambda: publisher.get_subscription_count() > 0, timeout):
            raise HarnessTimeoutError(f"nobody subscribed to {publisher.topic_name} within {timeout} s")
        publisher.publish(msg)

    def kick(self, rad_s: float, namespace: str = "", timeout: float = DEFAULT_TIMEOUT_S) -> None:
        """Kick the sim in ``namespace``: a caster-rate step of ``rad_s`` [rad/s] on ``caster/kick``."""
        self.publish(_topic_in(namespace, "caster/kick"), Float64(data=float(rad_s)), timeout)

    def set_speed(
        self,
        m_s: float,
        namespace: str = "",
        msg_type: type = TwistStamped,
        timeout: float = DEFAULT_TIMEOUT_S,
    ) -> None:
        """Publish towing speed ``m_s`` [m/s] on ``towing/velocity`` as TwistStamped, Twist or Odometry."""
        msg = msg_type()
        if msg_type is Twist:
            msg.linear.x = float(m_s)
        elif msg_type is TwistStamped:
            msg.header.stamp = self.probe.get_clock().now().to_msg()
            msg.twist.linear.x = float(m_s)
        elif msg_type is Odometry:
            msg.header.stamp = self.probe.get_clock().now().to_msg()
            msg.twist.twist.linear.x = float(m_s)
        else:
            raise HarnessError(f"speed message type must be TwistStamped, Twist or Odometry, got {msg_type}")
        self.publish(_topic_in(namespace, "towing/velocity"), msg, timeout)

    def process_env(self) -> dict[str, str]:
        """Return the environment for a node process on this harness's domain, with the same isolation."""
        return process_env(self.domain_id)

    # ----------------------------------------------------------------- shutdown
    def _check_open(self) -> None:
        if self._closed:
            raise HarnessError("the harness is closed")

    def close(self, check_threads: bool | None = None) -> None:
        """Destroy the nodes, shut executor and context down, then check no thread was left running.

        Raises LeakedThreadsError naming the threads started since the harness was created that are
        still alive (``check_threads`` False skips the check; None: as given at creation).
        """
        if self._closed:
            return
        self._closed = True
        try:
            # Nodes a test added to the executor itself are destroyed too.
            nodes = list(self.executor.get_nodes())
            nodes += [n for n in [*self.nodes, self._probe] if n is not None and n not in nodes]
            for node in nodes:
                self.executor.remove_node(node)
                node.destroy_node()
            self.nodes.clear()
            self._probe = None
            self._publishers.clear()
            self.executor.shutdown(timeout_sec=2.0)
        finally:
            rclpy.try_shutdown(context=self.context)
        if self.context.ok():
            raise HarnessError("the harness's context is still up after shutdown")
        if check_threads if check_threads is not None else self.check_threads:
            self._check_threads()

    def _check_threads(self) -> None:
        deadline = time.monotonic() + _THREAD_GRACE_S
        leaked = []
        for thread in threading.enumerate():
            if thread.ident in self._threads_before or thread is threading.current_thread():
                continue
            thread.join(timeout=max(0.0, deadline - time.monotonic()))
            if thread.is_alive():
                leaked.append(thread)
        if leaked:
            names = ", ".join(f"{t.name} ({type(t).__name__})" for t in leaked)
            raise LeakedThreadsError(f"threads leaked by the test: {names}")
