"""A bag's caster angle, towing speed and kicks as series for the identification (no ROS needed).

Read as the offline monitor reads (:mod:`shimmy_ros.estimation.offline`): any rosbag2 MCAP bag with
ros2msg schemas, the caster one joint of a sensor_msgs/JointState topic (the busiest, or ``--topic``),
the speed on a TwistStamped, Twist or Odometry topic, decoded with the bag's own schemas. Samples
are kept at their header stamps, or at their receive (log) times where most header stamps are zero
or fail to increase (the monitor's ``StampCheck``); non-finite angles, repeated and out-of-order
stamps are dropped and counted (the monitor's input rules). A ``caster/kick`` topic
(std_msgs/Float64, a caster-rate impulse without a stamp) is timed at the stamp of the last caster
state received before it, as the report times it; so are the speed messages (a Twist has no stamp,
and a sim's speed node stamps on its own clock, which runs apart from simulated time when the sim
lags).
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass, field

import numpy as np

from shimmy_ros.bag.metadata import group_run_config
from shimmy_ros.bag.reader import header_stamp_ns, read_bag, schema_decoders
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
    stamp_source: str = "header"
    dropped: dict[str, int] = field(default_factory=dict)


def _stamp(decoded) -> int | None:
    header = getattr(decoded, "header", None)
    if header is None:
        return None
    return header_stamp_ns(header)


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
    header: list[int] = []  # every state naming the joint with a finite angle: its header stamp,
    received: list[int] = []  # its log time
    angles: list[float] = []
    speed_at: list[tuple[int, int, float]] = []  # (states before it, its log time, speed)
    kick_at: list[tuple[int, int]] = []  # (states before it, its log time)
    dropped = {"other_joint": 0, "malformed": 0, "nonfinite": 0, "repeated_or_out_of_order": 0}
    for message in bag.messages(topics):
        decoded = decoders[types[message.topic]](message.data)
        if message.topic == state_topic:
            problem, angle, _ = read_joint(decoded.name, decoded.position, decoded.velocity, joint)
            if problem:
                dropped["other_joint" if problem == OTHER_JOINT else "malformed"] += 1
            elif not math.isfinite(angle):
                dropped["nonfinite"] += 1
            else:
                header.append(_stamp(decoded) or 0)
                received.append(message.log_time_ns)
                angles.append(angle)
        elif message.topic == kick_topic:
            kick_at.append((len(angles), message.log_time_ns))
        else:
            value = towing_speed_of(decoded)
            if math.isfinite(value):
                speed_at.append((len(angles), message.log_time_ns, value))
    if not angles:
        raise BagError(f"no samples of joint '{joint}' on {state_topic} in {bag.directory}")
    stamps = np.asarray(header, dtype=np.int64)
    # the monitor's StampCheck, over the whole bag: a driver that never stamps leaves zeros or repeats,
    # and its samples are then timed as received (the node's stamp_source: receive)
    unusable = np.count_nonzero(stamps == 0) + np.count_nonzero(np.diff(stamps) <= 0)
    stamp_source = "header"
    if 2 * unusable > stamps.size:
        stamps, stamp_source = (
            np.asarray(received, dtype=np.int64),
            "receive (header stamps zero or repeating)",
        )
    keep = np.ones(stamps.size, dtype=bool)
    newest = np.maximum.accumulate(stamps)
    keep[1:] = stamps[1:] > newest[:-1]
    dropped["repeated_or_out_of_order"] += int(np.count_nonzero(~keep))
    # a kick or a speed is timed at the last state received before it: on the state's clock (a sim's
    # speed node stamps on its own, which runs apart from simulated time when the sim lags; a Twist
    # and a kick have no stamp)
    at_state = np.concatenate(([-1], np.maximum.accumulate(np.where(keep, np.arange(keep.size), -1))))
    received_ns = np.asarray(received, dtype=np.int64)

    def timed(before: int, log_ns: int) -> int:
        i = at_state[before]
        return int(stamps[i]) if i >= 0 else int(log_ns - received_ns[0] + stamps[0])

    kicks = [timed(before, log_ns) for before, log_ns in kick_at]
    speed_stamps = [timed(before, log_ns) for before, log_ns, _ in speed_at]
    speeds = [value for *_, value in speed_at]
    order = np.argsort(np.asarray(speed_stamps, dtype=np.int64), kind="stable")
    return BagSeries(
        directory=str(bag.directory),
        sha256=file_sha256(bag.mcap_path),
        state_topic=state_topic,
        speed_topic=speed_topic,
        kick_topic=kick_topic,
        stamps_ns=stamps[keep],
        angle_rad=np.asarray(angles, dtype=float)[keep],
        speed_stamps_ns=np.asarray(speed_stamps, dtype=np.int64)[order],
        speed_m_s=np.asarray(speeds, dtype=float)[order],
        kick_stamps_ns=np.asarray(kicks, dtype=np.int64),
        run_speed_m_s=run_speed,
        stamp_source=stamp_source,
        dropped=dropped,
    )
