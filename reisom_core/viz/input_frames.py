"""The input camera's frames for the result's stamps and a scene cloud, read from a bag (the input .mcap or
DIR/result.mcap): RGB, optional depth, and the scene reconstructor's cloud if the bag carries one."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from reisom_core.errors import InputError
from reisom_core.topics import DEPTH, RGB, SCENE_CLOUD
from reisom_core.geometry import camera
from reisom_core.io import BagReader
from reisom_core.io.convert.cloud import cloud_to_points
from reisom_core.io.convert.image import msg_to_depth, msg_to_rgb
from reisom_core.io.convert.stamps import header_stamp_ns


@dataclass
class InputFrames:
    """Per result frame: RGB (H, W, 3 uint8) and depth (H, W float32 m), None where the bag has none."""

    rgb: list[np.ndarray | None]
    depth: list[np.ndarray | None]
    scene_points: np.ndarray | None = None  # (N, 3) in the scene frame
    scene_colors: np.ndarray | None = None  # (N, 3) 0..1

    @property
    def num_rgb(self) -> int:
        return sum(f is not None for f in self.rgb)


def _match(stamps_s: np.ndarray, t: float, tolerance_s: float) -> int | None:
    i = int(np.argmin(np.abs(stamps_s - t)))
    return i if abs(stamps_s[i] - t) <= tolerance_s else None


def read_input_frames(bag_path: str | Path, stamps_s: np.ndarray, with_depth: bool = True,
                      tolerance_s: float | None = None, depth_frames: set[int] | None = None) -> InputFrames:
    """Images whose header stamps are nearest to each result stamp (within ``tolerance_s``, default half the
    median frame interval); a bag without the RGB topic is an InputError. ``depth_frames`` keeps depth only for
    those result frames (memory: a long 640x480 sequence holds ~1 MB of depth per frame)."""
    stamps_s = np.asarray(stamps_s, dtype=np.float64)
    if tolerance_s is None:
        tolerance_s = 0.5 * float(np.median(np.diff(stamps_s))) if len(stamps_s) > 1 else 0.05
    frames = InputFrames([None] * len(stamps_s), [None] * len(stamps_s))
    with BagReader(bag_path) as bag:
        if not bag.has_topic(RGB.name):
            raise InputError(f"bag {bag_path} has no RGB topic {RGB.name}")
        topics = [RGB.name] + ([DEPTH.name] if with_depth and bag.has_topic(DEPTH.name) else [])
        if bag.has_topic(SCENE_CLOUD.name):
            topics.append(SCENE_CLOUD.name)
        for topic, _, msg in bag.messages(topics):
            if topic == SCENE_CLOUD.name:
                frames.scene_points, frames.scene_colors = cloud_to_points(msg, topic)
                continue
            i = _match(stamps_s, header_stamp_ns(msg) * 1e-9, tolerance_s)
            if i is None:
                continue
            if topic == RGB.name:
                frames.rgb[i] = msg_to_rgb(msg, topic)
            elif depth_frames is None or i in depth_frames:
                frames.depth[i] = msg_to_depth(msg, topic)
    return frames


def bag_has_rgb(bag_path: str | Path) -> bool:
    with BagReader(bag_path) as bag:
        return bag.has_topic(RGB.name)


def depth_cloud_world(frames: InputFrames, T_world_cam: np.ndarray, intrinsics, indices: list[int],
                      stride: int = 3, max_depth_m: float = 3.0) -> tuple[np.ndarray, np.ndarray] | None:
    """A coloured world cloud back-projected from the depth images of ``indices`` (None without depth)."""
    pts, cols = [], []
    for t in indices:
        d, rgb = frames.depth[t], frames.rgb[t]
        if d is None:
            continue
        intr = intrinsics if (d.shape[1], d.shape[0]) == (intrinsics.width, intrinsics.height) else \
            intrinsics.scaled(d.shape[1], d.shape[0])
        d = np.where(np.isfinite(d) & (d < max_depth_m), d, 0).astype(np.float32)
        p, _, c = camera.depth_to_points(d, intr, T_world_cam[t], colors=rgb if rgb is not None and
                                         rgb.shape[:2] == d.shape else None, stride=stride)
        pts.append(p)
        cols.append(c if c is not None else np.full((len(p), 3), 0.6))
    if not pts:
        return None
    return np.concatenate(pts), np.concatenate(cols)
