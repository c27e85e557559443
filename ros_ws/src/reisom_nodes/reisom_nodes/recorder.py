"""The recorder node: subscribes raw to a list of topics (or every topic it discovers) and writes what it receives
into one .mcap through reisom_core.io.BagWriter (what ``ros2 bag record`` does).

``stream`` (the default): the file is written as the messages arrive, chunk by chunk, each complete chunk handed to
the operating system at once and the chunk in progress closed every ``flush_period_s``; SIGTERM and Ctrl-C finish
the file (summary, footer). A SIGKILL or a crash loses at most the last ``flush_period_s`` (the chunk in progress):
the file stays readable (``reisom info`` scans it, ``reisom info --repair`` finishes it).
``stream: false`` (the offline result bags, whose directory is moved into place at the end): every message is kept
in memory and written sorted by stamp, atomically, on shutdown, so the same run gives the same bytes."""

from __future__ import annotations

import signal
import struct
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path
import sys
from collections.abc import Callable
from typing import Any

from rclpy.qos import DurabilityPolicy, ReliabilityPolicy

from reisom_core.errors import InputError
from reisom_core.io import BagWriter, typestore
from reisom_core.io.typestore import has_type

from reisom_nodes.node_base import ReisomNode, qos_kind_of, run_node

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
    """Messages received so far, in arrival order (``keep``: all of them; otherwise the last one per topic)."""

    keep: bool = True
    messages: list[tuple[str, str, int, int, bytes]] = field(default_factory=list)  # topic, type, stamp, seq, raw
    last: dict[str, tuple[str, str, int, int, bytes]] = field(default_factory=dict)
    total: int = 0
    bytes: int = 0
    counts: dict[str, int] = field(default_factory=dict)
    lock: threading.Lock = field(default_factory=threading.Lock)

    def add(self, topic: str, typename: str, stamp_ns: int, raw: bytes) -> None:
        with self.lock:
            item = (topic, typename, stamp_ns, self.total, raw)
            if self.keep:
                self.messages.append(item)
            self.last[topic] = item
            self.total += 1
            self.bytes += len(raw)
            self.counts[topic] = self.counts.get(topic, 0) + 1


class RecorderNode(ReisomNode):
    """Records topics into ``output``; ``finish()`` (called on shutdown) completes the file."""

    def __init__(self, *, context=None, parameters=None, node_name: str = "reisom_recorder") -> None:
        super().__init__(node_name, context=context, parameters=parameters)
        self.output = self.declare("output", "", "the .mcap file to write (it must not exist when streaming)")
        self.stream = bool(self.declare("stream", True,
                                        "write the file as messages arrive (crash-safe: a kill loses at most the "
                                        "last flush_period_s); false: in memory, sorted by stamp, written "
                                        "atomically on shutdown (deterministic bytes)"))
        self.flush_period_s = float(self.declare("flush_period_s", 1.0,
                                                 "streaming: close the chunk in progress and hand it to the disk at "
                                                 "least this often (s)"))
        self.topic_specs = self.declare("topics", [], "topics to record as NAME or NAME:pkg/msg/Type (a reisom "
                                                      "topic needs no type); empty: every topic discovered")
        self.stamp_source = self.declare("stamp_source", "receive",
                                         "bag time of each message: 'receive' (arrival time, as ros2 bag) or "
                                         "'header' (the message's header stamp when it has one: deterministic)")
        self.compression = self.declare("compression", "zstd", "chunk compression: zstd, lz4 or none")
        self.discovery_period_s = float(self.declare("discovery_period_s", 0.5,
                                                     "how often to look for new topics when recording all"))
        self.max_messages = int(self.declare("max_messages", 0, "stop after this many messages (0: no limit)"))
        self.drain_timeout_s = float(self.declare(
            "drain_timeout_s", 2.0, "on stop (Ctrl-C, SIGTERM, max_messages), keep taking the messages already "
                                    "delivered to this process until none came for drain_idle_s, at most this "
                                    "long (s); 0: stop at once"))
        self.drain_idle_s = float(self.declare("drain_idle_s", 0.25,
                                               "on stop, the quiet time (s) that ends the drain"))
        if not self.output:
            raise InputError("recorder: parameter 'output' is empty (give the .mcap to write)")
        if self.stamp_source not in ("receive", "header"):
            raise InputError(f"recorder: stamp_source must be 'receive' or 'header', got {self.stamp_source!r}")
        self.recording = Recording(keep=not self.stream)
        self._subs: dict[str, Any] = {}
        self._types: dict[str, str] = {}
        self._kinds: dict[str, str] = {}  # topic -> QoS kind subscribed with (the channel's QoS metadata)
        self.written: Path | None = None
        self.written_counts: dict[str, int] = {}  # per topic, the messages the finished file holds
        self._bag: BagWriter | None = None
        self._bag_lock = threading.Lock()
        if self.topic_specs:
            for spec in self.topic_specs:
                name, _, typename = spec.partition(":")
                self.subscribe(name.strip(), typename.strip() or None)
        else:
            self._discover()
            self.create_timer(self.discovery_period_s, self.guarded(self._discover, "topic discovery"))
        if self.stream:
            self._bag = BagWriter(Path(self.output), compression=self.compression, atomic=False)
            self._bag.__enter__()
            self._last_flush = time.monotonic()
            self._unflushed = 0
            self.create_timer(max(0.05, self.flush_period_s / 2), self.guarded(self._flush_due, "recording flush"))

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
        self._kinds[topic] = qos_kind_of(topic)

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
            self._kinds[name] = kind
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
        raw = bytes(raw)
        if self._bag is not None:
            with self._bag_lock:
                if self.written is not None:
                    return  # finished: later messages are not part of the recording
                self._bag.set_qos(topic, self._kinds.get(topic, qos_kind_of(topic)))
                self._bag.add(topic, typename, raw, stamp)
                self._unflushed += 1
        self.recording.add(topic, typename, stamp, raw)
        if self.max_messages and self.recording.total >= self.max_messages:
            self.done.set()

    def _flush_due(self) -> None:
        if self._bag is None or self._unflushed == 0 or time.monotonic() - self._last_flush < self.flush_period_s:
            return
        with self._bag_lock:
            if self.written is None:
                self._bag.flush(fsync=True)
                self._unflushed = 0
                self._last_flush = time.monotonic()

    def settle(self, spin_once: Callable[[float], None]) -> None:
        """Drain: a reliable publisher counts a message as delivered once this process's middleware has it, which
        can be before this node's callback took it (a busy machine, the first message's type lookup); stopping
        right then would leave it out of the file. Take them until ``drain_idle_s`` passes without one (at most
        ``drain_timeout_s``)."""
        if self.drain_timeout_s <= 0 or self.written is not None:
            return
        t0 = time.monotonic()
        quiet_since, seen = t0, self.recording.total
        while time.monotonic() - t0 < self.drain_timeout_s and time.monotonic() - quiet_since < self.drain_idle_s:
            spin_once(min(0.05, self.drain_idle_s))
            if self.recording.total != seen:
                quiet_since, seen = time.monotonic(), self.recording.total
        if time.monotonic() - quiet_since < self.drain_idle_s:
            self.get_logger().warning(f"stopped while messages were still arriving (drained for "
                                      f"{self.drain_timeout_s:.1f} s): later ones are not in the recording")

    def destroy_node(self) -> None:
        if self._bag is not None and self.written is None:
            self.finish()  # a streamed recording is finished even when the node failed
        super().destroy_node()

    def counts(self) -> dict[str, int]:
        with self.recording.lock:
            return dict(self.recording.counts)

    def finish(self) -> Path | None:
        """Complete ``output``: streaming, write its summary; otherwise write the recording (sorted by stamp, then
        arrival) atomically. Idempotent."""
        if self.written is not None:
            return self.written
        if self._bag is not None:
            with self._bag_lock:
                bag, self.written = self._bag, Path(self.output)
                bag.__exit__(None, None, None)
                self.written_counts = self.counts()
            self.get_logger().info(f"recorded {self.recording.total} messages on {len(self.recording.counts)} "
                                   f"topics into {self.written}")
            return self.written
        with self.recording.lock:
            messages = sorted(self.recording.messages, key=lambda m: (m[2], m[3]))
        out = Path(self.output)
        out.parent.mkdir(parents=True, exist_ok=True)
        qos = {t: self._kinds.get(t, qos_kind_of(t)) for t in self._types}
        with BagWriter(out, compression=self.compression, qos=qos) as bag:
            for topic, typename, stamp, _, raw in messages:
                bag.add(topic, typename, raw, stamp)
        self.written = out
        self.written_counts = {}
        for topic, *_ in messages:
            self.written_counts[topic] = self.written_counts.get(topic, 0) + 1
        self.get_logger().info(f"recorded {len(messages)} messages on {len(self.recording.counts)} topics "
                               f"into {out}")
        return out


def run_recorder(factory: Callable[..., RecorderNode], args: list[str] | None = None, **kwargs: Any) -> int:
    """``run_node`` for a recorder, with SIGTERM (systemd, docker, a supervisor) and Ctrl-C (SIGINT) both ending
    the recording between callbacks, never inside one: the node stops at its next spin, takes what was already
    delivered (``settle``) and finishes its file. The exit code is then 0 after SIGTERM, 130 after Ctrl-C."""
    holder: list[RecorderNode] = []
    stopped_by: list[int] = []

    def on_stop_signal(signum: int, frame: Any) -> None:
        if not stopped_by:
            stopped_by.append(signum)
        if holder:
            holder[0].done.set()

    def make(**kw: Any) -> RecorderNode:
        node = factory(**kw)
        holder.append(node)
        if stopped_by:
            node.done.set()
        return node

    previous = {sig: signal.signal(sig, on_stop_signal) for sig in (signal.SIGTERM, signal.SIGINT)}
    try:
        code = run_node(make, args, **kwargs)
    finally:
        for sig, handler in previous.items():
            signal.signal(sig, handler)
    if stopped_by and holder and holder[0].written is not None:
        name = signal.Signals(stopped_by[0]).name
        print(f"reisom recorder: {name}: finished {holder[0].written} ({holder[0].recording.total} messages)",
              file=sys.stderr, flush=True)
    if stopped_by and stopped_by[0] == signal.SIGINT and code == 0:
        code = 130
    return code


def main(args: list[str] | None = None) -> None:
    """Console script (``ros2 run reisom_nodes recorder``)."""
    sys.exit(run_recorder(RecorderNode, args))


if __name__ == "__main__":
    main()
