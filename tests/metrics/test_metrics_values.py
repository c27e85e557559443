"""Each metric against hand-computed cases: cube overlap volume, sphere-in-box depth, jerk of polynomials,
MPJPE/MRPE with known offsets and invisible frames."""

import numpy as np
import pytest
import trimesh

from reisom_core.errors import InputError
from reisom_core.geometry import se3, so3
from reisom_core.geometry.sdf import MeshDistance
from reisom_core.metrics import (METRIC_KEYS, compute_metrics, intersection_volume_cm3,
                                 intersection_volume_voxel_cm3, jerk_magnitude, mpjpe_mm, mrpe_mm,
                                 penetration_depth_mm, per_frame_root_error_mm)


def _box(extents, centre=(0, 0, 0)):
    m = trimesh.creation.box(extents=extents)
    return np.asarray(m.vertices) + centre, np.asarray(m.faces)


def test_mpjpe_root_aligned_and_invisible_frames_excluded():
    rng = np.random.default_rng(0)
    gt = rng.normal(size=(5, 21, 3)) * 0.05
    pred = gt + np.array([1.0, 2.0, 3.0])  # a pure translation: 0 after root alignment
    assert mpjpe_mm(pred, gt) == pytest.approx(0.0, abs=1e-9)
    pred = gt.copy()
    pred[:, 1:] += np.array([0.0, 0.003, 0.004])  # every non-root joint off by 5 mm
    assert mpjpe_mm(pred, gt) == pytest.approx(5.0 * 20 / 21)
    pred[2, 1:] += 1.0  # a wild frame, not visible
    vis = np.array([True, True, False, True, True])
    assert mpjpe_mm(pred, gt, vis) == pytest.approx(5.0 * 20 / 21)
    assert np.isnan(mpjpe_mm(pred, gt, np.zeros(5, bool)))


def test_mrpe_first_visible_frame_alignment():
    gt = np.zeros((4, 3))
    gt[:, 0] = [0.0, 0.01, 0.02, 0.03]
    pred = gt + [0.5, 0.5, 0.5]  # constant offset: removed by the first-frame alignment
    assert mrpe_mm(pred, gt) == pytest.approx(0.0, abs=1e-9)
    pred = gt.copy()
    pred[:, 1] = [0.0, 0.002, 0.004, 0.006]  # drifts 2 mm per frame
    assert mrpe_mm(pred, gt) == pytest.approx((0 + 2 + 4 + 6) / 4)
    # first frame invisible: align at frame 1 instead
    vis = np.array([False, True, True, True])
    pred2 = pred.copy()
    pred2[0] += 10.0
    assert mrpe_mm(pred2, gt, vis) == pytest.approx((0 + 2 + 4) / 3)
    # the per-frame curve the plots draw is MRPE's term: NaN where invisible, its mean is MRPE
    per = per_frame_root_error_mm(pred2, gt, vis)
    assert np.isnan(per[0]) and per[1:] == pytest.approx([0.0, 2.0, 4.0])
    assert np.nanmean(per) == pytest.approx(mrpe_mm(pred2, gt, vis))
    assert np.isnan(per_frame_root_error_mm(pred2, gt, np.zeros(4, bool))).all()


def test_intersection_volume_of_two_cubes_exact_and_voxel():
    a = _box((0.1, 0.1, 0.1))  # 10 cm cubes
    b = _box((0.1, 0.1, 0.1), (0.03, 0.02, 0.01))
    expected = 7.0 * 8.0 * 9.0  # cm^3
    assert intersection_volume_cm3(*a, *b) == pytest.approx(expected, rel=1e-9)
    assert intersection_volume_voxel_cm3(*a, *b, pitch_m=2e-3) == pytest.approx(expected, rel=0.02)
    far = _box((0.1, 0.1, 0.1), (0.5, 0, 0))
    assert intersection_volume_cm3(*a, *far) == 0.0
    assert intersection_volume_voxel_cm3(*a, *far) == 0.0
    # small rotated cube fully inside: its own volume
    R = so3.axis_angle_to_matrix(np.array([0.3, 0.2, 0.1]))
    cv, cf = _box((0.02, 0.02, 0.02))
    assert intersection_volume_cm3(cv @ R.T, cf, *a) == pytest.approx(8.0, rel=1e-9)


def test_intersection_volume_invalid_mesh_raises_or_falls_back():
    a = _box((0.1, 0.1, 0.1))
    fine = trimesh.creation.box(extents=(0.1, 0.1, 0.1)).subdivide().subdivide().subdivide()
    bv = np.asarray(fine.vertices) + (0.03, 0.02, 0.01)
    open_faces = np.asarray(fine.faces)[:-2]  # two small triangles missing: a hole, not closed
    with pytest.raises(InputError, match="hand mesh"):
        intersection_volume_cm3(bv, open_faces, *a)
    v = intersection_volume_cm3(bv, open_faces, *a, on_invalid="voxel", voxel_pitch_m=2e-3)
    assert v == pytest.approx(7 * 8 * 9, rel=0.05)
    with pytest.raises(InputError):
        intersection_volume_cm3(np.zeros((3, 2)), np.zeros((1, 3), int), *a)


def test_penetration_depth_sphere_pushed_into_box():
    bv, bf = _box((0.2, 0.2, 0.1))  # top face at z = 0.05
    sphere = trimesh.creation.icosphere(subdivisions=4, radius=0.02)
    sv = np.asarray(sphere.vertices)
    md = MeshDistance(bv, bf)
    # sphere centre 12 mm above the top face, radius 20 mm: lowest point 8 mm inside
    verts = sv + [0.0, 0.0, 0.05 + 0.012]
    assert penetration_depth_mm(verts, md) == pytest.approx(8.0, abs=0.05)
    assert penetration_depth_mm(verts, (bv, bf)) == pytest.approx(8.0, abs=0.05)
    assert penetration_depth_mm(verts + [0, 0, 0.05], md) == 0.0
    batch = np.stack([verts, verts + [0, 0, 0.05], verts - [0, 0, 0.003]])
    np.testing.assert_allclose(penetration_depth_mm(batch, md), [8.0, 0.0, 11.0], atol=0.05)


def test_jerk_of_polynomials():
    fps = 30.0
    t = np.arange(40) / fps
    J = 3
    lin = np.zeros((40, J, 3))
    lin[..., 0] = 0.5 * t[:, None]
    assert jerk_magnitude(lin, fps) == pytest.approx(0.0, abs=1e-9)
    quad = np.zeros((40, J, 3))
    quad[..., 1] = 2.0 * t[:, None] ** 2 + 0.1 * t[:, None]
    assert jerk_magnitude(quad, fps) == pytest.approx(0.0, abs=1e-6)
    c = 0.7
    cub = np.zeros((40, J, 3))
    cub[..., 2] = c * t[:, None] ** 3  # jerk 6c m/s^3 -> 0.6c in 10 m/s^3
    assert jerk_magnitude(cub, fps) == pytest.approx(6 * c / 10.0, rel=1e-6)
    # only windows inside the selected frames count
    sel = np.zeros(40, bool)
    sel[10:20] = True
    mixed = lin.copy()
    mixed[25:] += 1.0  # a jump outside the selection
    assert jerk_magnitude(mixed, fps, sel) == pytest.approx(0.0, abs=1e-9)
    assert np.isnan(jerk_magnitude(lin[:3], fps))
    sparse = np.zeros(40, bool)
    sparse[::2] = True
    assert np.isnan(jerk_magnitude(lin, fps, sparse))


def _hand_like_box(T):
    """A stand-in 'closed hand' (a 4x4x4 cm cube) moving through a 10 cm cube object."""
    hv, hf = _box((0.04, 0.04, 0.04))
    x = np.linspace(-0.2, 0.0, T)  # ends with the small cube's centre at the object centre
    return np.stack([hv + [xi, 0, 0] for xi in x]), hf, x


def test_compute_metrics_keys_values_and_nan_rules():
    T = 12
    hv, hf, x = _hand_like_box(T)
    ov, of = _box((0.1, 0.1, 0.1))
    # the object at a non-trivial pose: put everything in the world through T_world_obj
    T_world_obj = np.repeat(se3.make_T(so3.axis_angle_to_matrix(np.array([0, 0, 0.5])), np.array([1, 2, 0.0]))[None],
                            T, 0)
    hv_world = se3.transform_points(T_world_obj, hv)
    rng = np.random.default_rng(0)
    gt = rng.normal(size=(T, 21, 3)) * 0.05
    pred = gt.copy()
    inter = np.zeros(T, bool)
    inter[6:] = True
    m = compute_metrics(pred, gt, None, inter, 30.0, hv_world, hf, ov, of, T_world_obj)
    assert tuple(m) == METRIC_KEYS
    assert m["mpjpe_mm"] == pytest.approx(0.0, abs=1e-9) and m["mrpe_mm"] == pytest.approx(0.0, abs=1e-9)
    # expected per-frame overlap of the 4 cm cube [x-0.02, x+0.02] with [-0.05, 0.05] along x
    ov_len = np.clip(np.minimum(x + 0.02, 0.05) - np.maximum(x - 0.02, -0.05), 0, None)
    iv = ov_len[inter] * 0.04 * 0.04 * 1e6
    assert m["iv_mean_cm3"] == pytest.approx(iv.mean(), rel=1e-6)
    assert m["iv_max_cm3"] == pytest.approx(iv.max(), rel=1e-6)
    # deepest cube corner inside: distance to the nearest face of the big cube
    depth = np.where(x + 0.02 > -0.05, np.minimum(0.05 + (x + 0.02), 0.03), 0.0) * 1000
    assert m["id_mean_mm"] == pytest.approx(depth[inter].mean(), abs=0.01)
    assert m["id_max_mm"] == pytest.approx(depth[inter].max(), abs=0.01)
    assert m["jm"] == pytest.approx(jerk_magnitude(pred[6:], 30.0))
    # no interaction frames: physics + jerk undefined
    m0 = compute_metrics(pred, gt, None, np.zeros(T, bool), 30.0, hv_world, hf, ov, of, T_world_obj)
    assert np.isnan([m0["iv_mean_cm3"], m0["id_max_mm"], m0["jm"]]).all() and m0["mpjpe_mm"] == 0.0
    # no meshes: only pose + jerk
    m1 = compute_metrics(pred, gt, None, inter, 30.0, None, None, None, None, None)
    assert np.isnan(m1["iv_mean_cm3"]) and not np.isnan(m1["jm"])
    # stride
    m2 = compute_metrics(pred, gt, None, inter, 30.0, hv_world, hf, ov, of, T_world_obj, frame_stride=2)
    assert m2["iv_max_cm3"] == pytest.approx(iv[::2].max(), rel=1e-6)


def test_compute_metrics_open_object_mesh_falls_back_to_voxels():
    T = 4
    hv, hf, x = _hand_like_box(T)
    fine = trimesh.creation.box(extents=(0.1, 0.1, 0.1)).subdivide().subdivide()
    ov, of = np.asarray(fine.vertices), np.asarray(fine.faces)[:-1]  # one small triangle missing
    Two = np.repeat(np.eye(4)[None], T, 0)
    j = np.zeros((T, 21, 3))
    m = compute_metrics(j, j, None, None, 30.0, hv, hf, ov, of, Two)
    ov_len = np.clip(np.minimum(x + 0.02, 0.05) - np.maximum(x - 0.02, -0.05), 0, None)
    assert m["iv_max_cm3"] == pytest.approx((ov_len * 0.04 * 0.04 * 1e6).max(), rel=0.05)
    with pytest.raises(InputError, match="object mesh"):
        compute_metrics(j, j, None, None, 30.0, hv, hf, ov, of, Two, iv_on_invalid="raise")
