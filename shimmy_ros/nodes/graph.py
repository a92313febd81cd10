"""graph: every node of the package in one process on one executor (no launch; see runner.py).

Parameters come from config/graph.yaml, then from the command line (``--ros-args -p ...``), then from
the code that runs the graph (a scenario), each overriding the one before.
"""

from __future__ import annotations

import sys
from collections.abc import Callable, Sequence

from rclpy.node import Node

from shimmy_ros.config_paths import config_dir
from shimmy_ros.nodes.damper_node import DamperNode
from shimmy_ros.nodes.monitor_node import MonitorNode
from shimmy_ros.nodes.recorder_node import RecorderNode
from shimmy_ros.nodes.runner import NodeFactory, RunResult, run_nodes
from shimmy_ros.nodes.sim_node import SimNode

GRAPH_NODES = (SimNode, MonitorNode, DamperNode, RecorderNode)


def graph_factories() -> list[NodeFactory]:
    """Return factories for GRAPH_NODES; the recorder stores the sim's run configuration in its bag."""
    made: dict[str, SimNode] = {}

    def sim(context):
        made["sim"] = SimNode(context=context)
        return made["sim"]

    def recorder(context):
        return RecorderNode(context=context, run_config=made["sim"].run_config)

    # the monitor asks the sim for its model and set: its map follows what the sim runs
    return [sim, MonitorNode, DamperNode, recorder]


def graph_arguments(args: Sequence[str] | None) -> list[str]:
    """Return ``args`` with config/graph.yaml loaded first, so command-line parameters override it."""
    args = list(args) if args else ["graph"]
    return [args[0], "--ros-args", "--params-file", str(config_dir() / "graph.yaml"), *args[1:]]


def run_graph(
    args: Sequence[str] | None = None,
    duration: float | None = None,
    on_started: Callable[[list[Node]], None] | None = None,
    factories: Sequence[NodeFactory] | None = None,
    **run_options,
) -> RunResult:
    """Run the graph in this process; see :func:`shimmy_ros.nodes.runner.run_nodes` for the options."""
    factories = graph_factories() if factories is None else factories
    return run_nodes(
        factories, graph_arguments(args), duration=duration, on_started=on_started, **run_options
    )


def main() -> None:
    """Run the graph until SIGINT."""
    sys.exit(run_graph(sys.argv).status)


if __name__ == "__main__":
    main()
