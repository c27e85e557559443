"""Finite garbage does not pass the edge: absurd translations are refused (camera) or masked with a warning
(object pose, hand), and infinite/negative/too-far depth pixels are invalid, not measurements."""

from __future__ import annotations

import numpy as np
import pytest

from reisom_core.errors import InputError
from reisom_core.io import convert
from reisom_core.io.sequence_bag import SCENE_BOUND_M, check_scene_bounds
from reisom_core.types import HandObservations, ObjectObservations, PerceptionSequence, CameraIntrinsics


def _seq(T: int = 5) -> PerceptionSequence:
    eye = np.tile(np.eye(4), (T, 1, 1))
    obj_T = eye.copy()
    obj_T[:, 2, 3] = 0.5
    hand = HandObservations(side="right", hand_pose=np.zeros((T, 48)), betas=np.zeros(10),
                            transl_cam=np.tile([0.0, 0.0, 0.4], (T, 1)), valid=np.ones(T, bool))
    box = np.array([[0, 0, 0], [0.1, 0, 0], [0, 0.1, 0], [0, 0, 0.1]], float)
    obj = ObjectObservations(vertices_obj=box, faces=np.array([[0, 1, 2], [0, 1, 3], [0, 2, 3], [1, 2, 3]]),
                             T_cam_obj=obj_T, valid=np.ones(T, bool))
    return PerceptionSequence(stamps_s=np.arange(T) / 30.0, intrinsics=CameraIntrinsics(50, 50, 16, 12, 32, 24),
                              T_scene_cam=eye.copy(), hand=hand, obj=obj,
                              scene_points=np.array([[0.0, 0.0, 1.0], [0.0, 0.0, 1e30]]),
                              scene_colors=np.zeros((2, 3)))


def test_absurd_values_are_refused_or_masked_with_a_warning():
    seq = _seq()
    seq.hand.transl_cam[2, 2] = 1e30
    seq.obj.T_cam_obj[3, 0, 3] = 1e30
    check_scene_bounds(seq, "test")
    assert seq.hand.valid.tolist() == [True, True, False, True, True] and np.abs(seq.hand.transl_cam).max() < 1
    assert seq.obj.valid.tolist() == [True, True, True, False, True] and np.abs(seq.obj.T_cam_obj).max() < 2
    assert len(seq.scene_points) == 1
    text = " | ".join(seq.warnings)
    assert "hand translation on /reisom/hand/estimates beyond 100 m from the camera in frame(s) [2]" in text
    assert "object pose on /reisom/object/pose" in text and "[3]" in text and "1 scene points" in text
    seq = _seq()
    seq.T_scene_cam[4, 1, 3] = 1e30
    with pytest.raises(InputError, match=r"camera pose on /tf in test is 1e\+30 m .* frame\(s\) \[4\]"):
        check_scene_bounds(seq, "test")
    assert SCENE_BOUND_M == 100.0


def test_infinite_negative_and_far_depth_is_invalid():
    depth = np.full((4, 5), 0.8, np.float32)
    depth[0, 0], depth[1, 1], depth[2, 2], depth[3, 3] = np.inf, -1.0, 1e30, np.nan
    out = convert.msg_to_depth(convert.depth_to_msg(depth, 1), "/camera/depth/image_raw")
    assert out[0, 0] == 0 and out[1, 1] == 0 and out[2, 2] == 0 and np.isnan(out[3, 3])
    assert np.all(out[depth == np.float32(0.8)] == np.float32(0.8))
