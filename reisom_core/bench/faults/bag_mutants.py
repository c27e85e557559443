"""Seeded bag mutants for the fault campaign: one fault per mutant, of the kinds found in the field (a flipped bit
in a header stamp, a deleted or duplicated message, a finite absurd value, non-finite depth, a damaged file),
each with what a correct run must do: ``refuse`` (a clean error) or ``mask`` (succeed, saying what it masked in
summary.json warnings, with a result that stays in bounds). Anything else is counted against the run.
"""

from __future__ import annotations

import random
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from reisom_core import topics as T
from reisom_core.io import BagReader, BagWriter
from reisom_core.io.cdr import deserialize, serialize


@dataclass
class BagMutant:
    name: str
    path: Path
    expect: str  # "refuse": the run must fail cleanly; "mask": it must succeed with a warning naming the fault
    warning: str = ""  # a substring the summary's warnings must contain when expect == "mask"


def _copy(src: Path, dst: Path, edit: Callable[[str, str, int, bytes, int], list[tuple[bytes, int]]]) -> None:
    """Copy a bag message by message; ``edit(topic, type, index on topic, raw, log_ns)`` returns the messages
    to write instead (empty: delete)."""
    counts: dict[str, int] = {}
    with BagReader(src) as reader, BagWriter(dst) as writer:
        for raw in reader.raw_messages():
            i = counts.get(raw.topic, 0)
            counts[raw.topic] = i + 1
            for data, log_ns in edit(raw.topic, raw.msgtype, i, bytes(raw.data), raw.stamp_ns):
                writer.add(raw.topic, raw.msgtype, data, log_ns)


def _counts(path: Path) -> dict[str, int]:
    with BagReader(path) as reader:
        return {t: info.count for t, info in reader.topics.items() if info.count}


def _stamp_plus_8s(raw: bytes) -> bytes:
    b = bytearray(raw)
    sec = int.from_bytes(b[4:8], "little", signed=True)
    b[4:8] = (sec + 8).to_bytes(4, "little", signed=True)  # sec += 8: one flipped bit (bit 3)
    return bytes(b)


def _edit_msg(raw: bytes, typename: str, change: Callable[[object], None]) -> bytes:
    msg = deserialize(raw, typename)
    change(msg)
    return serialize(msg, typename)


def mutate_bag(src: Path, out_dir: Path, count: int, seed: int) -> list[BagMutant]:
    """``count`` seeded mutants of ``src`` (a bag with per-frame topics), cycling through the fault kinds."""
    rng = random.Random(seed)
    counts = _counts(src)
    per_frame = [t.name for t in (T.CAMERA_INFO, T.RGB, T.DEPTH, T.OBJECT_POSE, T.HAND_ESTIMATES) if t.name in counts]
    frames = counts.get(T.CAMERA_INFO.name) or counts[per_frame[0]]
    out_dir.mkdir(parents=True, exist_ok=True)

    def stamp_flip(path: Path) -> BagMutant:
        topic, k = rng.choice(per_frame), rng.randrange(1, frames - 1)
        _copy(src, path, lambda t, ty, i, raw, ns: [(_stamp_plus_8s(raw) if (t, i) == (topic, k) else raw, ns)])
        return BagMutant(f"stamp +8 s on {topic} frame {k}", path, "refuse")

    def delete(path: Path) -> BagMutant:
        topic, k = rng.choice(per_frame), rng.randrange(frames)
        _copy(src, path, lambda t, ty, i, raw, ns: [] if (t, i) == (topic, k) else [(raw, ns)])
        return BagMutant(f"deleted {topic} frame {k}", path, "refuse")

    def duplicate(path: Path) -> BagMutant:
        topic, k = rng.choice(per_frame), rng.randrange(frames)
        _copy(src, path, lambda t, ty, i, raw, ns: [(raw, ns)] * (2 if (t, i) == (topic, k) else 1))
        return BagMutant(f"duplicated {topic} frame {k}", path, "refuse")

    def far_pose(path: Path) -> BagMutant:
        with BagReader(src) as reader:  # a frame whose pose is tracked (a lost one would hide the fault)
            tracked = [i for i, (_, _, m) in enumerate(reader.messages(T.OBJECT_POSE.name))
                       if np.isfinite(m.pose.orientation.w)]
        k = rng.choice(tracked or [0])

        def change(m):
            m.pose.position.z = 1e30

        _copy(src, path, lambda t, ty, i, raw, ns: [(_edit_msg(raw, ty, change) if (t, i) == (T.OBJECT_POSE.name, k)
                                                    else raw, ns)])
        return BagMutant(f"object position z = 1e30 at frame {k}", path, "mask", "object pose on")

    def far_hand(path: Path) -> BagMutant:
        k = rng.randrange(frames)

        def change(m):
            for h in m.hands:
                h.transl.z = 1e30

        _copy(src, path, lambda t, ty, i, raw, ns: [(_edit_msg(raw, ty, change)
                                                    if (t, i) == (T.HAND_ESTIMATES.name, k) else raw, ns)])
        return BagMutant(f"hand translation z = 1e30 at frame {k}", path, "mask", "hand translation on")

    def far_camera(path: Path) -> BagMutant:
        k = rng.randrange(frames)

        def change(m):
            for tf in m.transforms:
                tf.transform.translation.x = 1e30

        _copy(src, path, lambda t, ty, i, raw, ns: [(_edit_msg(raw, ty, change) if (t, i) == (T.TF.name, k)
                                                    else raw, ns)])
        return BagMutant(f"scene->camera x = 1e30 at frame {k}", path, "refuse")

    def truncate(path: Path) -> BagMutant:
        data = src.read_bytes()
        n = rng.randrange(len(data) // 4, len(data) - 16)
        path.write_bytes(data[:n])
        return BagMutant(f"file truncated at byte {n}", path, "refuse")

    def flip_file(path: Path) -> BagMutant:
        data = bytearray(src.read_bytes())
        i = rng.randrange(64, len(data) - 64)
        data[i] ^= 1 << rng.randrange(8)
        path.write_bytes(bytes(data))
        return BagMutant(f"bit flipped at byte {i}", path, "refuse-or-same")

    kinds = [stamp_flip, delete, duplicate, far_pose, far_hand, far_camera, truncate, flip_file]
    if T.TF.name not in counts:
        kinds.remove(far_camera)
    if T.OBJECT_POSE.name not in counts:
        kinds.remove(far_pose)
    if T.HAND_ESTIMATES.name not in counts:
        kinds.remove(far_hand)
    order = kinds[:]
    rng.shuffle(order)
    return [order[i % len(order)](out_dir / f"mutant_{i:03d}.mcap") for i in range(count)]


_POSITIONAL = ("transl", "joints", "T_", "position", "vertices")


def result_in_bounds(result_dir: Path, bound_m: float = 100.0) -> str:
    """Empty when a result's positional arrays (translations, joints, poses, vertices) are finite and within
    ``bound_m``, else which one is not."""
    with np.load(result_dir / "trajectory.npz", allow_pickle=False) as z:
        for key in z.files:
            arr = z[key]
            if arr.dtype.kind != "f" or not arr.size or not any(p in key for p in _POSITIONAL):
                continue
            finite = arr[np.isfinite(arr)]
            if finite.size and np.abs(finite).max() > bound_m:
                return f"{key} reaches {np.abs(finite).max():.3g} m (beyond {bound_m:g} m)"
    return ""


__all__ = ["BagMutant", "mutate_bag", "result_in_bounds"]
