"""Decode a recorded run (a rosbag2 MCAP bag) into numpy time series for the report.

Messages are decoded with :class:`mcap_ros2.decoder.DecoderFactory` from the ``ros2msg`` schemas stored
in the MCAP file itself, so nothing here needs ROS. Topics are found by their name relative to the
node namespace (``caster/state`` matches ``/caster/state`` and ``/ns/caster/state``) and their type;
when several topics match, the one with the most messages is used.

Time axes: every series has ``t_s`` [s], the one axis all panels share (:mod:`~shimmy_ros.report.run_clock`).
"""

from __future__ import annotations

import os
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from shimmy_ros.bag.metadata import group_run_config
from shimmy_ros.bag.reader import Bag, header_stamp_ns, read_bag, schema_decoders
from shimmy_ros.report.run_clock import Clock, clock_origin_ns, usable_stamps

DIAGNOSTIC_LEVEL_NAMES = ("OK", "WARN", "ERROR", "STALE")
CASTER_JOINT = "caster"

# Role -> (topic name relative to the namespace, message type).
TOPIC_ROLES = {
    "state": ("caster/state", "sensor_msgs/msg/JointState"),
    "tyre_wrench": ("caster/tyre_wrench", "geometry_msgs/msg/WrenchStamped"),
    "damper_command": ("damper/torque_command", "geometry_msgs/msg/WrenchStamped"),
    "towing_velocity": ("towing/velocity", "geometry_msgs/msg/TwistStamped"),
    "kick": ("caster/kick", "std_msgs/msg/Float64"),
    "diagnostics": ("diagnostics", "diagnostic_msgs/msg/DiagnosticArray"),
    "monitor_estimate": ("monitor/estimate", "std_msgs/msg/Float64MultiArray"),
}


def level_name(level: int) -> str:
    """Return the DiagnosticStatus name of ``level`` (``OK`` .. ``STALE``, else the number)."""
    return DIAGNOSTIC_LEVEL_NAMES[level] if 0 <= level < len(DIAGNOSTIC_LEVEL_NAMES) else str(level)


@dataclass(frozen=True)
class CasterState:
    """The ``caster`` joint of ``caster/state``: angle [rad], rate [rad/s], applied yaw torque [N m]."""

    t_s: np.ndarray
    sim_t_s: np.ndarray
    angle_rad: np.ndarray
    rate_rad_s: np.ndarray
    effort_nm: np.ndarray

    def __len__(self) -> int:
        """Return the number of samples."""
        return self.t_s.size


@dataclass(frozen=True)
class WrenchSeries:
    """A WrenchStamped topic: force [N] and torque [N m], each of shape (n, 3) for x, y, z."""

    t_s: np.ndarray
    force_n: np.ndarray
    torque_nm: np.ndarray

    def __len__(self) -> int:
        """Return the number of samples."""
        return self.t_s.size

    def nonzero_fields(self) -> list[str]:
        """Return the fields (``force.y``, ``torque.z`` ...) that are not zero in every sample."""
        out = []
        for part, values in (("force", self.force_n), ("torque", self.torque_nm)):
            for i, axis in enumerate("xyz"):
                if values.size and np.any(values[:, i] != 0.0):
                    out.append(f"{part}.{axis}")
        return out

    def field(self, name: str) -> np.ndarray:
        """Return one field by name, e.g. ``torque.z``."""
        part, axis = name.split(".")
        return (self.force_n if part == "force" else self.torque_nm)[:, "xyz".index(axis)]


@dataclass(frozen=True)
class ScalarSeries:
    """A scalar time series (towing speed [m/s], kick [rad/s])."""

    t_s: np.ndarray
    value: np.ndarray

    def __len__(self) -> int:
        """Return the number of samples."""
        return self.t_s.size


@dataclass(frozen=True)
class EstimateSeries:
    """The monitor's numeric estimates over time: one column per label of the recorded layout."""

    t_s: np.ndarray
    columns: dict[str, np.ndarray]

    def __len__(self) -> int:
        """Return the number of estimates."""
        return self.t_s.size


@dataclass(frozen=True)
class DiagnosticSeries:
    """Levels (0 OK, 1 WARN, 2 ERROR, 3 STALE), messages and key-values of one status name over time."""

    t_s: np.ndarray
    level: np.ndarray
    messages: tuple[str, ...]
    values: tuple[dict[str, str], ...] = ()  # the key-values of each report

    def __len__(self) -> int:
        """Return the number of reports."""
        return self.t_s.size

    def value(self, *keys: str) -> tuple[str | None, ...]:
        """Return per report the value of the first of ``keys`` it carries (None where it has none)."""
        out = []
        for kv in self.values or ({},) * len(self):
            out.append(next((kv[k] for k in keys if k in kv), None))
        return tuple(out)


# The damper's mode key-values, preferred first: ``auto`` reports the mode it is in as
# ``effective_mode``; the fixed modes report only ``mode``.
DAMPER_MODE_KEYS = ("effective_mode", "mode")
DAMPER_STATUS_SUFFIX = "damper"


@dataclass(frozen=True)
class ModeSeries:
    """The damper's mode over time, from the key-values of its diagnostic status."""

    status: str  # the status name it comes from
    t_s: np.ndarray
    mode: tuple[str, ...]

    def __len__(self) -> int:
        """Return the number of reports."""
        return self.t_s.size

    def transitions(self) -> list[tuple[float, str]]:
        """Return (t [s], mode) of the first report and of every report whose mode differs from the last."""
        out: list[tuple[float, str]] = []
        for t, mode in zip(self.t_s, self.mode, strict=True):
            if not out or out[-1][1] != mode:
                out.append((float(t), mode))
        return out


@dataclass
class RunData:
    """Everything the report panels draw from, decoded from one bag."""

    bag_dir: Path
    start_ns: int | None
    end_ns: int | None
    duration_s: float  # first to last message [s]
    run_config: dict[str, Any]
    topic_types: dict[str, str]
    topic_counts: dict[str, int]
    topic_first_s: dict[str, float]  # receive times, for the rates
    topic_last_s: dict[str, float]
    time_origin_ns: int = 0  # the ROS time [ns] of t_s = 0
    scenario_clock: bool = False  # t_s is the scenario's clock (from clock_origin_ns), not receive time
    start_s: float = 0.0  # the bag's first and last message on the t_s axis
    end_s: float = 0.0
    roles: dict[str, str] = field(default_factory=dict)  # role -> topic name used
    state: CasterState | None = None
    state_problem: str = ""  # why ``state`` is None although the topic exists
    tyre_wrench: WrenchSeries | None = None
    damper_command: WrenchSeries | None = None
    towing_speed: ScalarSeries | None = None
    kicks: ScalarSeries | None = None
    diagnostics: dict[str, DiagnosticSeries] = field(default_factory=dict)
    monitor: EstimateSeries | None = None

    def topic_rate_hz(self, topic: str) -> float | None:
        """Mean rate of ``topic`` [Hz]: (count - 1) / (last - first receive time); None below 2 messages."""
        n = self.topic_counts.get(topic, 0)
        if n < 2:
            return None
        span = self.topic_last_s[topic] - self.topic_first_s[topic]
        return (n - 1) / span if span > 0 else None

    def start_towing_speed(self) -> tuple[float | None, str]:
        """Return the towing speed [m/s] the run started with and where it comes from.

        The first finite ``towing/velocity`` message if the bag has one (a scenario commands its
        speed right after start-up, and the sim runs at that speed), else the sim's ``towing_speed``
        parameter stored in the run configuration; (None, "") if neither is there.
        """
        if self.towing_speed is not None:
            finite = self.towing_speed.value[np.isfinite(self.towing_speed.value)]
            if finite.size:
                return float(finite[0]), f"first {self.roles['towing_velocity']} message"
        value = (self.run_config.get("parameters") or {}).get("towing_speed")
        try:
            return (float(value), "run configuration parameter") if value is not None else (None, "")
        except (TypeError, ValueError):
            return None, ""

    def damper_modes(self) -> ModeSeries | None:
        """Return the damper's mode over time (``effective_mode``, else ``mode``), or None.

        From the diagnostic status whose name ends with ``damper`` (the one with most reports that
        carry a mode); reports without a mode key are left out.
        """
        best: ModeSeries | None = None
        for name, d in self.diagnostics.items():
            if not name.rstrip().endswith(DAMPER_STATUS_SUFFIX):
                continue
            modes = d.value(*DAMPER_MODE_KEYS)
            keep = np.array([m is not None for m in modes], dtype=bool)
            if keep.any() and (best is None or keep.sum() > len(best)):
                best = ModeSeries(name, d.t_s[keep], tuple(m for m in modes if m is not None))
        return best

    @property
    def time_label(self) -> str:
        """Return the label of the time axis."""
        return "simulated time [s]" if self.scenario_clock else "time since the bag's first message [s]"

    def missing(self, role: str) -> str:
        """Return a one-line reason why the series of ``role`` is absent (for skipped panels)."""
        if role == "state" and self.state_problem:
            return self.state_problem
        suffix, type_name = TOPIC_ROLES[role]
        if role in self.roles:
            return f"topic {self.roles[role]} has no messages"
        return f"no {suffix} topic ({type_name}) in the bag"


def _topic_for(role: str, topics: dict[str, str]) -> list[str]:
    suffix, type_name = TOPIC_ROLES[role]
    return [
        name
        for name, t in topics.items()
        if t == type_name and (name.lstrip("/") == suffix or name.endswith("/" + suffix))
    ]


class _StateCollector:
    def __init__(self) -> None:
        self.log, self.stamp, self.angle, self.rate, self.effort = [], [], [], [], []
        self.without_joint = 0
        self._index: dict[tuple[str, ...], int | None] = {}

    def add(self, log_ns: int, msg: Any) -> None:
        names = tuple(msg.name)
        if names not in self._index:
            self._index[names] = names.index(CASTER_JOINT) if CASTER_JOINT in names else None
        i = self._index[names]
        if i is None:
            self.without_joint += 1
            return

        def pick(values: Any) -> float:
            return float(values[i]) if len(values) > i else np.nan

        self.log.append(log_ns)
        self.stamp.append(header_stamp_ns(msg.header))
        self.angle.append(pick(msg.position))
        self.rate.append(pick(msg.velocity))
        self.effort.append(pick(msg.effort))

    def clock(self, origin_ns: int, scenario: bool) -> Clock:
        """Return the report's clock: with a clock origin, placed on the simulated time of these states."""
        stamp = np.asarray(self.stamp, dtype=np.int64)
        if not scenario or not usable_stamps(stamp):
            return Clock(origin_ns, scenario)
        log = np.asarray(self.log, dtype=np.int64)
        return Clock(origin_ns, scenario, log, stamp - origin_ns)

    def result(self, clock: Clock) -> CasterState | None:
        if not self.log:
            return None
        stamp = np.asarray(self.stamp, dtype=np.int64)
        if clock.state_log_ns.size:
            t = (stamp - clock.origin_ns) * 1e-9
            sim_t = t
        else:
            t = clock.received(self.log)
            # no usable stamps: fall back to the receive times
            sim_t = t[0] + (stamp - stamp[0]) * 1e-9 if usable_stamps(stamp) else t.copy()
        return CasterState(t, sim_t, np.asarray(self.angle), np.asarray(self.rate), np.asarray(self.effort))


class _WrenchCollector:
    def __init__(self) -> None:
        self.log, self.stamp, self.force, self.torque = [], [], [], []

    def add(self, log_ns: int, msg: Any) -> None:
        w = msg.wrench
        self.log.append(log_ns)
        self.stamp.append(header_stamp_ns(msg.header))
        self.force.append((w.force.x, w.force.y, w.force.z))
        self.torque.append((w.torque.x, w.torque.y, w.torque.z))

    def result(self, clock: Clock) -> WrenchSeries | None:
        if not self.log:
            return None
        return WrenchSeries(
            clock.stamped(self.stamp, self.log),
            np.asarray(self.force, dtype=float),
            np.asarray(self.torque, dtype=float),
        )


class _ScalarCollector:
    def __init__(self, get: Callable[[Any], float]) -> None:
        self.log, self.value, self._get = [], [], get

    def add(self, log_ns: int, msg: Any) -> None:
        self.log.append(log_ns)
        self.value.append(float(self._get(msg)))

    def result(self, clock: Clock) -> ScalarSeries | None:
        return ScalarSeries(clock.received(self.log), np.asarray(self.value)) if self.log else None


class _DiagnosticCollector:
    def __init__(self) -> None:
        self.by_name: dict[str, tuple[list, list, list, list]] = {}

    def add(self, log_ns: int, msg: Any) -> None:
        for status in msg.status:
            log, level, text, values = self.by_name.setdefault(str(status.name), ([], [], [], []))
            raw = status.level
            log.append(log_ns)
            level.append(raw[0] if isinstance(raw, (bytes, bytearray)) else int(raw))
            text.append(str(status.message))
            values.append({str(kv.key): str(kv.value) for kv in status.values})

    def result(self, clock: Clock) -> dict[str, DiagnosticSeries]:
        return {
            name: DiagnosticSeries(
                clock.received(log), np.asarray(level, dtype=int), tuple(text), tuple(values)
            )
            for name, (log, level, text, values) in sorted(self.by_name.items())
        }


class _EstimateCollector:
    def __init__(self) -> None:
        self.log: list[int] = []
        self.rows: list[list[float]] = []
        self.labels: list[str] = []

    def add(self, log_ns: int, msg: Any) -> None:
        labels = msg.layout.dim[0].label.split(",") if msg.layout.dim else []
        if not labels or len(labels) != len(msg.data) or (self.labels and labels != self.labels):
            return  # not the monitor's layout
        self.labels = labels
        self.log.append(log_ns)
        self.rows.append([float(v) for v in msg.data])

    def result(self, clock: Clock) -> EstimateSeries | None:
        if not self.log:
            return None
        table = np.asarray(self.rows, dtype=float)
        return EstimateSeries(
            clock.received(self.log), {name: table[:, i] for i, name in enumerate(self.labels)}
        )


def load_run_data(bag: Bag | str | os.PathLike[str], namespace: str = "") -> RunData:
    """Decode ``bag`` (a :class:`Bag` or a bag directory) into :class:`RunData`.

    ``namespace`` picks one wheel group of a bag of several: its topics, its nodes' diagnostic
    statuses and its run configuration (``groups`` entry).

    A missing or unfinished bag raises :class:`~shimmy_ros.bag.writer.BagError` (from
    :func:`~shimmy_ros.bag.reader.read_bag`); a message that does not decode raises ValueError.
    """
    if not isinstance(bag, Bag):
        bag = read_bag(bag)
    types = {name: rec.type_name for name, rec in bag.topics.items()}
    ns = "/" + namespace.strip("/") if namespace.strip("/") else ""
    if ns:
        types = {n: t for n, t in types.items() if n.startswith(ns + "/") or n == "/diagnostics"}
    data = RunData(
        bag_dir=bag.directory,
        start_ns=bag.start_ns,
        end_ns=bag.end_ns,
        duration_s=bag.duration_s,
        run_config=group_run_config(bag.run_config or {}, ns) if ns else dict(bag.run_config or {}),
        topic_types=types,
        topic_counts={name: rec.message_count for name, rec in bag.topics.items() if name in types},
        topic_first_s={},
        topic_last_s={},
    )
    collectors: dict[str, Any] = {}
    role_of: dict[str, str] = {}
    for role in TOPIC_ROLES:
        matches = _topic_for(role, types)
        if matches:
            topic = max(matches, key=lambda name: (bag.topics[name].message_count, -len(name)))
            data.roles[role] = topic
            role_of[topic] = role
    makers = {
        "state": _StateCollector,
        "tyre_wrench": _WrenchCollector,
        "damper_command": _WrenchCollector,
        "towing_velocity": lambda: _ScalarCollector(lambda m: m.twist.linear.x),
        "kick": lambda: _ScalarCollector(lambda m: m.data),
        "monitor_estimate": _EstimateCollector,
        "diagnostics": _DiagnosticCollector,
    }
    for topic, role in role_of.items():
        collectors[topic] = makers[role]()
    decoders = schema_decoders(bag.mcap_path) if collectors else {}
    sim_origin = clock_origin_ns(data.run_config)
    origin = sim_origin if sim_origin is not None else bag.start_ns or 0
    for msg in bag.messages():
        t_s = (msg.log_time_ns - origin) * 1e-9
        data.topic_first_s.setdefault(msg.topic, t_s)
        data.topic_last_s[msg.topic] = t_s
        collector = collectors.get(msg.topic)
        if collector is None:
            continue
        decoder = decoders.get(msg.type_name)
        if decoder is None:
            raise ValueError(f"bag {bag.directory}: no ros2msg schema for {msg.type_name} ({msg.topic})")
        try:
            decoded = decoder(msg.data)
        except Exception as exc:  # mcap_ros2 raises several types on bad CDR
            raise ValueError(
                f"bag {bag.directory}: cannot decode {msg.topic} message at log time {msg.log_time_ns} ns "
                f"({type(exc).__name__}: {exc})"
            ) from None
        collector.add(msg.log_time_ns, decoded)

    states = collectors.get(data.roles.get("state", ""))
    clock = states.clock(origin, sim_origin is not None) if states else Clock(origin, sim_origin is not None)
    data.time_origin_ns, data.scenario_clock = origin, clock.scenario
    if bag.start_ns is not None and bag.end_ns is not None:
        data.start_s, data.end_s = (float(t) for t in clock.received([bag.start_ns, bag.end_ns]))

    def result(role: str) -> Any:
        topic = data.roles.get(role)
        return collectors[topic].result(clock) if topic else None

    data.state = result("state")
    if "state" in data.roles and data.state is None and collectors[data.roles["state"]].without_joint:
        data.state_problem = f"topic {data.roles['state']} has no '{CASTER_JOINT}' joint"
    data.tyre_wrench = result("tyre_wrench")
    data.damper_command = result("damper_command")
    data.towing_speed = result("towing_velocity")
    data.kicks = result("kick")
    data.diagnostics = result("diagnostics") or {}
    if ns:  # statuses are named "<node fqn>: <concern>": the group's own nodes
        data.diagnostics = {k: v for k, v in data.diagnostics.items() if k.startswith(ns + "/")}
    data.monitor = result("monitor_estimate")
    return data
