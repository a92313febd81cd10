"""The nodes' parameter tables of docs/nodes.md, made from the nodes' own declarations.

Each node class is created unconfigured (``autostart`` false) and its declared parameters are read
back: name, type, the default it was declared with and the description of its ParameterDescriptor,
the text ``ros2 param describe`` shows. So the page states what the code declares and cannot go
stale unnoticed (``test/test_docs_parameters.py`` compares them). ROS's own parameters and the
model-dependent ``params.*`` are left out; the page describes those in prose.

The page holds one block per node between markers::

    <!-- generated: parameters sim_node (python -m shimmy_ros.nodes.parameter_docs) -->
    ...
    <!-- end generated -->

``python -m shimmy_ros.nodes.parameter_docs`` prints every block; ``--write FILE`` rewrites the
blocks of FILE in place, ``--check FILE`` exits with status 1 when one differs. Run on its own, the
generator's nodes live in a private rclpy Context on a domain no other process on the host uses,
with loopback discovery, so they never show in another ROS graph.
"""

from __future__ import annotations

import argparse
import os
import re
import sys
from collections.abc import Iterator, Mapping
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path

import rclpy
from rclpy.context import Context
from rclpy.parameter import Parameter
from rclpy.signals import SignalHandlerOptions

from shimmy_ros.nodes.harness import RosHarness
from shimmy_ros.nodes.isolation import FIRST_DOMAIN, LAST_DOMAIN, claim_free_domain
from shimmy_ros.nodes.model_parameters import PREFIX as MODEL_PREFIX
from shimmy_ros.nodes.runner import ROS_PARAMETER_PREFIXES

__all__ = [
    "COMMAND",
    "NODES",
    "ParameterDoc",
    "block",
    "documented_parameters",
    "main",
    "node_parameters",
    "parameter_table",
    "stale_blocks",
    "update_blocks",
]

COMMAND = "python -m shimmy_ros.nodes.parameter_docs"
# executable -> the harness's short name of its node class
NODES = {"sim_node": "sim", "damper_node": "damper", "monitor_node": "monitor", "recorder_node": "recorder"}
# Declared by rclpy for every node; their meaning is ROS's, not the package's.
ROS_PARAMETERS = ("use_sim_time", "start_type_description_service")
SKIPPED_PREFIXES = (*ROS_PARAMETER_PREFIXES, MODEL_PREFIX)
END_MARKER = "<!-- end generated -->"
_BLOCK = re.compile(
    r"^<!-- generated: parameters (?P<node>\S+) \("
    + re.escape(COMMAND)
    + r"\) -->\n.*?^"
    + re.escape(END_MARKER)
    + r"$",
    re.M | re.S,
)
_TYPE_NAMES = {
    Parameter.Type.BOOL: "bool",
    Parameter.Type.INTEGER: "int",
    Parameter.Type.DOUBLE: "double",
    Parameter.Type.STRING: "string",
    Parameter.Type.BYTE_ARRAY: "byte[]",
    Parameter.Type.BOOL_ARRAY: "bool[]",
    Parameter.Type.INTEGER_ARRAY: "int[]",
    Parameter.Type.DOUBLE_ARRAY: "double[]",
    Parameter.Type.STRING_ARRAY: "string[]",
}


@dataclass(frozen=True)
class ParameterDoc:
    """One declared parameter as the page states it: name, type name, declared default, description."""

    name: str
    type_name: str
    default: object
    description: str


def begin_marker(executable: str) -> str:
    """Return the line that opens the generated block of ``executable`` (a key of :data:`NODES`)."""
    return f"<!-- generated: parameters {executable} ({COMMAND}) -->"


def documented(name: str) -> bool:
    """Return whether parameter ``name`` belongs in a generated table (not ROS's own, not ``params.*``)."""
    return name not in ROS_PARAMETERS and not name.startswith(SKIPPED_PREFIXES)


def documented_parameters(node) -> list[ParameterDoc]:
    """Return ``node``'s documented parameters in declaration order, with the defaults it declared.

    The value rclpy holds is the start-up one (``autostart`` false here), so the default comes from
    what the node's ``declare`` recorded; a parameter declared around it has no default to state
    and raises ValueError.
    """
    names = [n for n in node.list_parameters([], 0).names if documented(n)]
    undeclared = [n for n in names if n not in node.declared_defaults]
    if undeclared:
        raise ValueError(f"{node.get_name()}: {', '.join(undeclared)} not declared through declare()")
    docs = []
    for name, descriptor in zip(names, node.describe_parameters(names), strict=True):
        default = node.declared_defaults[name]
        kind = Parameter.Type.from_parameter_value(default)
        docs.append(ParameterDoc(name, _TYPE_NAMES[kind], default, descriptor.description))
    return docs


@contextmanager
def private_context() -> Iterator[Context]:
    """Yield an initialised rclpy Context on a domain claimed free on this host, loopback discovery only.

    Raises RuntimeError when every domain is taken: the nodes would join someone's graph.
    """
    # rcl reads these at init; static peers would be contacted across hosts even on loopback
    os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    os.environ.pop("ROS_LOCALHOST_ONLY", None)
    os.environ.pop("ROS_STATIC_PEERS", None)
    domain, claim = claim_free_domain(FIRST_DOMAIN + os.getpid() % (LAST_DOMAIN - FIRST_DOMAIN))
    if claim is None:
        raise RuntimeError("no free ROS domain on this host for the documentation's nodes")
    context = Context()
    try:
        # No log files and no /rosout: the nodes only declare their parameters.
        args = ["--ros-args", "--log-level", "warn", "--disable-external-lib-logs", "--disable-rosout-logs"]
        rclpy.init(
            args=args, context=context, domain_id=domain, signal_handler_options=SignalHandlerOptions.NO
        )
        try:
            yield context
        finally:
            rclpy.try_shutdown(context=context)
    finally:
        claim.close()


def node_parameters(context: Context | None = None) -> dict[str, list[ParameterDoc]]:
    """Return executable -> its node's documented parameters, each node created unconfigured.

    ``context``: an initialised rclpy Context (a test's); None: a private one (:func:`private_context`).
    """
    if context is None:
        with private_context() as own:
            return node_parameters(own)
    out = {}
    for executable, short in NODES.items():
        cls = RosHarness.node_class(short)
        node = cls(context=context, parameter_overrides=[Parameter("autostart", value=False)])
        try:
            out[executable] = documented_parameters(node)
        finally:
            node.destroy_node()
    return out


def _format_default(value) -> str:
    if isinstance(value, bool):
        text = "true" if value else "false"
    elif isinstance(value, float):
        text = f"{value:.6g}"
        if text.lstrip("-").isdigit():
            text += ".0"  # a double stays recognisable as one, as it must be given (500.0)
    elif isinstance(value, str):
        text = value or '""'
    elif isinstance(value, list | tuple):
        text = "[" + ", ".join(f'"{v}"' if isinstance(v, str) else _format_default(v) for v in value) + "]"
    else:
        text = str(value)
    return text


def _cell(text: str) -> str:
    # Markdown would read these as a cell break, HTML, emphasis or code; intraword _ is literal.
    text = re.sub(r"([\\|<*`])", r"\\\1", text)
    return re.sub(r"(?<![A-Za-z0-9])_|_(?![A-Za-z0-9])", r"\\_", text)


def parameter_table(docs: list[ParameterDoc]) -> str:
    """Return the Markdown table (name, type, default, meaning) of ``docs``, ending in a newline."""
    rows = ["| name | type | default | meaning |", "|---|---|---|---|"]
    for doc in docs:
        default = _format_default(doc.default).replace("|", "\\|")
        rows.append(f"| `{doc.name}` | {doc.type_name} | `{default}` | {_cell(doc.description)} |")
    return "\n".join(rows) + "\n"


def block(executable: str, docs: list[ParameterDoc]) -> str:
    """Return the generated block of ``executable``: markers around its table, blank lines between."""
    return f"{begin_marker(executable)}\n\n{parameter_table(docs)}\n{END_MARKER}"


def _blocks_in(text: str) -> dict[str, re.Match]:
    found: dict[str, re.Match] = {}
    for match in _BLOCK.finditer(text):
        name = match["node"]
        if name not in NODES:
            raise ValueError(f"generated block of unknown node {name!r}; the nodes: {', '.join(NODES)}")
        if name in found:
            raise ValueError(f"two generated blocks of {name}")
        found[name] = match
    missing = [n for n in NODES if n not in found]
    if missing:
        raise ValueError(f"no generated block of {', '.join(missing)} (a line {begin_marker(missing[0])})")
    return found


def stale_blocks(text: str, parameters: Mapping[str, list[ParameterDoc]]) -> list[str]:
    """Return the executables whose block in ``text`` differs from ``parameters`` (ValueError: none there)."""
    found = _blocks_in(text)
    return [n for n in NODES if found[n].group(0) != block(n, parameters[n])]


def update_blocks(text: str, parameters: Mapping[str, list[ParameterDoc]]) -> str:
    """Return ``text`` with every node's generated block made from ``parameters`` (ValueError: none there)."""
    _blocks_in(text)
    return _BLOCK.sub(lambda m: block(m["node"], parameters[m["node"]]), text)


def main(argv: list[str] | None = None) -> int:
    """Print, write or check the generated parameter blocks; return the exit status."""
    parser = argparse.ArgumentParser(prog=COMMAND, description=__doc__.split("\n", 1)[0])
    action = parser.add_mutually_exclusive_group()
    action.add_argument("--write", metavar="FILE", type=Path, help="rewrite FILE's generated blocks in place")
    action.add_argument(
        "--check", metavar="FILE", type=Path, help="exit 1 if a generated block of FILE is stale"
    )
    args = parser.parse_args(argv)
    path = args.write or args.check
    text = path.read_text() if path else ""
    parameters = node_parameters()
    if path is None:
        print("\n\n".join(block(n, parameters[n]) for n in NODES))
        return 0
    try:
        stale = stale_blocks(text, parameters)
    except ValueError as exc:
        print(f"{path}: {exc}", file=sys.stderr)
        return 2
    if args.check:
        if stale:
            print(
                f"{path}: the parameter tables of {', '.join(stale)} differ from the nodes' declarations; "
                f"run: {COMMAND} --write {path}",
                file=sys.stderr,
            )
            return 1
        return 0
    if stale:
        path.write_text(update_blocks(text, parameters))
        print(f"{path}: rewrote the parameter tables of {', '.join(stale)}", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
