"""recorder_node: records topics as raw CDR into a rosbag2 bag (MCAP storage) via shimmy_ros.bag.

Parameters (units SI):
- ``output_dir`` (string): the bag directory to create; "" = ``rosbag2_YYYY_MM_DD-HH_MM_SS`` in the
  working directory, as ``ros2 bag record`` names it. It must not hold a bag already.
- ``topics`` (string[]): topics to record; relative names resolve in the node's namespace. Default:
  everything the package publishes, ``/diagnostics`` and ``/clock`` (:data:`PACKAGE_TOPICS`).
  Topics of the package are subscribed at start-up with their known types, so a publisher that
  appears later is recorded from its first message; any other topic is subscribed as soon as the
  graph shows it (``discovery_period``) with the type its publishers offer.
- ``compression`` (zstd | lz4 | none), ``chunk_size`` [bytes], ``flush_period`` [s]: chunk policy
  of :class:`~shimmy_ros.bag.writer.BagWriter`; the flush timer bounds what a SIGKILL can lose to
  about ``flush_period`` of messages (``shimmy bag recover DIR`` restores the rest).
- ``queue_depth``: history depth of every subscription (reliable unless a publisher offers best effort).
- ``topic_wait_timeout`` [s]: a topic named in an explicitly given ``topics`` list that has neither a
  publisher nor a message this long after start-up is reported by name as WARN (a misspelt name
  records nothing without any error otherwise); with the default list, unseen topics (the optional
  inputs a run without a scenario lacks) are only listed in the diagnostics values.
- ``run_config`` (string, JSON object): the run configuration stored in the bag (standalone use);
  code that starts the recorder in-process passes ``run_config=`` instead.

Publishes ``/diagnostics`` once a second: the bag path, messages per topic, what is on disk and,
as ERROR, a bag that cannot be created or written (disk full, read-only directory): the node then
keeps running and counts what it could not record rather than taking the graph down.

Log time of a message is its receive time on the node's clock (wall time; sim time with
``use_sim_time``); publish time equals it, because the EventsExecutor the package runs on does not
deliver rmw message info (source timestamps) to Python callbacks.
"""

from __future__ import annotations

import json
import time
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import Any

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from geometry_msgs.msg import TwistStamped, WrenchStamped
from rclpy.clock import Clock, ClockType
from rclpy.context import Context
from rclpy.qos import QoSProfile, ReliabilityPolicy
from rosgraph_msgs.msg import Clock as ClockMsg
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64, Float64MultiArray

from shimmy_ros import __version__
from shimmy_ros.bag.metadata import qos_profile_dict
from shimmy_ros.bag.schema import full_type_name
from shimmy_ros.bag.writer import DEFAULT_CHUNK_SIZE, BagError, BagWriteError, BagWriter
from shimmy_ros.nodes.base import ShimmyNode
from shimmy_ros.nodes.diagnostics import node_status, publish_status
from shimmy_ros.nodes.ros_interop import (
    UnknownMessageTypeError,
    message_class,
    qos_from_offered,
    type_name_of,
)
from shimmy_ros.nodes.runner import NodeConfigError, main_for

NODE_NAME = "shimmy_recorder"

# What the package publishes: topic (relative names resolve in the recorder's namespace) -> type.
PACKAGE_TOPICS: dict[str, type] = {
    "caster/state": JointState,
    "caster/tyre_wrench": WrenchStamped,
    "damper/torque_command": WrenchStamped,
    "towing/velocity": TwistStamped,
    "caster/kick": Float64,
    "monitor/estimate": Float64MultiArray,
    "/diagnostics": DiagnosticArray,
    "/clock": ClockMsg,
}


def package_topics(namespaces: Sequence[str] = ("",)) -> dict[str, type]:
    """Return PACKAGE_TOPICS with every relative topic once per namespace (``/front/caster/state``...)."""
    out: dict[str, type] = {}
    for topic, cls in PACKAGE_TOPICS.items():
        for ns in [""] if topic.startswith("/") else namespaces:
            out[f"{ns.rstrip('/')}/{topic}" if ns.strip("/") else topic] = cls
    return out


def default_bag_name(now: float | None = None) -> str:
    """Return rosbag2's default bag directory name for the local time ``now``."""
    return time.strftime("rosbag2_%Y_%m_%d-%H_%M_%S", time.localtime(now))


class _Recorded:
    """One recorded topic: its subscription, type and the QoS it was subscribed with."""

    def __init__(self, type_name: str, subscription, reliable: bool):
        self.type_name = type_name
        self.subscription = subscription
        self.reliable = reliable
        self.received = 0
        self.added_to_bag = False


class RecorderNode(ShimmyNode):
    """Record the configured topics into one bag; see the module docstring."""

    def __init__(
        self,
        context: Context | None = None,
        run_config: Mapping[str, Any] | Callable[[], Mapping[str, Any]] | None = None,
        namespaces: Sequence[str] = ("",),
        **kwargs,
    ):
        """``namespaces``: whose package topics the default ``topics`` hold (wheel groups of one graph)."""
        super().__init__(NODE_NAME, context=context, **kwargs)
        self._given_run_config = run_config  # a callable is asked at configure (the sim's, in the graph)
        self._namespaces = tuple(namespaces)
        self.declare(
            "output_dir",
            "",
            "bag directory to create; empty: rosbag2_YYYY_MM_DD-HH_MM_SS in the working directory",
        )
        self.declare(
            "topics",
            list(package_topics(self._namespaces)),
            "what to record (relative names resolve in the node's namespace); default: the package's "
            "topics, /diagnostics, /clock",
        )
        self.declare("compression", "zstd", "MCAP chunk compression: zstd, lz4 or none")
        self.declare("chunk_size", DEFAULT_CHUNK_SIZE, "chunk size before compression [bytes]")
        self.declare(
            "flush_period",
            1.0,
            "the open chunk is written at least this often, what a SIGKILL can lose [s]; 0 = never",
        )
        self.declare("discovery_period", 0.5, "how often the graph is searched for configured topics [s]")
        self.declare("queue_depth", 1000, "history depth of each subscription")
        self.declare(
            "run_config", "", "JSON object stored in the bag as the run configuration (standalone use)"
        )
        self.declare(
            "topic_wait_timeout",
            5.0,
            "topics of an explicitly given topics list with no publisher and no message after this long "
            "are a WARN by name [s]",
        )
        self.writer: BagWriter | None = None
        self.recorded: dict[str, _Recorded] = {}
        self.start()

    def _configure(self) -> None:
        """Check the settings and create the bag (run configuration included), subscribe the known topics.

        The bag is created here, not on activate, so a directory that cannot hold it shows at once;
        an inactive recorder keeps it open and records nothing, cleanup closes it.
        """
        default_topics = list(package_topics(self._namespaces))
        topics = self.value("topics")
        self.compression, self.chunk_size = self.value("compression"), self.value("chunk_size")
        self.flush_period, self.discovery_period = self.value("flush_period"), self.value("discovery_period")
        self.queue_depth = self.value("queue_depth")
        self.topic_wait_timeout = self.value("topic_wait_timeout")
        if (
            self.flush_period < 0
            or self.discovery_period <= 0
            or self.queue_depth < 1
            or self.topic_wait_timeout < 0
        ):
            raise NodeConfigError(
                "recorder needs flush_period >= 0 s, discovery_period > 0 s, queue_depth >= 1 "
                "and topic_wait_timeout >= 0 s"
            )
        self.topics = sorted({self.resolve_topic_name(t) for t in topics if t})
        self.topics_given = list(topics) != default_topics
        if not self.topics:
            raise NodeConfigError("recorder: 'topics' is empty; nothing to record")
        known = {self.resolve_topic_name(t): cls for t, cls in package_topics(self._namespaces).items()}
        self.bag_dir = Path(self.value("output_dir") or default_bag_name()).absolute()
        config = self._run_config(self._given_run_config, self.value("run_config"))

        self.recorded = {}
        self.dropped = 0  # messages received but not in the bag (bag not created or write failed)
        self.error: str | None = None
        self.writer = None
        try:
            self.writer = BagWriter(
                self.bag_dir, compression=self.compression, chunk_size=self.chunk_size, metadata=config
            )
        except BagWriteError as exc:
            self._report_error(str(exc))
        except (BagError, ValueError) as exc:  # bad compression or chunk size, unstorable config
            raise NodeConfigError(f"recorder: {exc}") from exc

        graph_types = dict(self.get_topic_names_and_types())
        for topic in self.topics:
            if topic not in known:
                continue
            cls = known[topic]
            # A topic already in the graph with another type (a sim of this process reading Odometry on
            # towing/velocity): a participant refuses a second type on one topic, so take the graph's.
            shown = [full_type_name(t) for t in graph_types.get(topic, [])]
            if shown and type_name_of(cls) not in shown:
                try:
                    cls = message_class(shown[0])
                except UnknownMessageTypeError as exc:
                    self.get_logger().warning(f"not recording {topic}: {exc}")
                    continue
            self._subscribe(topic, cls)
        steady = Clock(clock_type=ClockType.STEADY_TIME)  # timers keep running under use_sim_time
        self._steady = steady
        self._started_ns = steady.now().nanoseconds
        self.diag_pub = self.managed_publisher(DiagnosticArray, "/diagnostics", 10)
        self._discover()
        self.get_logger().info(
            f"recording {len(self.topics)} topics ({', '.join(self.topics)}) into {self.bag_dir} "
            f"({self.compression})"
        )

    def _activate(self) -> None:
        steady = self._steady
        self.diagnostics_timer = self.activation_timer(1.0, self._publish_diagnostics, clock=steady)
        if self.flush_period > 0:
            self.activation_timer(self.flush_period, self._flush, clock=steady)
        self.activation_timer(self.discovery_period, self._discover, clock=steady)

    def _deactivate(self) -> None:
        self._flush()  # what was recorded before the pause is on disk

    def _cleanup(self) -> None:
        self.close()

    def _shutdown(self) -> None:
        self.close()

    def _run_config(self, given, text: str) -> dict[str, Any]:
        config: dict[str, Any] = {}
        if text:
            try:
                config = json.loads(text)
            except json.JSONDecodeError as exc:
                raise NodeConfigError(f"recorder: run_config is not JSON: {exc}") from exc
            if not isinstance(config, dict):
                raise NodeConfigError("recorder: run_config must be a JSON object")
        if given is not None:
            config.update(given() if callable(given) else given)
        config.setdefault("package_version", __version__)
        config["recorder"] = {
            "node": self.get_fully_qualified_name(),
            "topics": self.topics,
            "compression": self.compression,
            "chunk_size": self.chunk_size,
            "queue_depth": self.queue_depth,
        }
        return config

    # ----------------------------------------------------------------- subscriptions
    def _offered(self, topic: str) -> list[dict[str, Any]]:
        return [qos_profile_dict(info.qos_profile) for info in self.get_publishers_info_by_topic(topic)]

    def _published_types(self, topic: str, subscribed: str) -> list[str]:
        """Return the types ``topic`` is published with when none of its publishers uses ``subscribed``."""
        types = sorted({full_type_name(i.topic_type) for i in self.get_publishers_info_by_topic(topic)})
        return [] if not types or full_type_name(subscribed) in types else types

    def _subscribe(self, topic: str, msg_class: type) -> None:
        offered = self._offered(topic)
        qos = qos_from_offered(offered, self.queue_depth) if offered else QoSProfile(depth=self.queue_depth)
        previous = self.recorded.get(topic)
        if previous is not None:
            self.destroy_managed(previous.subscription)
        sub = self.managed_subscription(
            msg_class, topic, lambda data, t=topic: self._on_message(t, data), qos, raw=True
        )
        entry = _Recorded(type_name_of(msg_class), sub, qos.reliability == ReliabilityPolicy.RELIABLE)
        if previous is not None:
            entry.received, entry.added_to_bag = previous.received, previous.added_to_bag
        self.recorded[topic] = entry

    def _discover(self) -> None:
        """Subscribe to configured topics that appeared; re-subscribe where only best effort matches."""
        types = dict(self.get_topic_names_and_types())
        for topic in self.topics:
            entry = self.recorded.get(topic)
            if entry is None:
                if topic not in types:
                    continue
                try:
                    self._subscribe(topic, message_class(types[topic][0]))
                except UnknownMessageTypeError as exc:
                    self.get_logger().warning(f"not recording {topic}: {exc}", throttle_duration_sec=10.0)
            elif not entry.added_to_bag and (published := self._published_types(topic, entry.type_name)):
                # A package topic published with another type than the default (towing/velocity as
                # Odometry or Twist, by the nodes' speed_msg_type): take the publishers' type instead.
                try:
                    self._subscribe(topic, message_class(published[0]))
                except UnknownMessageTypeError as exc:
                    self.get_logger().warning(f"not recording {topic}: {exc}", throttle_duration_sec=10.0)
            elif entry.reliable and any(p["reliability"] != "reliable" for p in self._offered(topic)):
                # A reliable subscription does not match a best-effort publisher.
                self._subscribe(topic, message_class(entry.type_name))

    # ----------------------------------------------------------------- writing
    def _on_message(self, topic: str, data: bytes) -> None:
        if not self.active:  # configured but inactive: nothing recorded
            return
        entry = self.recorded[topic]
        entry.received += 1
        writer = self.writer
        if writer is None or writer.failed is not None:
            self.dropped += 1
            return
        now_ns = self.get_clock().now().nanoseconds
        try:
            if not entry.added_to_bag:
                writer.add_topic(topic, entry.type_name, self._offered(topic) or None)
                entry.added_to_bag = True
            writer.write(topic, data, now_ns)
        except BagWriteError as exc:
            self.dropped += 1
            self._report_error(str(exc))

    def _flush(self) -> None:
        if self.writer is not None and self.writer.failed is None and not self.writer.closed:
            try:
                self.writer.flush()
            except BagWriteError as exc:
                self._report_error(str(exc))

    def _report_error(self, message: str) -> None:
        if self.error != message:
            self.get_logger().error(message)
        self.error = message

    @property
    def received(self) -> int:
        """Messages received on all recorded topics (in the bag or dropped)."""
        return sum(entry.received for entry in self.recorded.values())

    @property
    def message_counts(self) -> dict[str, int]:
        """Messages in the bag per topic (on disk or in the open chunk)."""
        return dict(self.writer.message_counts) if self.writer is not None else {}

    def close(self) -> None:
        """Finalise the bag (summary, index, metadata.yaml); safe to call more than once."""
        if self.writer is not None and not self.writer.closed:
            try:
                self.writer.close()
            except BagWriteError as exc:
                self._report_error(str(exc))

    def destroy_node(self) -> None:
        """Finalise the bag, then destroy the node."""
        self.close()
        super().destroy_node()

    # ----------------------------------------------------------------- health
    def health_status(self) -> DiagnosticStatus:
        """Return the recorder's status: ERROR if the bag cannot be written, WARN if nothing arrives."""
        counts = self.message_counts
        flushed = self.writer.flushed_message_counts if self.writer is not None else {}
        values = {
            "bag": str(self.bag_dir),
            "messages": str(sum(counts.values())),
            "messages_on_disk": str(sum(flushed.values())),
            "dropped": str(self.dropped),
        }
        values.update({f"count {t}": str(n) for t, n in sorted(counts.items())})
        unseen = self.topics_not_seen()
        values["topics_not_seen"] = ", ".join(unseen)
        warnings = self.graph_warnings()
        waited = (self._steady.now().nanoseconds - self._started_ns) * 1e-9
        if unseen and self.topics_given and waited >= self.topic_wait_timeout:
            warnings.insert(
                0, f"configured topics not seen after {self.topic_wait_timeout:g} s: {', '.join(unseen)}"
            )
        if not counts:
            warnings.insert(0, "no messages received yet")
        summary = f"recording {len(counts)} of {len(self.topics)} configured topics"
        if self.error is not None:
            level, message = DiagnosticStatus.ERROR, f"not recording: {self.error}"
        elif warnings:
            level, message = DiagnosticStatus.WARN, f"{summary}; " + "; ".join(warnings)
        else:
            level, message = DiagnosticStatus.OK, summary
        return node_status(self, "recorder", level, message, values)

    def topics_not_seen(self) -> list[str]:
        """Return the configured topics with no message received and no publisher in the graph."""
        received = {topic for topic, entry in self.recorded.items() if entry.received}
        return [t for t in self.topics if t not in received and not self.count_publishers(t)]

    def _publish_diagnostics(self) -> None:
        publish_status(self.diag_pub, self.health_status(), self.get_clock().now().to_msg())


def main() -> None:
    """Run recorder_node until SIGINT or SIGTERM; the bag is finalised on the way out."""
    main_for(RecorderNode)


if __name__ == "__main__":
    main()
