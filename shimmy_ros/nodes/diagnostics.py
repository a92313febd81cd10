"""The package's diagnostic statuses: one per node and concern, published as DiagnosticArray at 1 Hz."""

from __future__ import annotations

from collections.abc import Mapping

from builtin_interfaces.msg import Time
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rclpy.node import Node
from rclpy.publisher import Publisher

HARDWARE_ID = "shimmy_ros"


def node_status(
    node: Node,
    concern: str,
    level: bytes,
    message: str,
    values: Mapping[str, str],
    hardware_id: str = HARDWARE_ID,
) -> DiagnosticStatus:
    """Return a status named ``"<node fqn>: <concern>"`` with ``values`` as key/value pairs."""
    return DiagnosticStatus(
        level=level,
        name=f"{node.get_fully_qualified_name()}: {concern}",
        message=message,
        hardware_id=hardware_id,
        values=[KeyValue(key=k, value=v) for k, v in values.items()],
    )


def publish_status(publisher: Publisher, status: DiagnosticStatus, stamp: Time) -> None:
    """Publish one status as a DiagnosticArray stamped ``stamp``."""
    msg = DiagnosticArray(status=[status])
    msg.header.stamp = stamp
    publisher.publish(msg)
