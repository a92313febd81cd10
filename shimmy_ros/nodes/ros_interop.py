"""Message classes by type name and QoS profiles to and from the rosbag2 form (recorder and replay).

rosbag2 stores each topic's type as ``pkg/msg/Type`` and its offered QoS as a list of dicts (see
:mod:`shimmy_ros.bag.metadata`); a node needs the Python message class and an rclpy QoSProfile.
"""

from __future__ import annotations

import importlib
from collections.abc import Iterable, Mapping
from typing import Any

from rclpy.duration import Duration
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

from shimmy_ros.bag.schema import full_type_name, split_type_name
from shimmy_ros.errors import ShimmyError


class UnknownMessageTypeError(ShimmyError, LookupError):
    """A message type whose Python module is not installed."""


def message_class(type_name: str) -> type:
    """Return the Python class of ``pkg/msg/Type`` (or ``pkg/Type``); raise UnknownMessageTypeError."""
    pkg, name = split_type_name(full_type_name(type_name))
    try:
        return getattr(importlib.import_module(f"{pkg}.msg"), name)
    except (ImportError, AttributeError):
        raise UnknownMessageTypeError(
            f"message type {type_name} is not installed (no {pkg}.msg.{name})"
        ) from None


def type_name_of(msg_class: type) -> str:
    """Return ``pkg/msg/Type`` for a generated message class."""
    pkg = msg_class.__module__.split(".")[0]
    return f"{pkg}/msg/{msg_class.__name__}"


def _duration_ns(value: Mapping[str, int] | None) -> int:
    if not value:
        return 0
    return int(value.get("sec", 0)) * 1_000_000_000 + int(value.get("nsec", 0))


def qos_from_offered(profiles: Iterable[Mapping[str, Any]], depth: int) -> QoSProfile:
    """Return a QoS compatible with every offered profile, keeping the last ``depth`` messages.

    As rosbag2 does: reliable only if every publisher offers reliable, transient-local only if every
    publisher offers it (a reliable or transient-local request would not match a weaker offer);
    deadline, lifespan and liveliness are left at their defaults, which match any offer.
    """
    profiles = list(profiles)
    reliable = all(p.get("reliability", "reliable") == "reliable" for p in profiles)
    latched = bool(profiles) and all(p.get("durability") == "transient_local" for p in profiles)
    return QoSProfile(
        history=HistoryPolicy.KEEP_LAST,
        depth=depth,
        reliability=ReliabilityPolicy.RELIABLE if reliable else ReliabilityPolicy.BEST_EFFORT,
        durability=DurabilityPolicy.TRANSIENT_LOCAL if latched else DurabilityPolicy.VOLATILE,
    )


def qos_like_offered(profiles: Iterable[Mapping[str, Any]], min_depth: int) -> QoSProfile:
    """Return the QoS a replaying publisher offers for the recorded offers, depth at least ``min_depth``.

    The strongest of them: reliable (transient-local) if any recorded publisher offered it, since such
    an offer still matches every subscription the weaker ones matched; lifespan of the first.
    """
    profiles = list(profiles)
    reliable = not profiles or any(p.get("reliability", "reliable") == "reliable" for p in profiles)
    latched = any(p.get("durability") == "transient_local" for p in profiles)
    qos = QoSProfile(
        history=HistoryPolicy.KEEP_LAST,
        depth=max([min_depth, *(int(p.get("depth", 0) or 0) for p in profiles)]),
        reliability=ReliabilityPolicy.RELIABLE if reliable else ReliabilityPolicy.BEST_EFFORT,
        durability=DurabilityPolicy.TRANSIENT_LOCAL if latched else DurabilityPolicy.VOLATILE,
    )
    lifespan = _duration_ns(profiles[0].get("lifespan")) if profiles else 0
    if lifespan and lifespan < 2**63 - 1:
        qos.lifespan = Duration(nanoseconds=lifespan)
    return qos
