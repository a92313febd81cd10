"""Recover a bag whose writer died (SIGKILL, power cut, full disk): ``shimmy bag recover DIR``.

A killed :class:`~shimmy_ros.bag.writer.BagWriter` leaves an MCAP file without DataEnd, summary and
footer, possibly ending in a partly written record, and no (or a stale) ``metadata.yaml``. Every chunk
is written whole with its schemas and channels inside it, so the file up to the last complete chunk
is a valid MCAP data section. :func:`recover_bag` reads it with mcap's non-seeking
:class:`~mcap.stream_reader.StreamReader` and stops at the first truncated record (or broken record
frame); a complete chunk whose content fails its CRC or decompression is skipped. Every schema,
channel, message (log and publish time and sequence number kept), metadata and attachment record is
copied into a new MCAP file with summary and indexes (written beside the original, then renamed over
it), and ``metadata.yaml`` is rewritten from what was recovered. A file that is already complete
only gets ``metadata.yaml`` rewritten from its summary.

What is lost: the chunk that was open in the writer's memory, i.e. the messages accepted since the
last chunk was written. The writer writes the open chunk as soon as its records reach
``chunk_size`` bytes (default 768 KiB), as soon as a message arrives ``chunk_interval_s`` (default
1 s) or more of log time after the chunk's first message, and on every ``flush()``. So the open
chunk only ever holds messages whose log times lie within ``chunk_interval_s`` of its first one,
fewer than ``chunk_size`` bytes of them: at 1 kHz JointState plus 100 Hz clock with the defaults,
at most 1000 + 100 messages. A chunk that was being written when the process died is incomplete on
disk and is dropped; those are the same messages. After a power cut (not a killed process) without
``fsync=True`` the pages the kernel had not yet written are lost as well.

Recovery needs free space for a second copy of the recovered data; the original file is only
replaced once the copy is complete, so a recovery that fails leaves the bag as it was.
"""

from __future__ import annotations

import os
from collections import defaultdict
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path

from mcap.reader import SeekingReader
from mcap.records import (
    Attachment,
    Channel,
    Chunk,
    DataEnd,
    Footer,
    Header,
    McapRecord,
    Message,
    Metadata,
    Schema,
)
from mcap.stream_reader import StreamReader, breakup_chunk
from mcap.writer import CompressionType, IndexType, Writer

from shimmy_ros.errors import BagError

from .layout import DEFAULT_CHUNK_SIZE, LIBRARY, MCAP_PROFILE, mcap_file_name
from .metadata import (
    bag_metadata,
    dump_metadata,
    read_metadata_file,
    topic_record_from_channel,
    write_metadata_file,
)


@dataclass
class RecoveryReport:
    """What :func:`recover_bag` found and wrote."""

    directory: Path
    mcap_path: Path
    message_counts: dict[str, int] = field(default_factory=dict)
    was_complete: bool = False  # the MCAP file had its summary: only metadata.yaml was rewritten
    chunks: int = 0  # complete chunks copied
    damaged_chunks: int = 0  # complete chunks whose content failed its CRC or decompression (skipped)
    bytes_discarded: int = 0  # length of the unreadable tail of the original file
    stop_reason: str = ""

    @property
    def message_count(self) -> int:
        """Messages in the recovered bag."""
        return sum(self.message_counts.values())


def find_mcap_file(directory: str | os.PathLike[str]) -> Path:
    """Return the MCAP file of a bag directory (from metadata.yaml, rosbag2's name, or the only one)."""
    directory = Path(directory)
    if not directory.is_dir():
        raise BagError(f"{directory} is not a bag directory")
    info = read_metadata_file(directory)
    if info is not None:
        for rel in info.get("relative_file_paths") or []:
            candidate = directory / Path(str(rel)).name
            if candidate.suffix == ".mcap" and candidate.is_file():
                return candidate
    candidate = directory / mcap_file_name(directory)
    if candidate.is_file():
        return candidate
    found = sorted(directory.glob("*.mcap"))
    if len(found) == 1:
        return found[0]
    if not found:
        raise BagError(f"no .mcap file in {directory}")
    raise BagError(f"several .mcap files in {directory} ({[p.name for p in found]}); expected one")


def _complete_summary(path: Path):
    """Return the summary of a complete MCAP file (footer, statistics, chunk indexes), else None."""
    try:
        with open(path, "rb") as f:
            summary = SeekingReader(f).get_summary()
    except Exception:  # any damage means: not complete
        return None
    if summary is None or summary.statistics is None:
        return None
    if summary.statistics.message_count and not summary.chunk_indexes:
        return None
    return summary


def _records(path: Path, stop: list[str]) -> Iterator[tuple[McapRecord, list[McapRecord] | None, int]]:
    """Yield (record, records inside it if a chunk, file offset after it) until the data ends or breaks.

    A chunk whose framing is intact but whose content fails its CRC or decompression is yielded with
    ``None`` as its records (skipped; later chunks are still read).
    """
    size = path.stat().st_size
    with open(path, "rb") as f:
        reader = StreamReader(f, emit_chunks=True, record_size_limit=size).records
        end = 0
        while True:
            try:
                record = next(reader)
            except StopIteration:
                stop.append("end of file")
                return
            except Exception as exc:  # a truncated or damaged tail ends the recoverable data
                kind = "end of file" if end == size else f"truncated or damaged record at offset {end}"
                detail = f"{type(exc).__name__}: {exc}" if str(exc) else type(exc).__name__
                stop.append(f"{kind} ({detail})")
                return
            inner: list[McapRecord] | None = []
            if isinstance(record, Chunk):
                try:
                    inner = breakup_chunk(record, validate_crc=True)
                except Exception:  # damaged content inside intact framing
                    inner = None
            end = f.tell()
            yield record, inner, end
            if isinstance(record, (DataEnd, Footer)):
                stop.append(f"{type(record).__name__} record at offset {end}")
                return


def recover_bag(
    directory: str | os.PathLike[str],
    *,
    compression: str = "zstd",
    chunk_size: int = DEFAULT_CHUNK_SIZE,
    keep_original: bool = False,
) -> RecoveryReport:
    """Make a crashed bag readable again and return what it holds (see the module docstring).

    ``keep_original`` keeps the damaged file as ``<name>.mcap.orig``. Raises :class:`BagError` if the
    directory holds no readable MCAP file (e.g. the header itself is missing).
    """
    directory = Path(directory)
    path = find_mcap_file(directory)
    report = RecoveryReport(directory=directory, mcap_path=path)

    summary = _complete_summary(path)
    if summary is not None:
        stats = summary.statistics
        topics = [
            topic_record_from_channel(
                ch, summary.schemas.get(ch.schema_id), stats.channel_message_counts.get(ch.id, 0)
            )
            for ch in summary.channels.values()
        ]
        start = stats.message_start_time if stats.message_count else None
        write_metadata_file(directory, bag_metadata(path.name, topics, start, stats.message_end_time))
        report.was_complete = True
        report.chunks = len(summary.chunk_indexes)
        report.message_counts = {t.name: t.message_count for t in topics}
        report.stop_reason = "complete file"
        return report

    compression_type = {
        "zstd": CompressionType.ZSTD,
        "lz4": CompressionType.LZ4,
        "none": CompressionType.NONE,
    }
    if compression not in compression_type:
        raise ValueError(f"compression must be one of {sorted(compression_type)}, not {compression!r}")
    tmp = path.with_name(path.name + ".recovering")
    tmp.unlink(missing_ok=True)
    out_file = open(tmp, "wb")
    out = Writer(
        out_file, chunk_size=chunk_size, compression=compression_type[compression], index_types=IndexType.ALL
    )
    schema_ids: dict[int, int] = {}
    schemas: dict[int, Schema] = {}
    channels: dict[int, tuple[int, Channel]] = {}
    counts: dict[int, int] = defaultdict(int)
    start_ns: int | None = None
    end_ns: int | None = None
    applied_end = 0
    started = False
    stop: list[str] = []

    def apply(rec: McapRecord) -> None:
        nonlocal start_ns, end_ns
        if isinstance(rec, Schema):
            if rec.id not in schema_ids:
                schema_ids[rec.id] = out.register_schema(rec.name, rec.encoding, rec.data)
                schemas[rec.id] = rec
        elif isinstance(rec, Channel):
            if rec.id not in channels:
                new_schema = schema_ids.get(rec.schema_id, 0)
                channels[rec.id] = (
                    out.register_channel(rec.topic, rec.message_encoding, new_schema, rec.metadata),
                    rec,
                )
        elif isinstance(rec, Message):
            if rec.channel_id in channels:
                out.add_message(
                    channels[rec.channel_id][0], rec.log_time, rec.data, rec.publish_time, rec.sequence
                )
                counts[rec.channel_id] += 1
                start_ns = rec.log_time if start_ns is None else min(start_ns, rec.log_time)
                end_ns = rec.log_time if end_ns is None else max(end_ns, rec.log_time)
        elif isinstance(rec, Metadata):
            if rec.name != "rosbag2":  # the stale rosbag2 copy is rewritten below
                out.add_metadata(rec.name, rec.metadata)
        elif isinstance(rec, Attachment):
            out.add_attachment(rec.create_time, rec.log_time, rec.name, rec.media_type, rec.data)

    try:
        for record, inner, end in _records(path, stop):
            if isinstance(record, Header):
                out.start(
                    profile=record.profile or MCAP_PROFILE,
                    library=f"{record.library}; recovered by {LIBRARY}",
                )
                started = True
            elif not started:
                raise BagError(f"{path} does not start with an MCAP header")
            elif isinstance(record, Chunk):
                if inner is None:
                    report.damaged_chunks += 1
                    continue
                for rec in inner:
                    apply(rec)
                report.chunks += 1
            else:
                apply(record)
            applied_end = end
        if not started:
            raise BagError(f"{path} is not an MCAP file or has lost its header ({stop[-1] if stop else ''})")
        topics = [
            topic_record_from_channel(channel, schemas.get(channel.schema_id), counts.get(old_id, 0))
            for old_id, (_, channel) in channels.items()
        ]
        report.bytes_discarded = path.stat().st_size - applied_end
        info = bag_metadata(path.name, topics, start_ns, end_ns)
        out.add_metadata("rosbag2", {"serialized_metadata": dump_metadata(info)})
        out.finish()
        out_file.flush()
        os.fsync(out_file.fileno())
        out_file.close()
        if keep_original:
            os.replace(path, path.with_name(path.name + ".orig"))
        os.replace(tmp, path)
        write_metadata_file(directory, info)
    except BaseException:
        out_file.close()
        tmp.unlink(missing_ok=True)
        raise
    report.message_counts = {t.name: t.message_count for t in topics}
    report.stop_reason = stop[-1] if stop else ""
    return report
