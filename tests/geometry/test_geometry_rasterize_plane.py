"""CPU mask/depth rendering against analytic projections, and the RANSAC support-plane fit."""

import numpy as np
import trimesh

from reisom_core.geometry import fit_plane_ransac, render_depth, render_mask, rotation_normal_to_z
from reisom_core.types import CameraIntrinsics

INTR = CameraIntrinsics(fx=600.0, fy=600.0, cx=319.5, cy=239.5, width=640, height=480)


def _iou(a, b):
    return (a & b).sum() / (a | b).sum()


def _pixel_grid():
    v, u = np.mgrid[0:INTR.height, 0:INTR.width]
    return u.astype(float), v.astype(float)


def test_sphere_mask_matches_analytic_projection_and_depth():
    r, c = 0.05, np.array([0.03, -0.02, 0.5])
    m = trimesh.creation.icosphere(subdivisions=5, radius=r)
    mask = render_mask(np.asarray(m.vertices) + c, m.faces, INTR)
    # analytic: the pixel ray hits the sphere iff its distance to the centre is < r
    u, v = _pixel_grid()
    d = np.stack([(u - INTR.cx) / INTR.fx, (v - INTR.cy) / INTR.fy, np.ones_like(u)], -1)
    d /= np.linalg.norm(d, axis=-1, keepdims=True)
    tca = d @ c
    dist2 = c @ c - tca**2
    truth = dist2 < r * r
    assert _iou(mask, truth) > 0.98
    np.testing.assert_array_equal(render_mask(np.asarray(m.vertices) + c, m.faces, INTR, cull_back_faces=True), mask)
    depth, hit = render_depth(np.asarray(m.vertices) + c, m.faces, INTR)
    assert _iou(hit, truth) > 0.98
    both = hit & truth
    t_hit = tca - np.sqrt(np.clip(r * r - dist2, 0, None))
    z_true = (t_hit[..., None] * d)[..., 2]
    assert np.abs(depth[both] - z_true[both]).max() < 1e-3  # tessellation of the sphere


def test_box_mask_and_near_plane_clipping():
    m = trimesh.creation.box(extents=(0.1, 0.08, 0.06))
    v = np.asarray(m.vertices) + [0.0, 0.0, 0.4]
    mask = render_mask(v, m.faces, INTR)
    # front face at z = 0.37 is the silhouette: x in +-0.05, y in +-0.04
    u, vv = _pixel_grid()
    x, y = (u - INTR.cx) / INTR.fx * 0.37, (vv - INTR.cy) / INTR.fy * 0.37
    truth = (np.abs(x) < 0.05) & (np.abs(y) < 0.04)
    assert _iou(mask, truth) > 0.98
    # a big box straddling the camera plane: the part in front covers the whole view
    big = trimesh.creation.box(extents=(10.0, 10.0, 2.0))
    assert render_mask(np.asarray(big.vertices) + [0, 0, 0.5], big.faces, INTR).all()
    # behind the camera: empty
    assert not render_mask(v - [0, 0, 1.0], m.faces, INTR).any()


def test_fit_plane_ransac_table_with_clutter():
    rng = np.random.default_rng(0)
    n_true = np.array([0.1, -0.9, -0.2])
    n_true /= np.linalg.norm(n_true)
    d_true = 0.7
    # table points: random points on the plane + 3 mm noise
    a = np.cross(n_true, [1, 0, 0])
    a /= np.linalg.norm(a)
    b = np.cross(n_true, a)
    st = rng.uniform(-0.5, 0.5, (4000, 2))
    table = -d_true * n_true + st[:, :1] * a + st[:, 1:] * b + rng.normal(0, 0.003, (4000, 1)) * n_true
    clutter = rng.uniform(-0.5, 0.5, (1500, 3)) + [0, -0.3, 0]
    pts = np.vstack([table, clutter])
    n, d, inl = fit_plane_ransac(pts, threshold_m=0.01, up_hint=-n_true, return_inliers=True)
    assert np.dot(n, -n_true) > 0.999  # oriented toward the hint
    np.testing.assert_allclose(n @ table.T + d, 0, atol=0.015)
    assert inl[:4000].mean() > 0.95
    R = rotation_normal_to_z(n)
    np.testing.assert_allclose(R @ n, [0, 0, 1], atol=1e-12)
    np.testing.assert_allclose(np.linalg.det(R), 1.0, atol=1e-12)
