"""Keep a test process's ROS traffic to itself: loopback discovery, a private domain, a log directory.

Two test runs on one machine (two engineers, two checkouts, CI beside a developer) must not see each
other's nodes: two runs sharing a domain mixed their ``/caster/state`` streams. Discovery is kept on
loopback and each process claims a domain no other process on the host uses. Importing this module
changes nothing; :func:`isolate_process` or the first :class:`~shimmy_ros.testing.RosHarness` does.
"""

from __future__ import annotations

import os
import socket
import tempfile
import threading
from pathlib import Path

__all__ = ["claim_free_domain", "domains_in_use", "isolate_process", "isolated_domain_id", "process_env"]

# Domain IDs 0-101 are valid on Linux with the default RTPS ports; 0 is the default of every other
# ROS user on the host, so it is never claimed.
FIRST_DOMAIN, LAST_DOMAIN = 1, 101
_RTPS_BASE_PORT, _RTPS_DOMAIN_GAIN = 7400, 250

_lock = threading.Lock()
_claimed: tuple[int, socket.socket | None] | None = None


def domains_in_use() -> set[int]:
    """Return the DDS domains with a participant on this host: RTPS ports are 7400 + 250 * domain + offset."""
    used = set()
    for table in ("/proc/net/udp", "/proc/net/udp6"):
        try:
            rows = Path(table).read_text().splitlines()[1:]
        except OSError:
            continue
        for row in rows:
            port = int(row.split()[1].rsplit(":", 1)[1], 16)
            if port >= _RTPS_BASE_PORT:
                used.add((port - _RTPS_BASE_PORT) // _RTPS_DOMAIN_GAIN)
    return used


def claim_free_domain(first: int) -> tuple[int, socket.socket | None]:
    """Claim the first domain in 1-101, from ``first`` on (cyclically), that no process here uses.

    The claim is a socket bound to the domain's last RTPS port (offset 249, a participant's only from
    the 120th on), to be held as long as the domain is in use: another process sees the domain taken
    even while this one has no participant (between two tests), and two processes starting together
    cannot both bind it. Returns ``(first, None)`` when every domain is taken.
    """
    used = domains_in_use()
    count = LAST_DOMAIN - FIRST_DOMAIN + 1
    for k in range(count):
        domain = FIRST_DOMAIN + (first - FIRST_DOMAIN + k) % count
        if domain in used:
            continue
        claim = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        try:
            claim.bind(("127.0.0.1", _RTPS_BASE_PORT + _RTPS_DOMAIN_GAIN * domain + 249))
        except OSError:
            claim.close()
            continue
        return domain, claim
    return first, None


def isolated_domain_id() -> int:
    """Return this process's test domain: ``$ROS_DOMAIN_ID`` when set, else one claimed for the process.

    The claim starts from a domain derived from the PID and is held until the process ends, so every
    harness of the process (and every node process it starts) shares the one domain.
    """
    global _claimed
    if "ROS_DOMAIN_ID" in os.environ:
        return int(os.environ["ROS_DOMAIN_ID"])
    with _lock:
        if _claimed is None:
            _claimed = claim_free_domain(FIRST_DOMAIN + os.getpid() % (LAST_DOMAIN - FIRST_DOMAIN))
        return _claimed[0]


def prepare_discovery_and_logs() -> None:
    """Set loopback discovery and a log directory in this process, before the first rclpy context.

    rcl reads the discovery range at every ``rclpy.init`` and the log directory at the first one; the
    deprecated ``ROS_LOCALHOST_ONLY`` would conflict with the range, so it is removed.
    """
    os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    os.environ.pop("ROS_LOCALHOST_ONLY", None)
    os.environ.setdefault("ROS_LOG_DIR", tempfile.mkdtemp(prefix="shimmy_ros_log_"))


def isolate_process() -> int:
    """Apply the isolation to this process's environment, ``ROS_DOMAIN_ID`` included; return the domain.

    For a test suite whose subprocesses inherit ``os.environ`` unchanged (a command-line tool that
    starts nodes): call it once at import of the suite's conftest, before any rclpy context. The
    variable is set in this process only, never in the shell that started it.
    """
    prepare_discovery_and_logs()
    domain = isolated_domain_id()
    os.environ["ROS_DOMAIN_ID"] = str(domain)
    return domain


def process_env(domain_id: int | None = None, base: dict[str, str] | None = None) -> dict[str, str]:
    """Return the environment for a node process with this process's isolation (``base``: os.environ).

    Output is unbuffered, so a test reading the process's stdout sees each line as it is written.
    """
    prepare_discovery_and_logs()
    env = dict(os.environ if base is None else base)
    env["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    env.pop("ROS_LOCALHOST_ONLY", None)
    env.setdefault("ROS_LOG_DIR", os.environ["ROS_LOG_DIR"])
    env["ROS_DOMAIN_ID"] = str(isolated_domain_id() if domain_id is None else domain_id)
    env["PYTHONUNBUFFERED"] = "1"
    return env
