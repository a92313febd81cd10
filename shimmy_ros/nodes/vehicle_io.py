"""A vehicle's standard inputs and outputs for the nodes: towing speed types, joint names, state QoS.

One place for what the sim, the damper and the monitor share when they run on a vehicle rather than
on each other: the towing speed arrives as ``geometry_msgs/TwistStamped`` (default), ``Twist`` (a
``cmd_vel``) or ``nav_msgs/Odometry``, chosen by the parameter ``speed_msg_type``; the caster is one
joint among many in a ``sensor_msgs/JointState`` (``joint_name``, other joints ``joint_prefix``-ed,
``frame_id``); the state topics are published ``reliable`` (default) or ``sensor_data`` (best effort);
a state's stamp is its header's (``stamp_source`` ``header``) or, for a driver that leaves the header
unstamped, the node clock's at reception (``receive``).

ROS 2 matches a best-effort subscription with both kinds of publisher, but a reliable subscription
with a best-effort publisher never: it receives nothing (rclpy reports an incompatible-QoS event).
A node subscribing with ``state_qos`` ``sensor_data`` therefore works on either sim.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass

from geometry_msgs.msg import Twist, TwistStamped
from nav_msgs.msg import Odometry
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy, qos_profile_sensor_data

from shimmy_ros.estimation.monitor import towing_speed_of
from shimmy_ros.nodes.runner import NodeConfigError

__all__ = [
    "CASTER_JOINT",
    "SPEED_MSG_TYPES",
    "STAMP_SOURCES",
    "STATE_QOS",
    "JointNaming",
    "declare_joint_naming",
    "declare_speed_msg_type",
    "declare_stamp_source",
    "declare_state_qos",
    "joint_index",
    "joint_naming",
    "speed_message",
    "speed_msg_type",
    "stamp_source",
    "state_qos",
    "state_stamp_ns",
    "state_publisher_qos",
    "state_subscription_qos",
    "subscribe_towing_speed",
]

# The model's name of the caster joint (Model.joints); on the wire it is called ``joint_name``.
CASTER_JOINT = "caster"
# speed_msg_type -> message class; towing_speed_of reads linear.x [m/s] of each
SPEED_MSG_TYPES = {"TwistStamped": TwistStamped, "Twist": Twist, "Odometry": Odometry}
STATE_QOS = ("reliable", "sensor_data")
STAMP_SOURCES = ("header", "receive")


def _choice(parameter: str, value: str, allowed: Sequence[str]) -> str:
    if value not in allowed:
        raise NodeConfigError(f"{parameter} must be one of {', '.join(allowed)}, not {value!r}")
    return value


def declare_speed_msg_type(node) -> None:
    """Declare ``speed_msg_type`` (TwistStamped | Twist | Odometry) on ``node`` (in its constructor)."""
    node.declare(
        "speed_msg_type",
        "TwistStamped",
        "message type on towing/velocity: TwistStamped, Twist (a cmd_vel) or Odometry; another value "
        "fails the configure (with autostart: status 2); start-up only",
    )


def speed_msg_type(node) -> str:
    """Return ``node``'s ``speed_msg_type``; an unknown type raises NodeConfigError (configure fails)."""
    return _choice("speed_msg_type", node.value("speed_msg_type"), tuple(SPEED_MSG_TYPES))


def speed_message(speed_msg_type: str, speed: float, stamp=None):
    """Return a ``speed_msg_type`` message carrying the towing speed ``speed`` [m/s] in linear.x.

    ``stamp`` (builtin_interfaces/Time) goes into the header of the stamped types.
    """
    msg = SPEED_MSG_TYPES[_choice("speed_msg_type", speed_msg_type, tuple(SPEED_MSG_TYPES))]()
    twist = (
        msg
        if speed_msg_type == "Twist"
        else msg.twist
        if speed_msg_type == "TwistStamped"
        else msg.twist.twist
    )
    twist.linear.x = speed
    if stamp is not None and speed_msg_type != "Twist":
        msg.header.stamp = stamp
    return msg


def subscribe_towing_speed(
    node, speed_msg_type: str, callback: Callable[[float], None], topic: str = "towing/velocity", depth=10
):
    """Subscribe ``topic`` with the ``speed_msg_type`` message; ``callback`` gets linear.x [m/s].

    Every message's speed is passed on, non-finite ones included (the sim counts them as refused).
    """
    msg_class = SPEED_MSG_TYPES[_choice("speed_msg_type", speed_msg_type, tuple(SPEED_MSG_TYPES))]
    return node.managed_subscription(msg_class, topic, lambda msg: callback(towing_speed_of(msg)), depth)


def declare_state_qos(
    node,
    text: str = "QoS of the caster/state subscription: reliable or sensor_data (best effort); start-up only",
) -> None:
    """Declare ``state_qos`` (reliable | sensor_data) on ``node`` (in its constructor)."""
    node.declare("state_qos", "reliable", text)


def state_qos(node) -> str:
    """Return ``node``'s ``state_qos``; an unknown one raises NodeConfigError (configure fails)."""
    return _choice("state_qos", node.value("state_qos"), STATE_QOS)


def state_publisher_qos(kind: str, depth: int) -> QoSProfile:
    """Return the QoS the sim publishes states with: reliable keep-last ``depth``, or sensor_data as is."""
    if _choice("state_qos", kind, STATE_QOS) == "reliable":
        return QoSProfile(depth=depth)
    return qos_profile_sensor_data  # best effort, volatile, keep-last 5


def state_subscription_qos(kind: str, depth: int) -> QoSProfile:
    """Return the QoS a node subscribes to states with: reliable or best effort, keep-last ``depth``.

    The subscription keeps its own depth with sensor_data too: its queue is what absorbs a burst of
    states while the executor is busy, best effort or not.
    """
    reliability = ReliabilityPolicy.RELIABLE
    if _choice("state_qos", kind, STATE_QOS) == "sensor_data":
        reliability = ReliabilityPolicy.BEST_EFFORT
    return QoSProfile(
        history=HistoryPolicy.KEEP_LAST,
        depth=depth,
        reliability=reliability,
        durability=DurabilityPolicy.VOLATILE,
    )


def declare_stamp_source(
    node,
    text: str = "caster/state stamps: header (header.stamp), or receive (the node clock at reception, for "
    "a driver that leaves header.stamp 0); another value fails the configure; start-up only",
) -> None:
    """Declare ``stamp_source`` (header | receive) on ``node`` (in its constructor)."""
    node.declare("stamp_source", "header", text)


def stamp_source(node) -> str:
    """Return ``node``'s ``stamp_source``; an unknown one raises NodeConfigError (configure fails)."""
    return _choice("stamp_source", node.value("stamp_source"), STAMP_SOURCES)


def state_stamp_ns(node, msg, source: str) -> int:
    """Return the stamp [integer ns] of the state ``msg``: its header's, or ``node``'s clock now (receive)."""
    if source == "receive":
        return node.get_clock().now().nanoseconds
    return msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec


@dataclass(frozen=True)
class JointNaming:
    """How the sim names its joints and frames on the wire.

    ``joint_name`` is the caster joint's name; ``joint_prefix`` is prepended to the model's other
    joints (so several casters merge into one ``joint_states`` without collisions); ``frame_id`` is
    the JointState's header frame, ``wrench_frame_id`` the tyre wrench's.
    """

    joint_name: str = CASTER_JOINT
    joint_prefix: str = ""
    frame_id: str = ""
    wrench_frame_id: str = "contact"

    def wire_names(self, model_joints: Sequence[str]) -> list[str]:
        """Return the published names of the model's joints ``model_joints``; NodeConfigError on a clash."""
        names = [self.joint_name if j == CASTER_JOINT else self.joint_prefix + j for j in model_joints]
        if len(set(names)) < len(names):
            raise NodeConfigError(f"joint_name / joint_prefix give joints of one name: {names}")
        return names


def declare_joint_naming(node) -> None:
    """Declare ``joint_name``, ``joint_prefix``, ``frame_id``, ``wrench_frame_id`` (in the constructor)."""
    node.declare("joint_name", CASTER_JOINT, "published name of the caster joint; start-up only")
    node.declare(
        "joint_prefix",
        "",
        "prefix of the model's other joints' names (several casters in one joint_states without "
        "collisions); start-up only",
    )
    node.declare("frame_id", "", "header.frame_id of caster/state; start-up only")
    node.declare("wrench_frame_id", "contact", "header.frame_id of caster/tyre_wrench; start-up only")


def joint_naming(node) -> JointNaming:
    """Return ``node``'s joint naming; an empty ``joint_name`` raises NodeConfigError (configure fails)."""
    naming = JointNaming(
        *(node.value(n) for n in ("joint_name", "joint_prefix", "frame_id", "wrench_frame_id"))
    )
    if not naming.joint_name:
        raise NodeConfigError("joint_name must not be empty")
    return naming


def joint_index(names: Sequence[str], joint: str) -> int | None:
    """Return the index of ``joint`` in a JointState's ``names`` (None when absent)."""
    try:
        return list(names).index(joint)
    except ValueError:
        return None
