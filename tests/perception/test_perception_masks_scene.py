"""CPU mask tracker and RGB-D odometry scene on exact synthetic RGB-D frames."""

import numpy as np
from scenes import default_intrinsics, look_at, render

from reisom_core.perception.config import BoxMaskConfig, OdometryConfig
from reisom_core.perception.masks_box import BoxDepthMaskTracker
from reisom_core.types import Frame, ObjectPrompt
from reisom_core.perception.scene_odometry import RgbdOdometryScene, motion_magnitude


def _iou(a, b):
    return (a & b).sum() / max((a | b).sum(), 1)


def _T_obj(x):
    T = np.eye(4)
    T[:3, 3] = [x, 0.1, 0.05]
    return T


def test_box_tracker_follows_moving_object_and_reports_loss():
    intr = default_intrinsics(160, 120)
    Tc = look_at([0.0, -0.4, 0.35], [0, 0.1, 0.05])
    tr = BoxDepthMaskTracker(BoxMaskConfig())
    ious = []
    for i in range(8):
        rgb, d, obj = render(Tc, intr, _T_obj(0.004 * i))
        f = Frame(i, i / 30, rgb, d, intr)
        if i == 0:
            vv, uu = np.nonzero(obj)
            m = tr.reset(f, ObjectPrompt(box_xyxy=[uu.min(), vv.min(), uu.max() + 1, vv.max() + 1]))
        else:
            m = tr.update(f)
        assert not m.lost
        assert m.mask.dtype == bool and m.mask.shape == (120, 160)
        ious.append(_iou(m.mask, obj))
    assert min(ious) > 0.8, ious
    # the object leaves the view: the mask is reported lost within a few frames
    lost = []
    for i in range(8, 12):
        rgb, d, obj = render(Tc, intr, _T_obj(5.0))
        lost.append(tr.update(Frame(i, i / 30, rgb, d, intr)).lost)
    assert any(lost)


def test_odometry_tracks_a_moving_camera_and_builds_the_floor_plane():
    intr = default_intrinsics(320, 240)
    sc = RgbdOdometryScene(OdometryConfig(cloud_every=1))
    T0 = look_at([0.0, -0.5, 0.4], [0, 0.1, 0.05])
    for i in range(6):
        T = look_at([0.01 * i, -0.5 + 0.004 * i, 0.4], [0.005 * i, 0.1, 0.05])
        rgb, d, _ = render(T, intr)
        est = sc.update(Frame(i, i / 30, rgb, d, intr))
        err_t, err_r = motion_magnitude(np.linalg.inv(np.linalg.inv(T0) @ T) @ est.T_scene_cam)
        assert err_t < 0.003 and err_r < 0.3, (i, err_t, err_r)
    assert est.static is False
    pts, cols = sc.cloud()
    assert len(pts) > 500 and cols.shape == pts.shape
    n, d = sc.support_plane()
    n_floor_scene = (np.linalg.inv(T0)[:3, :3] @ np.array([0, 0, 1.0]))
    assert abs(abs(n @ n_floor_scene) - 1) < 0.01  # the dominant plane is the floor


def test_static_camera_is_detected_and_fixed_to_identity():
    intr = default_intrinsics(160, 120)
    T = look_at([0.0, -0.5, 0.4], [0, 0.1, 0.05])
    rgb, d, _ = render(T, intr)
    sc = RgbdOdometryScene(OdometryConfig(static_check_frames=4))
    for i in range(6):
        est = sc.update(Frame(i, i / 30, rgb, d, intr))
        np.testing.assert_allclose(est.T_scene_cam, np.eye(4), atol=1e-12)
    assert est.static and sc.static
