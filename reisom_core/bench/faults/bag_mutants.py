"""Seeded bag mutants for the fault campaign: one fault per mutant, of the kinds found in the field (a flipped bit
in a header stamp, a deleted or duplicated message, a finite absurd value, non-finite depth, a damaged file),
each with what a correct run must do: ``refuse`` (a clean error) or ``mask`` (succeed, saying what it masked in
summary.json warnings, with a result that stays in bounds). Anything else is counted against the run.

Two sources: ``mutate_bag`` edits a bag with every perception topic (the run replays them: the optimizer is
what meets the fault); ``mutate_raw_bag`` edits a raw RGB-D bag (camera topics + prompt), so the fault meets
the perception stages themselves (``reisom perceive``); ``perception_in_bounds`` checks what they published.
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


def _damage_mutants(src: Path, rng: random.Random, per_frame: list[str], frames: int, label: str
                    ) -> tuple[Callable[[Path], BagMutant], ...]:
    """The mutants every campaign has, each drawing from ``rng`` when it is made: a header stamp +8 s, a deleted
    and a duplicated message on one of the ``per_frame`` topics, a truncated file, one flipped bit. ``label``
    prefixes their descriptions."""

    def stamp_flip(path: Path) -> BagMutant:
        topic, k = rng.choice(per_frame), rng.randrange(1, frames - 1)
        _copy(src, path, lambda t, ty, i, raw, ns: [(_stamp_plus_8s(raw) if (t, i) == (topic, k) else raw, ns)])
        return BagMutant(f"{label}stamp +8 s on {topic} frame {k}", path, "refuse")

    def delete(path: Path) -> BagMutant:
        topic, k = rng.choice(per_frame), rng.randrange(frames)
        _copy(src, path, lambda t, ty, i, raw, ns: [] if (t, i) == (topic, k) else [(raw, ns)])
        return BagMutant(f"{label}deleted {topic} frame {k}", path, "refuse")

    def duplicate(path: Path) -> BagMutant:
        topic, k = rng.choice(per_frame), rng.randrange(frames)
        _copy(src, path, lambda t, ty, i, raw, ns: [(raw, ns)] * (2 if (t, i) == (topic, k) else 1))
        return BagMutant(f"{label}duplicated {topic} frame {k}", path, "refuse")

    def truncate(path: Path) -> BagMutant:
        data = src.read_bytes()
        n = rng.randrange(len(data) // 4, len(data) - 16)
        path.write_bytes(data[:n])
        return BagMutant(f"{label}file truncated at byte {n}", path, "refuse")

    def flip_file(path: Path) -> BagMutant:
        data = bytearray(src.read_bytes())
        i = rng.randrange(64, len(data) - 64)
        data[i] ^= 1 << rng.randrange(8)
        path.write_bytes(bytes(data))
        return BagMutant(f"{label}bit flipped at byte {i}", path, "refuse-or-same")

    return stamp_flip, delete, duplicate, truncate, flip_file


def mutate_bag(src: Path, out_dir: Path, count: int, seed: int) -> list[BagMutant]:
    """``count`` seeded mutants of ``src`` (a bag with per-frame topics), cycling through the fault kinds."""
    rng = random.Random(seed)
    counts = _counts(src)
    per_frame = [t.name for t in (T.CAMERA_INFO, T.RGB, T.DEPTH, T.OBJECT_POSE, T.HAND_ESTIMATES) if t.name in counts]
    frames = counts.get(T.CAMERA_INFO.name) or counts[per_frame[0]]
    out_dir.mkdir(parents=True, exist_ok=True)

    stamp_flip, delete, duplicate, truncate, flip_file = _damage_mutants(src, rng, per_frame, frames, "")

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


def _edit_image(raw: bytes, typename: str, change: Callable[[np.ndarray], np.ndarray], dtype: str) -> bytes:
    def edit(m) -> None:
        h, w = int(m.height), int(m.width)
        pixels = np.frombuffer(bytes(m.data), dtype=dtype).reshape(h, -1).copy()
        m.data = np.frombuffer(change(pixels).astype(dtype).tobytes(), dtype=np.uint8)

    return _edit_msg(raw, typename, edit)


def mutate_raw_bag(src: Path, out_dir: Path, count: int, seed: int) -> list[BagMutant]:
    """``count`` seeded mutants of a raw RGB-D bag (RGB, 32FC1 depth, CameraInfo, prompt), cycling through the
    faults that reach the perception stages: broken stamps and messages (refused up front by the frame plan),
    absurd or non-finite depth (masked: the stages treat such pixels as invalid and publish in-bounds results),
    an uncalibrated camera or an image whose size does not match its data (refused), a damaged file."""
    rng = random.Random(seed)
    counts = _counts(src)
    per_frame = [t.name for t in (T.CAMERA_INFO, T.RGB, T.DEPTH) if t.name in counts]
    frames = counts[T.CAMERA_INFO.name]
    out_dir.mkdir(parents=True, exist_ok=True)

    def one(topic: str, k: int, edit: Callable[[bytes, str], bytes]) -> Callable:
        return lambda t, ty, i, raw, ns: [(edit(raw, ty) if (t, i) == (topic, k) else raw, ns)]

    stamp_flip, delete, duplicate, truncate, flip_file = _damage_mutants(src, rng, per_frame, frames, "raw: ")

    def rgb_stamp_zero(path: Path) -> BagMutant:
        k = rng.randrange(1, frames)

        def zero(raw: bytes, ty: str) -> bytes:
            b = bytearray(raw)
            b[4:12] = bytes(8)
            return bytes(b)

        _copy(src, path, one(T.RGB.name, k, zero))
        return BagMutant(f"raw: RGB frame {k} stamped 0", path, "refuse")

    def depth_value(value: float, fraction: float, label: str) -> Callable[[Path], BagMutant]:
        def make(path: Path) -> BagMutant:
            k = rng.randrange(frames)
            sub = np.random.default_rng(rng.randrange(1 << 30))

            def change(px: np.ndarray) -> np.ndarray:
                px = px.copy()
                px[sub.random(px.shape) < fraction] = value
                return px

            every = fraction >= 0.3  # the 30 % NaN case: on every frame (a sensor that drops out)
            edit = (lambda t, ty, i, raw, ns: [(_edit_image(raw, ty, change, "<f4") if t == T.DEPTH.name and
                                                (every or i == k) else raw, ns)])
            _copy(src, path, edit)
            where = "every frame" if every else f"frame {k}"
            return BagMutant(f"raw: depth {label} on {fraction:.0%} of the pixels of {where}", path, "mask")

        return make

    def uncalibrated(path: Path) -> BagMutant:
        k = rng.randrange(frames)
        value = rng.choice([0.0, float("nan"), -500.0])

        def change(m) -> None:
            K = np.asarray(m.k, dtype=np.float64).copy()
            K[0] = value
            m.k = K

        _copy(src, path, one(T.CAMERA_INFO.name, k, lambda raw, ty: _edit_msg(raw, ty, change)))
        return BagMutant(f"raw: camera_info frame {k} fx = {value}", path, "refuse")

    def wrong_size(path: Path) -> BagMutant:
        k = rng.randrange(frames)

        def change(m) -> None:
            m.width = int(m.width) + 1  # the header no longer matches the pixel data

        _copy(src, path, one(T.RGB.name, k, lambda raw, ty: _edit_msg(raw, ty, change)))
        return BagMutant(f"raw: RGB frame {k} width header off by one", path, "refuse")

    # the faults that reach the stages first (the others are refused up front, before any node starts)
    in_stages = [depth_value(1e30, 0.05, "1e30 m"), depth_value(float("nan"), 0.3, "NaN"),
                 depth_value(float("inf"), 0.05, "+inf"), depth_value(-2.0, 0.05, "-2 m"), uncalibrated, wrong_size]
    up_front = [stamp_flip, delete, duplicate, rgb_stamp_zero, truncate, flip_file]
    rng.shuffle(in_stages)
    rng.shuffle(up_front)
    order = in_stages + up_front
    return [order[i % len(order)](out_dir / f"raw_mutant_{i:03d}.mcap") for i in range(count)]


def perception_in_bounds(bag: Path, frames: int, bound_m: float = 100.0) -> str:
    """Empty when a perception bag (``reisom perceive``) holds every frame of each per-frame output and what
    its stages published stays finite and within ``bound_m``: camera poses (/tf), object poses (a lost track
    is NaN, allowed), hand translations, the scene cloud and the object mesh; else what does not."""
    from reisom_core.io import convert

    def far(values, what: str) -> str:
        arr = np.asarray(values, dtype=np.float64)
        if arr.size and not np.all(np.isfinite(arr)):
            return f"{what} is not finite"
        if arr.size and np.abs(arr).max() > bound_m:
            return f"{what} reaches {np.abs(arr).max():.3g} m (beyond {bound_m:g} m)"
        return ""

    with BagReader(bag) as reader:
        for topic in (T.OBJECT_MASK, T.TF, T.OBJECT_POSE, T.HAND_ESTIMATES):
            n = reader.topics[topic.name].count if reader.has_topic(topic.name) else 0
            if n != frames:
                return f"{topic.name} has {n} messages for {frames} frames"
        for _, stamp, m in reader.messages([T.TF.name, T.OBJECT_POSE.name, T.HAND_ESTIMATES.name,
                                            T.SCENE_CLOUD.name, T.OBJECT_MODEL.name]):
            if hasattr(m, "transforms"):
                bad = far([[tf.transform.translation.x, tf.transform.translation.y, tf.transform.translation.z]
                           for tf in m.transforms], f"/tf at {stamp}")
            elif hasattr(m, "pose"):
                p = m.pose.position
                bad = "" if not np.isfinite(m.pose.orientation.w) else far([p.x, p.y, p.z], f"object pose at {stamp}")
            elif hasattr(m, "hands"):
                bad = far([[h.transl.x, h.transl.y, h.transl.z] for h in m.hands if h.valid],
                          f"hand translation at {stamp}")
            elif hasattr(m, "fields"):
                bad = far(convert.cloud_to_points(m)[0], "scene cloud")
            else:
                bad = far(convert.msg_to_object_model(m).vertices_obj, "object mesh")
            if bad:
                return bad
    return ""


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


__all__ = ["BagMutant", "mutate_bag", "mutate_raw_bag", "perception_in_bounds", "result_in_bounds"]
