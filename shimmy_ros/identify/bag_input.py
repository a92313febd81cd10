"""A bag's caster angle, towing speed and kicks as series for the identification (no ROS needed).

Read as the offline monitor reads (:mod:`shimmy_ros.estimation.offline`): any rosbag2 MCAP bag with
ros2msg schemas, the caster one joint of a sensor_msgs/JointState topic (the busiest, or ``--topic``),
the speed on a TwistStamped, Twist or Odometry topic, decoded with the bag's own schemas. Samples
are kept at their header stamps; non-finite angles, repeated and out-of-order stamps are dropped
and counted (the monitor's input rules). A ``caster/kick`` topic (std_msgs/Float64, a caster-rate
impulse without a stamp) is timed at the stamp of the last caster state received before it, as the
report times it; so are the speed messages (a Twist has no stamp, and a sim's speed node stamps on
its own clock, which runs apart from simulated time when the sim lags).
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass, field

import numpy as np

from shimmy_ros.bag.metadata import group_run_config
from shimmy_ros.bag.reader import read_bag, schema_decoders
from shimmy_ros.config_paths import file_sha256
from shimmy_ros.errors import BagError
from shimmy_ros.estimation.joint_input import OTHER_JOINT, read_joint
from shimmy_ros.estimation.monitor import towing_speed_of
from shimmy_ros.estimation.offline import JOINT_STATE, SPEED_TYPES

__all__ = ["BagSeries", "read_series"]

KICK_TYPE = "std_msgs/msg/Float64"


@dataclass
class BagSeries:
    """One bag's caster angle [rad], speed [m/s] and kick stamps [ns], all on the state's clock."""

    directory: str
    sha256: str
    state_topic: str
    speed_topic: str | None
    kick_topic: str | None
    stamps_ns: np.ndarray
    angle_rad: np.ndarray
    speed_stamps_ns: np.ndarray
    speed_m_s: np.ndarray
    kick_stamps_ns: np.ndarray
    run_speed_m_s: float  # the run configuration's towing_speed, NaN if none
    dropped: dict[str, int] = field(default_factory=dict)


def _stamp(decoded) -> int | None:
    header = getattr(decoded, "header", None)
    if header is None:
        return None
    return int(header.stamp.sec) * 1_000_000_000 + int(header.stamp.nanosec)


def _kick_topic(topics: dict) -> str | None:
    found = [
        name for name, rec in topics.items() if name.endswith("caster/kick") and rec.type_name == KICK_TYPE
    ]
    return max(found, key=lambda name: topics[name].message_count) if found else None


def read_series(
    directory: str | os.PathLike[str],
    *,
    joint: str = "caster",
    state_topic: str | None = None,
    speed_topic: str | None = None,
) -> BagSeries:
    """Return the series of one bag (module docstring); BagError where it holds no such joint."""
    bag = read_bag(directory)
    state_topic = bag.pick_topic(state_topic, (JOINT_STATE,), "state")
    if state_topic is None:
        raise BagError(f"no sensor_msgs/msg/JointState topic in {bag.directory}")
    speed_topic = bag.pick_topic(speed_topic, SPEED_TYPES, "speed")
    kick_topic = _kick_topic(bag.topics)
    config = group_run_config(bag.run_config or {}, state_topic)
    run_speed = float(dict(config.get("parameters", {})).get("towing_speed", math.nan))
    decoders = schema_decoders(bag.mcap_path)
    topics = [t for t in (state_topic, speed_topic, kick_topic) if t]
    types = {t: bag.topics[t].type_name for t in topics}
    stamps: list[int] = []
    angles: list[float] = []
    speed_stamps: list[int] = []
    speeds: list[float] = []
    kicks: list[int] = []
    dropped = {"other_joint": 0, "malformed": 0, "nonfinite": 0, "repeated_or_out_of_order": 0}
    last = None  # the last accepted state's stamp
    for message in bag.messages(topics):
        decoded = decoders[types[message.topic]](message.data)
        if message.topic == state_topic:
            problem, angle, _ = read_joint(decoded.name, decoded.position, decoded.velocity, joint)
            stamp = _stamp(decoded)
            if problem:
                dropped["other_joint" if problem == OTHER_JOINT else "malformed"] += 1
            elif not math.isfinite(angle):
                dropped["nonfinite"] += 1
            elif stamp is None or (last is not None and stamp <= last):
                dropped["repeated_or_out_of_order"] += 1
            else:
                stamps.append(stamp)
                angles.append(angle)
                last = stamp
        elif message.topic == kick_topic:
            if last is not None:
                kicks.append(last)
        else:
            value = towing_speed_of(decoded)
            # on the state's clock: the speed node's own stamps run apart from simulated time when the
            # sim lags, and a Twist has none
            stamp = last if last is not None else _stamp(decoded)
            if math.isfinite(value) and stamp is not None:
                speed_stamps.append(stamp)
                speeds.append(value)
    if not stamps:
        raise BagError(f"no samples of joint '{joint}' on {state_topic} in {bag.directory}")
    order = np.argsort(np.asarray(speed_stamps, dtype=np.int64), kind="stable")
    return BagSeries(
        directory=str(bag.directory),
        sha256=file_sha256(bag.mcap_path),
        state_topic=state_topic,
        speed_topic=speed_topic,
        kick_topic=kick_topic,
        stamps_ns=np.asarray(stamps, dtype=np.int64),
        angle_rad=np.asarray(angles, dtype=float),
        speed_stamps_ns=np.asarray(speed_stamps, dtype=np.int64)[order],
        speed_m_s=np.asarray(speeds, dtype=float)[order],
        kick_stamps_ns=np.asarray(kicks, dtype=np.int64),
        run_speed_m_s=run_speed,
        dropped=dropped,
    )
