"""The live stages' outputs on one timeline (reisom_core.live.align_live_timeline): every camera frame between the
hand stage's first and newest frame, camera poses interpolated from the scene stage's frames, object poses
interpolated in the scene frame (lost where the pose stage lost them or is too far), the nearest calibration,
and the frames the hand stage skipped marked for completion."""

from __future__ import annotations

import numpy as np
import pytest

from reisom_core.errors import InputError
from reisom_core.geometry import se3
from reisom_core.live import align_live_timeline
from reisom_core.perception.stage_alignment import AlignmentConfig

PERIOD = 33_333_333  # 30 fps, ns


def _T(x: float, yaw: float = 0.0) -> np.ndarray:
    T = np.eye(4)
    c, s = np.cos(yaw), np.sin(yaw)
    T[:3, :3] = [[c, -s, 0], [s, c, 0], [0, 0, 1]]
    T[:3, 3] = [x, 0.0, 0.5]
    return T


def _stamps(frames) -> np.ndarray:
    return 1_000_000_000 + np.asarray(list(frames), np.int64) * PERIOD


def test_the_camera_timeline_interpolates_camera_and_object_and_marks_skipped_hands():
    hand = _stamps(range(0, 10, 2))  # 0, 2, .., 8
    info = _stamps(range(12))
    cam = _stamps([0, 3, 6, 9])
    T_sc = np.stack([_T(0.01 * f, 0.02 * f) for f in (0, 3, 6, 9)])  # camera moves 1 cm and 0.02 rad per frame
    pose = _stamps([0, 3, 6, 9])
    T_co_true = [se3.invert_T(_T(0.01 * f, 0.02 * f)) @ _T(0.2) for f in range(12)]  # the object rests in scene
    T_co = np.stack([T_co_true[f] for f in (0, 3, 6, 9)])
    T_co[3] = np.nan  # the pose stage lost it at frame 9
    line = align_live_timeline(hand, info, cam, T_sc, pose, T_co, "camera")
    assert line.stamps_ns.tolist() == _stamps(range(9)).tolist()  # camera frames from the first to the last hand
    assert line.hand_processed.tolist() == [f % 2 == 0 for f in range(9)]
    assert line.info_stamps_ns.tolist() == line.stamps_ns.tolist()
    for k in range(9):
        np.testing.assert_allclose(line.T_scene_cam[k], _T(0.01 * k, 0.02 * k), atol=1e-9)
    # frames 0..6 between valid poses: the object where it rests; frames 7, 8 only held from frame 6 (0.2 s)
    assert line.object_valid.all()
    for k in range(9):
        np.testing.assert_allclose(line.T_cam_obj[k], T_co_true[k], atol=1e-9)
    notes = " ".join(line.notes)
    assert "hand stage skipped 4 of 9 frames" in notes
    assert "camera pose interpolated on 6 of 9 frames" in notes and "object pose interpolated on 6 of 9" in notes


def test_far_object_poses_are_lost_and_the_hand_timeline_keeps_hand_frames_only():
    hand = _stamps([0, 2, 4, 30])
    info = _stamps(range(31))
    cam = _stamps(range(31))
    T_sc = np.stack([np.eye(4)] * 31)
    line = align_live_timeline(hand, info, cam, T_sc, _stamps([0]), _T(0.1)[None], "hand")
    assert line.stamps_ns.tolist() == hand.tolist() and line.hand_processed.all()
    assert line.object_valid.tolist() == [True, True, True, False]  # 1 s from the only pose: lost
    assert "no object pose within 0.5 s on 1 of 4 frames: lost" in " ".join(line.notes)


def test_frames_without_a_camera_pose_are_dropped_and_none_is_refused():
    hand = _stamps([0, 1, 2, 40])
    info = _stamps(range(41))
    line = align_live_timeline(hand, info, _stamps([1]), np.eye(4)[None], np.zeros(0, np.int64),
                               np.zeros((0, 4, 4)), "hand", AlignmentConfig(max_gap_s=0.5, hold_s=0.2))
    assert line.stamps_ns.tolist() == hand[:3].tolist() and not line.object_valid.any()
    assert "1 frames without a camera pose in reach: dropped" in line.notes
    with pytest.raises(InputError, match="scene stage processed no frame near them"):
        align_live_timeline(hand, info, _stamps([200]), np.eye(4)[None], np.zeros(0, np.int64),
                            np.zeros((0, 4, 4)))
    with pytest.raises(InputError, match="no frame on /reisom/hand/estimates"):
        align_live_timeline(np.zeros(0, np.int64), info, _stamps([1]), np.eye(4)[None], np.zeros(0, np.int64),
                            np.zeros((0, 4, 4)))
    with pytest.raises(InputError, match="calibration"):
        align_live_timeline(hand, np.zeros(0, np.int64), _stamps([1]), np.eye(4)[None], np.zeros(0, np.int64),
                            np.zeros((0, 4, 4)))
