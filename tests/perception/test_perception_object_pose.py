"""Object models (mesh file, TSDF fusion) and the ICP pose tracker against exact synthetic depth."""

import numpy as np
import pytest
import trimesh
from scenes import box_mesh, default_intrinsics, look_at, render
from scipy.spatial.transform import Rotation

from reisom_core.errors import ConfigError, InputError
from reisom_core.perception.config import FusionConfig, IcpPoseConfig, MeshFileConfig
from reisom_core.perception.object_fusion import TsdfFusionModeler
from reisom_core.perception.object_mesh import MeshFileModeler, load_object_mesh
from reisom_core.perception.pose_icp import IcpPoseTracker
from reisom_core.types import CameraEstimate, Frame, MaskEstimate, ObjectModel

HALF = (0.04, 0.03, 0.05)
BOX_SYMMETRIES = [np.eye(3)] + [Rotation.from_euler(a, 180, degrees=True).as_matrix() for a in "xyz"]


def pose_error(T_est, T_gt, symmetries=(np.eye(3),)):
    """(translation m, rotation deg), the rotation up to the object's symmetries."""
    dt = np.linalg.norm(T_est[:3, 3] - T_gt[:3, 3])
    dr = min(np.degrees(Rotation.from_matrix(T_gt[:3, :3].T @ T_est[:3, :3] @ S.T).magnitude()) for S in symmetries)
    return dt, dr


def test_mesh_file_in_millimetres_is_scaled_repaired_and_centred(tmp_path):
    box = trimesh.creation.box(extents=[80.0, 60.0, 3000.0])  # 3 m across: must be millimetres
    box.apply_translation([100.0, 0, 0])
    open_box = trimesh.Trimesh(box.vertices, box.faces[:-2])  # remove one face pair: not watertight
    path = tmp_path / "obj.ply"
    open_box.export(path)
    model = load_object_mesh(path)
    assert model.scale_applied == pytest.approx(1e-3)
    assert any("millimetres" in w for w in model.warnings) and any("pymeshfix" in w for w in model.warnings)
    mesh = trimesh.Trimesh(model.vertices_obj, model.faces)
    assert mesh.is_watertight
    np.testing.assert_allclose(mesh.extents, [0.08, 0.06, 3.0], atol=1e-6)
    np.testing.assert_allclose(model.T_source_obj[:3, 3], [0.1, 0, 0], atol=1e-9)
    np.testing.assert_allclose(0.5 * (mesh.bounds[0] + mesh.bounds[1]), 0, atol=1e-9)


def test_mesh_file_errors(tmp_path):
    with pytest.raises(InputError, match="not found"):
        load_object_mesh(tmp_path / "missing.obj")
    (tmp_path / "x.txt").write_text("no")
    with pytest.raises(InputError, match="unsupported format"):
        load_object_mesh(tmp_path / "x.txt")
    with pytest.raises(ConfigError):
        MeshFileModeler(MeshFileConfig(path=None))


def test_tsdf_fusion_recovers_a_watertight_box_at_metric_scale():
    intr = default_intrinsics(320, 240)
    T_wo = np.eye(4)
    T_wo[:3, 3] = [0, 0.1, 0.05]
    m = TsdfFusionModeler(FusionConfig(frames=6))
    Ts = [look_at([0.05 * i - 0.12, -0.4, 0.35], [0, 0.1, 0.05]) for i in range(6)]
    model = None
    for i, T in enumerate(Ts):
        rgb, d, obj = render(T, intr, T_wo, HALF)
        cam = CameraEstimate(i, np.linalg.inv(Ts[0]) @ T, d, intr)
        model = m.update(Frame(i, i / 30, rgb, d, intr), MaskEstimate(i, obj, False, 1.0), cam)
        assert (model is None) == (i < 5)
    assert m.ready and trimesh.Trimesh(model.vertices_obj, model.faces).is_watertight
    # every fused vertex lies near the true box surface (exact depth): check in the world frame
    T_w_obj = Ts[0] @ model.T_cam_obj_ref
    v_w = model.vertices_obj @ T_w_obj[:3, :3].T + T_w_obj[:3, 3]
    box = box_mesh(HALF)
    box.apply_transform(T_wo)
    _, dist, _ = trimesh.proximity.closest_point(box, v_w[:: max(1, len(v_w) // 400)])
    assert np.median(dist) < 0.004
    assert model.extent_m == pytest.approx(np.linalg.norm(2 * np.array(HALF)), rel=0.25)


def test_icp_registers_then_tracks_and_detects_loss():
    intr = default_intrinsics(320, 240)
    bm = box_mesh(HALF)
    model = ObjectModel(np.asarray(bm.vertices), np.asarray(bm.faces), "test")
    Tc = look_at([0.0, -0.4, 0.35], [0, 0.1, 0.05])
    tr = IcpPoseTracker(IcpPoseConfig())
    for i in range(8):
        T_wo = np.eye(4)
        T_wo[:3, :3] = Rotation.from_euler("z", 20 + 3 * i, degrees=True).as_matrix()
        T_wo[:3, 3] = [0.004 * i, 0.1, 0.05]
        rgb, d, obj = render(Tc, intr, T_wo, HALF)
        pe = tr.update(Frame(i, i / 30, rgb, d, intr), MaskEstimate(i, obj, False, 1.0), model)
        dt, dr = pose_error(pe.T_cam_obj, np.linalg.inv(Tc) @ T_wo, BOX_SYMMETRIES)
        assert not pe.lost and dt < 0.005 and dr < 3.0, (i, dt, dr)
        assert pe.reregistered == (i == 0)
    # a mask on the floor instead of the object: lost, last good pose kept
    wrong = np.zeros_like(obj)
    wrong[200:230, 20:60] = True
    pe2 = tr.update(Frame(8, 8 / 30, rgb, d, intr), MaskEstimate(8, wrong, False, 1.0), model)
    assert pe2.lost
    np.testing.assert_allclose(pe2.T_cam_obj, pe.T_cam_obj)
    # an empty / lost mask is lost too
    assert tr.update(Frame(9, 9 / 30, rgb, d, intr), MaskEstimate(9, np.zeros_like(obj), True, 0.0), model).lost


def test_icp_keeps_tracking_through_an_occluder_in_front():
    intr = default_intrinsics(320, 240)
    bm = box_mesh(HALF)
    model = ObjectModel(np.asarray(bm.vertices), np.asarray(bm.faces), "test")
    Tc = look_at([0.0, -0.4, 0.35], [0, 0.1, 0.05])
    tr = IcpPoseTracker(IcpPoseConfig())
    for i in range(6):
        T_wo = np.eye(4)
        T_wo[:3, :3] = Rotation.from_euler("z", 20 + 2 * i, degrees=True).as_matrix()
        T_wo[:3, 3] = [0.003 * i, 0.1, 0.05]
        rgb, d, obj = render(Tc, intr, T_wo, HALF)
        if i >= 2:  # a "hand" 10 cm in front covers the upper 40 % of the object
            vv, uu = np.nonzero(obj)
            cut = vv.min() + 0.4 * (vv.max() - vv.min())
            occ = np.zeros_like(obj)
            occ[vv.min() - 5:int(cut), uu.min() - 5:uu.max() + 5] = True
            d = np.where(occ, d - 0.1, d).astype(np.float32)
            obj = obj & ~occ
        pe = tr.update(Frame(i, i / 30, rgb, d, intr), MaskEstimate(i, obj, False, 1.0), model)
        dt, dr = pose_error(pe.T_cam_obj, np.linalg.inv(Tc) @ T_wo, BOX_SYMMETRIES)
        assert not pe.lost and dt < 0.005 and dr < 3.0, (i, dt, dr, pe.score)


def test_icp_tracking_is_repeatable_with_many_threads_available():
    """Open3D sums ICP's normal equations per thread in finishing order: the tracker pins its thread count, so the
    same frames give bit-identical poses even where more threads are offered (here 4 on any machine)."""
    import open3d as o3d

    intr = default_intrinsics(320, 240)
    bm = box_mesh(HALF)
    Tc = look_at([0.0, -0.4, 0.35], [0, 0.1, 0.05])
    frames = []
    for i in range(8):
        T_wo = np.eye(4)
        T_wo[:3, :3] = Rotation.from_euler("z", 20 + 3 * i, degrees=True).as_matrix()
        T_wo[:3, 3] = [0.004 * i, 0.1, 0.05]
        frames.append(render(Tc, intr, T_wo, HALF))

    def track() -> np.ndarray:
        o3d.utility.set_max_threads(4)
        model = ObjectModel(np.asarray(bm.vertices), np.asarray(bm.faces), "test")
        tr = IcpPoseTracker(IcpPoseConfig())
        return np.stack([tr.update(Frame(i, i / 30, rgb, d, intr), MaskEstimate(i, obj, False, 1.0), model).T_cam_obj
                         for i, (rgb, d, obj) in enumerate(frames)])

    runs = [track() for _ in range(4)]  # without the pinned thread count most runs of 4 differ somewhere
    for other in runs[1:]:
        assert np.array_equal(runs[0], other), np.abs(runs[0] - other).max()
