"""graph: every node of the package in one process on one executor (no launch; see runner.py).

Parameters come from config/graph.yaml, then from the command line (``--ros-args -p ...``), then from
the code that runs the graph (a scenario, a wheel group), each overriding the one before.

Several casters (``graph --groups NAME|FILE``, a YAML ``groups:`` list, see
:func:`shimmy_ros.scenario.load_groups`): one sim, monitor and damper per group in the group's
namespace, with the group's model, set, ``params.*``, damper and monitor settings; the monitor and
damper follow the sim of their own namespace (``sim_node`` resolves there). One executor, one
/clock (the first group's sim; the others have ``publish_clock`` false), one timeline (every sim's
simulated time 0 at one ROS time, set as the recorder is made), one recorder in the root
namespace recording every group's topics into one bag, whose run configuration holds each group's
under ``groups`` keyed by namespace (one group: the single sim's format, as before).
"""

from __future__ import annotations

import argparse
import sys
import time
from collections.abc import Callable, Sequence

from rclpy.node import Node
from rclpy.parameter import Parameter

from shimmy_ros.config_paths import config_dir
from shimmy_ros.errors import ShimmyError
from shimmy_ros.integrate.settings import SimSettings
from shimmy_ros.nodes.damper_node import DamperNode
from shimmy_ros.nodes.monitor_node import MonitorNode
from shimmy_ros.nodes.recorder_node import RecorderNode
from shimmy_ros.nodes.runner import NodeConfigError, NodeFactory, RunResult, run_nodes, share_arguments
from shimmy_ros.nodes.sim_node import SimNode
from shimmy_ros.scenario import WheelGroup, load_groups

GRAPH_NODES = (SimNode, MonitorNode, DamperNode, RecorderNode)
# integer sim_node parameters; every other number a group gives is a double (YAML writes 1 for 1.0)
_INT_SIM_SETTINGS = {n for n, spec in SimSettings.descriptions().items() if type(spec[0]) is int}


def parameters_of(settings: dict, ints: set[str] = frozenset()) -> list[Parameter]:
    """Return node parameters of ``settings``; integers become doubles but for the names in ``ints``."""
    return [
        Parameter(k, value=float(v) if type(v) is int and k not in ints else v) for k, v in settings.items()
    ]


def sim_parameters(group: WheelGroup, first: bool) -> list[Parameter]:
    """Return the sim_node overrides of ``group``; only the ``first`` group's sim publishes /clock."""
    given = dict(group.sim)
    given.update({k: v for k, v in (("model", group.model), ("parameter_set", group.parameter_set)) if v})
    if group.options:
        given["model_options"] = [f"{k}={v}" for k, v in group.options.items()]
    given.update({f"params.{k}": float(v) for k, v in group.params.items()})
    params = parameters_of(given, _INT_SIM_SETTINGS)
    if not first:
        params.append(Parameter("publish_clock", value=False))
    return params


class GroupNodes:
    """The nodes of one wheel group (filled as the factories run)."""

    def __init__(self, group: WheelGroup):
        self.group = group
        self.sim: SimNode | None = None
        self.monitor: MonitorNode | None = None
        self.damper: DamperNode | None = None

    def run_config(self) -> dict:
        """Return the sim's run configuration, with the group's namespace, damper, monitor settings if set."""
        config = self.sim.run_config()
        given = {
            "namespace": self.group.namespace,
            "damper": self.group.damper,
            "monitor": self.group.monitor,
        }
        config.update({k: v for k, v in given.items() if v})
        return config


def graph_run_config(groups: Sequence[GroupNodes], clock_origin_ns: int | None = None) -> dict:
    """Return the bag's run configuration: one group's as before; several under ``groups`` by namespace."""
    if len(groups) == 1:
        return groups[0].run_config()
    return {
        "groups": {g.group.namespace or "/": g.run_config() for g in groups},
        "clock_origin_ns": clock_origin_ns,
    }


def group_factories(
    groups: Sequence[WheelGroup],
    made: list[GroupNodes],
    recorder_overrides: Sequence[Parameter] = (),
    run_config: Callable[[Sequence[GroupNodes], int | None], dict] = graph_run_config,
) -> list[NodeFactory]:
    """Return factories for every group's sim, monitor, damper, then the one recorder.

    ``made`` receives one :class:`GroupNodes` per group. Before the recorder is made, every sim's
    simulated time 0 is set to now at one ROS time (none has stepped yet: the executor does not spin
    before every node is there), the origin the run configuration names; ``run_config(made,
    origin_ns)`` is what the bag stores.
    """
    if not groups:
        raise NodeConfigError("a graph needs at least one wheel group")
    made.extend(GroupNodes(g) for g in groups)
    origin: dict[str, int] = {}
    factories: list[NodeFactory] = []
    for i, g in enumerate(made):
        ns = {"namespace": g.group.namespace} if g.group.namespace else {}

        def sim(context, g=g, ns=ns, first=i == 0):
            share_arguments(context)  # a command-line -p is meant for one of the graph's nodes
            g.sim = SimNode(context=context, parameter_overrides=sim_parameters(g.group, first), **ns)
            return g.sim

        def monitor(context, g=g, ns=ns):
            share_arguments(context)
            g.monitor = MonitorNode(context=context, parameter_overrides=parameters_of(g.group.monitor), **ns)
            return g.monitor

        def damper(context, g=g, ns=ns):
            share_arguments(context)
            g.damper = DamperNode(context=context, parameter_overrides=parameters_of(g.group.damper), **ns)
            return g.damper

        factories += [sim, monitor, damper]

    def recorder(context):
        share_arguments(context)
        origin["ns"] = time.time_ns()
        for g in made:
            g.sim.start_clock(origin["ns"])
        return RecorderNode(
            context=context,
            run_config=lambda: run_config(made, origin.get("ns")),
            namespaces=[g.namespace for g in groups],
            parameter_overrides=list(recorder_overrides),
        )

    return [*factories, recorder]


def graph_factories() -> list[NodeFactory]:
    """Return factories for GRAPH_NODES (one group, root namespace); the bag holds the sim's run config."""
    return group_factories([WheelGroup()], [])


def graph_arguments(args: Sequence[str] | None) -> list[str]:
    """Return ``args`` with config/graph.yaml loaded first, so command-line parameters override it."""
    args = list(args) if args else ["graph"]
    return [args[0], "--ros-args", "--params-file", str(config_dir() / "graph.yaml"), *args[1:]]


def run_graph(
    args: Sequence[str] | None = None,
    duration: float | None = None,
    on_started: Callable[[list[Node]], None] | None = None,
    factories: Sequence[NodeFactory] | None = None,
    groups: Sequence[WheelGroup] | None = None,
    made: list[GroupNodes] | None = None,
    **run_options,
) -> RunResult:
    """Run the graph in this process; see :func:`shimmy_ros.nodes.runner.run_nodes` for the options.

    ``groups`` runs those wheel groups (default one at the root), ``made`` receives their nodes;
    ``factories`` replaces the graph's nodes altogether (a scenario builds its own).
    """
    if factories is None:
        factories = group_factories(groups or [WheelGroup()], made if made is not None else [])
    return run_nodes(
        factories, graph_arguments(args), duration=duration, on_started=on_started, **run_options
    )


def split_arguments(argv: Sequence[str]) -> tuple[argparse.Namespace, list[str]]:
    """Return the graph's own options (before ``--ros-args``) and the arguments left for ROS."""
    argv = list(argv)
    cut = argv.index("--ros-args") if "--ros-args" in argv else len(argv)
    parser = argparse.ArgumentParser(prog="graph", description="the package's nodes in one process")
    parser.add_argument("--groups", help="wheel groups: a YAML file, or a name in config/groups/")
    options = parser.parse_args(argv[1:cut])
    return options, [argv[0], *argv[cut:]]


def main() -> None:
    """Run the graph until SIGINT."""
    options, args = split_arguments(sys.argv)
    try:
        groups = load_groups(options.groups) if options.groups else None
    except ShimmyError as exc:  # a bad groups file
        print(f"error: {exc}", file=sys.stderr)
        sys.exit(2)
    sys.exit(run_graph(args, groups=groups).status)


if __name__ == "__main__":
    main()
