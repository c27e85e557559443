"""The frames of an input bag, checked at the edge before anything runs: the camera frames' header stamps
(CameraInfo, else RGB) must increase strictly, and every other per-frame topic of the bag must carry exactly
those stamps. A flipped bit in one stamp, a deleted or duplicated message, or a frame stamped 0 is refused here
with an InputError naming the topic, the frame and the stamps, instead of stalling a stage or silently dropping
frames later. The resulting ``FramePlan`` is what the player announces and the optimizer checks completeness
against.

Stamps are read from the CDR bytes (the header opens each message) without decoding images.
"""

from __future__ import annotations

import struct
from dataclasses import dataclass, field
from pathlib import Path

from reisom_core import topics as T
from reisom_core.errors import InputError
from reisom_core.io.bag_reader import BagReader

# Per-frame topics whose messages open with a std_msgs/Header stamped with their image's stamp.
PER_FRAME_TOPICS = (T.CAMERA_INFO, T.RGB, T.DEPTH, T.OBJECT_MASK, T.OBJECT_POSE, T.HAND_ESTIMATES)


@dataclass
class FramePlan:
    """The sequence a bag holds: one stamp per frame (ns, strictly increasing) and the per-frame topics checked."""

    stamps_ns: list[int]
    reference: str
    topics: list[str] = field(default_factory=list)

    @property
    def frames(self) -> int:
        return len(self.stamps_ns)

    def index_of(self, stamp_ns: int) -> int | None:
        import bisect

        i = bisect.bisect_left(self.stamps_ns, stamp_ns)
        return i if i < len(self.stamps_ns) and self.stamps_ns[i] == stamp_ns else None

    def describe_frames(self, stamps_ns: list[int], limit: int = 8) -> str:
        """``frame 12 (1.400000000 s), ...`` for stamps of this plan (``?`` for stamps not in it)."""
        items = []
        for s in sorted(stamps_ns)[:limit]:
            i = self.index_of(s)
            items.append(f"{'?' if i is None else i} ({s / 1e9:.9f} s)")
        more = f" and {len(stamps_ns) - limit} more" if len(stamps_ns) > limit else ""
        return ", ".join(items) + more


def _cdr_stamp_ns(raw: bytes) -> int:
    """The header stamp opening a CDR message (after the 4-byte encapsulation header)."""
    if len(raw) < 12:
        raise ValueError("message shorter than a header")
    sec, nanosec = struct.unpack_from("<iI" if raw[1] == 1 else ">iI", raw, 4)
    if nanosec >= 1_000_000_000:
        raise ValueError(f"nanosec {nanosec} out of range")
    return sec * 1_000_000_000 + nanosec


def _stamps(reader: BagReader, topic: str) -> list[int]:
    stamps = []
    for i, raw in enumerate(reader.raw_messages([topic])):
        try:
            stamps.append(_cdr_stamp_ns(bytes(raw.data)))
        except ValueError as exc:
            raise InputError(f"bag {reader.path}: message {i} on {topic} has no valid header stamp ({exc})") from None
    return stamps


def frame_plan(path: str | Path) -> FramePlan:
    """Check the bag's per-frame stamps and return its frames (InputError naming topic/frame/stamp if not)."""
    with BagReader(path) as reader:
        present = [t.name for t in PER_FRAME_TOPICS if reader.has_topic(t.name) and reader.topics[t.name].count]
        reference = next((t for t in (T.CAMERA_INFO.name, T.RGB.name, T.HAND_ESTIMATES.name) if t in present), None)
        if reference is None:
            raise InputError(f"bag {reader.path} has no camera frames (no {T.CAMERA_INFO.name} or {T.RGB.name} "
                             "messages)")
        stamps = _stamps(reader, reference)
        for i in range(1, len(stamps)):
            if stamps[i] <= stamps[i - 1]:
                kind = "duplicate" if stamps[i] == stamps[i - 1] else "out-of-order"
                raise InputError(f"bag {reader.path}: {kind} stamp on {reference}: frame {i} is stamped "
                                 f"{stamps[i] / 1e9:.9f} s after frame {i - 1} at {stamps[i - 1] / 1e9:.9f} s "
                                 "(a corrupt or re-stamped bag: fix the stamps, or cut the bag at that frame)")
        plan = FramePlan(stamps, reference, present)
        ref_set = set(stamps)
        for topic in present:
            if topic == reference:
                continue
            got = _stamps(reader, topic)
            dup = len(got) - len(set(got))
            missing = sorted(ref_set - set(got))
            extra = sorted(set(got) - ref_set)
            if missing or extra or dup:
                parts = []
                if missing:
                    parts.append(f"no message for frame(s) {plan.describe_frames(missing)}")
                if extra:
                    parts.append(f"message(s) stamped {', '.join(f'{s / 1e9:.9f} s' for s in extra[:5])}, which "
                                 f"is no frame of {reference}")
                if dup:
                    parts.append(f"{dup} duplicate stamp(s)")
                raise InputError(f"bag {reader.path}: {topic} has {'; '.join(parts)} ({len(got)} messages for "
                                 f"{len(stamps)} frames): every frame needs one message on each per-frame topic "
                                 "(a deleted message or a corrupt stamp); repair the bag or cut it")
    return plan


__all__ = ["FramePlan", "PER_FRAME_TOPICS", "frame_plan"]
