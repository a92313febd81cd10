"""pytest fixtures of the harness: ``pytest_plugins = ["shimmy_ros.testing.pytest_plugin"]`` in a conftest.py.

Each fixture yields a fresh :class:`~shimmy_ros.testing.RosHarness` for one test and closes it after
the test, failing the test's teardown when a thread it started is still running.
"""

from __future__ import annotations

import pytest

from shimmy_ros.nodes.harness import RosHarness


@pytest.fixture
def ros_harness():
    """Yield a RosHarness on a SingleThreadedExecutor for one test."""
    with RosHarness(executor="single") as harness:
        yield harness


@pytest.fixture
def ros_events_harness():
    """Yield a RosHarness on rclpy's EventsExecutor (what the package's executables spin) for one test."""
    with RosHarness(executor="events") as harness:
        yield harness
