"""Unfinished .mcap bags: what a recording that was killed (SIGKILL, a crash, power loss) left behind.

A streaming ``BagWriter`` (``atomic=False``: ``reisom record``) writes each chunk as it completes and the summary
only at the end, so a killed recorder leaves a file with every complete chunk but no summary, no footer and
usually the start of the chunk in progress. ``scan_bag`` reads such a file record by record from the start, stops
at the first record that is cut off or unreadable, and says what it holds (the same fields as ``bag_info``, plus
``finished``, ``readable_bytes`` and ``lost_bytes``); ``repair_bag`` writes the readable part as a finished bag
(atomically), which every reader then opens normally.
"""

from __future__ import annotations

import io
import mmap
import os
import struct
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Iterator

from mcap.data_stream import ReadDataStream
from mcap.opcode import Opcode
from mcap.records import Channel, Chunk, Message, Schema
from mcap.stream_reader import breakup_chunk
from mcap.writer import CompressionType
from mcap.writer import Writer as McapWriter

from reisom_core.errors import InputError
from reisom_core.io.atomic import temp_path_for
from reisom_core.io.bag_reader import MAGIC, TopicInfo, _normalize, _resolve_path

_RECORD_HEAD = 9  # opcode (1) + length (8)


@dataclass
class BagScan:
    """What a sequential read of a bag found; ``finished``: it has its data-end record, summary and footer."""

    path: Path
    size_bytes: int
    finished: bool = False
    closed: bool = False  # the file ends with the closing magic (written to the end: damage, not a cut)
    readable_bytes: int = len(MAGIC)  # end of the last complete, valid record
    stop_reason: str = ""  # why the scan stopped before the end (empty for a finished bag)
    chunks: int = 0
    library: str = ""
    profile: str = ""
    compression: set[str] = field(default_factory=set)
    schemas: dict[int, Schema] = field(default_factory=dict)
    channels: dict[int, Channel] = field(default_factory=dict)
    counts: dict[int, int] = field(default_factory=dict)
    first: dict[int, int] = field(default_factory=dict)
    last: dict[int, int] = field(default_factory=dict)

    @property
    def lost_bytes(self) -> int:
        return 0 if self.finished else self.size_bytes - self.readable_bytes

    @property
    def message_count(self) -> int:
        return sum(self.counts.values())

    def topics(self) -> dict[str, TopicInfo]:
        out: dict[str, TopicInfo] = {}
        for cid, channel in sorted(self.channels.items()):
            schema = self.schemas.get(channel.schema_id)
            msgtype = _normalize(schema.name) if schema is not None else ""
            have = out.get(channel.topic)
            count = self.counts.get(cid, 0) + (have.count if have else 0)
            firsts = [v for v in (self.first.get(cid), have.first_ns if have else None) if v is not None]
            lasts = [v for v in (self.last.get(cid), have.last_ns if have else None) if v is not None]
            out[channel.topic] = TopicInfo(channel.topic, msgtype, count, min(firsts) if firsts else None,
                                           max(lasts) if lasts else None,
                                           channel.metadata.get("offered_qos_profiles", ""))
        return dict(sorted(out.items()))


def _records(path: Path, scan: BagScan) -> Iterator[Schema | Channel | Message]:
    """Schemas, channels and messages of ``path`` in file order, up to the first cut-off or unreadable record;
    fills ``scan`` as it goes (its ``readable_bytes`` and ``stop_reason`` are final when the iterator ends)."""
    with open(path, "rb") as stream:
        if scan.size_bytes < len(MAGIC) or stream.read(len(MAGIC)) != MAGIC:
            raise InputError(f"not an mcap bag (bad magic): {path}")
        if scan.size_bytes == len(MAGIC):
            scan.stop_reason = "the file ends after its magic (nothing was written)"
            return
        with mmap.mmap(stream.fileno(), 0, access=mmap.ACCESS_READ) as data:
            scan.closed = scan.size_bytes >= 2 * len(MAGIC) and data[scan.size_bytes - len(MAGIC):] == MAGIC
            pos = len(MAGIC)
            while True:
                if pos + _RECORD_HEAD > scan.size_bytes:
                    scan.stop_reason = (f"the file ends inside a record header at byte {pos}" if pos < scan.size_bytes
                                        else "the file ends after a complete record (no summary, no footer)")
                    return
                opcode, length = struct.unpack_from("<BQ", data, pos)
                end = pos + _RECORD_HEAD + length
                if end > scan.size_bytes:
                    what = "chunk" if opcode == Opcode.CHUNK else f"record (opcode 0x{opcode:02x})"
                    scan.stop_reason = (f"the last {what} is cut off: it starts at byte {pos} and needs "
                                        f"{end - pos} bytes, {scan.size_bytes - pos} are there")
                    return
                body = ReadDataStream(io.BytesIO(data[pos + _RECORD_HEAD:end]))
                try:
                    if opcode == Opcode.HEADER:
                        from mcap.records import Header

                        header = Header.read(body)
                        scan.library, scan.profile = header.library, header.profile
                        items: list = []
                    elif opcode == Opcode.CHUNK:
                        chunk = Chunk.read(body)
                        items = [r for r in breakup_chunk(chunk, validate_crc=True)
                                 if isinstance(r, (Schema, Channel, Message))]
                        scan.compression.add(chunk.compression or "none")
                        scan.chunks += 1
                    elif opcode == Opcode.SCHEMA:
                        items = [Schema.read(body)]
                    elif opcode == Opcode.CHANNEL:
                        items = [Channel.read(body)]
                    elif opcode == Opcode.MESSAGE:
                        items = [Message.read(body, length)]
                    else:
                        items = []
                except Exception as exc:  # a damaged record (CRC, decompression, field lengths)
                    scan.stop_reason = f"unreadable record at byte {pos}: {type(exc).__name__}: {exc}"
                    return
                scan.readable_bytes = end
                for item in items:
                    yield item
                if opcode == Opcode.DATA_END:
                    closing = data[scan.size_bytes - len(MAGIC):] == MAGIC and scan.size_bytes >= end + len(MAGIC)
                    scan.finished = bool(closing)
                    scan.readable_bytes = scan.size_bytes if closing else end
                    if not closing:
                        scan.stop_reason = "the data section ends but the summary or footer is cut off"
                    return
                pos = end


def _collect(scan: BagScan, record: Schema | Channel | Message) -> None:
    if isinstance(record, Schema):
        scan.schemas[record.id] = record
    elif isinstance(record, Channel):
        scan.channels[record.id] = record
    else:
        cid, stamp = record.channel_id, int(record.log_time)
        scan.counts[cid] = scan.counts.get(cid, 0) + 1
        scan.first[cid] = min(scan.first.get(cid, stamp), stamp)
        scan.last[cid] = max(scan.last.get(cid, stamp), stamp)


def scan_bag(path: str | os.PathLike) -> BagScan:
    """Read ``path`` sequentially (no summary needed) and say what is readable; InputError if it is no mcap."""
    path = _resolve_path(Path(path))
    scan = BagScan(path=path, size_bytes=path.stat().st_size)
    for record in _records(path, scan):
        _collect(scan, record)
    return scan


def scan_info(scan: BagScan) -> dict[str, Any]:
    """``bag_info``'s dict for a scanned bag, plus ``finished``, ``readable_bytes``, ``lost_bytes``, ``stop_reason``."""
    from reisom_core.io.bag_info import _durability

    topics = scan.topics()
    firsts = [t.first_ns for t in topics.values() if t.first_ns is not None]
    lasts = [t.last_ns for t in topics.values() if t.last_ns is not None]
    start, end = (min(firsts), max(lasts)) if firsts else (None, None)
    return {
        "path": str(scan.path), "size_bytes": scan.size_bytes, "storage": "mcap", "library": scan.library,
        "profile": scan.profile, "compression": sorted(scan.compression),
        "message_count": scan.message_count, "start_ns": start, "end_ns": end,
        "duration_s": 0.0 if start is None else (end - start) / 1e9,
        "topics": [{"name": t.name, "type": t.msgtype, "count": t.count, "frequency_hz": t.frequency_hz,
                    "first_ns": t.first_ns, "last_ns": t.last_ns, "durability": _durability(t.qos)}
                   for t in topics.values()],
        "finished": scan.finished, "readable_bytes": scan.readable_bytes, "lost_bytes": scan.lost_bytes,
        "stop_reason": scan.stop_reason, "chunks": scan.chunks,
    }


_COMPRESSIONS = {"zstd": CompressionType.ZSTD, "lz4": CompressionType.LZ4, "none": CompressionType.NONE}


def repair_bag(path: str | os.PathLike, out: str | os.PathLike | None = None) -> BagScan:
    """Write the readable part of ``path`` as a finished bag at ``out`` (default: ``path`` itself, replaced only
    once the copy is complete), with its schemas, channels (metadata kept), messages and a full summary."""
    path = _resolve_path(Path(path))
    out = Path(out) if out is not None else path
    scan = BagScan(path=path, size_bytes=path.stat().st_size)
    tmp = temp_path_for(out)
    try:
        with open(tmp, "wb") as stream:
            writer: McapWriter | None = None
            schema_ids: dict[int, int] = {}
            channel_ids: dict[int, int] = {}
            for record in _records(path, scan):
                if writer is None:
                    compression = sorted(scan.compression - {"none"}) or ["none"]
                    writer = McapWriter(stream, compression=_COMPRESSIONS.get(compression[0], CompressionType.ZSTD),
                                        enable_crcs=True, enable_data_crcs=True)
                    writer.start(profile=scan.profile, library=scan.library)
                _collect(scan, record)
                if isinstance(record, Schema):
                    schema_ids[record.id] = writer.register_schema(record.name, record.encoding, record.data)
                elif isinstance(record, Channel):
                    channel_ids[record.id] = writer.register_channel(
                        record.topic, record.message_encoding, schema_ids.get(record.schema_id, 0),
                        dict(record.metadata))
                elif record.channel_id in channel_ids:
                    writer.add_message(channel_ids[record.channel_id], record.log_time, record.data,
                                       record.publish_time, record.sequence)
            if writer is None:
                writer = McapWriter(stream, enable_crcs=True, enable_data_crcs=True)
                writer.start(profile=scan.profile, library=scan.library)
            writer.finish()
            stream.flush()
            os.fsync(stream.fileno())
        os.chmod(tmp, 0o644)
        os.replace(tmp, out)
    finally:
        tmp.unlink(missing_ok=True)
    return scan


__all__ = ["BagScan", "repair_bag", "scan_bag", "scan_info"]
