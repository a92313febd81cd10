"""Console-script entry points: catch an early stop first, then import and run the executable.

``sim_node`` etc. (setup.py) call these, so a Ctrl-C during the node module's imports is kept (see
:mod:`shimmy_ros.nodes.early_stop`); the node modules themselves are imported only then.
"""

from __future__ import annotations

import importlib

from shimmy_ros.nodes.early_stop import catch_early


def _run(module: str) -> None:
    catch_early()
    importlib.import_module(f"shimmy_ros.nodes.{module}").main()


def sim_node() -> None:
    """Run sim_node."""
    _run("sim_node")


def monitor_node() -> None:
    """Run monitor_node."""
    _run("monitor_node")


def damper_node() -> None:
    """Run damper_node."""
    _run("damper_node")


def recorder_node() -> None:
    """Run recorder_node."""
    _run("recorder_node")


def graph() -> None:
    """Run the in-process graph."""
    _run("graph")
