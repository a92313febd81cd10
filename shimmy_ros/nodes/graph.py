"""graph: every node of the package in one process on one SingleThreadedExecutor (no launch)."""

from __future__ import annotations

from collections.abc import Callable, Sequence

from rclpy.node import Node

from shimmy_ros.nodes.damper_node import DamperNode
from shimmy_ros.nodes.monitor_node import MonitorNode
from shimmy_ros.nodes.recorder_node import RecorderNode
from shimmy_ros.nodes.runner import RunResult, main_for, run_nodes
from shimmy_ros.nodes.sim_node import SimNode

GRAPH_NODES = (SimNode, MonitorNode, DamperNode, RecorderNode)


def run_graph(
    args: Sequence[str] | None = None,
    duration: float | None = None,
    on_started: Callable[[list[Node]], None] | None = None,
) -> RunResult:
    """Run the whole graph in this process; see :func:`shimmy_ros.nodes.runner.run_nodes`."""
    return run_nodes(GRAPH_NODES, args=args, duration=duration, on_started=on_started)


def main() -> None:
    """Run the graph until SIGINT."""
    main_for(*GRAPH_NODES)


if __name__ == "__main__":
    main()
