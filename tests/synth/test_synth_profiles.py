"""Perception error profiles produce the configured magnitudes (statistics on generated noise), and objects load
as documented (watertight, centred, metres)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from reisom_core.errors import ConfigError
from reisom_core.synth import load_object, preset
from reisom_core.synth import profiles as P
from reisom_core.synth.hand_estimates import hand_forward, root_aligned_mpjpe_m


def test_smooth_noise_std_and_smoothness():
    rng = np.random.default_rng(0)
    x = P.smooth_noise(rng, (4000, 8), 0.3, 3.0)
    assert abs(x.std() - 0.3) < 0.03
    lag1 = np.corrcoef(x[1:, 0], x[:-1, 0])[0, 1]
    assert lag1 > 0.9  # temporally smooth


def test_depth_scale_error_statistics():
    prof = P.HandEstimateProfile(depth_scale_sigma=0.1, depth_drift_sigma_per_sqrt_s=0.0, depth_jitter_sigma=0.0)
    rng = np.random.default_rng(1)
    s0 = np.array([P.sample_depth_scale_path(rng, 10, 30.0, prof)[0] for _ in range(3000)])
    assert abs(s0.mean() - 1.0) < 0.01 and abs(s0.std() - 0.1) < 0.01
    paths = np.stack([P.sample_depth_scale_path(rng, 10, 30.0, prof) for _ in range(10)])
    np.testing.assert_allclose(paths, paths[:, :1].repeat(10, 1))  # no drift when its sigma is 0


def test_object_pose_noise_and_loss():
    prof = P.ObjectPoseProfile(trans_sigma_m=0.002, depth_sigma_m=0.005, rot_sigma_rad=math.radians(1.0),
                               noise_smoothing_frames=0.0, loss_probability=0.05, loss_run_frames=(2, 2))
    rng = np.random.default_rng(2)
    T = 4000
    T_cam_obj = np.repeat(np.eye(4)[None], T, 0)
    T_cam_obj[:, 2, 3] = 0.7
    est, valid = P.simulate_object_poses(rng, T_cam_obj, 1.0, np.zeros(T), np.ones(T, bool), prof)
    err = est[valid, :3, 3] - T_cam_obj[valid, :3, 3]
    np.testing.assert_allclose(err.std(0), [0.002, 0.002, 0.005], rtol=0.1)
    angles = np.arccos(np.clip((np.trace(est[valid, :3, :3], axis1=1, axis2=2) - 1) / 2, -1, 1))
    # |axis-angle| of an isotropic 3D Gaussian: RMS = sqrt(3) sigma
    assert abs(np.sqrt((angles ** 2).mean()) - math.sqrt(3) * math.radians(1.0)) < math.radians(0.1)
    lost_frac = 1.0 - valid.mean()
    assert 0.05 < lost_frac < 0.15  # runs of 2 frames starting with p = 0.05 (overlaps merge)
    assert np.isfinite(est).all()
    # Occluded / out-of-view frames are always lost, frame 0 never.
    occl = np.zeros(T)
    occl[10:20] = 0.95
    _, valid2 = P.simulate_object_poses(rng, T_cam_obj, 1.0, occl, np.ones(T, bool), prof)
    assert not valid2[10:20].any() and valid2[0]


def test_mesh_scale_and_smoothing():
    obj = load_object("ycb:006_mustard_bottle")
    prof = P.ObjectMeshProfile(scale_sigma=0.05, smoothing_iterations=8)
    rng = np.random.default_rng(3)
    scales = np.array([P.simulate_object_mesh(rng, obj.vertices, obj.faces, obj.vertex_colors, 1.0,
                                              P.ObjectMeshProfile(scale_sigma=0.05, smoothing_iterations=0))[3]
                       for _ in range(400)])
    assert abs(scales.std() - 0.05) < 0.008 and abs(scales.mean() - 1.0) < 0.01
    v, f, _, s = P.simulate_object_mesh(rng, obj.vertices, obj.faces, obj.vertex_colors, 1.0, prof)
    moved = np.linalg.norm(v / s - obj.vertices, axis=1)
    assert moved.max() > 5e-4  # detail is smoothed away
    assert moved.mean() < 5e-3  # but the shape stays


def test_mask_boundary_noise_bounded():
    rng = np.random.default_rng(4)
    masks = np.zeros((50, 60, 80), bool)
    masks[:, 20:40, 30:55] = True
    prof = P.MaskProfile(max_boundary_px=2, max_shift_px=1)
    noisy = P.simulate_masks(rng, masks, prof)
    diff_area = np.abs(noisy.sum((1, 2)).astype(int) - masks.sum((1, 2)))
    assert diff_area.max() <= 2 * 2 * (20 + 25) + 2 * 4 * 4 and diff_area.max() > 0
    # every changed pixel is within boundary + shift of the true boundary
    import cv2

    k = np.ones((9, 9), np.uint8)  # boundary radius 2 + shift 1 (diagonal) < 4
    for t in range(50):
        m = masks[t].astype(np.uint8)
        band = cv2.dilate(m, k).astype(bool) & ~cv2.erode(m, k).astype(bool)
        assert not ((noisy[t] ^ masks[t]) & ~band).any()


def test_hand_estimates_match_profile(hand_model, small_seq):
    gt = small_seq.gt
    obs = small_seq.perception.hand
    prof = preset(gt.profile).profile.hand
    from reisom_core.hand import transform_hand_params
    import torch

    root = hand_model.root_joint(torch.as_tensor(gt.betas, dtype=torch.float32)).numpy().astype(np.float64)
    pose_c, transl_c = transform_hand_params(gt.hand_pose, gt.transl, root, np.linalg.inv(gt.T_world_cam))
    _, j_gt = hand_forward(hand_model, pose_c, gt.betas, transl_c)
    v = obs.valid
    assert v.sum() >= 5
    err = root_aligned_mpjpe_m(obs.joints_cam[v], j_gt[v]) * 1e3
    assert abs(err - prof.root_aligned_mpjpe_mm) < 0.35 * prof.root_aligned_mpjpe_mm
    # Depth error is along the viewing ray: the estimated root projects near the true root's pixel.
    K = gt.intrinsics
    uv_est = obs.keypoints_2d[v, 0]
    z = j_gt[v, 0, 2]
    uv_gt = np.stack([K.fx * j_gt[v, 0, 0] / z + K.cx, K.fy * j_gt[v, 0, 1] / z + K.cy], -1)
    ratio = np.linalg.norm(obs.joints_cam[v, 0], axis=-1) / np.linalg.norm(j_gt[v, 0], axis=-1)
    assert np.abs(ratio - 1).max() > 0.01  # there is a depth error
    assert np.median(np.linalg.norm(uv_est - uv_gt, axis=-1)) < 1.5  # but little 2D error (px at 96x72)
    assert not obs.valid[~gt.visible].any()


def test_presets():
    d, h = preset("dexycb"), preset("hoi4d")
    assert (d.num_frames, d.camera) == (52, "static") and (h.num_frames, h.camera) == (133, "moving")
    assert h.profile.hand.root_aligned_mpjpe_mm > d.profile.hand.root_aligned_mpjpe_mm
    with pytest.raises(ConfigError):
        preset("nope")
    with pytest.raises(ConfigError):
        preset("dexycb-harsh")
    # the paper-calibrated presets have wider depth errors than their -mild variants; the scenes are the same
    for name in ("dexycb", "hoi4d"):
        paper, mild = preset(name), preset(f"{name}-mild")
        assert mild.name == f"{name}-mild" and (mild.num_frames, mild.camera) == (paper.num_frames, paper.camera)
        assert paper.profile.hand.depth_drift_sigma_per_sqrt_s > mild.profile.hand.depth_drift_sigma_per_sqrt_s
        assert paper.profile.object_pose == mild.profile.object_pose and paper.profile.depth == mild.profile.depth


def test_with_hand_profile_changes_only_the_hand(hand_model, small_seq):
    from reisom_core.synth.sequence import with_hand_profile

    base = small_seq.gt.profile
    other = "hoi4d" if base == "dexycb" else "dexycb"
    mild = with_hand_profile(small_seq, f"{base}-mild", hand_model)
    assert mild.gt.profile == f"{base}-mild" and mild.config.profile == f"{base}-mild"
    assert np.array_equal(mild.perception.T_scene_cam, small_seq.perception.T_scene_cam)
    assert np.array_equal(mild.perception.obj.T_cam_obj, small_seq.perception.obj.T_cam_obj)
    assert np.array_equal(mild.gt.joints_world, small_seq.gt.joints_world)
    assert np.array_equal(mild.perception.hand.valid, small_seq.perception.hand.valid)  # same dropouts
    assert not np.allclose(mild.perception.hand.transl_cam, small_seq.perception.hand.transl_cam)
    assert np.array_equal(mild.gt.input_transl_cam, mild.perception.hand.transl_cam)
    with pytest.raises(ConfigError, match="differ beyond the hand"):
        with_hand_profile(small_seq, other, hand_model)


@pytest.mark.parametrize("spec", ["ycb:011_banana", "ycb:024_bowl", "box", "cylinder"])
def test_objects_watertight_centred(spec):
    obj = load_object(spec)
    tm = obj.trimesh()
    assert tm.is_watertight and tm.volume > 0
    np.testing.assert_allclose(tm.center_mass, 0.0, atol=1e-6)
    assert len(obj.faces) <= 8000  # decimated to 5000; pymeshfix hole filling may add some
    assert 0.01 < obj.radius < 0.5  # metres
    assert obj.vertex_colors.shape == obj.vertices.shape and obj.vertex_colors.std() > 0.02  # textured


def test_user_mesh_in_millimetres(tmp_path):
    import trimesh

    box = trimesh.creation.box(extents=(50.0, 80.0, 4000.0))  # mm, > 3 m extent
    path = tmp_path / "part.stl"
    box.export(path)
    obj = load_object(f"mesh:{path}")
    assert abs(np.ptp(obj.vertices, axis=0).max() - 4.0) < 1e-6
    with pytest.raises(ConfigError):
        load_object("mesh:/no/such/file.stl")
    with pytest.raises(ConfigError):
        load_object("sphere")
