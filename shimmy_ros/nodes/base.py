"""What every node of the package shares: parameter declaration, refusal of unknown names, graph checks.

A node of this package declares its parameters through :meth:`ShimmyNode.declare`, so a value of the
wrong type given at start-up (``-p rate:=500`` for a double) ends the node with a reason instead of an
rclpy traceback; it refuses undeclared parameters naming them (rclpy's own message lists none); and it
reports in its diagnostics when another node in the graph has its fully qualified name, because two
such nodes mix their topics, services and parameters without any error.
"""

from __future__ import annotations

from rcl_interfaces.msg import ParameterDescriptor
from rclpy.exceptions import (
    InvalidParameterTypeException,
    InvalidParameterValueException,
    ParameterNotDeclaredException,
)
from rclpy.node import Node
from rclpy.parameter import Parameter

from shimmy_ros.nodes.runner import NodeConfigError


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


class ShimmyNode(Node):
    """rclpy Node with the package's parameter handling and graph-consistency warnings."""

    def __init__(self, node_name: str, **kwargs):
        super().__init__(node_name, **kwargs)
        self.add_pre_set_parameters_callback(self._refuse_undeclared)
        self._logged_graph_warnings: set[str] = set()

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
            return self.declare_parameter(name, default, descriptor).value
        except InvalidParameterTypeException as exc:
            hint = " (write a double with a decimal point, e.g. 500.0)" if isinstance(default, float) else ""
            raise NodeConfigError(
                f"parameter '{name}' must be of type {type(default).__name__}{hint}: {exc}"
            ) from exc
        except InvalidParameterValueException as exc:  # outside the descriptor's range
            raise NodeConfigError(f"parameter '{name}' refused: {exc}") from exc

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
