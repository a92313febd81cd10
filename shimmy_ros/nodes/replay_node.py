"""replay_node: republish a finished bag's raw messages with their recorded timing (``shimmy replay``).

One publisher per replayed topic, with the recorded type and a QoS like the recorded offered one
(depth at least :data:`MIN_DEPTH` so a burst at a high rate is not dropped), publishes the stored CDR
bytes unchanged. Pacing: message ``k`` leaves at wall time ``(log_time_k - origin) / rate`` after
the start of playback, where ``origin`` is the bag's first log time (plus ``start_offset_s``); so
the wall time between two messages is their log-time difference divided by ``rate`` (``rate`` 2 =
twice as fast). A 1 ms timer on the steady clock (unaffected by ``use_sim_time``) publishes every
message that is due; the bag is read lazily, one message ahead.

``/clock``: a recorded ``/clock`` topic is replayed like any other (if selected). Otherwise the node
publishes rosgraph_msgs/Clock itself at ``clock_rate_hz`` (0 = off): the playback time
``origin + elapsed wall time * rate``, capped at the bag's last log time, and at the end that last
replayed log time, so ``use_sim_time`` nodes follow the replay.

Before the first message the node waits until every replay publisher has ``min_subscribers``
subscriptions or ``wait_for_subscribers_s`` passes (with two listeners, starting on the first one
discovered would lose the other's first messages: the topics are volatile). :attr:`ReplayNode.done`
becomes true once every matched reliable subscriber has acknowledged every replayed message (at
least ``drain_s`` and at most ``ack_timeout_s`` after the last one was published), so nothing is
still in flight when the caller stops spinning and the process exits: a reliable writer destroyed
with unacknowledged samples loses them, which on a loaded machine a fixed short drain did.
"""

from __future__ import annotations

import os
import time
from collections.abc import Iterable, Iterator

from builtin_interfaces.msg import Time
from rclpy.clock import Clock, ClockType
from rclpy.context import Context
from rclpy.duration import Duration
from rclpy.qos import QoSProfile
from rosgraph_msgs.msg import Clock as ClockMsg

from shimmy_ros.bag.reader import Bag, BagMessage, read_bag
from shimmy_ros.nodes.base import UnmanagedShimmyNode
from shimmy_ros.nodes.ros_interop import message_class, qos_like_offered

NODE_NAME = "shimmy_replay"
CLOCK_TOPIC = "/clock"
MIN_DEPTH = 1000
TICK_S = 0.001
DEFAULT_CLOCK_RATE_HZ = 100.0
DEFAULT_WAIT_FOR_SUBSCRIBERS_S = 3.0  # as shimmy_ros.cli.replay_cmd
DEFAULT_DRAIN_S = 0.2
DEFAULT_ACK_TIMEOUT_S = 10.0


def check_options(
    rate: float,
    clock_rate_hz: float,
    wait_for_subscribers_s: float,
    start_offset_s: float,
    min_subscribers: int = 1,
) -> None:
    """Raise ValueError for a replay option out of range (rate > 0, min_subscribers >= 1, the others >= 0)."""
    if not (isinstance(min_subscribers, int) and min_subscribers >= 1):
        raise ValueError(f"subscribers must be an integer >= 1, not {min_subscribers}")
    if not rate > 0:
        raise ValueError(f"rate must be > 0, not {rate}")
    if not clock_rate_hz >= 0:
        raise ValueError(f"clock rate must be >= 0 Hz (0 = off), not {clock_rate_hz}")
    if not wait_for_subscribers_s >= 0:
        raise ValueError(f"wait for subscribers must be >= 0 s, not {wait_for_subscribers_s}")
    if not start_offset_s >= 0:
        raise ValueError(f"start offset must be >= 0 s, not {start_offset_s}")


def select_topics(bag: Bag, topics: Iterable[str] | None) -> list[str]:
    """Return the bag topics to replay (all if ``topics`` is None); ValueError for an unknown one."""
    if topics is None:
        return sorted(bag.topics)
    chosen = list(dict.fromkeys(topics))
    unknown = [t for t in chosen if t not in bag.topics]
    if unknown:
        raise ValueError(
            f"topic(s) {', '.join(unknown)} not in bag {bag.directory}; its topics: "
            f"{', '.join(sorted(bag.topics)) or '(none)'}"
        )
    return chosen


def _time_msg(ns: int) -> Time:
    return Time(sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000)


class ReplayNode(UnmanagedShimmyNode):
    """Republish a bag's messages paced by their log times (see the module docstring).

    ``bag`` is a bag directory or an opened :class:`~shimmy_ros.bag.reader.Bag`; ``topics`` None
    replays every topic. Properties: :attr:`done`, :attr:`published` (messages per topic).
    """

    def __init__(
        self,
        bag: Bag | str | os.PathLike[str],
        *,
        rate: float = 1.0,
        topics: Iterable[str] | None = None,
        clock_rate_hz: float = DEFAULT_CLOCK_RATE_HZ,
        wait_for_subscribers_s: float = DEFAULT_WAIT_FOR_SUBSCRIBERS_S,
        min_subscribers: int = 1,
        start_offset_s: float = 0.0,
        drain_s: float = DEFAULT_DRAIN_S,
        ack_timeout_s: float = DEFAULT_ACK_TIMEOUT_S,
        context: Context | None = None,
        **kwargs,
    ):
        check_options(rate, clock_rate_hz, wait_for_subscribers_s, start_offset_s, min_subscribers)
        self.bag = bag if isinstance(bag, Bag) else read_bag(bag)
        self.topics = select_topics(self.bag, topics)
        classes = {}
        for topic in self.topics:
            try:
                classes[topic] = message_class(self.bag.topics[topic].type_name)
            except (LookupError, ValueError) as exc:  # a type that is not installed, a bad name
                raise ValueError(f"cannot replay {topic}: {exc}") from None
        super().__init__(NODE_NAME, context=context, **kwargs)
        self._messages = None  # what destroy_node closes, should the start below refuse a parameter
        self.start()  # it declares none: refuse every start-up parameter but ROS's own
        self.rate = float(rate)
        self.drain_s = float(drain_s)
        self.ack_timeout_s = max(float(ack_timeout_s), self.drain_s)
        self._done = False
        self.unacknowledged_at_exit: list[str] = []
        self.wait_for_subscribers_s = float(wait_for_subscribers_s)
        self.min_subscribers = min_subscribers
        self._replay_pubs = {
            topic: self.create_publisher(
                classes[topic],
                topic,
                qos_like_offered(self.bag.topics[topic].offered_qos_profiles, MIN_DEPTH),
            )
            for topic in self.topics
        }
        self._published = dict.fromkeys(self.topics, 0)
        if CLOCK_TOPIC in self.topics:
            self.clock_source = "recorded"
        elif clock_rate_hz > 0 and self.bag.start_ns is not None:
            self.clock_source = "generated"
        else:
            self.clock_source = "off"
        self._clock_pub = None
        self._clock_period_ns = 0
        if self.clock_source == "generated":
            self._clock_pub = self.create_publisher(ClockMsg, CLOCK_TOPIC, QoSProfile(depth=10))
            self._clock_period_ns = int(round(1e9 / clock_rate_hz))
        self.clock_messages = 0
        self._last_clock_ns: int | None = None

        start = self.bag.start_ns if self.bag.start_ns is not None else 0
        self.origin_ns = start + int(round(start_offset_s * 1e9))
        self.end_ns = self.bag.end_ns if self.bag.end_ns is not None else start
        self._messages: Iterator[BagMessage] | None = self.bag.messages(self.topics, start_ns=self.origin_ns)
        self._next: BagMessage | None = None
        self.last_log_ns: int | None = None
        self._advance()  # open the file and decode the first chunk now, not at the start of playback
        self._created_ns = time.monotonic_ns()
        self._play_start_ns: int | None = None
        self._last_publish_ns: int | None = None
        self._finished_ns: int | None = None
        self._next_clock_ns = 0
        self.waited_s = 0.0
        self._timer = self.create_timer(TICK_S, self._tick, clock=Clock(clock_type=ClockType.STEADY_TIME))
        self.get_logger().info(
            f"replaying {', '.join(self.topics) or 'no topics'} from {self.bag.directory} at rate "
            f"{self.rate:g} (clock: {self.clock_source})"
        )

    # -- state ---------------------------------------------------------------------------------

    @property
    def done(self) -> bool:
        """True once every message was published and acknowledged (see the module docstring)."""
        if self._done or self._finished_ns is None:
            return self._done
        since_s = (time.monotonic_ns() - self._finished_ns) / 1e9
        if since_s >= self.drain_s:
            # Latched: once true it is read again after the node (and its publishers) are destroyed.
            self._done = (
                self._check_acked(final=since_s >= self.ack_timeout_s) or since_s >= self.ack_timeout_s
            )
        return self._done

    def _check_acked(self, final: bool) -> bool:
        zero = Duration(seconds=0)
        pending = [t for t, p in self._replay_pubs.items() if not p.wait_for_all_acked(zero)]
        if pending and final:
            self.unacknowledged_at_exit = pending
            self.get_logger().warning(
                f"messages on {', '.join(pending)} not acknowledged by every subscriber "
                f"{self.ack_timeout_s:g} s after the end of the replay"
            )
        return not pending

    @property
    def published(self) -> dict[str, int]:
        """Messages published per replayed topic."""
        return dict(self._published)

    @property
    def play_wall_time_s(self) -> float:
        """Wall time [s] from the start of playback to the last message published (0 before)."""
        if self._play_start_ns is None or self._last_publish_ns is None:
            return 0.0
        return (self._last_publish_ns - self._play_start_ns) / 1e9

    # -- playback ------------------------------------------------------------------------------

    def _subscribers_ready(self, now_ns: int) -> bool:
        if now_ns - self._created_ns >= self.wait_for_subscribers_s * 1e9:
            missing = [
                f"{t} ({p.get_subscription_count()})"
                for t, p in self._replay_pubs.items()
                if p.get_subscription_count() < self.min_subscribers
            ]
            if missing:
                self.get_logger().warning(
                    f"fewer than {self.min_subscribers} subscriber(s) after "
                    f"{self.wait_for_subscribers_s:g} s on {', '.join(missing)}; replaying anyway"
                )
            return True
        return all(p.get_subscription_count() >= self.min_subscribers for p in self._replay_pubs.values())

    def _advance(self) -> BagMessage | None:
        if self._next is None and self._messages is not None:
            self._next = next(self._messages, None)
            if self._next is None:
                self._messages = None
        return self._next

    def _tick(self) -> None:
        now = time.monotonic_ns()
        if self._finished_ns is not None:
            self._publish_clock(now, self._final_clock_ns(), final=True)
            return
        if self._play_start_ns is None:
            if not self._subscribers_ready(now):
                return
            self._play_start_ns = now
            self.waited_s = (now - self._created_ns) / 1e9
        playback_ns = self.origin_ns + int((now - self._play_start_ns) * self.rate)
        while (msg := self._advance()) is not None and msg.log_time_ns <= playback_ns:
            data = msg.data if isinstance(msg.data, bytes) else bytes(msg.data)
            self._replay_pubs[msg.topic].publish(data)
            self._published[msg.topic] += 1
            self.last_log_ns = msg.log_time_ns
            self._last_publish_ns = time.monotonic_ns()
            self._next = None
        if msg is None:
            self._finished_ns = time.monotonic_ns()
            self._publish_clock(now, self._final_clock_ns(), final=True)
            self.get_logger().info(f"replay finished: {sum(self._published.values())} messages")
        else:
            self._publish_clock(now, min(playback_ns, self.end_ns))

    def _final_clock_ns(self) -> int:
        # Never step back: the clock may already be a tick past the last message.
        last = self.last_log_ns if self.last_log_ns is not None else self.origin_ns
        return max(last, self._last_clock_ns if self._last_clock_ns is not None else last)

    def _publish_clock(self, now_ns: int, clock_ns: int, final: bool = False) -> None:
        """Publish the generated clock every clock period, and a changed final value at once."""
        if self._clock_pub is None:
            return
        if now_ns < self._next_clock_ns and not (final and clock_ns != self._last_clock_ns):
            return
        self._clock_pub.publish(ClockMsg(clock=_time_msg(clock_ns)))
        self.clock_messages += 1
        self._last_clock_ns = clock_ns
        self._next_clock_ns += self._clock_period_ns
        if self._next_clock_ns <= now_ns:  # fell behind: resume the period from now
            self._next_clock_ns = now_ns + self._clock_period_ns

    def destroy_node(self) -> None:
        """Close the bag file (the message generator) and destroy the node."""
        if self._messages is not None:
            self._messages.close()
            self._messages = None
        super().destroy_node()
