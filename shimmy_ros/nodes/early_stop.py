"""A stop asked for while an executable is still importing (Ctrl-C or SIGTERM in its first seconds).

Python's default SIGINT handler raises KeyboardInterrupt wherever the main thread is; during the
imports of rclpy, numpy and numba one of them swallowed it, the signal was lost and the node then ran
until a second one (seen: sim_node stopped 0.7 s after start ran on). The executables therefore
record a stop from their first line on, and :func:`shimmy_ros.nodes.runner.run_nodes` honours it. Only
the standard library here: this runs before the heavy imports.
"""

from __future__ import annotations

import signal
import threading

requested = threading.Event()


def catch_early() -> None:
    """Make SIGINT and SIGTERM set :data:`requested` until the runner installs its own handlers."""
    if threading.current_thread() is not threading.main_thread():
        return
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, lambda *_: requested.set())
