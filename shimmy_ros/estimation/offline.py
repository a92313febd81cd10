"""The monitor on a recorded bag: the live node's estimator and rules on the bag's messages.

Any rosbag2 MCAP bag whose channels carry ros2msg schemas (this package's recorder, ``ros2 bag
record``, the rosbags library) is decoded without ROS. The caster joint is picked by name from
sensor_msgs/JointState messages (a vehicle's ``joint_states`` holds many joints); the towing speed
comes from geometry_msgs/TwistStamped, geometry_msgs/Twist or nav_msgs/Odometry. The samples are fed
and judged in blocks of ``1 / rate_hz`` of header stamps, as the node does at its estimate rate, so
both give the same estimates on the same messages: the joint read and a missing velocity differenced
as the node does (:mod:`~shimmy_ros.estimation.joint_input`), the dropped samples counted by the same
reasons.
"""

from __future__ import annotations

import math
import os
from collections.abc import Mapping
from dataclasses import dataclass, field

from shimmy_ros.bag.metadata import group_run_config
from shimmy_ros.bag.reader import Bag, header_stamp_ns, read_bag, schema_decoders
from shimmy_ros.errors import ParameterError, ShimmyError
from shimmy_ros.estimation.estimator import EstimatorSettings, EstimatorStats
from shimmy_ros.estimation.joint_input import OTHER_JOINT, BackwardDifference, input_counts, read_joint
from shimmy_ros.estimation.monitor import ESTIMATE_FIELDS, JointMonitor, towing_speed_of
from shimmy_ros.estimation.rules import RuleSettings
from shimmy_ros.maps.lookup import MapLookup
from shimmy_ros.maps.risk_map import read_map

__all__ = ["BagMonitorResult", "monitor_bag"]

JOINT_STATE = "sensor_msgs/msg/JointState"
SPEED_TYPES = ("geometry_msgs/msg/TwistStamped", "geometry_msgs/msg/Twist", "nav_msgs/msg/Odometry")


@dataclass
class BagMonitorResult:
    """Level timeline and estimates of one joint in a bag (times [s] from the first state's stamp)."""

    joint: str
    state_topic: str
    speed_topic: str | None
    map_reason: str
    levels: list[dict] = field(default_factory=list)
    times: list[float] = field(default_factory=list)
    rows: list[tuple[float, ...]] = field(default_factory=list)
    samples: int = 0
    # the input's counters by reason (joint_input.INPUT_COUNT_KEYS), as the node's diagnostics
    input_counts: dict[str, int] = field(default_factory=lambda: input_counts(EstimatorStats(), 0, 0))

    def estimates(self) -> dict[str, list]:
        """Return the estimates as columns: ``t`` [s] and every field of ``ESTIMATE_FIELDS``."""
        columns = {"t": list(self.times)}
        for i, name in enumerate(ESTIMATE_FIELDS):
            columns[name] = [row[i] for row in self.rows]
        return columns

    def summary(self) -> dict:
        """Return counts and the time [s] spent at each level."""
        spent = {"OK": 0.0, "WARN": 0.0, "ERROR": 0.0}
        end = self.times[-1] if self.times else 0.0
        for this, following in zip(self.levels, [*self.levels[1:], None][: len(self.levels)], strict=True):
            stop = following["t"] if following else end
            spent[this["level"]] += max(stop - this["t"], 0.0)
        return {
            "joint": self.joint,
            "state_topic": self.state_topic,
            "speed_topic": self.speed_topic,
            "samples": self.samples,
            **self.input_counts,
            "map": self.map_reason or "valid",
            "level_changes": len(self.levels),
            "time_at_level_s": spent,
            "highest_level": max((lv["level"] for lv in self.levels), key=("OK", "WARN", "ERROR").index)
            if self.levels
            else None,
        }


def monitor_bag(
    bag: Bag | str | os.PathLike[str],
    *,
    joint: str = "caster",
    state_topic: str | None = None,
    speed_topic: str | None = None,
    map_file: str | os.PathLike[str] | None = None,
    parameters: Mapping[str, float] | None = None,
    estimator: EstimatorSettings | None = None,
    rules: RuleSettings | None = None,
    rate_hz: float = 20.0,
) -> BagMonitorResult:
    """Run the monitor on ``bag`` (see the module docstring); the map from ``map_file`` or the run config.

    Without ``map_file``, a bag recorded from this package's sim names its model, parameter set and
    parameters, and their shipped map is used; any other bag is judged without a map ("no valid map").
    ``parameters`` override those (a vehicle's caster length: a map axis the bag does not record).
    """
    if not rate_hz > 0:
        raise ParameterError(f"rate must be > 0 Hz, not {rate_hz}")
    if not isinstance(bag, Bag):
        bag = read_bag(bag)
    state_topic = bag.pick_topic(state_topic, (JOINT_STATE,), "state")
    if state_topic is None:
        raise ParameterError(f"no sensor_msgs/msg/JointState topic in {bag.directory}")
    speed_topic = bag.pick_topic(speed_topic, SPEED_TYPES, "speed")
    config = group_run_config(bag.run_config or {}, state_topic)  # several casters: the topic's group
    given = {k: float(v) for k, v in (parameters or {}).items()}
    parameters = {k: float(v) for k, v in dict(config.get("parameters", {})).items()} | given
    model, parameter_set = str(config.get("model", "")), str(config.get("parameter_set", ""))
    if map_file is not None and not model:
        # a bag from elsewhere: the map says which model it is, and its parameters are the vehicle's
        try:
            risk_map = read_map(map_file)
        except ShimmyError:
            pass  # MapLookup below gives the reason
        else:
            model, parameter_set = risk_map.model, risk_map.parameter_set
            parameters = dict(risk_map.parameters) | given
    lookup = MapLookup(model, parameter_set, parameters, map_file or "") if model else None
    reason = lookup.reason if lookup is not None else "no valid map: the bag names no model (give --map)"
    result = BagMonitorResult(joint, state_topic, speed_topic, reason)

    decoders = schema_decoders(bag.mcap_path)
    topics = [state_topic] + ([speed_topic] if speed_topic else [])
    types = {t: bag.topics[t].type_name for t in topics}
    monitor = JointMonitor(estimator, rules)
    differences = BackwardDifference(monitor.estimator_settings.max_gap_s)
    other_joint = malformed = 0
    block_ns = int(round(1e9 / rate_hz))
    speed = parameters.get("towing_speed", math.nan)
    stamps: list[int] = []
    angles: list[float] = []
    rates: list[float] = []
    origin: int | None = None
    block_end: int | None = None
    last_level: str | None = None

    def judge() -> None:
        nonlocal last_level
        monitor.feed(stamps, angles, rates)
        stamps.clear()
        angles.clear()
        rates.clear()
        answer = lookup.answer(towing_speed=speed) if lookup is not None and math.isfinite(speed) else None
        why = (
            reason if lookup is None else (lookup.reason or ("" if answer else "no valid map: speed unknown"))
        )
        state = monitor.judge(answer, why, speed)
        if state is None:
            return
        t = (state.stamp_ns - origin) / 1e9
        result.times.append(t)
        result.rows.append(state.row())
        level = JointMonitor.level_name(state.verdict.level)
        if level != last_level:
            result.levels.append({"t": t, "level": level, "message": state.verdict.message})
            last_level = level

    for message in bag.messages(topics):
        decoded = decoders[types[message.topic]](message.data)
        if message.topic != state_topic:
            value = towing_speed_of(decoded)
            if math.isfinite(value):
                speed = value
            continue
        problem, angle, rate = read_joint(decoded.name, decoded.position, decoded.velocity, joint)
        if problem:
            other_joint += problem == OTHER_JOINT
            malformed += problem != OTHER_JOINT
            continue
        stamp = header_stamp_ns(decoded.header)
        if origin is None:
            origin, block_end = stamp, stamp + block_ns
        while stamp >= block_end:  # the node judges at its estimate rate: once per block of stamps
            judge()
            block_end += block_ns
        result.samples += 1
        differenced = differences.rate(stamp, angle)
        stamps.append(stamp)
        angles.append(angle)
        rates.append(differenced if rate is None else rate)
    if stamps:
        judge()
    result.input_counts = input_counts(monitor.angle.stats, other_joint, malformed)
    return result
