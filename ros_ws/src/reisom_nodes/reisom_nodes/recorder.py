"""The recorder node: subscribes raw to a list of topics (or every topic it discovers) and writes what it received
into one .mcap through reisom_core.io.BagWriter, atomically, when it shuts down (what ``ros2 bag record`` does)."""

from __future__ import annotations

import struct
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from rclpy.qos import DurabilityPolicy, ReliabilityPolicy

from reisom_core.errors import InputError
from reisom_core.io import BagWriter, typestore
from reisom_core.io.typestore import has_type

from reisom_nodes.node_base import ReisomNode, main_for, qos_kind_of

_HEADER_TYPES = ("std_msgs/msg/Header", "builtin_interfaces/msg/Time")


def _first_field(typename: str) -> tuple | None:
    store = typestore()
    if typename not in store.fielddefs:
        return None
    fields = store.fielddefs[typename][1]
    return fields[0][1] if fields else None


def _starts_with_stamp(typename: str) -> bool:
    if typename in _HEADER_TYPES:
        return True
    first = _first_field(typename)
    return first is not None and first[0].name == "NAME" and first[1] in _HEADER_TYPES


def stamp_offset(typename: str) -> int | None:
    """Byte offset of the header stamp in a CDR message of ``typename`` (None when it has none up front):
    4 for a type opening with a Header/Time, 8 for a sequence of such types (TFMessage, MarkerArray)."""
    if _starts_with_stamp(typename):
        return 4
    first = _first_field(typename)
    if first is not None and first[0].name == "SEQUENCE":
        (kind, inner), _ = first[1]
        if kind.name == "NAME" and _starts_with_stamp(inner):
            return 8
    return None


def header_stamp_ns(raw: bytes, typename: str) -> int | None:
    """The header stamp (ns) of a CDR message, read without decoding it; None when the type has none."""
    offset = stamp_offset(typename)
    if offset is None or len(raw) < offset + 8:
        return None
    if offset == 8 and struct.unpack_from("<I", raw, 4)[0] == 0:
        return None  # empty sequence
    sec, nanosec = struct.unpack_from("<iI", raw, offset)
    return sec * 1_000_000_000 + nanosec if sec >= 0 else None


@dataclass
class Recording:
    """Messages received so far, in arrival order."""

    messages: list[tuple[str, str, int, int, bytes]] = field(default_factory=list)  # topic, type, stamp, seq, raw
    bytes: int = 0
    counts: dict[str, int] = field(default_factory=dict)
    lock: threading.Lock = field(default_factory=threading.Lock)

    def add(self, topic: str, typename: str, stamp_ns: int, raw: bytes) -> None:
        with self.lock:
            self.messages.append((topic, typename, stamp_ns, len(self.messages), raw))
            self.bytes += len(raw)
            self.counts[topic] = self.counts.get(topic, 0) + 1


class RecorderNode(ReisomNode):
    """Records topics; ``finish()`` (called on shutdown) writes ``output`` atomically."""

    def __init__(self, *, context=None, parameters=None, node_name: str = "reisom_recorder") -> None:
        super().__init__(node_name, context=context, parameters=parameters)
        self.output = self.declare("output", "", "the .mcap file to write on shutdown")
        self.topic_specs = self.declare("topics", [], "topics to record as NAME or NAME:pkg/msg/Type (a reisom "
                                                      "topic needs no type); empty: every topic discovered")
        self.stamp_source = self.declare("stamp_source", "receive",
                                         "bag time of each message: 'receive' (arrival time, as ros2 bag) or "
                                         "'header' (the message's header stamp when it has one: deterministic)")
        self.compression = self.declare("compression", "zstd", "chunk compression: zstd, lz4 or none")
        self.discovery_period_s = float(self.declare("discovery_period_s", 0.5,
                                                     "how often to look for new topics when recording all"))
        self.max_messages = int(self.declare("max_messages", 0, "stop after this many messages (0: no limit)"))
        if not self.output:
            raise InputError("recorder: parameter 'output' is empty (give the .mcap to write)")
        if self.stamp_source not in ("receive", "header"):
            raise InputError(f"recorder: stamp_source must be 'receive' or 'header', got {self.stamp_source!r}")
        self.recording = Recording()
        self._subs: dict[str, Any] = {}
        self._types: dict[str, str] = {}
        self.written: Path | None = None
        if self.topic_specs:
            for spec in self.topic_specs:
                name, _, typename = spec.partition(":")
                self.subscribe(name.strip(), typename.strip() or None)
        else:
            self._discover()
            self.create_timer(self.discovery_period_s, self.guarded(self._discover, "topic discovery"))

    def subscribe(self, topic: str, typename: str | None = None) -> None:
        if topic in self._subs:
            return
        if typename is None:
            from reisom_core import topics as T

            try:
                typename = T.by_name(topic).msgtype
            except KeyError:
                raise InputError(f"recorder: topic {topic} is not a reisom topic; give it as {topic}:pkg/msg/Type")
        if not has_type(typename):
            raise InputError(f"recorder: cannot record {topic}: unknown message type {typename}")
        self._types[topic] = typename

        def on_raw(raw: bytes, topic=topic, typename=typename) -> None:
            self._on_message(topic, typename, raw)

        self._subs[topic] = self.raw_subscription(topic, on_raw, typename, kind=qos_kind_of(topic))

    def _discover(self) -> None:
        for name, types in self.get_topic_names_and_types():
            if name in self._subs or name in ("/rosout", "/parameter_events") or not types:
                continue
            typename = types[0]
            if not has_type(typename):
                self.get_logger().warning(f"not recording {name}: unknown type {typename}")
                self._subs[name] = None
                continue
            kind = qos_kind_of(name, default=self._offered_kind(name))
            self._types[name] = typename
            self._subs[name] = self.raw_subscription(
                name, lambda raw, n=name, t=typename: self._on_message(n, t, raw), typename, kind=kind)

    def _offered_kind(self, topic: str) -> str:
        """The QoS kind that matches every publisher of ``topic`` (as ros2 bag adapts to offered QoS)."""
        infos = self.get_publishers_info_by_topic(topic)
        if any(i.qos_profile.reliability == ReliabilityPolicy.BEST_EFFORT for i in infos):
            return "sensor"
        if infos and all(i.qos_profile.durability == DurabilityPolicy.TRANSIENT_LOCAL for i in infos):
            return "latched"
        return "reliable"

    def _on_message(self, topic: str, typename: str, raw: bytes) -> None:
        stamp = None
        if self.stamp_source == "header":
            stamp = header_stamp_ns(raw, typename)
        if stamp is None:
            stamp = self.get_clock().now().nanoseconds
        self.recording.add(topic, typename, stamp, bytes(raw))
        if self.max_messages and len(self.recording.messages) >= self.max_messages:
            self.done.set()

    def counts(self) -> dict[str, int]:
        with self.recording.lock:
            return dict(self.recording.counts)

    def finish(self) -> Path | None:
        """Write the recording (sorted by stamp, then arrival) to ``output`` atomically; idempotent."""
        if self.written is not None:
            return self.written
        with self.recording.lock:
            messages = sorted(self.recording.messages, key=lambda m: (m[2], m[3]))
        out = Path(self.output)
        out.parent.mkdir(parents=True, exist_ok=True)
        qos = {t: qos_kind_of(t) for t in self._types}
        with BagWriter(out, compression=self.compression, qos=qos) as bag:
            for topic, typename, stamp, _, raw in messages:
                bag.add(topic, typename, raw, stamp)
        self.written = out
        self.get_logger().info(f"recorded {len(messages)} messages on {len(self.recording.counts)} topics "
                               f"into {out}")
        return out


main = main_for(RecorderNode)

if __name__ == "__main__":
    main()
