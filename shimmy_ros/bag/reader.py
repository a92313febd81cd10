"""Read a finished bag: messages in log-time order and the stored run configuration (replay, report).

:func:`read_bag` opens the MCAP file of a bag directory through its summary (a bag whose writer died
must first go through :func:`shimmy_ros.bag.recover.recover_bag`). Iterating the returned
:class:`Bag` yields :class:`BagMessage` tuples ``(topic, type_name, log_time_ns, data)`` with the raw
CDR bytes, in log-time order across topics; ``Bag.run_config`` is the run configuration the writer
stored (``{}`` if none).
"""

from __future__ import annotations

import os
import warnings
from collections.abc import Callable, Iterable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, NamedTuple

from mcap.reader import SeekingReader

from shimmy_ros.errors import BagError

from .metadata import (
    RUN_CONFIG_RECORD,
    TopicRecord,
    decode_run_config,
    read_metadata_file,
    topic_record_from_channel,
)
from .recover import find_mcap_file


def header_stamp_ns(header: Any) -> int:
    """Return a std_msgs/Header's stamp in integer nanoseconds (a decoded or an rclpy message's alike)."""
    return int(header.stamp.sec) * 1_000_000_000 + int(header.stamp.nanosec)


class BagMessage(NamedTuple):
    """One recorded message: topic, type (``pkg/msg/Type``), receive time [ns], CDR bytes."""

    topic: str
    type_name: str
    log_time_ns: int
    data: bytes


@dataclass
class Bag:
    """A finished bag: topics, time range, run configuration; iterate it for the messages."""

    directory: Path
    mcap_path: Path
    topics: dict[str, TopicRecord]
    start_ns: int | None
    end_ns: int | None
    run_config: dict[str, Any] = field(default_factory=dict)
    metadata: dict[str, Any] | None = None  # rosbag2_bagfile_information of metadata.yaml, if readable

    def pick_topic(self, wanted: str | None, types: tuple[str, ...], role: str) -> str | None:
        """Return ``wanted`` checked to be in the bag with one of ``types``, else the busiest such topic.

        None when no topic has one of ``types``; ``role`` names the topic in the error (BagError) for
        a ``wanted`` topic that is missing or of another type.
        """
        if wanted is not None:
            if wanted not in self.topics:
                names = ", ".join(sorted(self.topics))
                raise BagError(f"topic {wanted} is not in the bag; its topics: {names}")
            if self.topics[wanted].type_name not in types:
                kind = self.topics[wanted].type_name
                raise BagError(f"{role} topic {wanted} has type {kind}, not {' or '.join(types)}")
            return wanted
        found = [name for name, rec in self.topics.items() if rec.type_name in types]
        return max(found, key=lambda name: self.topics[name].message_count) if found else None

    @property
    def message_count(self) -> int:
        """Messages in the bag."""
        return sum(t.message_count for t in self.topics.values())

    @property
    def duration_s(self) -> float:
        """Time from the first to the last message's log time [s] (0 for an empty bag)."""
        return 0.0 if self.start_ns is None or self.end_ns is None else (self.end_ns - self.start_ns) * 1e-9

    def messages(
        self,
        topics: Iterable[str] | None = None,
        start_ns: int | None = None,
        end_ns: int | None = None,
    ) -> Iterator[BagMessage]:
        """Messages on ``topics`` (all if None) with ``start_ns <= log time < end_ns``, in log-time order."""
        wanted = None if topics is None else list(topics)
        with open(self.mcap_path, "rb") as f:
            reader = SeekingReader(f)
            for schema, channel, message in reader.iter_messages(
                wanted, log_time_order=True, starting_at=start_ns, ending_before=end_ns
            ):
                yield BagMessage(channel.topic, schema.name if schema else "", message.log_time, message.data)

    def __iter__(self) -> Iterator[BagMessage]:
        """All messages in log-time order."""
        return self.messages()


def read_bag(directory: str | os.PathLike[str]) -> Bag:
    """Open the bag in ``directory``; raise :class:`BagError` if it is missing or was not finished."""
    directory = Path(directory)
    path = find_mcap_file(directory)
    try:
        with open(path, "rb") as f:
            reader = SeekingReader(f)
            summary = reader.get_summary()
            if summary is None or summary.statistics is None:
                raise BagError(f"{path} has no summary")
            run_config: dict[str, Any] = {}
            for record in reader.iter_metadata():
                if record.name == RUN_CONFIG_RECORD:
                    run_config = decode_run_config(record.metadata)
    except BagError as exc:
        raise BagError(
            f"bag {directory} was not finished ({exc}); run `shimmy bag recover {directory}`"
        ) from None
    except Exception as exc:  # mcap raises several types for a file without footer or summary
        raise BagError(
            f"bag {directory} cannot be read ({type(exc).__name__}: {exc}); if its writer died, run "
            f"`shimmy bag recover {directory}`"
        ) from None
    stats = summary.statistics
    topics = {}
    for ch in summary.channels.values():
        record = topic_record_from_channel(
            ch, summary.schemas.get(ch.schema_id), stats.channel_message_counts.get(ch.id, 0)
        )
        topics[record.name] = record
    has_messages = stats.message_count > 0
    return Bag(
        directory=directory,
        mcap_path=path,
        topics=topics,
        start_ns=stats.message_start_time if has_messages else None,
        end_ns=stats.message_end_time if has_messages else None,
        run_config=run_config,
        metadata=read_metadata_file(directory),
    )


def schema_decoders(mcap_path: str | os.PathLike[str]) -> dict[str, Callable[[bytes], Any]]:
    """Return a decoder per type name, built from the schemas stored in the MCAP file (no ROS needed).

    Works for any rosbag2 MCAP file whose channels carry ros2msg schemas (this package's writer, ``ros2
    bag record``, the rosbags library).
    """
    with warnings.catch_warnings():  # mcap_ros2 warns on import about its deprecated reader example
        warnings.simplefilter("ignore", DeprecationWarning)
        from mcap_ros2.decoder import DecoderFactory

    factory = DecoderFactory()
    with open(mcap_path, "rb") as f:
        summary = SeekingReader(f).get_summary()
    decoders: dict[str, Callable[[bytes], Any]] = {}
    if summary is None:
        return decoders
    for channel in summary.channels.values():
        schema = summary.schemas.get(channel.schema_id)
        if schema is None or schema.name in decoders:
            continue
        decoder = factory.decoder_for(channel.message_encoding, schema)
        if decoder is not None:
            decoders[schema.name] = decoder
    return decoders
