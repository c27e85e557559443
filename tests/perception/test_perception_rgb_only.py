"""The CPU RGB-only default's parts: the silhouette pose of a given mesh against a known pose, GrabCut masks that
follow a moving object, the static-camera check (and its refusal of a moving camera), the resting support plane."""

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from reisom_core.errors import InputError
from reisom_core.geometry.rasterize import render_mask
from reisom_core.geometry.resting_plane import plane_points, resting_support_plane
from reisom_core.perception.config import GrabCutMaskConfig, PerceptionConfig, StaticCameraConfig
from reisom_core.perception.masks_grabcut import GrabCutMaskTracker
from reisom_core.perception.pose_silhouette import SilhouettePoseTracker
from reisom_core.perception.scene_static import CameraMovedError, StaticCameraScene
from reisom_core.types import CameraIntrinsics, Frame, MaskEstimate, ObjectModel, ObjectPrompt

K = CameraIntrinsics(600.0, 600.0, 320.0, 240.0, 640, 480)


def _box_mesh(size=(0.12, 0.07, 0.04)):
    import trimesh

    m = trimesh.creation.box(extents=size)
    return np.asarray(m.vertices, float), np.asarray(m.faces, np.int64)


def _T(rotvec, t):
    T = np.eye(4)
    T[:3, :3] = Rotation.from_rotvec(rotvec).as_matrix()
    T[:3, 3] = t
    return T


@pytest.mark.slow
def test_silhouette_pose_of_a_given_mesh_recovers_a_known_pose():
    """Registration from the mask alone puts an asymmetric box within a centimetre of its true pose (depth from
    the mesh's size), tracking follows it over frames, and a mask the mesh cannot explain is reported lost."""
    v, f = _box_mesh()
    model = ObjectModel(v, f, "test box")
    tracker = SilhouettePoseTracker()
    T_true = _T([0.4, -0.7, 0.3], [0.04, -0.02, 0.65])
    for i in range(4):
        if i:
            T_true = _T(np.array([0.04, 0.02, -0.03]), [0.004, 0.002, 0.006]) @ T_true
        mask = render_mask(v @ T_true[:3, :3].T + T_true[:3, 3], f, K)
        est = tracker.update(Frame(i, i / 30, np.zeros((480, 640, 3), np.uint8), None, K),
                             MaskEstimate(i, mask, False, 1.0), model)
        assert not est.lost and est.reregistered == (i == 0)
        t_err = np.linalg.norm(est.T_cam_obj[:3, 3] - T_true[:3, 3])
        assert t_err < 0.012, (i, t_err)
        # a box has 4 symmetric poses: the nearest one counts
        R_err = min(Rotation.from_matrix(est.T_cam_obj[:3, :3] @ S @ T_true[:3, :3].T).magnitude()
                    for S in (np.diag(d) for d in ([1, 1, 1], [1, -1, -1], [-1, 1, -1], [-1, -1, 1])))
        assert np.degrees(R_err) < 10.0, (i, np.degrees(R_err))
    # a thin ring is no box: the silhouette check reports the frame lost, with the last good pose
    yy, xx = np.mgrid[:480, :640]
    r = np.hypot(xx - 330, yy - 230)
    ring = (r > 80) & (r < 86)
    last = est.T_cam_obj
    est = tracker.update(Frame(9, 0.3, np.zeros((480, 640, 3), np.uint8), None, K), MaskEstimate(9, ring, False, 1.0),
                         model)
    assert est.lost and np.allclose(est.T_cam_obj, last)


def _texture(seed=0, shape=(480, 640)):
    import cv2

    rng = np.random.default_rng(seed)
    small = rng.integers(0, 255, (shape[0] // 8, shape[1] // 8, 3), dtype=np.uint8)
    return cv2.resize(small, shape[::-1], interpolation=cv2.INTER_CUBIC)


def test_static_camera_check_passes_a_still_view_and_refuses_a_moving_one():
    bg = _texture(1)
    rng = np.random.default_rng(2)
    still = StaticCameraScene()
    for i in range(5):
        noisy = np.clip(bg.astype(int) + rng.normal(0, 2, bg.shape), 0, 255).astype(np.uint8)
        cam = still.update(Frame(i, i / 30, noisy, None, K))
        assert cam.static and np.allclose(cam.T_scene_cam, np.eye(4))
    assert still.checked and still.max_shift_px < 0.5
    assert still.cloud()[0].shape == (0, 3) and still.support_plane() is None
    moving = StaticCameraScene(StaticCameraConfig(max_background_shift_px=2.0))
    moving.update(Frame(0, 0.0, bg, None, K))
    moving.update(Frame(1, 1 / 30, np.roll(bg, 1, axis=1), None, K))  # 1 px: within the tolerance
    with pytest.raises(CameraMovedError) as exc:
        moving.update(Frame(2, 2 / 30, np.roll(bg, 6, axis=1), None, K))
    msg = str(exc.value)
    assert isinstance(exc.value, InputError) and "frame 2" in msg and "scene=spatracker_v2" in msg
    assert "moving camera" in msg


def test_grabcut_masks_follow_a_moving_object_and_leave_the_hand_out():
    bg = (_texture(3) * 0.5 + 60).astype(np.uint8)  # a dull background
    yy, xx = np.mgrid[:480, :640]
    tracker = GrabCutMaskTracker(GrabCutMaskConfig())
    ious = []
    for i in range(8):
        cx, cy = 250 + 6 * i, 220 + 3 * i
        obj = ((xx - cx) / 45.0) ** 2 + ((yy - cy) / 30.0) ** 2 < 1.0
        img = bg.copy()
        img[obj] = (200, 40, 40)
        frame = Frame(i, i / 30, img, None, K)
        if i == 0:
            est = tracker.reset(frame, ObjectPrompt(box_xyxy=np.array([cx - 55, cy - 40, cx + 55, cy + 40])))
        else:
            hand = (np.abs(xx - cx) < 10) & (np.abs(yy - cy) < 60) if i == 7 else None
            est = tracker.update(frame, exclude_mask=hand)
            if hand is not None:
                assert not (est.mask & hand).any()
                obj = obj & ~hand
        assert not est.lost
        ious.append((est.mask & obj).sum() / (est.mask | obj).sum())
    assert min(ious) > 0.85, ious


def test_resting_plane_is_the_face_the_object_stands_on():
    import trimesh

    can = trimesh.creation.cylinder(radius=0.05, height=0.14, sections=32)
    v = np.asarray(can.vertices)
    up = np.array([0.0, -1.0, 0.0])  # camera up (image -y), the camera level with the table
    standing = _T(Rotation.from_euler("x", 90, degrees=True).as_rotvec(), [0.0, 0.1, 0.8])  # axis along y
    n, d = resting_support_plane(v, standing, up)
    assert n @ up > 0.999 and abs(d - 0.17) < 1e-3  # the plane y = 0.1 + 0.07
    lying = _T([0.0, 0.0, 0.0], [0.0, 0.1, 0.8])  # axis along the viewing direction: on its side
    n, d = resting_support_plane(v, lying, up)
    assert n @ up > 0.99 and abs(d - 0.15) < 3e-3  # the plane y = 0.1 + 0.05
    tilted = Rotation.from_euler("z", 20, degrees=True).as_matrix()  # a tilted table: the base says so
    T = standing.copy()
    T[:3, :3] = tilted @ T[:3, :3]
    n, _ = resting_support_plane(v, T, up)
    assert np.degrees(np.arccos(min(1.0, n @ (tilted @ up)))) < 1.0
    pts = plane_points(n, d, T[:3, 3], 0.2)
    assert len(pts) > 1000 and np.abs(pts @ n + d).max() < 1e-9
    with pytest.raises(InputError, match="vertices"):
        resting_support_plane(v[:3], standing, up)


def test_rgb_only_config_swaps_only_the_cpu_stages():
    from reisom_core.perception.backends import require_depth_source, rgb_only_config
    from reisom_core.perception.config import select_backends

    cfg = rgb_only_config(PerceptionConfig())
    assert (cfg.mask.backend, cfg.scene.backend, cfg.pose.backend, cfg.hand.backend) == \
        ("grabcut", "static_camera", "silhouette", "cpu")
    require_depth_source(cfg, has_depth=False)
    keep = rgb_only_config(select_backends(PerceptionConfig(), "mask=kcf"))
    assert keep.mask.backend == "kcf" and keep.scene.backend == "static_camera"
    foundation = select_backends(PerceptionConfig(), "foundation")
    assert rgb_only_config(foundation) is foundation  # depth is estimated there
