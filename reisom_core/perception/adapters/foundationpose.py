"""FoundationPose adapter (NVlabs/FoundationPose): register on the first frame, then ``track_one``, with
lost-track detection and re-registration.

FoundationPose needs the mesh centred and in metres (its most frequent user issue): ``prepare_mesh`` checks units
and centres it, and poses of the centred mesh are mapped back to the model frame. Inputs per frame: RGB uint8,
depth in metres with 0 invalid (NaN -> 0), a bool mask for registration, K. Lost track: the mask rendered from the
model at the tracked pose against the tracked mask, IoU < ``lost_mask_iou`` -> re-register on that frame.
"""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np

from ...errors import InputError, ModelUnavailableError
from ...types import CameraEstimate, CameraIntrinsics, Frame, MaskEstimate, ObjectModel, PoseEstimate
from ..config import FoundationPoseConfig
from ...upstream import import_upstream, torch_device

INSTALL = ("git clone https://github.com/NVlabs/FoundationPose, build its CUDA extensions (build_all.sh, "
           "nvdiffrast, or its Docker image) and set pose.foundationpose.repo_dir")
WEIGHT_FOLDERS = ("2023-10-28-18-33-37", "2024-01-11-20-02-45")  # refiner, scorer


def prepare_mesh(vertices: np.ndarray, max_extent_m: float = 2.0) -> tuple[np.ndarray, np.ndarray, float]:
    """(centred vertices in metres, T_model_centred (4, 4), scale applied): mm meshes scaled by 1e-3."""
    v = np.asarray(vertices, dtype=np.float64)
    scale = 1e-3 if np.linalg.norm(v.max(0) - v.min(0)) > max_extent_m else 1.0
    v = v * scale
    c = 0.5 * (v.max(0) + v.min(0))
    T = np.eye(4)
    T[:3, 3] = c
    return v - c, T, scale


def pose_to_model_frame(T_cam_centred: np.ndarray, T_model_centred: np.ndarray) -> np.ndarray:
    """FoundationPose's pose of the centred mesh -> T_cam_obj of the model frame."""
    return T_cam_centred @ np.linalg.inv(T_model_centred)


def clean_depth(depth_m: np.ndarray) -> np.ndarray:
    """Metres float32 with 0 for invalid (FoundationPose's convention)."""
    d = np.asarray(depth_m, dtype=np.float32).copy()
    d[~np.isfinite(d) | (d < 0)] = 0.0
    return d


def render_mask(vertices_obj: np.ndarray, faces: np.ndarray, T_cam_obj: np.ndarray,
                intr: CameraIntrinsics) -> np.ndarray:
    """Silhouette of the mesh at a pose (filled projected triangles in front of the camera): bool (H, W)."""
    p = vertices_obj @ T_cam_obj[:3, :3].T + T_cam_obj[:3, 3]
    out = np.zeros((intr.height, intr.width), np.uint8)
    z = p[:, 2]
    uv = np.stack([intr.fx * p[:, 0] / np.maximum(z, 1e-6) + intr.cx, intr.fy * p[:, 1] / np.maximum(z, 1e-6)
                   + intr.cy], -1)
    front = (z[faces] > 1e-3).all(1)
    tris = np.round(uv[faces[front]] * 4).astype(np.int32)  # 2 bits of sub-pixel precision
    for tri in tris:  # one call per triangle: fillPoly on many contours would cancel overlapping ones
        cv2.fillConvexPoly(out, tri, 1, lineType=cv2.LINE_8, shift=2)
    return out.astype(bool)


def mask_iou(a: np.ndarray, b: np.ndarray) -> float:
    u = np.logical_or(a, b).sum()
    return float(np.logical_and(a, b).sum() / u) if u else 0.0


class FoundationPoseTracker:
    """ObjectPoseTracker using FoundationPose (CUDA)."""

    def __init__(self, config: FoundationPoseConfig | None = None, weights_dir: str | None = None) -> None:
        self.config = config or FoundationPoseConfig()
        cfg = self.config
        self._fp = import_upstream("estimater", "pose backend foundationpose", INSTALL, cfg.repo_dir)
        wdir = Path(cfg.weights_dir) if cfg.weights_dir else (Path(cfg.repo_dir) / "weights" if cfg.repo_dir else None)
        missing = [w for w in WEIGHT_FOLDERS if wdir is None or not (wdir / w).is_dir()]
        if missing:
            raise ModelUnavailableError(
                f"pose backend foundationpose: weight folders {missing} not found in {wdir}; download them from "
                "the FoundationPose README (Google Drive link) into <repo_dir>/weights/")
        torch_device("pose backend foundationpose", "cuda")
        self.name = "foundationpose"
        self._est = None
        self._model: ObjectModel | None = None
        self._T_model_centred = np.eye(4)
        self._T: np.ndarray | None = None

    def _build(self, model: ObjectModel) -> None:
        import trimesh

        fp = self._fp
        v, self._T_model_centred, _ = prepare_mesh(model.vertices_obj)
        mesh = trimesh.Trimesh(v, model.faces, process=False)
        self._est = fp.FoundationPose(model_pts=mesh.vertices, model_normals=mesh.vertex_normals, mesh=mesh,
                                      scorer=fp.ScorePredictor(), refiner=fp.PoseRefinePredictor(),
                                      glctx=fp.dr.RasterizeCudaContext(), debug=0)
        self._model = model
        self._T = None

    def update(self, frame: Frame, mask: MaskEstimate, model: ObjectModel,
               camera: CameraEstimate | None = None) -> PoseEstimate:
        if self._est is None or self._model is not model:
            self._build(model)
        depth = frame.depth_m if frame.depth_m is not None else (camera.depth_m if camera else None)
        if depth is None:
            raise InputError(f"pose backend foundationpose: frame {frame.index} has no depth (sensor or estimated)")
        K = frame.intrinsics.K
        d = clean_depth(depth)
        reregistered = False
        if self._T is None:
            if mask.lost or not mask.mask.any():
                return PoseEstimate(frame.index, np.eye(4), lost=True, score=0.0)
            T_c = self._est.register(K=K, rgb=frame.rgb, depth=d, ob_mask=mask.mask,
                                     iteration=self.config.register_iterations)
            reregistered = True
        else:
            T_c = self._est.track_one(rgb=frame.rgb, depth=d, K=K, iteration=self.config.track_iterations)
        T = pose_to_model_frame(np.asarray(T_c, dtype=np.float64), self._T_model_centred)
        iou = mask_iou(render_mask(model.vertices_obj, model.faces, T, frame.intrinsics), mask.mask) \
            if not mask.lost else 0.0
        lost = iou < self.config.lost_mask_iou
        if lost and not reregistered and not mask.lost and mask.mask.any():
            T_c = self._est.register(K=K, rgb=frame.rgb, depth=d, ob_mask=mask.mask,
                                     iteration=self.config.register_iterations)
            T = pose_to_model_frame(np.asarray(T_c, dtype=np.float64), self._T_model_centred)
            iou = mask_iou(render_mask(model.vertices_obj, model.faces, T, frame.intrinsics), mask.mask)
            lost, reregistered = iou < self.config.lost_mask_iou, True
        if not lost:
            self._T = T
        return PoseEstimate(frame.index, T if not lost else (self._T if self._T is not None else T), lost=lost,
                            score=iou, reregistered=reregistered)
