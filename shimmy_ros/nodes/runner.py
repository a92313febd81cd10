"""Start nodes on one executor in one process, spin until SIGINT or a deadline, shut down cleanly.

Every executable of the package and the in-process graph go through :func:`run_nodes`, so they
share one shutdown path: SIGINT ends the spin, nodes are destroyed, the context is shut down and
the process exits 0 without a traceback.
"""

from __future__ import annotations

import sys
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import rclpy
from rclpy.context import Context
from rclpy.exceptions import InvalidParameterTypeException, InvalidParameterValueException
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.node import Node


class NodeConfigError(Exception):
    """A node cannot start with the parameters it was given (e.g. an unknown model)."""


NodeFactory = Callable[[Context], Node]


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
) -> RunResult:
    """Create the nodes, spin them on one SingleThreadedExecutor, return the status and nodes.

    ``duration`` [s] of wall time ends the spin on its own (the main job); otherwise it runs
    until SIGINT or an external shutdown. A NodeConfigError at start-up is printed and gives
    exit status 2. The returned nodes are destroyed but keep their Python attributes (counters).
    """
    context = Context()
    rclpy.init(args=list(args) if args is not None else None, context=context)
    nodes: list[Node] = []
    executor = SingleThreadedExecutor(context=context)
    status = 0
    names: list[str] = []
    try:
        for factory in factories:
            nodes.append(factory(context))
        for node in nodes:
            executor.add_node(node)
        names = [node.get_fully_qualified_name() for node in nodes]
        if on_started is not None:
            on_started(nodes)
        if duration is None:
            executor.spin()
        else:
            deadline = time.monotonic() + duration
            while context.ok() and time.monotonic() < deadline:
                executor.spin_once(timeout_sec=min(0.05, max(0.0, deadline - time.monotonic())))
    except (NodeConfigError, InvalidParameterTypeException, InvalidParameterValueException) as exc:
        print(f"error: {exc}", file=sys.stderr)
        status = 2
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except Exception:
        # SIGINT can shut the context down while a callback is publishing; that callback's
        # failure is part of shutting down, anything else is a real error.
        if context.ok():
            raise
    finally:
        for node in nodes:
            executor.remove_node(node)
            node.destroy_node()
        executor.shutdown(timeout_sec=1.0)
        rclpy.try_shutdown(context=context)
    return RunResult(status, nodes, names)


def main_for(*factories: NodeFactory) -> None:
    """Entry-point body of an executable: run ``factories`` with sys.argv and exit with the status."""
    sys.exit(run_nodes(factories, args=sys.argv).status)
