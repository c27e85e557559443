"""Live windows carry the grasp over (reisom_core.optim.window_carry): a later window reuses the grasp frame an
earlier one found (no new search), keeps the first window's world frame, starts from the optimized hand pose of
the frames they share, and ends close to a from-scratch reconstruction of the same frames (and no further from
the ground truth)."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from reisom_core.optim import ReconstructConfig, reconstruct
from reisom_core.optim.window_carry import WindowCarry
from reisom_core.types import STAGE_INTERACTION


def _config() -> ReconstructConfig:
    cfg = ReconstructConfig()
    cfg.interaction.steps = 120
    cfg.grasping.steps = 40
    cfg.sdf_resolution = 32
    cfg.num_threads = 1
    cfg.sdf_hand_vertices = 778
    return cfg


def _frames(seq, a: int, b: int):
    """The sequence's frames a..b-1."""
    s = slice(a, b)
    h, o = seq.hand, seq.obj
    hand = dataclasses.replace(h, hand_pose=h.hand_pose[s], transl_cam=h.transl_cam[s], valid=h.valid[s],
                               confidence=None if h.confidence is None else h.confidence[s],
                               joints_cam=None if h.joints_cam is None else h.joints_cam[s],
                               keypoints_2d=None if h.keypoints_2d is None else h.keypoints_2d[s])
    obj = dataclasses.replace(o, T_cam_obj=o.T_cam_obj[s], valid=o.valid[s])
    return dataclasses.replace(seq, stamps_s=seq.stamps_s[s], T_scene_cam=seq.T_scene_cam[s], hand=hand, obj=obj,
                               masks=None if seq.masks is None else seq.masks[s])


def _wrist_mm(a, b) -> float:
    return float(np.linalg.norm(a.hand.joints[:, 0] - b.hand.joints[:, 0], axis=-1).mean() * 1000)


@pytest.mark.slow
def test_a_later_window_reuses_the_grasp_and_stays_close_to_a_from_scratch_run(hand_model, gt_sequence):
    seq = gt_sequence.sequence
    T, t_star = seq.num_frames, gt_sequence.grasp_frame
    cfg = _config()
    first = reconstruct(_frames(seq, 0, 18), cfg, hand_model, carry=WindowCarry())
    assert first.grasp_frame == t_star
    carry = first.carry
    assert carry.grasp_stamp_s == pytest.approx(seq.stamps_s[t_star])  # found with frames after it: carried
    assert carry.windows == 1 and carry.stamps_s.size == 18

    # the next window: frames 6..T-1 (12 shared with the first, 6 new); the grasp is imposed, not searched
    a = 6
    later = reconstruct(_frames(seq, a, T), cfg, hand_model, carry=carry)
    scratch = reconstruct(_frames(seq, a, T), cfg, hand_model)
    assert later.grasp_frame == t_star - a
    assert any("grasp frame carried from an earlier window" in w for w in later.warnings)
    assert later.losses["interaction/carried_frames"] + later.losses["grasping/carried_frames"] == 12
    np.testing.assert_allclose(later.T_world_scene, first.T_world_scene)  # one world frame for every window
    assert (later.stage == STAGE_INTERACTION).sum() == T - t_star - 1
    assert later.carry.grasp_stamp_s == carry.grasp_stamp_s and later.carry.windows == 2
    # consistent with the from-scratch run on the same frames (both in the scene frame: compare there)
    from reisom_core.geometry import se3

    def in_scene(r):
        return dataclasses.replace(r, hand=dataclasses.replace(
            r.hand, joints=se3.transform_points(se3.invert_T(r.T_world_scene), r.hand.joints)))

    gap = _wrist_mm(in_scene(later), in_scene(scratch))
    truth = gt_sequence.joints_scene[a:, 0]
    err = {name: float(np.linalg.norm(in_scene(r).hand.joints[:, 0] - truth, axis=-1).mean() * 1000)
           for name, r in (("carried", later), ("scratch", scratch))}
    print(f"\nwrist: carried vs from scratch {gap:.1f} mm; vs ground truth: carried {err['carried']:.1f} mm, "
          f"from scratch {err['scratch']:.1f} mm")
    assert gap < 5.0  # the input is 52 mm off
    assert err["carried"] < 1.2 * err["scratch"] + 2.0  # not worse than starting over


def test_a_grasp_before_the_window_makes_the_whole_window_the_interaction_stage():
    stamps = np.arange(10) * 0.1 + 1.0
    carry = WindowCarry(grasp_stamp_s=0.5)
    assert carry.grasp_index(stamps) == 0
    assert WindowCarry(grasp_stamp_s=1.3).grasp_index(stamps) == 3
    assert WindowCarry(grasp_stamp_s=1.35).grasp_index(stamps) == 3  # between frames: the frame before
    assert WindowCarry().grasp_index(stamps) is None


def test_a_grasp_at_the_end_of_a_window_is_not_carried_yet():
    from reisom_core.optim.window_carry import next_carry

    stamps = np.arange(10) * 0.1
    pose, transl = np.zeros((10, 48)), np.zeros((10, 3))
    late = next_carry(WindowCarry(), stamps, 7, False, np.eye(4), pose, transl)  # 2 frames after it
    assert late.grasp_stamp_s is None and late.T_world_scene is not None
    found = next_carry(WindowCarry(), stamps, 3, False, np.eye(4), pose, transl)
    assert found.grasp_stamp_s == pytest.approx(0.3)
    wi, ci = found.rows(np.array([0.25, 0.5, 0.9, 1.5]))
    assert wi.tolist() == [1, 2] and ci.tolist() == [5, 9]


def test_hands_between_two_perceived_ones_are_interpolated():
    from reisom_core.optim.window_carry import interpolate_hands

    pose0, pose1 = np.zeros(48), np.zeros(48)
    pose1[3:6] = [0.0, 0.0, 0.8]  # one finger joint turns by 0.8 rad about z
    j0, j1 = np.zeros((21, 3)), np.ones((21, 3))
    p, t, j = interpolate_hands(1.0, pose0, np.zeros(3), j0, 1.2, pose1, np.array([0.2, 0.0, 0.0]), j1,
                                np.array([1.0, 1.05, 1.2]))
    np.testing.assert_allclose(p[0], pose0, atol=1e-9)
    np.testing.assert_allclose(p[2], pose1, atol=1e-9)
    np.testing.assert_allclose(p[1, 3:6], [0.0, 0.0, 0.2], atol=1e-9)  # a quarter of the way, geodesic
    np.testing.assert_allclose(t[1], [0.05, 0.0, 0.0])
    np.testing.assert_allclose(j[1], 0.25)


def test_a_window_ending_at_the_carried_grasp_has_no_interaction_frames(hand_model, gt_sequence):
    """A live window whose last frame is the carried grasp frame (a frame of an earlier window, nothing after it
    yet) is reconstructed by the grasping stage alone, with a warning; it used to crash in the interaction stage's
    first contact matching (a reshape of 0 frames), failing the window."""
    seq = gt_sequence.sequence
    t_star = gt_sequence.grasp_frame
    cfg = _config()
    cfg.grasping.steps = 10
    window = _frames(seq, 0, t_star + 1)
    res = reconstruct(window, cfg, hand_model, carry=WindowCarry(grasp_stamp_s=float(seq.stamps_s[t_star])))
    assert res.grasp_frame == t_star
    assert any("grasp at the last frame" in w for w in res.warnings), res.warnings
    assert res.hand.joints.shape[0] == t_star + 1 and np.isfinite(res.hand.joints).all()
    assert not (res.stage == STAGE_INTERACTION).any()
