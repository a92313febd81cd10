"""The harmonic analysis of a recorded bag: a channel, the wheel's rotation and the modes read from it."""

from __future__ import annotations

import math
import os
from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np

from shimmy_ros.errors import ParameterError, ShimmyError
from shimmy_ros.estimation.harmonics.modes import WheelsetMode, modes_of_model
from shimmy_ros.estimation.harmonics.order_tracking import _NS, analyse_harmonics, rotation_frequency_hz
from shimmy_ros.estimation.harmonics.records import HarmonicAnalysis, HarmonicSettings

JOINT_STATE = "sensor_msgs/msg/JointState"
WRENCH = "geometry_msgs/msg/WrenchStamped"
SPEED_TYPES = ("geometry_msgs/msg/TwistStamped", "geometry_msgs/msg/Twist", "nav_msgs/msg/Odometry")
JOINT_FIELDS = ("position", "velocity", "effort")
WRENCH_FIELDS = tuple(f"{v}.{a}" for v in ("force", "torque") for a in "xyz")


@dataclass
class BagHarmonics:
    """The harmonic analysis of one bag channel, with where the channel and rotation came from."""

    channel: str
    topic: str
    rotation_source: str
    modes_source: str
    analysis: HarmonicAnalysis

    def as_dict(self) -> dict:
        """Return everything as plain values (JSON)."""
        return {
            "channel": self.channel,
            "topic": self.topic,
            "rotation_source": self.rotation_source,
            "modes_source": self.modes_source,
            **self.analysis.as_dict(),
        }


def _header_ns(msg, log_time_ns: int) -> int:
    header = getattr(msg, "header", None)
    if header is None:
        return log_time_ns
    return int(header.stamp.sec) * _NS + int(header.stamp.nanosec)


def _hold(at_ns: np.ndarray, stamps_ns: list[int], values: list[float], before: float) -> np.ndarray:
    """Return the last value at or before each of ``at_ns`` (``before`` ahead of the first)."""
    if not stamps_ns:
        return np.full(at_ns.shape, before)
    order = np.argsort(np.asarray(stamps_ns), kind="stable")
    s, v = np.asarray(stamps_ns)[order], np.asarray(values, dtype=float)[order]
    i = np.searchsorted(s, at_ns, side="right") - 1
    first = before if math.isfinite(before) else v[0]
    return np.where(i >= 0, v[np.maximum(i, 0)], first)


def harmonics_of_bag(
    bag,
    *,
    joint: str | None = None,
    channel: str = "position",
    state_topic: str | None = None,
    wrench_topic: str | None = None,
    speed_topic: str | None = None,
    rotation_hz: float | None = None,
    wheel_radius_m: float | None = None,
    modes: Sequence[WheelsetMode] | None = None,
    parameters: Mapping[str, float] | None = None,
    settings: HarmonicSettings | None = None,
) -> BagHarmonics:
    """Run :func:`analyse_harmonics` on a channel of ``bag`` (a :class:`~shimmy_ros.bag.reader.Bag` or path).

    ``channel`` is a JointState field (``position``, ``velocity``, ``effort``) of ``joint`` (default:
    the first joint of the bag's model, e.g. ``wheel_left``) or a WrenchStamped field (``force.z``...,
    the sim's ``caster/tyre_wrench``: the wheelset's total bogie force). The rotation frequency is
    ``rotation_hz`` if given, else the towing speed of the speed topic (held from message to message,
    as the sim applies each speed on receipt; before the first one the run's ``towing_speed``) over
    2 pi R, else the run's constant ``towing_speed`` over 2 pi R. R and the modes come from the bag's
    model (run configuration: model, parameter set, parameters, ``parameters`` overriding them) unless
    ``wheel_radius_m`` / ``modes`` are given.
    """
    from shimmy_ros.bag.reader import Bag, read_bag, schema_decoders
    from shimmy_ros.models import create_model

    if not isinstance(bag, Bag):
        bag = read_bag(os.fspath(bag))
    config = dict(bag.run_config or {})
    params = {k: float(v) for k, v in dict(config.get("parameters", {})).items()}
    params |= {k: float(v) for k, v in (parameters or {}).items()}
    model_name = str(config.get("model", ""))
    model = None
    if model_name:
        try:
            model = create_model(model_name, str(config.get("parameter_set", "")) or None, params)
        except ShimmyError as exc:
            raise ParameterError(f"the bag's model {model_name} cannot be built: {exc}") from exc
    if modes is not None:
        modes_source = "given"
    elif model is not None and modes_of_model(model):
        modes, modes_source = modes_of_model(model), f"{model_name} linearisation (vertical_mode_roots)"
    else:
        modes, modes_source = (), "none (give modes)"
    if wheel_radius_m is None and model is not None and "wheel_radius" in model.p:
        wheel_radius_m = float(model.p["wheel_radius"])
    config_speed = (
        float(model.p["towing_speed"]) if model is not None else params.get("towing_speed", math.nan)
    )

    if channel in JOINT_FIELDS:
        topic = bag.pick_topic(state_topic, (JOINT_STATE,), "state")
        if joint is None and model is not None and getattr(model, "joints", ()):
            joint = model.joints[0][0]
        if joint is None:
            raise ParameterError("give the joint: the bag names no model with joints")
        label = f"{joint}.{channel}"
    elif channel in WRENCH_FIELDS:
        topic = bag.pick_topic(wrench_topic, (WRENCH,), "wrench")
        label = channel
    else:
        raise ParameterError(
            f"channel must be one of {', '.join(JOINT_FIELDS + WRENCH_FIELDS)}, got {channel!r}"
        )
    if topic is None:
        raise ParameterError(
            f"no {'JointState' if channel in JOINT_FIELDS else 'WrenchStamped'} topic in the bag"
        )
    speed_topic = None if rotation_hz is not None else bag.pick_topic(speed_topic, SPEED_TYPES, "speed")
    if rotation_hz is None and wheel_radius_m is None:
        raise ParameterError("give the rotation frequency or the wheel radius: the bag names no wheel model")
    if rotation_hz is None and speed_topic is None and not math.isfinite(config_speed):
        raise ParameterError("give the rotation frequency: the bag has no speed topic and no towing_speed")

    decoders = schema_decoders(bag.mcap_path)
    stamps: list[int] = []
    values: list[float] = []
    speed_stamps: list[int] = []
    speeds: list[float] = []
    topics = [topic] + ([speed_topic] if speed_topic else [])
    for message in bag.messages(topics):
        decoded = decoders[message.type_name](message.data)
        stamp = _header_ns(decoded, message.log_time_ns)
        if message.topic == speed_topic:
            twist = getattr(decoded, "twist", decoded)
            speed_stamps.append(stamp)
            speeds.append(float(getattr(twist, "twist", twist).linear.x))
            continue
        if channel in WRENCH_FIELDS:
            vector, axis = channel.split(".")
            value = float(getattr(getattr(decoded.wrench, vector), axis))
        else:
            names = list(decoded.name)
            if joint not in names:
                continue
            column = getattr(decoded, channel)
            i = names.index(joint)
            value = float(column[i]) if len(column) > i else math.nan
        stamps.append(stamp)
        values.append(value)
    if not stamps:
        raise ParameterError(f"no samples of {label} on {topic}")
    at = np.asarray(stamps, dtype=np.int64)
    if rotation_hz is not None:
        rotation, source = float(rotation_hz), f"given: {float(rotation_hz):g} Hz"
    elif speed_topic is not None and speeds:
        rotation = rotation_frequency_hz(_hold(at, speed_stamps, speeds, config_speed), wheel_radius_m)
        source = f"{speed_topic} linear.x / (2 pi {wheel_radius_m:g} m)"
    else:
        if not math.isfinite(config_speed):
            raise ParameterError(
                f"no speed on {speed_topic} and no towing_speed: give the rotation frequency"
            )
        rotation = float(rotation_frequency_hz(config_speed, wheel_radius_m))
        source = f"run towing_speed {config_speed:g} m/s / (2 pi {wheel_radius_m:g} m)"
    analysis = analyse_harmonics(at, values, rotation, tuple(modes), settings)
    return BagHarmonics(label, topic, source, modes_source, analysis)
