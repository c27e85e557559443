"""The live hand stream (reisom_core.live.LiveHandStream): the side it publishes and why, the stream's world frame
at the object's first tracked pose, and the perceived states of a hand-stage frame (moved by the camera pose,
the skipped frames in between interpolated and not observed, stage labels after a carried grasp, each frame
stated once)."""

from __future__ import annotations

import numpy as np
import pytest

from reisom_core import topics as T
from reisom_core.io.convert.hand import HandFrame
from reisom_core.live import HandStreamConfig, LiveHandStream
from reisom_core.optim.config import WorldFrameConfig
from reisom_core.optim.world_frame import support_points, world_from_scene
from reisom_core.types import STAGE_GRASPING, STAGE_INTERACTION

PERIOD = 33_333_333
T0 = 1_000_000_000


def _hand(side: str, x: float, confidence: float = 0.9, valid: bool = True) -> HandFrame:
    joints = np.zeros((21, 3)) + [x, 0.0, 0.4]
    return HandFrame(side, valid, confidence, np.zeros(48), np.zeros(10), np.array([x, 0.0, 0.4]), joints)


def _zero_root(betas):
    return np.zeros(3)


def _T(x: float = 0.0, z: float = 0.0) -> np.ndarray:
    T = np.eye(4)
    T[:3, 3] = [x, 0.0, z]
    return T


def test_the_side_is_the_configured_then_the_windows_then_the_most_often_labelled():
    stream = LiveHandStream()
    assert stream.choose_side().side is None
    stream.add_hands(T0, [_hand("left", 0.0), _hand("right", 0.1)])
    stream.add_hands(T0 + PERIOD, [_hand("left", 0.0), _hand("right", 0.1, valid=False)])
    choice = stream.choose_side()
    assert choice.side == "left" and "labelled most often" in choice.reason and "2 of 3" in choice.reason
    assert stream.choose_side(window_side="right").side == "right"
    assert LiveHandStream(side="right").choose_side(window_side="left").side == "right"


def test_once_the_object_has_a_pose_the_side_is_the_hand_that_manipulates_it():
    stream = LiveHandStream()
    cube = np.array([[x, y, z] for x in (-0.03, 0.03) for y in (-0.03, 0.03) for z in (-0.03, 0.03)])
    for f in range(6):  # the left hand, labelled more often, stays 30 cm away; the right one touches the object
        hands = [_hand("left", 0.3), _hand("left", 0.35, confidence=0.5)] + ([_hand("right", 0.03)] if f % 2 else [])
        stream.add_hands(T0 + f * PERIOD, hands)
        stream.add_camera_pose(T0 + f * PERIOD, np.eye(4))
    assert stream.choose_side().basis == "labels" and stream.choose_side().side == "left"
    stream.set_object_vertices(cube)
    stream.add_object_pose(T0, np.full((4, 4), np.nan))
    assert stream.choose_side().basis == "labels"  # no tracked pose yet
    T_co = _T(0.0, 0.43)
    T_co[1, 3] = 0.03  # a corner of the cube at the right hand's joints (0.03, 0, 0.4)
    stream.add_object_pose(T0 + 3 * PERIOD, T_co)  # held over frames 0..5
    choice = stream.choose_side()
    assert (choice.side, choice.basis) == ("right", "manipulating"), choice.reason
    assert "came within 3 cm of the object in 3 frames" in choice.reason
    assert stream.choose_side(window_side="left").side == "left"


def test_the_world_frame_waits_for_the_model_and_a_tracked_pose_and_is_the_reconstructions():
    stream = LiveHandStream()
    stream.add_camera_pose(T0, _T(0.0))
    stream.add_object_pose(T0, np.full((4, 4), np.nan))  # lost at the first frame
    stream.add_object_pose(T0 + PERIOD, _T(0.05, 0.5))
    assert stream.world_frame() is None  # no object model yet
    cube = np.array([[x, y, z] for x in (-0.03, 0.03) for y in (-0.03, 0.03) for z in (-0.03, 0.03)])
    stream.set_object_vertices(cube)
    fix = stream.world_frame()
    assert fix is not None and fix.stamp_ns == T0 + PERIOD  # the first pose the pose stage tracked
    # the reconstruction's own world-frame step at that frame (the camera pose held from frame 0)
    from types import SimpleNamespace

    T_so = _T(0.05, 0.5)
    seq = SimpleNamespace(scene_points=None, T_scene_cam=np.eye(4)[None], obj=SimpleNamespace(vertices_obj=cube))
    support, _ = support_points(seq, T_so, WorldFrameConfig())
    T_ws, _ = world_from_scene(np.eye(4), T_so[:3, 3], support, WorldFrameConfig())
    np.testing.assert_allclose(fix.T_world_scene, T_ws, atol=1e-12)
    assert any("rests on" in w for w in fix.warnings)
    far = LiveHandStream()
    far.set_object_vertices(cube)
    far.add_camera_pose(T0, np.eye(4))
    far.add_object_pose(T0 + 30 * PERIOD, _T(0.05, 0.5))  # 1 s from the only camera pose: not in reach
    assert far.world_frame() is None


def test_perceived_states_fill_the_skipped_frames_and_go_out_once():
    stream = LiveHandStream()
    for f in range(8):
        stream.add_frame(T0 + f * PERIOD)
    stream.add_camera_pose(T0, _T(0.1))  # the camera 10 cm along x in the scene, held for the frames after it
    T_world_scene = _T(0.0, 1.0)
    grasp_s = (T0 + 2 * PERIOD) / 1e9
    hands = stream.add_hands(T0, [_hand("right", 0.0), _hand("left", 0.5)])
    first = stream.perceive(T0, hands, "right", T_world_scene, grasp_s, _zero_root, "open")
    assert [(s.stamp_ns, s.observed, s.stage) for s in first] == [(T0, True, STAGE_GRASPING)]
    np.testing.assert_allclose(first[0].transl, [0.1, 0.0, 1.4])  # camera -> scene -> world
    assert first[0].frame_id == T.FRAME_WORLD and first[0].hand_model == "open" and first[0].side == "right"
    hands = stream.add_hands(T0 + 3 * PERIOD, [_hand("right", 0.03)])
    later = stream.perceive(T0 + 3 * PERIOD, hands, "right", T_world_scene, grasp_s, _zero_root)
    assert [s.stamp_ns for s in later] == [T0 + PERIOD, T0 + 2 * PERIOD, T0 + 3 * PERIOD]
    assert [s.observed for s in later] == [False, False, True]
    assert [s.stage for s in later] == [STAGE_GRASPING, STAGE_GRASPING, STAGE_INTERACTION]  # after t*
    np.testing.assert_allclose([s.transl[0] for s in later], [0.11, 0.12, 0.13], atol=1e-12)
    np.testing.assert_allclose(later[0].joints, np.zeros((21, 3)) + [0.11, 0.0, 1.4], atol=1e-12)
    assert stream.perceive(T0 + 3 * PERIOD, hands, "right", T_world_scene, grasp_s, _zero_root) == []  # once
    stream.mark_stated([T0 + 5 * PERIOD])  # a window's state went out for frame 5
    hands = stream.add_hands(T0 + 6 * PERIOD, [_hand("right", 0.06)])
    after = stream.perceive(T0 + 6 * PERIOD, hands, "right", T_world_scene, None, _zero_root)
    assert [s.stamp_ns for s in after] == [T0 + 4 * PERIOD, T0 + 6 * PERIOD]
    assert stream.stated() == {T0 + f * PERIOD for f in range(7)}


def test_before_the_world_frame_states_go_out_in_the_scene_or_the_camera_frame_at_once():
    stream = LiveHandStream()
    for f in range(40):
        stream.add_frame(T0 + f * PERIOD)
    first = stream.perceive(T0, stream.add_hands(T0, [_hand("right", 0.0)]), "right", None, None, _zero_root)
    assert [(s.stamp_ns, s.frame_id, s.observed) for s in first] == [(T0, T.FRAME_CAMERA, True)]  # no camera pose
    np.testing.assert_allclose(first[0].transl, [0.0, 0.0, 0.4])
    stream.add_camera_pose(T0 + 2 * PERIOD, _T(0.1))
    stamp = T0 + 2 * PERIOD  # no interpolation from a camera-frame hand: its frame moves with the camera
    states = stream.perceive(stamp, stream.add_hands(stamp, [_hand("right", 0.0)]), "right", None, None, _zero_root)
    assert [(s.stamp_ns, s.frame_id) for s in states] == [(stamp, T.FRAME_SCENE)]
    np.testing.assert_allclose(states[0].transl, [0.1, 0.0, 0.4])
    # the world frame is fixed meanwhile: the skipped frames are interpolated in world from the scene-frame hand
    T_world_scene = _T(0.0, 1.0)
    stamp = T0 + 4 * PERIOD
    states = stream.perceive(stamp, stream.add_hands(stamp, [_hand("right", 0.02)]), "right", T_world_scene, None,
                             _zero_root)
    assert [(s.stamp_ns, s.frame_id, s.observed) for s in states] == [
        (T0 + 3 * PERIOD, T.FRAME_WORLD, False), (stamp, T.FRAME_WORLD, True)]
    np.testing.assert_allclose([s.transl for s in states], [[0.11, 0.0, 1.4], [0.12, 0.0, 1.4]], atol=1e-12)
    waiting = LiveHandStream(HandStreamConfig(immediate_frames=False))
    waiting.add_camera_pose(T0, np.eye(4))
    hands = waiting.add_hands(T0, [_hand("right", 0.0)])
    assert waiting.perceive(T0, hands, "right", None, None, _zero_root) == []  # waits for the world frame
    assert waiting.frame_for(True, False) is None and stream.frame_for(True, False) == T.FRAME_CAMERA


@pytest.mark.parametrize("why", ["no world frame", "other side", "no camera pose", "gap too long"])
def test_no_state_where_the_stream_cannot_place_the_hand(why):
    stream = LiveHandStream(HandStreamConfig(immediate_frames=False))
    stream.add_frame(T0 + PERIOD)
    stream.add_camera_pose(T0, np.eye(4))
    hands = stream.add_hands(T0, [_hand("right", 0.0)])
    assert len(stream.perceive(T0, hands, "right", np.eye(4), None, _zero_root)) == 1
    if why == "gap too long":  # 0.6 s later (camera pose held up to 0.5 s: add one): no interpolation across it
        stamp = T0 + 18 * PERIOD
        stream.add_camera_pose(stamp, np.eye(4))
        states = stream.perceive(stamp, stream.add_hands(stamp, [_hand("right", 0.1)]), "right", np.eye(4), None,
                                 _zero_root)
        assert [s.stamp_ns for s in states] == [stamp]
        return
    stamp = T0 + 2 * PERIOD if why != "no camera pose" else T0 + 30 * PERIOD
    hands = stream.add_hands(stamp, [_hand("right" if why != "other side" else "left", 0.1)])
    world = None if why == "no world frame" else np.eye(4)
    assert stream.perceive(stamp, hands, "right", world, None, _zero_root) == []
    assert not stream.is_stated(T0 + PERIOD)
