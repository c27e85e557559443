"""Foundation-model adapters: SAM2 end to end with random weights on CPU; every other adapter's conversions as
pure functions with known answers; missing code/weights errors."""

import numpy as np
import pytest
import trimesh
from scenes import box_mesh, default_intrinsics, look_at, render
from scipy.spatial.transform import Rotation

from reisom_core.errors import InputError, ModelUnavailableError
from reisom_core.perception import PerceptionConfig, build_backends, select_backends
from reisom_core.perception.adapters import foundationpose, generative, haptic, spatracker
from reisom_core.types import CameraIntrinsics, Frame, ObjectPrompt


# ------------------------------------------------------------------------------------------------------------ SAM2
def test_sam2_adapter_end_to_end_random_weights():
    pytest.importorskip("sam2")
    from reisom_core.perception.adapters.sam2 import Sam2MaskTracker
    from reisom_core.perception.config import Sam2Config

    import torch

    torch.manual_seed(0)
    tr = Sam2MaskTracker(Sam2Config(device="cpu", image_size=256, allow_random_weights=True))
    assert tr.name == "sam2_random_weights" and tr.image_size == 256
    intr = default_intrinsics(96, 72)
    T_wo = np.eye(4)
    T_wo[:3, 3] = [0, 0.1, 0.05]
    Tc = look_at([0.0, -0.4, 0.35], [0, 0.1, 0.05])
    rgb, d, obj = render(Tc, intr, T_wo)
    vv, uu = np.nonzero(obj)
    m0 = tr.reset(Frame(5, 0.0, rgb, d, intr), ObjectPrompt(frame_index=5, box_xyxy=[uu.min(), vv.min(),
                                                                                     uu.max() + 1, vv.max() + 1]))
    outs = [m0] + [tr.update(Frame(6 + i, 0.1 * i, rgb, d, intr)) for i in range(2)]
    for i, m in enumerate(outs):
        assert m.index == 5 + i
        assert m.mask.shape == (72, 96) and m.mask.dtype == bool  # at the frame's resolution, not 256
        assert 0.0 <= m.score <= 1.0
    assert len(tr._store) == 3 and tr._state["num_frames"] == 3 and tr._state["obj_ids"] == [1]
    # a point prompt goes through the same path
    m = tr.reset(Frame(0, 0.0, rgb, d, intr), ObjectPrompt(points_uv=[[uu.mean(), vv.mean()]]))
    assert m.mask.shape == (72, 96)


def test_sam2_without_checkpoint_names_the_download():
    pytest.importorskip("sam2")
    cfg = select_backends(PerceptionConfig(), "mask=sam2")
    with pytest.raises(ModelUnavailableError, match="sam2.1_hiera_tiny.pt"):
        build_backends(cfg, stages=("mask",))


@pytest.mark.parametrize("stage", ["scene", "object_model", "pose", "hand"])
def test_foundation_backends_missing_code_raise_one_clear_error(stage):
    cfg = select_backends(PerceptionConfig(), "foundation")
    with pytest.raises(ModelUnavailableError, match="git clone"):
        build_backends(cfg, stages=(stage,))


# ------------------------------------------------------------------------------------------- SpatialTrackerV2
def test_spatracker_geometry_intrinsics_and_depth_round_trip():
    g = spatracker.preprocess_geometry(1280, 720)
    assert (g.resized_h, g.out_h, g.crop_top) == (294, 294, 0)  # round(720 * 518 / 1280 / 14) * 14
    g2 = spatracker.preprocess_geometry(480, 640)  # portrait: round(690.7 / 14) * 14 = 686 rows, cropped to 518
    assert (g2.resized_h, g2.out_h, g2.crop_top) == (686, 518, 84)
    intr = CameraIntrinsics(600.0, 610.0, 319.5, 239.5, 640, 480)
    for geom in (spatracker.preprocess_geometry(640, 480), spatracker.preprocess_geometry(480, 640)):
        intr_f = CameraIntrinsics(600.0, 610.0, geom.width / 2 - 0.5, geom.height / 2 - 0.5, geom.width, geom.height)
        back = spatracker.intrinsics_to_frame(spatracker.intrinsics_to_pre(intr_f, geom), geom)
        np.testing.assert_allclose([back.fx, back.fy, back.cx, back.cy], [600, 610, intr_f.cx, intr_f.cy], atol=1e-9)
    # a 3D point projects to the same place in both images
    geom = spatracker.preprocess_geometry(640, 480)
    Kp = spatracker.intrinsics_to_pre(intr, geom)
    X = np.array([0.1, -0.05, 0.8])
    u = intr.K @ X
    up = Kp @ X
    assert abs((up[0] / up[2] + 0.5) - geom.sx * (u[0] / u[2] + 0.5)) < 1e-9
    # depth: confidence < 0.5 -> 0, shape back to the frame
    dp = np.full((geom.out_h, 518), 1.25, np.float32)
    conf = np.ones_like(dp)
    conf[:, :259] = 0.2
    d = spatracker.depth_to_frame(dp, conf, geom)
    assert d.shape == (480, 640) and d.dtype == np.float32
    assert np.all(d[:, :300] == 0) and np.all(d[:, 340:] == 1.25)
    with pytest.raises(InputError):
        spatracker.depth_to_frame(np.zeros((10, 10)), None, geom)


def test_spatracker_c2w_becomes_scene_poses_anchored_on_frame0():
    rng = np.random.default_rng(1)
    c2w = np.stack([np.eye(4)] * 3)
    for i in range(3):
        c2w[i, :3, :3] = Rotation.random(random_state=i).as_matrix()
        c2w[i, :3, 3] = rng.normal(size=3)
    T = spatracker.c2w_to_T_scene_cam(c2w)
    np.testing.assert_allclose(T[0], np.eye(4), atol=1e-12)
    np.testing.assert_allclose(T[2], np.linalg.inv(c2w[0]) @ c2w[2], atol=1e-12)  # p_scene = T p_cam


# ------------------------------------------------------------------------------------------ Hi3DGen / Amodal3R
def test_occluder_and_three_valued_mask():
    depth = np.full((60, 80), 1.0, np.float32)
    obj = np.zeros((60, 80), bool)
    obj[10:50, 10:60] = True
    depth[obj] = np.linspace(0.8, 0.9, obj.sum())
    depth[20:40, 30:45] = 0.5  # a hand in front (300 px)
    obj[20:40, 30:45] = False
    depth[45:50, 55:58] = 0.5  # a 15 px speck: too small to count
    obj[45:50, 55:58] = False
    occ = generative.occluder_mask(depth, obj, 90.0, 100)
    assert occ[20:40, 30:45].all() and occ.sum() == 300
    m = generative.amodal_mask(obj, occ)
    assert m.dtype == np.uint8 and set(np.unique(m)) == {0, 188, 255}
    assert m[0, 0] == 255 and m[15, 15] == 188 and m[30, 35] == 0
    # background behind the object (farther than the object's 90th percentile) is not an occluder
    assert not generative.occluder_mask(np.where(obj, 0.85, 2.0).astype(np.float32), obj).any()


def test_rotate_x90_and_scale_factor_check():
    v = np.array([[0.0, 1.0, 0.0], [0.0, 0.0, 1.0]])
    np.testing.assert_allclose(generative.rotate_x90(v), [[0, 0, 1], [0, -1, 0]], atol=1e-12)
    generative.check_scale_factor(1.2)
    with pytest.raises(InputError, match="outside"):
        generative.check_scale_factor(1.6)


def test_generated_mesh_gets_metric_scale_from_depth():
    half = (0.04, 0.03, 0.05)
    intr = default_intrinsics(160, 120)
    T_wo = np.eye(4)
    T_wo[:3, 3] = [0, 0.1, 0.05]
    Tc = look_at([0.0, -0.3, 0.3], [0, 0.1, 0.05])
    _, d, obj = render(Tc, intr, T_wo, half)
    from reisom_core.geometry.camera import depth_to_points

    obs, _, _ = depth_to_points(d, intr, mask=obj)
    unit = box_mesh(half)
    unit.apply_scale(1.0 / 0.1)  # "generated" at an arbitrary scale (10x)
    model = generative.metric_model(np.asarray(unit.vertices), np.asarray(unit.faces), obs, "test", 0.5, 1.5)
    ext = trimesh.Trimesh(model.vertices_obj, model.faces).extents
    np.testing.assert_allclose(sorted(ext), sorted(2 * np.array(half)), rtol=0.12)


# ---------------------------------------------------------------------------------------------- FoundationPose
def test_foundationpose_mesh_units_centring_and_pose_mapping():
    v = np.array([[0, 0, 0], [3000.0, 100, 100], [1000, 50, 20]])
    vc, T_mc, s = foundationpose.prepare_mesh(v)
    assert s == 1e-3 and np.allclose(0.5 * (vc.max(0) + vc.min(0)), 0)
    T_cam_centred = np.eye(4)
    T_cam_centred[:3, :3] = Rotation.from_euler("y", 30, degrees=True).as_matrix()
    T_cam_centred[:3, 3] = [0.1, 0, 0.7]
    T_cam_obj = foundationpose.pose_to_model_frame(T_cam_centred, T_mc)
    p_model = v[1] * s
    np.testing.assert_allclose(T_cam_obj[:3, :3] @ p_model + T_cam_obj[:3, 3],
                               T_cam_centred[:3, :3] @ vc[1] + T_cam_centred[:3, 3], atol=1e-12)
    d = foundationpose.clean_depth(np.array([[np.nan, -1.0, 0.5]]))
    assert d.dtype == np.float32 and d.tolist() == [[0.0, 0.0, 0.5]]


def test_foundationpose_lost_track_mask_iou():
    half = (0.04, 0.03, 0.05)
    intr = default_intrinsics(160, 120)
    T_wo = np.eye(4)
    T_wo[:3, 3] = [0, 0.1, 0.05]
    Tc = look_at([0.0, -0.4, 0.35], [0, 0.1, 0.05])
    _, _, obj = render(Tc, intr, T_wo, half)
    bm = box_mesh(half)
    T_cam_obj = np.linalg.inv(Tc) @ T_wo
    rm = foundationpose.render_mask(np.asarray(bm.vertices), np.asarray(bm.faces), T_cam_obj, intr)
    assert foundationpose.mask_iou(rm, obj) > 0.85  # 160 x 120: the filled outline adds ~1 px
    T_bad = T_cam_obj.copy()
    T_bad[0, 3] += 0.08
    assert foundationpose.mask_iou(foundationpose.render_mask(np.asarray(bm.vertices), np.asarray(bm.faces),
                                                              T_bad, intr), obj) < 0.3


# ------------------------------------------------------------------------------------------------------- HaPTIC
def test_haptic_conversions():
    intr = haptic.default_intrinsics(640, 480)
    assert intr.fx == pytest.approx(800.0) and (intr.cx, intr.cy) == (320.0, 240.0)
    aa = Rotation.random(2 * 16, random_state=0).as_rotvec().reshape(2, 16, 3) * 0.5
    R = Rotation.from_rotvec(aa.reshape(-1, 3)).as_matrix().reshape(2, 16, 3, 3)
    np.testing.assert_allclose(haptic.rotmats_to_hand_pose(R[:, :1], R[:, 1:]), aa.reshape(2, 48), atol=1e-9)
    assert haptic.window_ranges(20, 8, 1) == [(0, 8), (7, 15), (14, 20)]
    assert haptic.window_ranges(8, 8, 1) == [(0, 8)]
    d0, d = haptic.chain_depth(None, np.array([1.0, 1.1]))
    d1, dd = haptic.chain_depth(d0, np.array([2.0, 2.2, 2.3]))
    np.testing.assert_allclose(dd, [1.1, 1.3, 1.4])
    assert d1 == pytest.approx(1.4)
    np.testing.assert_allclose(haptic.flip_box_center_u(np.array([100.0]), 640), [540.0])
    j = np.arange(63, dtype=float).reshape(21, 3)
    hp = np.arange(48, dtype=float).reshape(1, 48) / 100
    jl, hpl, trl = haptic.unflip_left(j, hp, np.array([[0.1, 0.2, 0.3]]))
    np.testing.assert_allclose(jl[:, 0], -j[:, 0])
    np.testing.assert_allclose(hpl.reshape(16, 3), hp.reshape(16, 3) * [1, -1, -1])
    np.testing.assert_allclose(trl, [[-0.1, 0.2, 0.3]])
    op = np.arange(21)[:, None] * np.ones(3)
    m21 = haptic.openpose_to_mano21(op)
    assert m21[0, 0] == 0 and m21[16, 0] == 4 and m21[17, 0] == 8 and m21[1, 0] == 5 and m21[13, 0] == 1


@pytest.mark.parametrize("side", ["right", "left"])
def test_haptic_results_are_read_as_camera_frame_hands(tmp_path, side):
    import pickle

    import torch

    from reisom_core.hand import load_hand_model
    from reisom_core.hand.joints import MANO21_TO_MEDIAPIPE
    from reisom_core.perception.config import HapticConfig

    model = load_hand_model(side, kind="open")
    torch.manual_seed(1)
    pose = torch.randn(1, 48) * 0.3
    transl = torch.tensor([[0.05, -0.02, 0.5]])
    joints = model(pose, torch.zeros(10), transl).joints[0].double().numpy()
    # what HaPTIC saves: right-hand rotations (mirrored back for a left hand), OpenPose-order camera joints
    saved_pose = pose.double().numpy()
    if side == "left":
        saved_pose = (saved_pose.reshape(16, 3) * [1, -1, -1]).reshape(1, 48)
    R = Rotation.from_rotvec(saved_pose.reshape(16, 3)).as_matrix()
    res = {"right": [torch.tensor([side == "right"])], "cJoints": torch.as_tensor(joints[MANO21_TO_MEDIAPIPE][None]),
           "global_orient": torch.as_tensor(R[None, :1]), "hand_pose": torch.as_tensor(R[None, 1:]),
           "betas": torch.zeros(1, 10), "intr": torch.tensor([[500.0, 0, 320], [0, 500.0, 240], [0, 0, 1]])}
    (tmp_path / "00000.jpg.pkl").write_bytes(pickle.dumps(res))
    est = haptic.HapticHandEstimator(HapticConfig(results_dir=str(tmp_path)), side=side)
    est._models[side] = model
    intr = CameraIntrinsics(500.0, 500.0, 320, 240, 640, 480)
    h = est.update(Frame(0, 0.0, np.zeros((480, 640, 3), np.uint8), None, intr))
    assert h.valid and h.side == side and h.source == "haptic"
    np.testing.assert_allclose(h.hand_pose, pose[0].numpy(), atol=1e-5)
    np.testing.assert_allclose(h.transl_cam, transl[0].numpy(), atol=1e-5)
    np.testing.assert_allclose(h.joints_cam, joints, atol=1e-9)
    assert np.isfinite(h.keypoints_2d).all()
    assert not est.update(Frame(1, 0.0, np.zeros((480, 640, 3), np.uint8), None, intr)).valid


def test_weight_lookup_explicit_then_weights_dir(tmp_path, monkeypatch):
    from reisom_core.upstream import find_weights, resolve_hf_weights

    monkeypatch.delenv("REISOM_WEIGHTS_DIR", raising=False)
    with pytest.raises(ModelUnavailableError, match="no weights_dir configured"):
        find_weights("x", None, None, "sam2", ("a.pt",), "get a.pt")
    with pytest.raises(ModelUnavailableError, match="get a.pt"):
        find_weights("x", str(tmp_path / "missing.pt"), None, "sam2", ("a.pt",), "get a.pt")
    (tmp_path / "sam2").mkdir()
    (tmp_path / "sam2" / "a.pt").write_bytes(b"0")
    assert find_weights("x", None, str(tmp_path), "sam2", ("a.pt",), "") == tmp_path / "sam2" / "a.pt"
    monkeypatch.setenv("REISOM_WEIGHTS_DIR", str(tmp_path))
    assert find_weights("x", None, None, "sam2", ("b.pt", "a.pt"), "") == tmp_path / "sam2" / "a.pt"
    (tmp_path / "spatracker_v2").mkdir()
    assert resolve_hf_weights("x", "Org/Model", None, "spatracker_v2", "") == str(tmp_path / "spatracker_v2")
