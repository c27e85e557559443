"""The offline driver on a small exact RGB-D video, the RGB-only refusal, configuration and backend selection."""

import numpy as np
import pytest
from scenes import default_intrinsics, look_at, render
from scipy.spatial.transform import Rotation

from reisom_core.configio import load_yaml
from reisom_core.errors import ConfigError, InputError
from reisom_core.perception import (Frame, ObjectPrompt, PerceptionConfig, build_backends, run_perception_detailed,
                                    select_backends)
from reisom_core.perception.config import canonical_backend

HALF = (0.04, 0.03, 0.05)


def _video(n=10, W=320, H=240):
    intr = default_intrinsics(W, H)
    Tc = look_at([0.0, -0.4, 0.35], [0, 0.1, 0.05])
    frames, gts, masks = [], [], []
    for i in range(n):
        k = max(0, i - 4)  # still for 5 frames (fusion), then slides and turns
        T_wo = np.eye(4)
        T_wo[:3, :3] = Rotation.from_euler("z", 4 * k, degrees=True).as_matrix()
        T_wo[:3, 3] = [0.006 * k, 0.1, 0.05]
        rgb, d, obj = render(Tc, intr, T_wo, HALF)
        frames.append(Frame(i, i / 30, rgb, d, intr))
        gts.append(np.linalg.inv(Tc) @ T_wo)
        masks.append(obj)
    return frames, gts, masks


def test_run_perception_static_camera_fused_object_tracked():
    frames, gts, masks = _video()
    vv, uu = np.nonzero(masks[0])
    prompt = ObjectPrompt(box_xyxy=[uu.min(), vv.min(), uu.max() + 1, vv.max() + 1])
    cfg = load_yaml(PerceptionConfig, None, ["object_model.fusion.frames=4", "scene.odometry.static_check_frames=3"])
    run = run_perception_detailed(frames, prompt, cfg, with_hands=False)
    seq = run.sequence
    assert seq.num_frames == 10 and seq.masks.shape == (10, 240, 320)
    assert run.backends["mask"] == "kcf_depth_band" and run.backends["object_model"] == "tsdf_fusion"
    np.testing.assert_allclose(seq.T_scene_cam, np.eye(4)[None].repeat(10, 0), atol=1e-12)  # static camera
    assert any("static" in w for w in run.warnings)
    ious = [(m & g).sum() / (m | g).sum() for m, g in zip(seq.masks, masks)]
    assert min(ious) > 0.75, ious
    assert seq.obj.valid.all()
    # the object's motion relative to frame 0 matches the truth (the fused model's frame is its own)
    for t in range(10):
        rel_est = seq.obj.T_cam_obj[t] @ np.linalg.inv(seq.obj.T_cam_obj[0])
        rel_gt = gts[t] @ np.linalg.inv(gts[0])
        p = np.array([0.0, 0.0, 0.6, 1.0])  # compare where both move a point near the object
        p = np.append(gts[0][:3, 3], 1.0)
        assert np.linalg.norm((rel_est @ p - rel_gt @ p)[:3]) < 0.006, t
        ang = np.degrees(Rotation.from_matrix(rel_est[:3, :3] @ rel_gt[:3, :3].T).magnitude())
        assert ang < 3.0, (t, ang)
    assert seq.scene_points is not None and len(seq.scene_points) > 100
    assert not seq.hand.valid.any()  # hands not run
    assert set(run.timings_s) == {"mask", "scene", "object_model", "pose"}


def test_rgb_only_input_without_mesh_or_with_a_depth_backend_is_refused_before_any_work():
    """RGB-only frames take the CPU RGB-only default, which needs the object's mesh; a scene backend that takes
    sensor depth, chosen explicitly, is refused naming the ways out."""
    frames, _, _ = _video(2, 64, 48)
    rgb_only = [Frame(f.index, f.stamp_s, f.rgb, None, f.intrinsics) for f in frames]
    with pytest.raises(InputError, match=r"no object mesh.*--mesh"):
        run_perception_detailed(rgb_only, ObjectPrompt(box_xyxy=[10, 10, 30, 30]), PerceptionConfig())
    explicit = select_backends(load_yaml(PerceptionConfig, None, ["object_model.mesh.path=can.ply"]),
                               "scene=rgbd_odometry")
    with pytest.raises(InputError) as exc:
        run_perception_detailed(rgb_only, ObjectPrompt(box_xyxy=[10, 10, 30, 30]), explicit)
    msg = str(exc.value)
    assert "depth topic" in msg and "SpatialTrackerV2" in msg and "scene=spatracker_v2" in msg
    assert "static_camera" in msg
    with pytest.raises(InputError):
        build_backends(PerceptionConfig(), has_depth=False)


def test_backend_selection_and_config():
    cfg = select_backends(PerceptionConfig(), "mask=kcf,hand=mediapipe")
    assert cfg.mask.backend == "kcf" and cfg.scene.backend == "cpu"
    assert canonical_backend("scene", select_backends(cfg, "foundation").scene.backend) == "spatracker_v2"
    with pytest.raises(ConfigError, match="not one of"):
        select_backends(cfg, "mask=watershed")
    with pytest.raises(ConfigError):
        build_backends(load_yaml(PerceptionConfig, None, ["pose.backend=nope"]))
    b = build_backends(select_backends(PerceptionConfig(), "mask=kcf"), stages=("mask",))
    assert b.mask.name == "kcf_depth_band" and b.scene is None
    with pytest.raises(ConfigError, match="motion_prior.kind"):  # the motion prior is the optimizer's
        select_backends(cfg, "motion_prior=egoallo")
    with pytest.raises(InputError, match="prompt"):
        ObjectPrompt()
    with pytest.raises(InputError, match="empty"):
        ObjectPrompt(box_xyxy=[5, 5, 5, 9])
    np.testing.assert_allclose(ObjectPrompt(points_uv=[[20, 30], [40, 35]]).bbox(), [10, 20, 50, 45])


def test_hand_exclusion_follows_the_bones_not_the_hull():
    from reisom_core.perception.driver import hand_exclusion_mask
    from reisom_core.types import HandEstimate

    h = HandEstimate.invalid(0, "right", "test")
    kp = np.zeros((21, 2))
    kp[:, 0] = np.linspace(20, 100, 21)
    kp[:, 1] = 50.0
    kp[16:, 1] = 90.0  # fingertips far below: a wide hull
    h.valid, h.keypoints_2d = True, kp
    m = hand_exclusion_mask([h], (120, 160))
    assert m[50, 60] and not m[70, 95] and not m[5, 5]  # (95, 70) is inside the keypoint hull, off the bones
    assert not hand_exclusion_mask([HandEstimate.invalid(0, "right", "t")], (120, 160)).any()


def test_close_sheet_makes_a_watertight_solid_with_the_seen_surface_in_front():
    import trimesh

    from reisom_core.perception.object_fusion import close_sheet

    grid = trimesh.creation.box(extents=[0.1, 0.1, 0.02])
    front = grid.faces[grid.face_normals[:, 2] < -0.5]  # the face towards a camera looking along +z
    sheet = trimesh.Trimesh(grid.vertices, front, process=True)
    v, f = close_sheet(np.asarray(sheet.vertices), np.asarray(sheet.faces), np.array([0, 0, 1.0]), 0.03)
    solid = trimesh.Trimesh(v, f)
    assert solid.is_watertight and solid.volume == pytest.approx(0.1 * 0.1 * 0.03, rel=1e-6)
    assert solid.bounds[0][2] == pytest.approx(-0.01) and solid.bounds[1][2] == pytest.approx(0.02)


def _hand_keypoints(wrist, up=30.0, spread=24.0) -> np.ndarray:
    """MANO21 2D keypoints of an upright open hand: wrist at ``wrist``, finger bases ``up`` px above it."""
    kp = np.zeros((21, 2))
    wx, wy = wrist
    bases = {1: -0.5, 4: -0.15, 10: 0.2, 7: 0.5}  # index, middle, ring, pinky
    for base, f in bases.items():
        for k in range(3):
            kp[base + k] = (wx + f * spread, wy - up - 10.0 * k)
    kp[13:16] = [(wx - 0.7 * spread, wy - 8.0 - 8.0 * k) for k in range(3)]
    tips = {16: 15, 17: 3, 18: 6, 19: 12, 20: 9}  # tip -> its last joint
    for tip, last in tips.items():
        kp[tip] = kp[last] + (0.0, -10.0)
    kp[0] = wrist
    return kp


def test_hand_exclusion_covers_palm_and_forearm_not_beside_the_fingers():
    from reisom_core.perception.driver import hand_exclusion_mask
    from reisom_core.types import HandEstimate

    h = HandEstimate.invalid(0, "right", "test")
    h.valid, h.keypoints_2d = True, _hand_keypoints((80.0, 100.0))
    m = hand_exclusion_mask([h], (160, 160))
    assert m[85, 80]  # the palm, between the bones
    assert m[130, 80]  # the forearm below the wrist
    assert not m[40, 130] and not m[150, 20]


def test_hand_holding_the_object_at_the_prompt_frame_is_left_out_of_mask_and_mesh():
    """The prompt box covers the object and the hand holding it; the hand's pixels stay out of the mask from the
    prompt's frame on, so the fused mesh is the object's size."""
    from reisom_core.perception.driver import hand_exclusion_mask
    from reisom_core.types import HandEstimate

    frames, _, masks = _video(6)
    vv, uu = np.nonzero(masks[0])
    x0, y0, x1, y1 = uu.min(), vv.min(), uu.max() + 1, vv.max() + 1
    # a "hand" over the left third of the object, in every frame (it holds it)
    kp = _hand_keypoints((x0 + 0.15 * (x1 - x0), y1 - 5.0), up=0.35 * (y1 - y0), spread=0.3 * (x1 - x0))

    class FakeHands:
        name = "fake_hand"

        def update_all(self, frame):
            h = HandEstimate.invalid(frame.index, "right", "fake_hand")
            h.valid, h.keypoints_2d, h.confidence = True, kp.copy(), 1.0
            return [h]

    cfg = load_yaml(PerceptionConfig, None, ["object_model.fusion.frames=4", "scene.odometry.static_check_frames=3"])
    backends = build_backends(cfg, stages=("mask", "scene", "object_model", "pose"))
    backends.hand = FakeHands()
    hand_px = hand_exclusion_mask(FakeHands().update_all(frames[0]), masks[0].shape)
    assert (hand_px & masks[0]).sum() > 0.1 * masks[0].sum()  # the hand does cover part of the object
    run = run_perception_detailed(frames, ObjectPrompt(box_xyxy=[x0, y0, x1, y1]), cfg, backends=backends)
    for m in run.sequence.masks:
        assert not (m & hand_px).any()  # the prompt's frame (0) included
    # the mesh fused from those masks is no larger than the object (extent 8x6x10 cm, seen from one side)
    ext = np.ptp(run.model.vertices_obj, axis=0)
    assert ext.max() < 2 * max(HALF) * 1.15, ext
