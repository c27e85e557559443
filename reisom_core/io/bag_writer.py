"""``BagWriter``: one deterministic, chunk-compressed .mcap file of CDR messages with ros2msg schemas.

Two ways to write, one format:

* atomic (the default, for result files): the file is written under a temporary name and renamed on a clean exit
  of the ``with`` block; on an exception it is removed, so no partial bag ever appears under the final name.
* streaming (``atomic=False``, for recordings): the file is written in place, chunk by chunk, each chunk reaching
  the operating system as soon as it is complete (``flush()`` closes the chunk in progress); the summary is written
  on exit, also after an exception. A process killed meanwhile leaves a readable file without summary that loses
  at most the chunk in progress (``reisom_core.io.bag_recovery`` scans and repairs it).

The bytes depend only on the messages added and their order (no wall-clock time, fixed library identifier), so
the same input gives the same file.
"""

from __future__ import annotations

import contextlib
import os
from pathlib import Path
from typing import Any, BinaryIO

from mcap.writer import CompressionType, IndexType
from mcap.writer import Writer as McapWriter

from reisom_core.errors import InputError, ReisomError
from reisom_core.io.atomic import temp_path_for
from reisom_core.io.cdr import serialize, typename_of
from reisom_core.io.typestore import has_type, msg_definition, type_hash
from reisom_core import topics as _topics

COMPRESSIONS = {"zstd": CompressionType.ZSTD, "lz4": CompressionType.LZ4, "none": CompressionType.NONE}
LIBRARY = "reisom_core.io.BagWriter"
PROFILE = "ros2"

# rosbag2's offered_qos_profiles YAML for the QoS intents in reisom_core.topics.
_QOS_YAML = {
    "sensor": ("best_effort", "volatile", 5),
    "reliable": ("reliable", "volatile", 10),
    "latched": ("reliable", "transient_local", 1),
}


def qos_profile_yaml(qos: str) -> str:
    """rosbag2's ``offered_qos_profiles`` metadata for a reisom QoS kind ("sensor", "reliable", "latched")."""
    reliability, durability, depth = _QOS_YAML[qos]
    return ("- history: keep_last\n"
            f"  depth: {depth}\n"
            f"  reliability: {reliability}\n"
            f"  durability: {durability}\n"
            "  deadline:\n    sec: 0\n    nsec: 0\n"
            "  lifespan:\n    sec: 0\n    nsec: 0\n"
            "  liveliness: automatic\n"
            "  liveliness_lease_duration:\n    sec: 0\n    nsec: 0\n"
            "  avoid_ros_namespace_conventions: false\n")


def _qos_for(topic: str) -> str:
    try:
        return _topics.by_name(topic).qos
    except KeyError:
        return "reliable"


class _WholeWrites:
    """An unbuffered binary file whose ``write`` always writes everything (mcap's writer ignores short writes), so
    each record the writer emits is in the operating system's hands when ``write`` returns."""

    def __init__(self, path: Path) -> None:
        self._fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o644)
        self._pos = 0
        self.closed = False

    def write(self, data: bytes) -> int:
        view = memoryview(data)
        while view:
            n = os.write(self._fd, view)
            view = view[n:]
        self._pos += len(data)
        return len(data)

    def tell(self) -> int:
        return self._pos

    def flush(self) -> None:
        return None

    def fileno(self) -> int:
        return self._fd

    def close(self) -> None:
        if not self.closed:
            self.closed = True
            os.close(self._fd)


class BagWriter:
    """Context manager writing one .mcap file: ``with BagWriter(path) as bag: bag.add(topic, type, msg, stamp_ns)``.

    ``compression``: "zstd" (default), "lz4" or "none" (per chunk). ``qos``: topic -> QoS kind override for the
    channel metadata (defaults from reisom_core.topics, else "reliable"). ``atomic=False`` streams the file in
    place (see the module docstring; an existing file is never overwritten then)."""

    def __init__(self, path: str | os.PathLike, compression: str = "zstd", chunk_size: int = 4 * 1024 * 1024,
                 qos: dict[str, str] | None = None, atomic: bool = True) -> None:
        if compression not in COMPRESSIONS:
            raise ReisomError(f"bag compression must be one of {sorted(COMPRESSIONS)}, got {compression!r}")
        self.path = Path(path)
        self.compression = compression
        self.chunk_size = int(chunk_size)
        self._qos = dict(qos or {})
        self.atomic = bool(atomic)
        self._tmp: Path | None = None
        self._stream: BinaryIO | _WholeWrites | None = None
        self._writer: McapWriter | None = None
        self._schemas: dict[str, int] = {}
        self._channels: dict[str, tuple[int, str]] = {}
        self._sequence: dict[int, int] = {}
        self.message_count = 0

    def __enter__(self) -> "BagWriter":
        if self._writer is not None:
            raise ReisomError(f"BagWriter for {self.path} is already open")
        if self.path.is_dir():
            raise InputError(f"cannot write bag {self.path}: it is a directory")
        if self.atomic:
            self._tmp = temp_path_for(self.path)
            self._stream = open(self._tmp, "wb")
        else:
            self.path.parent.mkdir(parents=True, exist_ok=True)
            try:
                self._stream = _WholeWrites(self.path)
            except FileExistsError:
                raise InputError(f"cannot record into {self.path}: the file exists (a recording never overwrites "
                                 "one; remove it or choose another name)") from None
            except OSError as exc:
                raise InputError(f"cannot write bag {self.path}: {exc.strerror or exc}") from None
            self._tmp = self.path
        self._writer = McapWriter(self._stream, chunk_size=self.chunk_size,
                                  compression=COMPRESSIONS[self.compression], index_types=IndexType.ALL,
                                  repeat_channels=True, repeat_schemas=True, use_chunking=True,
                                  use_statistics=True, use_summary_offsets=True, enable_crcs=True,
                                  enable_data_crcs=True)
        self._writer.start(profile=PROFILE, library=LIBRARY)
        return self

    def __exit__(self, exc_type: Any, exc: Any, tb: Any) -> None:
        writer, stream, tmp = self._writer, self._stream, self._tmp
        self._writer = self._stream = self._tmp = None
        if writer is None or stream is None or tmp is None:
            return
        if not self.atomic:  # a recording: keep what was written, finish it with its summary
            try:
                writer.finish()
                os.fsync(stream.fileno())
            finally:
                stream.close()
            return
        renamed = False
        try:
            if exc_type is None:
                writer.finish()
                stream.flush()
                os.fsync(stream.fileno())
            stream.close()
            if exc_type is None:
                os.chmod(tmp, 0o644)
                os.replace(tmp, self.path)
                renamed = True
        finally:
            if not stream.closed:
                stream.close()
            if not renamed:
                with contextlib.suppress(FileNotFoundError):
                    tmp.unlink()

    def set_qos(self, topic: str, qos: str) -> None:
        """The QoS kind of ``topic``'s channel metadata (takes effect with the topic's first message)."""
        self._qos.setdefault(topic, qos)

    def flush(self, fsync: bool = False) -> None:
        """Close the chunk in progress and hand everything written so far to the operating system (``fsync``: to
        the disk as well). A streaming writer killed after this loses nothing added before it."""
        if self._writer is None or self._stream is None:
            raise ReisomError(f"BagWriter for {self.path} is not open (use it as a context manager)")
        self._writer.flush()
        if fsync:
            os.fsync(self._stream.fileno())

    def _channel(self, topic: str, msgtype: str) -> int:
        assert self._writer is not None
        if topic in self._channels:
            channel_id, have = self._channels[topic]
            if have != msgtype:
                raise InputError(f"topic {topic} already carries {have} in {self.path}; cannot add {msgtype}")
            return channel_id
        if not has_type(msgtype):
            raise InputError(f"cannot write {topic} to {self.path}: unknown message type {msgtype!r}")
        if msgtype not in self._schemas:
            self._schemas[msgtype] = self._writer.register_schema(
                name=msgtype, encoding="ros2msg", data=msg_definition(msgtype).encode("utf-8"))
        qos = self._qos.get(topic, _qos_for(topic))
        channel_id = self._writer.register_channel(
            topic=topic, message_encoding="cdr", schema_id=self._schemas[msgtype],
            metadata={"offered_qos_profiles": qos_profile_yaml(qos), "topic_type_hash": type_hash(msgtype)})
        self._channels[topic] = (channel_id, msgtype)
        self._sequence[channel_id] = 0
        return channel_id

    def add_metadata(self, name: str, data: dict[str, str]) -> None:
        """A named mcap metadata record of string key-value pairs (e.g. how the bag was imported)."""
        if self._writer is None:
            raise ReisomError(f"BagWriter for {self.path} is not open (use it as a context manager)")
        self._writer.add_metadata(name, {str(k): str(v) for k, v in data.items()})

    def add(self, topic: str, msgtype: str | None, msg_or_raw: Any, stamp_ns: int) -> None:
        """Add one message: a rosbags message object (serialized here) or raw CDR bytes of ``msgtype``.

        ``stamp_ns`` (>= 0) is the message's log and publish time; readers return messages in stamp order."""
        if self._writer is None:
            raise ReisomError(f"BagWriter for {self.path} is not open (use it as a context manager)")
        if isinstance(msg_or_raw, (bytes, bytearray, memoryview)):
            if msgtype is None:
                raise InputError(f"raw bytes for {topic} need a message type")
            raw = bytes(msg_or_raw)
            if len(raw) < 4 or raw[:2] not in (b"\x00\x00", b"\x00\x01"):
                raise InputError(f"raw message for {topic} is not CDR (bad encapsulation header)")
        else:
            msgtype = msgtype or typename_of(msg_or_raw)
            if typename_of(msg_or_raw) != msgtype:
                raise InputError(f"message for {topic} is a {typename_of(msg_or_raw)}, not {msgtype}")
            raw = serialize(msg_or_raw, msgtype)
        stamp_ns = int(stamp_ns)
        if stamp_ns < 0:
            raise InputError(f"negative stamp {stamp_ns} ns for {topic}")
        channel_id = self._channel(topic, msgtype)
        self._writer.add_message(channel_id=channel_id, log_time=stamp_ns, data=raw, publish_time=stamp_ns,
                                 sequence=self._sequence[channel_id])
        self._sequence[channel_id] += 1
        self.message_count += 1
