"""End to end: from noisy perception (hand shifted along the camera ray by several cm, pose noise) reconstruct
improves the wrist trajectory (MRPE) and the penetration (IV, ID) over its inputs; plus input validation."""

from dataclasses import replace

import numpy as np
import pytest
import torch

from reisom_core.errors import InputError
from reisom_core.geometry import se3
from reisom_core.hand.frames import transform_hand_params
from reisom_core.metrics import compute_metrics
from reisom_core.optim import ReconstructConfig, reconstruct
from reisom_core.types import STAGE_INTERACTION


def _fast_config() -> ReconstructConfig:
    cfg = ReconstructConfig()
    cfg.interaction.steps = 150
    cfg.grasping.steps = 60
    cfg.sdf_resolution = 48
    cfg.num_threads = 1
    cfg.sdf_hand_vertices = 778  # the vertex-subset path, ~2x faster per step
    return cfg


def _metrics(model, gt, joints_sc, pose_sc, transl_sc):
    dt = model.v_template.dtype
    with torch.no_grad():
        out = model(torch.as_tensor(pose_sc, dtype=dt), torch.zeros(10, dtype=dt), torch.as_tensor(transl_sc, dtype=dt))
        vc, fc = model.closed_mesh(out.vertices)
    s = gt.sequence
    inter = np.arange(s.num_frames) > gt.grasp_frame
    return compute_metrics(joints_sc, gt.joints_scene, s.hand.valid, inter, 15.0, vc.double().numpy(), fc.numpy(),
                           s.obj.vertices_obj, s.obj.faces, gt.T_scene_obj)


def test_reconstruct_improves_mrpe_and_penetration(hand_model, gt_sequence):
    gt = gt_sequence
    s = gt.sequence
    root = hand_model.root_joint(torch.zeros(10)).double().numpy()
    ip, it = transform_hand_params(s.hand.hand_pose, s.hand.transl_cam, root, s.T_scene_cam)
    m_in = _metrics(hand_model, gt, gt.input_joints_scene, ip, it)
    res = reconstruct(s, _fast_config(), hand_model)
    T_scene_world = se3.invert_T(res.T_world_scene)
    pp, tt = transform_hand_params(res.hand.hand_pose, res.hand.transl, root, T_scene_world)
    joints_sc = se3.transform_points(T_scene_world, res.hand.joints)
    m_out = _metrics(hand_model, gt, joints_sc, pp, tt)
    print("\ninput :", {k: round(v, 2) for k, v in m_in.items()})
    print("output:", {k: round(v, 2) for k, v in m_out.items()}, res.timings_s)
    assert res.grasp_frame == gt.grasp_frame
    assert (res.stage == STAGE_INTERACTION).sum() == s.num_frames - gt.grasp_frame - 1
    assert m_out["mrpe_mm"] < 0.9 * m_in["mrpe_mm"]
    assert m_out["iv_mean_cm3"] < 0.1 * m_in["iv_mean_cm3"]
    assert m_out["id_max_mm"] < 0.2 * m_in["id_max_mm"]
    # the interaction-stage wrist is much closer to the truth than the estimate (absolute, scene frame)
    inter = slice(gt.grasp_frame + 1, None)
    err_in = np.linalg.norm(gt.input_joints_scene[inter, 0] - gt.joints_scene[inter, 0], axis=1).mean()
    err_out = np.linalg.norm(joints_sc[inter, 0] - gt.joints_scene[inter, 0], axis=1).mean()
    print(f"interaction wrist error: input {err_in * 1000:.1f} mm, output {err_out * 1000:.1f} mm")
    assert err_out < 0.6 * err_in
    # frames and bookkeeping
    assert np.allclose(res.T_world_cam, res.T_world_scene @ s.T_scene_cam)
    assert res.hand.frame == "world" and res.hand.joints.shape == (s.num_frames, 21, 3)
    z_world_in_scene = T_scene_world[:3, 2]
    assert z_world_in_scene @ np.array([0, 0, 1.0]) > 0.999  # the table's normal is the world's z
    assert np.isfinite(res.hand.hand_pose).all() and np.isfinite(res.hand.transl).all()
    assert res.losses["interaction/steps"] > 0 and "grasping/sdf" in res.losses
    assert res.observed.tolist() == s.hand.valid.tolist()


def test_input_errors_name_field_and_frame(hand_model, gt_sequence):
    s = gt_sequence.sequence
    bad = s.hand.hand_pose.copy()
    bad[5, 7] = np.nan
    with pytest.raises(InputError, match=r"hand.hand_pose.*frame 5"):
        reconstruct(replace(s, hand=replace(s.hand, hand_pose=bad)), _fast_config(), hand_model)
    with pytest.raises(InputError, match="no hand"):
        reconstruct(replace(s, hand=replace(s.hand, valid=np.zeros(s.num_frames, bool))), _fast_config(), hand_model)
    with pytest.raises(InputError, match=r"T_scene_cam.*shape"):
        reconstruct(replace(s, T_scene_cam=s.T_scene_cam[:-1]), _fast_config(), hand_model)


def test_no_grasp_sequence_is_reported_not_crashed(hand_model, gt_sequence):
    s = gt_sequence.sequence
    still = np.repeat(s.obj.T_cam_obj[:1], s.num_frames, 0)
    cfg = _fast_config()
    cfg.grasping.steps = 20
    res = reconstruct(replace(s, obj=replace(s.obj, T_cam_obj=still)), cfg, hand_model)
    assert res.grasp_frame is None
    assert (res.stage == 0).all()
    assert any("no grasp" in w for w in res.warnings)
    assert np.allclose(res.T_world_obj, res.T_world_obj[0])


def test_ablation_row2_translation_only_keeps_the_pose(hand_model, gt_sequence):
    """Table 1 row 2: L_con only, translation only: the finger pose stays the estimator's."""
    s = gt_sequence.sequence
    cfg = _fast_config()
    cfg.interaction.steps = 30
    cfg.grasping.steps = 0
    cfg.interaction.translation_only = True
    # the paper's free per-frame translations from the estimate (the default contact initialisation already
    # closes the contacts, leaving 30 Adam steps nothing to improve)
    cfg.interaction.contact_init = False
    cfg.interaction.temporal_basis = 0
    for term in ("sdf", "sm", "reg"):
        setattr(cfg.interaction.losses, term, False)
    res = reconstruct(s, cfg, hand_model)
    inter = res.stage == STAGE_INTERACTION
    assert np.allclose(res.hand.hand_pose[inter, 3:], s.hand.hand_pose[inter, 3:], atol=1e-9)
    assert "interaction/con" in res.losses and "interaction/sdf" not in res.losses
    assert res.losses["interaction/con"] < res.losses["interaction/initial_con"]


def test_contact_rematching_runs_and_keeps_pairs(hand_model, gt_sequence):
    s = gt_sequence.sequence
    cfg = _fast_config()
    cfg.interaction.steps = 40
    cfg.grasping.steps = 0
    cfg.contacts.rematch_contacts = True
    cfg.contacts.rematch_every = 15
    res = reconstruct(s, cfg, hand_model)
    assert res.losses["interaction/pairs"] > 0
    # re-matched around the moving hand, (almost) every interaction frame keeps pairs (with the temporal basis one
    # of the 14 frames can lose its pairs after 15 Adam steps, which move all frames together)
    assert res.losses["interaction/frames_with_contacts"] >= (res.stage == STAGE_INTERACTION).sum() - 1


def test_a_jittering_static_camera_track_is_snapped_and_the_hand_loses_its_jitter(hand_model, gt_sequence):
    """The scene stage's poses of a static camera jitter; reconstruct snaps them to one pose (recorded in the
    result) and the reconstructed wrist jerks less than with the track taken as it came."""
    s = gt_sequence.sequence
    rng = np.random.default_rng(11)
    T_jitter = np.asarray(s.T_scene_cam, dtype=np.float64).copy()
    T_jitter[1:, :3, 3] += rng.normal(0.0, 0.001, (s.num_frames - 1, 3))
    seq = replace(s, T_scene_cam=T_jitter)
    cfg = _fast_config()
    cfg.interaction.steps = 60
    cfg.grasping.steps = 20
    res = reconstruct(seq, cfg, hand_model)
    assert res.camera_track["static"] and res.camera_track["action"] == "snapped"
    assert np.allclose(res.T_world_cam, res.T_world_cam[0])
    assert res.camera_track["path_m"] > 0.01 and res.camera_track["path_out_m"] == 0.0
    cfg.camera_track.enabled = False
    kept = reconstruct(seq, cfg, hand_model)
    assert kept.camera_track["action"] == "kept" and not np.allclose(kept.T_world_cam, kept.T_world_cam[0])

    def wrist_jerk(r):
        w = se3.transform_points(se3.invert_T(r.T_world_scene), r.hand.joints)[:, 0]
        return float(np.linalg.norm(np.diff(w, 3, axis=0), axis=1).mean())

    print(f"\nwrist jerk: snapped {wrist_jerk(res) * 1000:.2f}, as it came {wrist_jerk(kept) * 1000:.2f} mm/frame^3")
    assert wrist_jerk(res) < 0.7 * wrist_jerk(kept)
