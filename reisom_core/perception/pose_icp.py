"""CPU object pose tracker: multi-start ICP registration on the first frame, then frame-to-frame ICP tracking.

The observed cloud is the masked depth (camera frame); it is registered point-to-plane (tracking can use
point-to-point: better when occlusion leaves only planes that slide, worse on the synthetic YCB suite) onto points
sampled on the model mesh (with the mesh's normals), restricted to the side facing the camera at the current estimate. A fitness
below ``lost_fitness`` or an inlier RMSE above ``lost_rmse_m`` marks the track lost: the last good pose is
reported with ``lost=True`` and a fresh multi-start registration is tried every ``reregister_every`` frames.
"""

from __future__ import annotations

import numpy as np
from scipy.spatial.transform import Rotation

from ..determinism import deterministic_open3d
from ..errors import InputError
from ..geometry.camera import depth_to_points, voxel_downsample
from .config import IcpPoseConfig
from ..types import CameraEstimate, Frame, MaskEstimate, ObjectModel, PoseEstimate


def start_rotations(n: int, seed: int = 0) -> np.ndarray:
    """``n`` well-spread rotations (the 24 rotations of the cube group first, then random ones): (n, 3, 3)."""
    cube = Rotation.create_group("O").as_matrix()
    if n <= len(cube):
        return cube[:n]
    extra = Rotation.random(n - len(cube), random_state=seed).as_matrix()
    return np.concatenate([cube, extra])


class _ModelCloud:
    """Points and normals sampled on a model mesh (object frame), built once per model."""

    def __init__(self, model: ObjectModel, n: int) -> None:
        import trimesh

        mesh = trimesh.Trimesh(model.vertices_obj, model.faces, process=False)
        pts, fid = trimesh.sample.sample_surface_even(mesh, n, seed=0)
        if len(pts) < n // 2:
            pts, fid = trimesh.sample.sample_surface(mesh, n, seed=0)
        self.points = np.asarray(pts, dtype=np.float64)
        self.normals = np.asarray(mesh.face_normals[fid], dtype=np.float64)
        self.model = model


def _o3d_cloud(points: np.ndarray, normals: np.ndarray | None = None):
    import open3d as o3d

    pc = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(points))
    if normals is not None:
        pc.normals = o3d.utility.Vector3dVector(normals)
    return pc


class IcpPoseTracker:
    """ObjectPoseTracker for RGB-D input (the CPU default)."""

    def __init__(self, config: IcpPoseConfig | None = None) -> None:
        import open3d  # noqa: F401  (fail at build time when missing)

        deterministic_open3d()  # multi-threaded ICP is not repeatable on identical input
        self.config = config or IcpPoseConfig()
        self.name = "icp"
        self._cloud: _ModelCloud | None = None
        self._T: np.ndarray | None = None  # last good T_cam_obj
        self._lost_frames = 0

    # -- observed points ------------------------------------------------------------------------------------------
    def _observed(self, frame: Frame, mask: MaskEstimate, camera: CameraEstimate | None) -> np.ndarray:
        depth = frame.depth_m if frame.depth_m is not None else (camera.depth_m if camera is not None else None)
        if depth is None:
            raise InputError(f"pose tracker {self.name}: frame {frame.index} has no depth (sensor or estimated)")
        intr = camera.intrinsics if (frame.depth_m is None and camera is not None) else frame.intrinsics
        st = max(1, self.config.observed_stride_px)
        K = intr.K.copy()
        K[:2] /= st
        p, _, _ = depth_to_points(depth[::st, ::st], K, mask=mask.mask[::st, ::st])
        if len(p) == 0:
            return p
        p, _ = voxel_downsample(p, self.config.observed_voxel_m)
        if len(p) > self.config.max_observed_points:
            p = p[np.linspace(0, len(p) - 1, self.config.max_observed_points).astype(int)]
        return p

    def _target(self, T_cam_obj: np.ndarray):
        """Model points facing the camera at ``T_cam_obj`` (object frame), as an Open3D cloud with normals."""
        pts, nrm = self._cloud.points, self._cloud.normals
        if self.config.visible_only:
            R, t = T_cam_obj[:3, :3], T_cam_obj[:3, 3]
            p_cam = pts @ R.T + t
            n_cam = nrm @ R.T
            facing = np.einsum("ij,ij->i", p_cam, n_cam) < 0.2 * np.linalg.norm(p_cam, axis=1) * 1.0
            if facing.sum() >= 50:
                pts, nrm = pts[facing], nrm[facing]
        return _o3d_cloud(pts, nrm)

    def _icp(self, obs: np.ndarray, T_cam_obj: np.ndarray, max_dist: float, iters: int,
             point_to_plane: bool = True):
        import open3d as o3d

        reg = o3d.pipelines.registration
        src = _o3d_cloud(obs)
        tgt = self._target(T_cam_obj)
        est = reg.TransformationEstimationPointToPlane() if point_to_plane else \
            reg.TransformationEstimationPointToPoint()
        res = reg.registration_icp(src, tgt, max_dist, np.linalg.inv(T_cam_obj), est,
                                   reg.ICPConvergenceCriteria(max_iteration=iters))
        T_cam_obj_new = np.linalg.inv(np.asarray(res.transformation))
        # refine once more against the visible side at the new estimate
        return T_cam_obj_new, float(res.fitness), float(res.inlier_rmse) if res.fitness > 0 else float("inf")

    # -- registration -------------------------------------------------------------------------------------------
    def register(self, obs: np.ndarray, hint: np.ndarray | None = None, mask: np.ndarray | None = None,
                 K: np.ndarray | None = None, depth_m: np.ndarray | None = None) -> tuple[np.ndarray, float, float]:
        """Global registration: multi-start ICP (or refinement from ``hint``) -> (T_cam_obj, fitness, rmse).

        Candidates are ranked by fitness, RMSE and, given ``mask`` and ``K``, silhouette coverage (how much of the
        model's visible side projects into the mask): that separates poses that fit the depth equally well but
        put part of the object where the mask is not (e.g. a flipped bottle)."""
        cfg = self.config
        candidates = []
        if hint is not None:  # a known pose (fused model, last good pose): trust it when it still fits
            T, fit, rmse = self._icp(obs, hint, cfg.track_max_distance_m, cfg.track_iterations)
            if not self._is_lost(fit, rmse) and (mask is None or K is None or
                                                 self.coverage(T, mask, K, depth_m) >= cfg.lost_coverage):
                return T, fit, rmse
            candidates.append(hint)
        centroid = np.median(obs, axis=0)
        # the visible surface is in front of the object's centre: push the start back along the viewing ray
        radius = 0.5 * self._cloud.model.extent_m / np.sqrt(3)
        centre = centroid + 0.5 * radius * centroid / max(np.linalg.norm(centroid), 1e-9)
        for R in start_rotations(cfg.register_rotations):
            T = np.eye(4)
            T[:3, :3] = R
            T[:3, 3] = centre
            candidates.append(T)
        sub = obs if len(obs) <= 400 else obs[np.linspace(0, len(obs) - 1, 400).astype(int)]
        scored = []
        for T0 in candidates:
            T1, fit, rmse = self._icp(sub, T0, cfg.register_max_distance_m, 30)
            scored.append((fit - 0.5 * rmse / cfg.register_max_distance_m, T1))
        scored.sort(key=lambda x: -x[0])
        if mask is not None and K is not None:  # re-rank the best few by silhouette coverage too
            top = []
            for key, T1 in scored[:6]:
                T2, fit, rmse = self._icp(obs, T1, cfg.track_max_distance_m, cfg.track_iterations)
                cov = self.coverage(T2, mask, K, depth_m)
                top.append((fit - 0.5 * rmse / cfg.track_max_distance_m + cov, T2, fit, rmse))
            _, T, fit, rmse = max(top, key=lambda x: x[0])
            return T, fit, rmse
        T, fit, rmse = self._icp(obs, scored[0][1], cfg.track_max_distance_m, cfg.track_iterations)
        return T, fit, rmse

    def _is_lost(self, fit: float, rmse: float) -> bool:
        return fit < self.config.lost_fitness or not np.isfinite(rmse) or rmse > self.config.lost_rmse_m

    def coverage(self, T_cam_obj: np.ndarray, mask: np.ndarray, K: np.ndarray,
                 depth_m: np.ndarray | None = None, occlusion_margin_m: float = 0.01) -> float:
        """Fraction of the model's camera-facing sample points at ``T_cam_obj`` that project into the mask
        (dilated by 2 px), ignoring points hidden behind something nearer in ``depth_m`` (a hand in front): low
        when the model does not explain the mask's shape (e.g. fitted to a flat patch)."""
        import cv2

        R, t = T_cam_obj[:3, :3], T_cam_obj[:3, 3]
        p = self._cloud.points @ R.T + t
        n = self._cloud.normals @ R.T
        vis = (np.einsum("ij,ij->i", p, n) < 0) & (p[:, 2] > 1e-3)
        if not vis.any():
            return 0.0
        p = p[vis]
        u = np.round(K[0, 0] * p[:, 0] / p[:, 2] + K[0, 2]).astype(int)
        v = np.round(K[1, 1] * p[:, 1] / p[:, 2] + K[1, 2]).astype(int)
        H, W = mask.shape
        inside = (u >= 0) & (u < W) & (v >= 0) & (v < H)
        m = cv2.dilate(mask.astype(np.uint8), np.ones((5, 5), np.uint8)) > 0
        hit = np.zeros(len(u), bool)
        hit[inside] = m[v[inside], u[inside]]
        counted = np.ones(len(u), bool)
        if depth_m is not None:  # z-buffer test: points behind a nearer surface are not expected in the mask
            z = np.full(len(u), np.nan)
            z[inside] = depth_m[v[inside], u[inside]]
            occluded = np.isfinite(z) & (z > 0) & (z < p[:, 2] - occlusion_margin_m)
            counted = ~occluded | hit
        if counted.sum() < 10:
            return 0.0
        return float(hit[counted].mean())

    def update(self, frame: Frame, mask: MaskEstimate, model: ObjectModel,
               camera: CameraEstimate | None = None) -> PoseEstimate:
        if self._cloud is None or self._cloud.model is not model:
            self._cloud = _ModelCloud(model, self.config.model_points)
            self._T = None
        last = self._T if self._T is not None else np.eye(4)
        if mask.lost or not mask.mask.any():
            self._lost_frames += 1
            return PoseEstimate(frame.index, last.copy(), lost=True, score=0.0)
        obs = self._observed(frame, mask, camera)
        if len(obs) < 30:
            self._lost_frames += 1
            return PoseEstimate(frame.index, last.copy(), lost=True, score=0.0)
        reregistered = False
        K = (camera.intrinsics if (frame.depth_m is None and camera is not None) else frame.intrinsics).K
        depth = frame.depth_m if frame.depth_m is not None else (camera.depth_m if camera is not None else None)
        if self._T is None:
            hint = model.T_cam_obj_ref
            if hint is not None and camera is not None and model.ref_frame_index is not None \
                    and model.ref_frame_index != frame.index:
                hint = None  # the hint is for another frame
            T, fit, rmse = self.register(obs, hint, mask.mask, K, depth)
            reregistered = True
        else:
            T, fit, rmse = self._icp(obs, self._T, self.config.track_max_distance_m, self.config.track_iterations,
                                     point_to_plane=self.config.track_point_to_plane)
            if self._is_lost(fit, rmse) and (self._lost_frames % max(1, self.config.reregister_every) == 0):
                T2, fit2, rmse2 = self.register(obs, self._T, mask.mask, K, depth)
                if fit2 - rmse2 / self.config.track_max_distance_m > fit - rmse / self.config.track_max_distance_m:
                    T, fit, rmse = T2, fit2, rmse2
                    reregistered = True
        lost = self._is_lost(fit, rmse)
        if not lost and self.config.lost_coverage > 0:
            lost = self.coverage(T, mask.mask, K, depth) < self.config.lost_coverage
        if lost:
            self._lost_frames += 1
            return PoseEstimate(frame.index, last.copy(), lost=True, score=fit, rmse_m=rmse,
                                reregistered=reregistered)
        self._lost_frames = 0
        self._T = T
        return PoseEstimate(frame.index, T.copy(), lost=False, score=fit, rmse_m=rmse, reregistered=reregistered)
