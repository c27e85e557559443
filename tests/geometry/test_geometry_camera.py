"""Camera projection, depth back-projection (the paper's sec. 3.2 formula), voxel downsampling."""

import numpy as np
import torch

from reisom_core.geometry import camera, se3, so3
from reisom_core.types import CameraIntrinsics

INTR = CameraIntrinsics(fx=500.0, fy=480.0, cx=319.5, cy=239.5, width=640, height=480)


def test_project_and_rays_round_trip():
    rng = np.random.default_rng(0)
    p = np.c_[rng.uniform(-0.3, 0.3, (100, 2)), rng.uniform(0.3, 2.0, 100)]
    uv, z = camera.project(p, INTR)
    np.testing.assert_allclose(z, p[:, 2])
    np.testing.assert_allclose(uv[:, 0], 500 * p[:, 0] / p[:, 2] + 319.5)
    rays = camera.pixel_rays(uv, INTR)
    np.testing.assert_allclose(rays * z[:, None], p, atol=1e-12)
    uvt, zt = camera.project(torch.from_numpy(p), INTR.K)
    np.testing.assert_allclose(uvt.numpy(), uv)
    # differentiable
    pt = torch.from_numpy(p).requires_grad_(True)
    camera.project(pt, INTR)[0].sum().backward()
    assert torch.isfinite(pt.grad).all()
    ok = camera.in_image(uv, z, INTR)
    assert ok.dtype == bool and ok.shape == (100,)


def test_backprojection_equals_paper_formula():
    rng = np.random.default_rng(1)
    intr = INTR.scaled(160, 120)
    depth = rng.uniform(0.5, 3.0, (intr.height, intr.width))
    depth[10:20, 30:40] = 0.0
    depth[100, 100] = np.nan
    # world-to-camera extrinsics [R | t] as the paper states them
    R = so3.axis_angle_to_matrix(np.array([0.2, -0.4, 0.1]))
    t = np.array([0.3, -0.1, 1.2])
    T_cam_scene = se3.make_T(R, t)
    T_scene_cam = se3.invert_T(T_cam_scene)
    pts, pix, _ = camera.depth_to_points(depth, intr, T_scene_cam)
    u, v = pix[:, 0], pix[:, 1]
    assert len(pts) == intr.width * intr.height - 100 - 1
    D = depth[v, u]
    uv1 = np.stack([u, v, np.ones_like(u)], 0).astype(float)
    paper = (R.T @ (D * (np.linalg.inv(intr.K) @ uv1) - t[:, None])).T
    np.testing.assert_allclose(pts, paper, atol=1e-12)
    # point map agrees and marks invalid pixels
    pm, valid = camera.backproject_depth(depth, intr)
    assert not valid[15, 35] and not valid[100, 100] and valid[0, 0]
    assert np.isnan(pm[15, 35]).all()
    # projecting camera points back gives the pixel
    uvp, _ = camera.project(pm[valid], intr)
    vv, uu = np.nonzero(valid)
    np.testing.assert_allclose(uvp, np.stack([uu, vv], -1), atol=1e-9)


def test_depth_to_points_mask_stride_colors():
    depth = np.ones((8, 10))
    rgb = np.full((8, 10, 3), 255, np.uint8)
    mask = np.zeros((8, 10), bool)
    mask[:4] = True
    intr = CameraIntrinsics(10, 10, 4.5, 3.5, 10, 8)
    pts, pix, col = camera.depth_to_points(depth, intr, mask=mask, colors=rgb, stride=2)
    assert len(pts) == 2 * 5
    np.testing.assert_allclose(col, 1.0)
    assert (pix[:, 1] % 2 == 0).all() and (pix[:, 1] < 4).all()


def test_voxel_downsample():
    rng = np.random.default_rng(2)
    centres = np.array([[0.05, 0.05, 0.05], [0.25, 0.05, 0.05], [0.05, 0.35, 0.15]])
    pts = np.concatenate([c + rng.uniform(-0.04, 0.04, (100, 3)) for c in centres])
    cols = np.concatenate([np.full((100, 3), i / 3.0) for i in range(3)])
    pts = np.vstack([pts, [[np.nan, 0, 0]]])
    cols = np.vstack([cols, [[9, 9, 9]]])
    out, oc = camera.voxel_downsample(pts, 0.1, cols)
    assert out.shape == (3, 3)
    order = np.argsort(out[:, 0] + 10 * out[:, 1])
    for k, i in enumerate(order):
        np.testing.assert_allclose(out[i], pts[k * 100:(k + 1) * 100].mean(0), atol=1e-12)
        np.testing.assert_allclose(oc[i], k / 3.0)


def test_look_at_puts_the_target_on_the_optical_axis_with_up_up():
    from reisom_core.geometry.camera import look_at
    from reisom_core.geometry.se3 import invert_T, transform_points

    eye, target = np.array([0.5, -0.4, 0.6]), np.array([0.0, 0.1, 0.05])
    T_world_cam = look_at(eye, target)
    assert np.allclose(T_world_cam[:3, :3].T @ T_world_cam[:3, :3], np.eye(3)) and np.linalg.det(T_world_cam[:3, :3]) > 0
    p_cam = transform_points(invert_T(T_world_cam), target[None])[0]
    assert np.allclose(p_cam[:2], 0.0, atol=1e-12) and np.isclose(p_cam[2], np.linalg.norm(target - eye))
    # a point above the target (world +z) appears above it in the image (camera -y)
    assert transform_points(invert_T(T_world_cam), (target + [0, 0, 0.1])[None])[0, 1] < 0
