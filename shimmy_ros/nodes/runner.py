"""Start nodes on one executor in one process, spin until SIGINT or a deadline, shut down cleanly.

Every executable of the package and the in-process graph go through :func:`run_nodes`, so they
share one shutdown path: SIGINT ends the spin, nodes are destroyed, the context is shut down and
the process exits 0 without a traceback.
"""

from __future__ import annotations

import os
import signal
import sys
import threading
import time
import weakref
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import rclpy
from rclpy.context import Context
from rclpy.exceptions import InvalidParameterTypeException, InvalidParameterValueException
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.node import Node
from rclpy.signals import SignalHandlerOptions

from shimmy_ros.errors import ShimmyError, did_you_mean
from shimmy_ros.nodes import early_stop


class NodeConfigError(ShimmyError):
    """A node cannot start with the parameters it was given (e.g. an unknown model)."""


NodeFactory = Callable[[Context], Node]

# Contexts whose command-line arguments several nodes share (the in-process graph): a global ``-p``
# there is meant for one of them, so each node only records what it does not take, and
# :func:`run_nodes` refuses what no node of the process takes.
_SHARED_ARGUMENTS: weakref.WeakSet = weakref.WeakSet()


# Parameters ROS itself reads from a node's overrides without the node declaring them.
ROS_PARAMETER_PREFIXES = ("qos_overrides.",)


def share_arguments(context: Context) -> None:
    """Say that several nodes take their start-up parameters from ``context``'s arguments."""
    _SHARED_ARGUMENTS.add(context)


def shares_arguments(context: Context) -> bool:
    """Tell whether several nodes take their start-up parameters from ``context``'s arguments."""
    return context in _SHARED_ARGUMENTS


def make_executor(context: Context):
    """Return the executor the package runs on: $SHIMMY_ROS_EXECUTOR = events (default) or single.

    The EventsExecutor serves a 500 Hz graph of five nodes in one process without losing samples,
    where the SingleThreadedExecutor's per-cycle wait-set rebuild falls behind (measured with the
    main job: 58 % of states delivered). It is driven by spin_once only (its spin() ignores
    SIGINT). Never MultiThreadedExecutor: on these rclpy builds its timers collapse.
    """
    kind = os.environ.get("SHIMMY_ROS_EXECUTOR", "events")
    if kind == "events":
        from rclpy.experimental import EventsExecutor

        return EventsExecutor(context=context)
    if kind != "single":
        raise NodeConfigError(f"SHIMMY_ROS_EXECUTOR must be 'single' or 'events', got '{kind}'")
    return SingleThreadedExecutor(context=context)


def _install_stop_handlers(stop: threading.Event) -> dict:
    """Make SIGINT and SIGTERM set ``stop``; return the handlers to restore (main thread only).

    A stop asked for during the executable's imports (:mod:`shimmy_ros.nodes.early_stop`) sets it at once.
    """
    if threading.current_thread() is not threading.main_thread():
        return {}
    if early_stop.requested.is_set():
        stop.set()
    previous = {}
    for sig in (signal.SIGINT, signal.SIGTERM):
        previous[sig] = signal.signal(sig, lambda *_: stop.set())
    return previous


def _restore_handlers(previous: dict) -> None:
    for sig, handler in previous.items():
        signal.signal(sig, handler)


@dataclass
class RunResult:
    """Outcome of :func:`run_nodes`: exit status, the (destroyed) nodes and their qualified names."""

    status: int
    nodes: list[Node] = field(default_factory=list)
    names: list[str] = field(default_factory=list)


def run_nodes(
    factories: Sequence[NodeFactory],
    args: Sequence[str] | None = None,
    duration: float | None = None,
    on_started: Callable[[list[Node]], None] | None = None,
    until: Callable[[], bool] | None = None,
    on_stopping: Callable[[list[Node]], Callable[[], bool] | None] | None = None,
    drain_timeout: float = 5.0,
) -> RunResult:
    """Create the nodes, spin them on one executor (:func:`make_executor`), return status and nodes.

    ``duration`` [s] of wall time or ``until()`` becoming true ends the spin on its own (the main
    job); otherwise it runs until SIGINT or an external shutdown. A NodeConfigError at start-up
    is printed and gives exit status 2. The returned nodes are destroyed but keep their Python
    attributes (counters).

    ``on_stopping(nodes)`` is called once the spin ends without SIGINT; it may quiesce the nodes and
    return a predicate, and the executor keeps spinning until it holds or ``drain_timeout`` [s] passes
    (so the messages in flight reach their subscribers before the nodes are destroyed).
    """
    context = Context()
    # rclpy's own SIGINT handler shuts the context down under a running callback, which then
    # fails inside spin_once now and then; here SIGINT/SIGTERM only ask the loop to stop.
    rclpy.init(
        args=list(args) if args is not None else None,
        context=context,
        signal_handler_options=SignalHandlerOptions.NO,
    )
    stop = threading.Event()
    previous = _install_stop_handlers(stop)
    nodes: list[Node] = []
    executor = make_executor(context)
    status = 0
    names: list[str] = []
    if len(factories) > 1:
        share_arguments(context)
    try:
        for factory in factories:
            if stop.is_set():  # asked to stop while starting: build no more
                break
            nodes.append(factory(context))
        if len(factories) > 1:
            refuse_unknown_in_process(nodes)
        for node in nodes:
            executor.add_node(node)
        names = [node.get_fully_qualified_name() for node in nodes]
        if on_started is not None and not stop.is_set():
            on_started(nodes)
        deadline = time.monotonic() + (duration if duration is not None else float("inf"))
        while not stop.is_set() and context.ok() and time.monotonic() < deadline:
            if until is not None and until():
                break
            executor.spin_once(timeout_sec=min(0.05, max(0.0, deadline - time.monotonic())))
        drained = on_stopping(nodes) if on_stopping is not None and not stop.is_set() else None
        drain_deadline = time.monotonic() + drain_timeout
        while drained is not None and not drained() and context.ok() and time.monotonic() < drain_deadline:
            executor.spin_once(timeout_sec=0.01)
    except (ShimmyError, InvalidParameterTypeException, InvalidParameterValueException) as exc:
        print(f"error: {exc}", file=sys.stderr)
        status = 2
    except ExternalShutdownException:
        pass
    finally:
        _restore_handlers(previous)
        for node in nodes:
            executor.remove_node(node)
            node.destroy_node()
        executor.shutdown(timeout_sec=1.0)
        rclpy.try_shutdown(context=context)
    return RunResult(status, nodes, names)


def refuse_unknown_in_process(nodes: Sequence[Node]) -> None:
    """Raise NodeConfigError naming the start-up parameters that no node of the process takes.

    A node of the package lists what it was given and does not take in ``unknown_overrides``; for
    any other node that is every override it has not declared (ROS's ``qos_overrides.*`` aside).
    """
    declared: set[str] = set()
    unknown: set[str] = set()
    for node in nodes:
        names = set(node._parameters)
        declared |= names
        listed = getattr(node, "unknown_overrides", None)
        if listed is None:
            listed = [n for n in node._parameter_overrides if n not in names]
        unknown |= {n for n in listed if not n.startswith(ROS_PARAMETER_PREFIXES)}
    refused = sorted(unknown - declared)
    if refused:
        named = ", ".join(f"'{n}'{did_you_mean(n, declared)}" for n in refused)
        raise NodeConfigError(f"no node of this process has parameter {named}")


def main_for(*factories: NodeFactory) -> None:
    """Entry-point body of an executable: run ``factories`` with sys.argv and exit with the status."""
    sys.exit(run_nodes(factories, args=sys.argv).status)
