"""``BagReader``: read a ROS 2 .mcap bag (CDR messages) into rosbags message objects, with clear errors.

A missing file, a file that is not an mcap, a truncated or corrupted file (bad magic, checksum mismatch,
unreadable record), an unknown message type or a missing required topic is an ``InputError`` naming the file
(and topic); it never surfaces as a deep library traceback.
"""

from __future__ import annotations

import os
import re
import struct
import zlib
from dataclasses import dataclass
from pathlib import Path
from typing import Any, BinaryIO, Iterable, Iterator, NamedTuple

import numpy as np
from mcap.reader import NonSeekingReader, SeekingReader
from mcap.records import Channel, Schema

from reisom_core.errors import InputError
from reisom_core.io.cdr import deserialize
from reisom_core.io.typestore import has_type

MAGIC = b"\x89MCAP0\r\n"
_FOOTER_RECORD = 1 + 8 + 8 + 8 + 4
_DATA_END_RECORD = 1 + 8 + 4
_OP_DATA_END = 0x0F
_OP_MESSAGE_INDEX = 0x07
_BLOCK = 16 * 1024 * 1024


@dataclass(frozen=True)
class TopicInfo:
    """One topic of a bag: its type, message count, first/last stamp (ns) and QoS metadata (rosbag2 YAML)."""

    name: str
    msgtype: str
    count: int
    first_ns: int | None
    last_ns: int | None
    qos: str = ""

    @property
    def frequency_hz(self) -> float | None:
        """Mean message rate over the topic's own time span (None with fewer than two messages)."""
        if self.count < 2 or self.first_ns is None or self.last_ns is None or self.last_ns <= self.first_ns:
            return None
        return (self.count - 1) / ((self.last_ns - self.first_ns) / 1e9)


class RawMessage(NamedTuple):
    topic: str
    msgtype: str
    stamp_ns: int
    data: bytes


def _normalize(name: str) -> str:
    parts = name.split("/")
    return f"{parts[0]}/msg/{parts[1]}" if len(parts) == 2 else name


def _resolve_path(path: Path) -> Path:
    """The .mcap file of ``path``: the file itself, or the single .mcap inside a rosbag2 directory."""
    if not path.exists():
        raise InputError(f"bag not found: {path}")
    if path.is_dir():
        files = sorted(path.glob("*.mcap"))
        if len(files) != 1:
            raise InputError(f"bag directory {path} holds {len(files)} .mcap files; expected exactly one")
        return files[0]
    return path


class BagReader:
    """Read an .mcap bag: ``topics``, ``message_count``, ``start_ns``/``end_ns``/``duration_ns``,
    ``messages(topics)`` -> (topic, stamp_ns, msg), ``raw_messages(topics)``, ``require_topics(names)``.

    ``verify`` checks the data-section and summary checksums when the file is opened (reads it once)."""

    def __init__(self, path: str | os.PathLike, verify: bool = True) -> None:
        self.path = _resolve_path(Path(path))
        self.size_bytes = self.path.stat().st_size
        self._stream: BinaryIO = open(self.path, "rb")
        self._store = None
        try:
            self._open(verify)
        except InputError:
            self._stream.close()
            raise
        except Exception as exc:  # any mcap/struct/zstd failure while reading the index = corrupt file
            self._stream.close()
            raise InputError(f"corrupt bag {self.path}: {type(exc).__name__}: {exc}") from exc

    # -- opening --------------------------------------------------------------------------------------------
    def _fail(self, why: str) -> InputError:
        return InputError(f"{why}: {self.path}")

    def _read_at(self, offset: int, length: int) -> bytes:
        self._stream.seek(offset)
        data = self._stream.read(length)
        if len(data) != length:
            raise self._fail(f"truncated bag (needs {offset + length} bytes, has {self.size_bytes})")
        return data

    def _open(self, verify: bool) -> None:
        if self.size_bytes < len(MAGIC) or self._read_at(0, len(MAGIC)) != MAGIC:
            raise self._fail("not an mcap bag (bad magic)")
        if self.size_bytes < 2 * len(MAGIC) + _FOOTER_RECORD or \
                self._read_at(self.size_bytes - len(MAGIC), len(MAGIC)) != MAGIC:
            raise self._fail("truncated or unfinished bag (no closing mcap magic)")
        footer_at = self.size_bytes - len(MAGIC) - _FOOTER_RECORD
        footer = self._read_at(footer_at, _FOOTER_RECORD)
        opcode, length, summary_start, _, summary_crc = struct.unpack("<BQQQI", footer)
        if opcode != 0x02 or length != 20 or summary_start > footer_at:
            raise self._fail("corrupt bag (bad footer record)")
        if summary_start and summary_crc:
            summary = self._read_at(summary_start, footer_at + _FOOTER_RECORD - 4 - summary_start)
            if zlib.crc32(summary) != summary_crc:
                raise self._fail("corrupt bag (summary checksum mismatch)")
        data_end_at = (summary_start or footer_at) - _DATA_END_RECORD
        if verify and data_end_at >= len(MAGIC):
            op, dlen, data_crc = struct.unpack("<BQI", self._read_at(data_end_at, _DATA_END_RECORD))
            if op != _OP_DATA_END or dlen != 4:
                raise self._fail("corrupt bag (no data-end record before the summary)")
            if data_crc and self._crc_range(0, data_end_at) != data_crc:
                raise self._fail("corrupt bag (data section checksum mismatch)")
        self._stream.seek(0)
        self._reader = SeekingReader(self._stream, validate_crcs=True)
        self.header = self._reader.get_header()
        self._summary = self._reader.get_summary()
        if self._summary is None:
            self._scan_without_summary()
        else:
            self._index_from_summary()

    def _crc_range(self, start: int, stop: int) -> int:
        crc = 0
        self._stream.seek(start)
        remaining = stop - start
        while remaining > 0:
            block = self._stream.read(min(_BLOCK, remaining))
            if not block:
                raise self._fail("truncated bag")
            crc = zlib.crc32(block, crc)
            remaining -= len(block)
        return crc

    def _index_from_summary(self) -> None:
        summary = self._summary
        assert summary is not None
        self._channels: dict[int, Channel] = dict(summary.channels)
        self._schemas: dict[int, Schema] = dict(summary.schemas)
        stats = summary.statistics
        counts = dict(stats.channel_message_counts) if stats is not None else {}
        first: dict[int, int] = {}
        last: dict[int, int] = {}
        self.compression = sorted({c.compression or "none" for c in summary.chunk_indexes})
        if not summary.chunk_indexes or any(not c.message_index_offsets for c in summary.chunk_indexes):
            # written without chunk or message indexes: count by reading the messages once
            for _, channel, message in self._reader.iter_messages(log_time_order=False):
                stamp = int(message.log_time)
                first[channel.id] = min(first.get(channel.id, stamp), stamp)
                last[channel.id] = max(last.get(channel.id, stamp), stamp)
                if stats is None:
                    counts[channel.id] = counts.get(channel.id, 0) + 1
            self._build_topics(counts, first, last)
            return
        for chunk in summary.chunk_indexes:
            for channel_id, offset in chunk.message_index_offsets.items():
                stamps = self._message_index_stamps(offset)
                if stamps.size:
                    first[channel_id] = min(first.get(channel_id, int(stamps.min())), int(stamps.min()))
                    last[channel_id] = max(last.get(channel_id, int(stamps.max())), int(stamps.max()))
                    if stats is None:
                        counts[channel_id] = counts.get(channel_id, 0) + int(stamps.size)
        self._build_topics(counts, first, last)

    def _message_index_stamps(self, offset: int) -> np.ndarray:
        op, length = struct.unpack("<BQ", self._read_at(offset, 9))
        if op != _OP_MESSAGE_INDEX or length < 6:
            raise self._fail("corrupt bag (bad message index)")
        payload = self._read_at(offset + 9, length)
        records_length = struct.unpack_from("<I", payload, 2)[0]
        if records_length % 16 or 6 + records_length > length:
            raise self._fail("corrupt bag (bad message index)")
        return np.frombuffer(payload, dtype="<u8", count=records_length // 8, offset=6)[0::2]

    def _scan_without_summary(self) -> None:
        self._stream.seek(0)
        self._channels, self._schemas = {}, {}
        counts: dict[int, int] = {}
        first: dict[int, int] = {}
        last: dict[int, int] = {}
        self.compression = []
        for schema, channel, message in NonSeekingReader(self._stream, validate_crcs=True).iter_messages(
                log_time_order=False):
            self._channels[channel.id] = channel
            if schema is not None:
                self._schemas[schema.id] = schema
            counts[channel.id] = counts.get(channel.id, 0) + 1
            first[channel.id] = min(first.get(channel.id, message.log_time), message.log_time)
            last[channel.id] = max(last.get(channel.id, message.log_time), message.log_time)
        self._build_topics(counts, first, last)

    def _build_topics(self, counts: dict[int, int], first: dict[int, int], last: dict[int, int]) -> None:
        topics: dict[str, TopicInfo] = {}
        self._channel_type: dict[int, str] = {}
        for channel_id, channel in sorted(self._channels.items()):
            schema = self._schemas.get(channel.schema_id)
            if channel.message_encoding != "cdr":
                raise self._fail(f"topic {channel.topic} uses message encoding {channel.message_encoding!r}, "
                                 "not cdr (ROS 2)")
            msgtype = _normalize(schema.name) if schema is not None else ""
            self._channel_type[channel_id] = msgtype
            if channel.topic in topics and topics[channel.topic].msgtype != msgtype:
                raise self._fail(f"topic {channel.topic} carries two types ({topics[channel.topic].msgtype}, "
                                 f"{msgtype})")
            have = topics.get(channel.topic)
            count = counts.get(channel_id, 0) + (have.count if have else 0)
            f = [v for v in (first.get(channel_id), have.first_ns if have else None) if v is not None]
            l_ = [v for v in (last.get(channel_id), have.last_ns if have else None) if v is not None]
            topics[channel.topic] = TopicInfo(channel.topic, msgtype, count, min(f) if f else None,
                                              max(l_) if l_ else None, channel.metadata.get("offered_qos_profiles", ""))
        self.topics: dict[str, TopicInfo] = dict(sorted(topics.items()))

    # -- summary --------------------------------------------------------------------------------------------
    @property
    def message_count(self) -> int:
        return sum(t.count for t in self.topics.values())

    @property
    def start_ns(self) -> int | None:
        firsts = [t.first_ns for t in self.topics.values() if t.first_ns is not None]
        return min(firsts) if firsts else None

    @property
    def end_ns(self) -> int | None:
        lasts = [t.last_ns for t in self.topics.values() if t.last_ns is not None]
        return max(lasts) if lasts else None

    @property
    def duration_ns(self) -> int:
        return 0 if self.start_ns is None or self.end_ns is None else self.end_ns - self.start_ns

    def has_topic(self, topic: str) -> bool:
        return topic in self.topics and self.topics[topic].count > 0

    def require_topics(self, topics: Iterable[str], why: str = "") -> None:
        """InputError naming the topics of ``topics`` with no message in the bag, and the topics it has."""
        missing = [t for t in topics if not self.has_topic(t)]
        if missing:
            present = ", ".join(f"{t.name} ({t.msgtype})" for t in self.topics.values() if t.count) or "none"
            raise InputError(f"bag {self.path} lacks required topic(s) {', '.join(missing)}"
                             f"{' (' + why + ')' if why else ''}; topics present: {present}")

    def msgtype(self, topic: str) -> str:
        if topic not in self.topics:
            raise InputError(f"bag {self.path} has no topic {topic}")
        return self.topics[topic].msgtype

    def metadata(self, name: str) -> dict[str, str] | None:
        """The key-value pairs of the mcap metadata record ``name`` (the last one of that name), or None."""
        found = None
        try:
            if self._summary is None:
                self._stream.seek(0)
                records = NonSeekingReader(self._stream, validate_crcs=True).iter_metadata()
            else:
                records = self._reader.iter_metadata()
            for record in records:
                if record.name == name:
                    found = dict(record.metadata)
        except Exception as exc:
            raise InputError(f"corrupt bag {self.path} (metadata): {type(exc).__name__}: {exc}") from exc
        return found

    # -- messages -------------------------------------------------------------------------------------------
    def raw_messages(self, topics: Iterable[str] | str | None = None) -> Iterator[RawMessage]:
        """(topic, msgtype, stamp_ns, CDR bytes) in stamp order, optionally only ``topics``."""
        wanted = [topics] if isinstance(topics, str) else (list(topics) if topics is not None else None)
        if wanted is not None:
            wanted = [t for t in wanted if t in self.topics]
            if not wanted:
                return
        try:
            if self._summary is None:
                self._stream.seek(0)
                source = NonSeekingReader(self._stream, validate_crcs=True).iter_messages(wanted, log_time_order=True)
            else:
                source = self._reader.iter_messages(topics=wanted, log_time_order=True)
            for _, channel, message in source:
                yield RawMessage(channel.topic, self._channel_type[channel.id], int(message.log_time),
                                 bytes(message.data))
        except InputError:
            raise
        except Exception as exc:  # mcap/zstd/lz4/CRC failures inside a chunk
            raise InputError(f"corrupt bag {self.path}: {type(exc).__name__}: {exc}") from exc

    def messages(self, topics: Iterable[str] | str | None = None) -> Iterator[tuple[str, int, Any]]:
        """(topic, stamp_ns, rosbags message) in stamp order, optionally only ``topics``."""
        for raw in self.raw_messages(topics):
            yield raw.topic, raw.stamp_ns, self.decode(raw)

    def decode(self, raw: RawMessage) -> Any:
        """The rosbags message of a RawMessage (types from the reisom store, else from the bag's schema)."""
        where = f"{raw.topic} in {self.path}"
        if has_type(raw.msgtype):
            return deserialize(raw.data, raw.msgtype, where)
        store = self._schema_store()
        if raw.msgtype not in store.fielddefs:
            raise InputError(f"unknown message type {raw.msgtype!r} on {where} (no usable schema in the bag)")
        try:
            return store.deserialize_cdr(raw.data, raw.msgtype)
        except Exception as exc:
            raise InputError(f"corrupt {raw.msgtype} message on {where}: {exc}") from exc

    def _schema_store(self) -> Any:
        """A type store extending the reisom one with the ros2msg schemas of types reisom does not know."""
        if self._store is None:
            from rosbags.typesys import Stores, get_types_from_msg, get_typestore

            from reisom_core.io.typestore import typestore

            store = get_typestore(Stores.ROS2_JAZZY)
            store.register({k: v for k, v in typestore().fielddefs.items() if k not in store.fielddefs})
            for schema in self._schemas.values():
                if schema.encoding != "ros2msg" or _normalize(schema.name) in store.fielddefs:
                    continue
                text = schema.data.decode("utf-8", errors="replace")
                blocks = re.split(r"^=+\s*\nMSG: (\S+)\s*\n", text, flags=re.MULTILINE)
                types: dict = {}
                try:
                    types.update(get_types_from_msg(blocks[0], _normalize(schema.name)))
                    for name, body in zip(blocks[1::2], blocks[2::2]):
                        if _normalize(name) not in store.fielddefs:
                            types.update(get_types_from_msg(body, _normalize(name)))
                    store.register(types)
                except Exception:  # an unparsable schema leaves the type unknown; decode() says so
                    continue
            self._store = store
        return self._store

    # -- context --------------------------------------------------------------------------------------------
    def close(self) -> None:
        self._stream.close()

    def __enter__(self) -> "BagReader":
        return self

    def __exit__(self, *exc: Any) -> None:
        self.close()
