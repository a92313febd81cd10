"""rosbag2 bag writer: one MCAP file (``<dirname>_0.mcap``) plus ``metadata.yaml``, from raw CDR bytes.

The node layer passes serialised messages, type names and receive timestamps; nothing here imports
ROS. The MCAP file uses the ``ros2`` profile: ``ros2msg`` schemas with nested definitions
(:mod:`shimmy_ros.bag.schema`), ``cdr`` channels whose metadata holds ``offered_qos_profiles`` and
``topic_type_hash``, chunks compressed with zstd (or lz4, or none) and indexed (message indexes,
chunk indexes, statistics, summary offsets), and MCAP metadata records ``shimmy_ros/run`` (the run
configuration, written right after the header so it survives a crash) and ``rosbag2`` (the
``metadata.yaml`` text, written on close as rosbag2 does). Each topic's messages carry MCAP sequence
numbers 1, 2, ... so a gap is visible in the file itself.

Flush policy and what a crash can lose. Messages collect in an open chunk in memory. The chunk is
compressed and written with unbuffered ``os.write`` calls (nothing waits in a user-space buffer)
as soon as its message records reach ``chunk_size`` bytes (uncompressed), as soon as a
message arrives ``chunk_interval_s`` or more of log time after the chunk's first message, and on
every :meth:`BagWriter.flush` (the node calls it from a timer, so a quiet topic's last messages do
not wait for the next one). Only the open chunk is lost when the process is killed: at most the
messages of the last ``chunk_interval_s`` of log time and never more than ``chunk_size`` bytes of
records; everything written before is on disk and :func:`shimmy_ros.bag.recover.recover_bag`
restores it. Written chunks sit in the kernel's page cache, which survives the death of the process;
``fsync=True`` also makes them survive a power cut, at the cost of one ``fsync`` per chunk.

Errors. Failing to create the bag (directory not writable, bag already there) raises
:class:`BagWriteError` from the constructor. A write that fails later (disk full, file size limit,
I/O error) is undone by truncating the file back to the end of the last complete chunk, so the file
stays a valid MCAP prefix; the error is raised as :class:`BagWriteError` naming the directory, the
cause and how many messages are safely on disk and how many were lost (those of the chunk that could
not be written). The writer then refuses further messages; :meth:`BagWriter.close` tries to finish
the bag with :func:`~shimmy_ros.bag.recover.recover_bag` and, if the disk is still full, leaves the
valid prefix for ``shimmy bag recover DIR``.

A writer is used from one thread (the recorder node's executor); it is not locked.
"""

from __future__ import annotations

import errno
import os
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from mcap.writer import CompressionType, IndexType, Writer

from shimmy_ros.errors import BagError, BagWriteError

from .layout import DEFAULT_CHUNK_SIZE, LIBRARY, MCAP_PROFILE, mcap_file_name
from .metadata import (
    RUN_CONFIG_RECORD,
    BagMetadataError,
    TopicRecord,
    bag_metadata,
    dump_metadata,
    encode_run_config,
    qos_profile_list,
    qos_to_yaml_string,
    write_metadata_file,
)
from .recover import recover_bag
from .schema import SCHEMA_ENCODING, full_type_name, message_definition, type_description_hash

DEFAULT_CHUNK_INTERVAL_S = 1.0
_MESSAGE_RECORD_OVERHEAD = 31  # opcode 1 + length 8 + channel 2 + sequence 4 + log time 8 + publish time 8
_COMPRESSION = {"zstd": CompressionType.ZSTD, "lz4": CompressionType.LZ4, "none": CompressionType.NONE}


class _DirectFile:
    """Append-only file without a user-space buffer: every ``write`` has reached the kernel on return."""

    def __init__(self, path: Path, *, fsync: bool):
        self._fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_EXCL | os.O_CLOEXEC, 0o644)
        self._pos = 0
        self._fsync = fsync

    def write(self, data: bytes | bytearray | memoryview) -> int:
        view = memoryview(data)
        while view:
            n = os.write(self._fd, view)
            self._pos += n
            view = view[n:]
        return len(data)

    def tell(self) -> int:
        return self._pos

    def flush(self) -> None:
        if self._fsync:
            os.fsync(self._fd)

    def truncate(self, size: int) -> None:
        os.ftruncate(self._fd, size)
        os.lseek(self._fd, size, os.SEEK_SET)
        self._pos = size

    def close(self) -> None:
        if self._fd >= 0:
            os.close(self._fd)
            self._fd = -1


@dataclass
class _Topic:
    record: TopicRecord
    channel_id: int
    committed: int = 0  # messages of this topic in chunks already on disk
    pending: int = 0  # messages of this topic in the open chunk


class BagWriter:
    """Write a rosbag2 bag (MCAP storage) from raw CDR messages; see the module docstring.

    ``directory`` is created (with parents) and must not already hold a bag. ``compression`` is
    ``"zstd"``, ``"lz4"`` or ``"none"``. ``metadata`` is the run configuration stored in the bag.
    """

    def __init__(
        self,
        directory: str | os.PathLike[str],
        *,
        compression: str = "zstd",
        chunk_size: int = DEFAULT_CHUNK_SIZE,
        chunk_interval_s: float | None = DEFAULT_CHUNK_INTERVAL_S,
        metadata: Mapping[str, Any] | None = None,
        fsync: bool = False,
    ):
        """Create the bag directory and the MCAP file, and store the run configuration."""
        if compression not in _COMPRESSION:
            raise ValueError(f"compression must be one of {sorted(_COMPRESSION)}, not {compression!r}")
        if chunk_size <= 0:
            raise ValueError(f"chunk_size must be positive, not {chunk_size}")
        if chunk_interval_s is not None and not chunk_interval_s > 0:
            raise ValueError(f"chunk_interval_s must be positive or None, not {chunk_interval_s}")
        try:
            run_record = encode_run_config(metadata or {})
        except BagMetadataError as exc:
            raise BagError(str(exc)) from None
        self.directory = Path(directory)
        self.file_name = mcap_file_name(self.directory)
        self.path = self.directory / self.file_name
        self._chunk_size = int(chunk_size)
        self._chunk_interval_ns = None if chunk_interval_s is None else int(chunk_interval_s * 1e9)
        self._topics: dict[str, _Topic] = {}
        self._schemas: dict[str, int] = {}
        self._chunk_bytes = 0
        self._chunk_first_ns: int | None = None
        self._start_ns: int | None = None
        self._end_ns: int | None = None
        self._error: BagWriteError | None = None
        self._closed = False
        self.bytes_flushed = 0
        self.chunks_flushed = 0
        self._stream = self._create_file(fsync)
        self._mcap = Writer(
            self._stream,
            chunk_size=2**62,  # chunks are closed by this class's policy, never by the library
            compression=_COMPRESSION[compression],
            index_types=IndexType.ALL,
            use_chunking=True,
            use_statistics=True,
            use_summary_offsets=True,
        )
        try:
            self._mcap.start(profile=MCAP_PROFILE, library=LIBRARY)
            if run_record:
                self._mcap.add_metadata(RUN_CONFIG_RECORD, run_record)
            self._stream.flush()
        except OSError as exc:
            self._stream.close()
            raise BagWriteError(
                f"cannot start bag {self.path}: {exc.strerror or exc}", err=exc.errno
            ) from exc
        self.bytes_flushed = self._stream.tell()

    def _create_file(self, fsync: bool) -> _DirectFile:
        try:
            self.directory.mkdir(parents=True, exist_ok=True)
            if (self.directory / "metadata.yaml").exists() or self.path.exists():
                raise BagWriteError(
                    f"cannot create bag in {self.directory}: it already holds a bag (metadata.yaml or "
                    f"{self.file_name}); choose a new directory",
                    err=errno.EEXIST,
                )
            return _DirectFile(self.path, fsync=fsync)
        except BagWriteError:
            raise
        except OSError as exc:
            reason = exc.strerror or str(exc)
            raise BagWriteError(
                f"cannot create bag in {self.directory}: {reason} ({exc.filename or self.path})",
                err=exc.errno,
            ) from exc

    # -- state ---------------------------------------------------------------------------------

    @property
    def message_counts(self) -> dict[str, int]:
        """Messages accepted per topic (on disk or in the open chunk)."""
        return {name: t.committed + t.pending for name, t in self._topics.items()}

    @property
    def flushed_message_counts(self) -> dict[str, int]:
        """Messages per topic in chunks already written to the file (what a crash cannot lose)."""
        return {name: t.committed for name, t in self._topics.items()}

    @property
    def pending_messages(self) -> int:
        """Messages in the open chunk (what a crash now would lose)."""
        return sum(t.pending for t in self._topics.values())

    @property
    def failed(self) -> BagWriteError | None:
        """The write error that stopped this writer, or None."""
        return self._error

    @property
    def closed(self) -> bool:
        """True after :meth:`close`."""
        return self._closed

    def _check_open(self) -> None:
        if self._closed:
            raise BagError(f"bag {self.directory} is closed")
        if self._error is not None:
            raise BagWriteError(
                f"bag {self.directory} stopped after a write error: {self._error}",
                err=self._error.errno,
                messages_on_disk=self._error.messages_on_disk,
            )

    # -- writing -------------------------------------------------------------------------------

    def add_topic(
        self,
        name: str,
        type_name: str,
        qos_profile: Any = None,
        *,
        type_hash: str | None = None,
        serialization_format: str = "cdr",
    ) -> None:
        """Declare a topic (at any time; it is recorded from its first message).

        ``qos_profile`` is one offered profile or a list of them (rclpy QoSProfile-like objects or
        rosbag2 dicts). ``type_hash`` defaults to the hash of the installed type description. Adding
        a known topic again with the same type does nothing; with another type it raises BagError.
        """
        self._check_open()
        try:
            type_name = full_type_name(type_name)
        except ValueError as exc:
            raise BagError(str(exc)) from None
        known = self._topics.get(name)
        if known is not None:
            if known.record.type_name != type_name:
                raise BagError(f"topic {name} is recorded as {known.record.type_name}, not {type_name}")
            return
        try:
            profiles = qos_profile_list(qos_profile)
        except BagMetadataError as exc:
            raise BagError(f"topic {name}: {exc}") from None
        schema_id = self._schemas.get(type_name)
        if schema_id is None:
            try:
                text = message_definition(type_name)
            except (LookupError, ValueError, OSError) as exc:
                raise BagError(f"topic {name}: {exc}") from None
            schema_id = self._mcap.register_schema(type_name, SCHEMA_ENCODING, text.encode("utf-8"))
            self._schemas[type_name] = schema_id
            self._chunk_bytes += len(text) + 30
        if type_hash is None:
            type_hash = type_description_hash(type_name)
        qos_text = qos_to_yaml_string(profiles)
        channel_id = self._mcap.register_channel(
            name,
            serialization_format,
            schema_id,
            {"offered_qos_profiles": qos_text, "topic_type_hash": type_hash},
        )
        self._chunk_bytes += len(name) + len(qos_text) + len(type_hash) + 60
        record = TopicRecord(name, type_name, serialization_format, profiles, type_hash)
        self._topics[name] = _Topic(record, channel_id)

    def write(
        self,
        topic: str,
        cdr_bytes: bytes | bytearray | memoryview,
        log_time_ns: int,
        publish_time_ns: int | None = None,
    ) -> None:
        """Record one serialised message received at ``log_time_ns`` [ns since the epoch]."""
        entry = self._topics.get(topic)
        if entry is None or self._error is not None or self._closed:
            self._check_open()
            raise BagError(f"topic {topic} was not added to bag {self.directory}; call add_topic first")
        if log_time_ns < 0:
            raise ValueError(f"log_time_ns must be >= 0, not {log_time_ns}")
        publish = log_time_ns if publish_time_ns is None else publish_time_ns
        if publish < 0:
            raise ValueError(f"publish_time_ns must be >= 0, not {publish}")
        self._mcap.add_message(
            entry.channel_id, log_time_ns, cdr_bytes, publish, sequence=entry.committed + entry.pending + 1
        )
        entry.pending += 1
        if self._start_ns is None or log_time_ns < self._start_ns:
            self._start_ns = log_time_ns
        if self._end_ns is None or log_time_ns > self._end_ns:
            self._end_ns = log_time_ns
        self._chunk_bytes += len(cdr_bytes) + _MESSAGE_RECORD_OVERHEAD
        if self._chunk_first_ns is None:
            self._chunk_first_ns = log_time_ns
        if self._chunk_bytes >= self._chunk_size or (
            self._chunk_interval_ns is not None
            and log_time_ns - self._chunk_first_ns >= self._chunk_interval_ns
        ):
            self._write_chunk()

    def flush(self) -> None:
        """Write the open chunk now (bounds what a crash can lose; see the module docstring)."""
        self._check_open()
        self._write_chunk()

    def _write_chunk(self) -> None:
        if self._chunk_first_ns is None:  # no message since the last chunk
            return
        start = self._stream.tell()
        try:
            self._mcap.flush()
        except OSError as exc:
            raise self._fail(exc, start, "writing a chunk") from exc
        for t in self._topics.values():
            t.committed += t.pending
            t.pending = 0
        self._chunk_bytes = 0
        self._chunk_first_ns = None
        self.bytes_flushed = self._stream.tell()
        self.chunks_flushed += 1

    def _fail(self, exc: OSError, good_offset: int, action: str) -> BagWriteError:
        """Undo the partial record, stop the writer and describe the damage."""
        try:
            self._stream.truncate(good_offset)
        except OSError:
            pass  # the partial tail stays; recover_bag ignores it
        on_disk = sum(t.committed for t in self._topics.values())
        lost = self.pending_messages
        for t in self._topics.values():
            t.pending = 0
        self._error = BagWriteError(
            f"bag {self.directory}: {action} failed: {exc.strerror or exc}; {on_disk} messages are safe on "
            f"disk, {lost} of the unwritten chunk were lost; no further messages are recorded",
            err=exc.errno,
            messages_on_disk=on_disk,
            messages_lost=lost,
        )
        return self._error

    # -- closing -------------------------------------------------------------------------------

    def topic_records(self) -> list[TopicRecord]:
        """Return the topics with their message counts so far (as metadata.yaml will list them)."""
        out = []
        for t in self._topics.values():
            rec = t.record
            out.append(
                TopicRecord(
                    rec.name,
                    rec.type_name,
                    rec.serialization_format,
                    rec.offered_qos_profiles,
                    rec.type_description_hash,
                    t.committed + t.pending,
                )
            )
        return out

    def close(self) -> None:
        """Write the open chunk, the MCAP summary and metadata.yaml; idempotent."""
        if self._closed:
            return
        self._closed = True
        if self._error is not None:
            self._close_after_error()
            return
        try:
            self._write_chunk()
        except BagWriteError:
            self._close_after_error()
            return
        info = bag_metadata(self.file_name, self.topic_records(), self._start_ns, self._end_ns)
        start = self._stream.tell()
        try:
            self._mcap.add_metadata("rosbag2", {"serialized_metadata": dump_metadata(info)})
            self._mcap.finish()
            self._stream.flush()
        except OSError as exc:
            self._fail(exc, start, "finishing the MCAP file")
            self._close_after_error()
            return
        self._stream.close()
        try:
            write_metadata_file(self.directory, info)
        except OSError as exc:
            raise BagWriteError(
                f"bag {self.directory}: the MCAP file is complete but metadata.yaml could not be written "
                f"({exc.strerror or exc}); run `shimmy bag recover {self.directory}`",
                err=exc.errno,
                messages_on_disk=sum(t.message_count for t in self.topic_records()),
            ) from exc

    def _close_after_error(self) -> None:
        self._stream.close()
        error = self._error
        assert error is not None
        try:
            recover_bag(self.directory)
        except (OSError, BagError) as exc:
            raise BagWriteError(
                f"{error}. The file holds a valid MCAP prefix with those messages but could not be "
                f"finished ({exc}); free space and run `shimmy bag recover {self.directory}`",
                err=error.errno,
                messages_on_disk=error.messages_on_disk,
                messages_lost=error.messages_lost,
            ) from exc

    def __enter__(self) -> BagWriter:
        """Return the writer."""
        return self

    def __exit__(self, *exc_info: object) -> None:
        """Close the writer (also after an exception)."""
        self.close()
