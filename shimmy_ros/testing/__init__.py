"""Launch-free ROS 2 test harness for suites that test a vehicle stack against shimmy_ros's nodes.

``RosHarness`` gives a test a private rclpy Context on an isolated domain with one executor, the
package's nodes by short name, collectors, bounded waits and the sim's inputs (kick, towing speed).
Add ``pytest_plugins = ["shimmy_ros.testing.pytest_plugin"]`` to a conftest.py for the fixtures
``ros_harness`` and ``ros_events_harness``. Only the plugin module needs pytest.
"""

from shimmy_ros.nodes.harness import (
    DEFAULT_TIMEOUT_S,
    NODE_CLASSES,
    Collector,
    HarnessError,
    HarnessTimeoutError,
    LeakedThreadsError,
    RosHarness,
    spin_executor_until,
)
from shimmy_ros.nodes.isolation import claim_free_domain, isolate_process, isolated_domain_id, process_env

__all__ = [
    "DEFAULT_TIMEOUT_S",
    "NODE_CLASSES",
    "Collector",
    "HarnessError",
    "HarnessTimeoutError",
    "LeakedThreadsError",
    "RosHarness",
    "claim_free_domain",
    "isolate_process",
    "isolated_domain_id",
    "process_env",
    "spin_executor_until",
]
