"""The frame check at the edge: a flipped bit in one stamp, a deleted or duplicated message, or a frame stamped
0 is refused before anything runs, naming the topic and the frame (never a stalled stage or a silent drop)."""

from __future__ import annotations

import numpy as np
import pytest

from reisom_core import topics as T
from reisom_core.errors import InputError
from reisom_core.io import BagWriter, convert
from reisom_core.io.frame_plan import frame_plan
from reisom_core.types import CameraIntrinsics

FRAMES = 6
BASE = 1_000_000_000
STEP = 33_000_000


def _bag(path, stamp=lambda topic, i: BASE + i * STEP, drop=lambda topic, i: False, dup=lambda topic, i: False):
    K = CameraIntrinsics(20.0, 20.0, 4.0, 3.0, 8, 6)
    rgb, depth = np.zeros((6, 8, 3), np.uint8), np.ones((6, 8), np.float32)
    with BagWriter(path) as w:
        for i in range(FRAMES):
            for topic, make in ((T.CAMERA_INFO, lambda s: convert.intrinsics_to_msg(K, s)),
                                (T.RGB, lambda s: convert.rgb_to_msg(rgb, s)),
                                (T.DEPTH, lambda s: convert.depth_to_msg(depth, s))):
                if drop(topic.name, i):
                    continue
                s = stamp(topic.name, i)
                for _ in range(2 if dup(topic.name, i) else 1):
                    w.add(topic.name, topic.msgtype, make(s), BASE + i * STEP)
    return path


def test_consistent_bag_gives_its_frames(tmp_path):
    plan = frame_plan(_bag(tmp_path / "ok.mcap"))
    assert plan.frames == FRAMES and plan.reference == T.CAMERA_INFO.name
    assert plan.stamps_ns == [BASE + i * STEP for i in range(FRAMES)]
    assert set(plan.topics) == {T.CAMERA_INFO.name, T.RGB.name, T.DEPTH.name}


def test_flipped_bit_in_a_depth_stamp_is_refused(tmp_path):
    bag = _bag(tmp_path / "flip.mcap", stamp=lambda t, i: BASE + i * STEP + (8_000_000_000 if t == T.DEPTH.name
                                                                               and i == 3 else 0))
    with pytest.raises(InputError, match=r"/camera/depth/image_raw has no message for frame\(s\) 3 \(1\.099"):
        frame_plan(bag)


def test_deleted_and_duplicated_messages_are_refused(tmp_path):
    with pytest.raises(InputError, match=r"/camera/depth/image_raw has no message for frame\(s\) 4"):
        frame_plan(_bag(tmp_path / "del.mcap", drop=lambda t, i: t == T.DEPTH.name and i == 4))
    with pytest.raises(InputError, match="duplicate stamp on /camera/color/camera_info: frame 3"):
        frame_plan(_bag(tmp_path / "dup.mcap", dup=lambda t, i: t == T.CAMERA_INFO.name and i == 2))
    with pytest.raises(InputError, match="/camera/color/image_raw has .*1 duplicate"):
        frame_plan(_bag(tmp_path / "dup2.mcap", dup=lambda t, i: t == T.RGB.name and i == 2))


def test_frame_stamped_zero_is_refused(tmp_path):
    bag = _bag(tmp_path / "zero.mcap", stamp=lambda t, i: 0 if t == T.RGB.name and i == 4 else BASE + i * STEP)
    with pytest.raises(InputError, match=r"image_raw has no message for frame\(s\) 4 .*stamped 0\.000000000 s"):
        frame_plan(bag)
    bag = _bag(tmp_path / "zero_info.mcap",
               stamp=lambda t, i: 0 if t == T.CAMERA_INFO.name and i == 4 else BASE + i * STEP)
    with pytest.raises(InputError, match="out-of-order stamp on /camera/color/camera_info: frame 4"):
        frame_plan(bag)
