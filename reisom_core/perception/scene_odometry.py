"""CPU scene reconstructor: sensor depth, camera poses from OpenCV RGB-D odometry, one voxelised scene cloud.

Poses chain frame-to-frame odometry (cv2.Odometry, OpenCV 5 API: ``OdometryFrame(depth, gray, mask)``,
``compute(src, dst) -> Rt`` with ``Rt = T_dst_src``) at a reduced resolution. If the motion over the first frames
stays below the static thresholds the camera is declared static: T_scene_cam = I from then on (reported in
``CameraEstimate.static``). The scene frame is the first frame's camera frame. Pixels marked as moving (object,
hand) are left out of both the odometry and the cloud.
"""

from __future__ import annotations

import cv2
import numpy as np

from ..errors import ConfigError, InputError
from ..geometry.camera import depth_to_points, voxel_downsample
from .config import OdometryConfig
from .masks_box import fit_plane_lstsq
from ..types import CameraEstimate, Frame

_ODOMETRY_TYPES = {"rgbd": "OdometryType_RGB_DEPTH", "depth": "OdometryType_DEPTH", "rgb": "OdometryType_RGB"}


def motion_magnitude(T: np.ndarray) -> tuple[float, float]:
    """(translation m, rotation deg) of a rigid transform."""
    c = np.clip((np.trace(T[:3, :3]) - 1.0) / 2.0, -1.0, 1.0)
    return float(np.linalg.norm(T[:3, 3])), float(np.degrees(np.arccos(c)))


def fit_support_plane(points: np.ndarray, distance_m: float,
                      towards: np.ndarray | None = None) -> tuple[np.ndarray, float] | None:
    """The dominant plane of a cloud as (unit normal, d) with n.p + d = 0, normal turned towards ``towards``."""
    try:
        from ..geometry.plane import fit_plane_ransac  # the core's RANSAC when present (contract: points only)
        try:
            normal, offset = fit_plane_ransac(points, threshold_m=distance_m)
        except TypeError:
            normal, offset = fit_plane_ransac(points)
    except ImportError:
        fit = fit_plane_lstsq(points, iters=200, thresh_m=distance_m)
        if fit is None:
            return None
        normal, offset = fit[0], fit[1]
    normal = np.asarray(normal, dtype=np.float64)
    offset = float(offset)
    ref = np.zeros(3) if towards is None else towards
    if normal @ ref + offset < 0:
        normal, offset = -normal, -offset
    return normal, offset


class RgbdOdometryScene:
    """SceneReconstructor for RGB-D input (the CPU default)."""

    def __init__(self, config: OdometryConfig | None = None, work_width: int = 320) -> None:
        self.config = config or OdometryConfig()
        if self.config.method not in _ODOMETRY_TYPES:
            raise ConfigError(f"scene.odometry.method: {self.config.method!r} is not one of {list(_ODOMETRY_TYPES)}")
        self.name = f"rgbd_odometry_{self.config.method}"
        self.work_width = work_width
        self._odo = None
        self._prev = None  # (OdometryFrame, T_scene_cam) of the last keyframe
        self._T = np.eye(4)
        self._count = 0
        self._static: bool | None = None  # None: undecided
        self._max_motion = (0.0, 0.0)
        self._pts: list[np.ndarray] = []
        self._cols: list[np.ndarray] = []
        self._cloud: tuple[np.ndarray, np.ndarray] | None = None

    @property
    def static(self) -> bool | None:
        return self._static

    def _setup(self, frame: Frame) -> None:
        s = frame.width / self.work_width if frame.width > self.work_width else 1.0
        self._scale = s
        self._size = (int(round(frame.width / s)), int(round(frame.height / s)))
        K = frame.intrinsics.scaled(*self._size).K.astype(np.float32)
        settings = cv2.OdometrySettings()
        settings.setCameraMatrix(K)
        settings.setMinDepth(self.config.min_depth_m)
        settings.setMaxDepth(self.config.max_depth_m)
        settings.setMaxTranslation(self.config.max_step_translation_m)
        self._odo = cv2.Odometry(getattr(cv2, _ODOMETRY_TYPES[self.config.method]), settings,
                                 cv2.OdometryAlgoType_COMMON)

    def _odometry_frame(self, frame: Frame, exclude_mask: np.ndarray | None):
        depth = frame.depth_m.astype(np.float32)
        depth = np.where(np.isfinite(depth), depth, 0.0).astype(np.float32)
        gray = cv2.cvtColor(frame.rgb, cv2.COLOR_RGB2GRAY)
        valid = (depth > self.config.min_depth_m) & (depth < self.config.max_depth_m)
        if exclude_mask is not None:
            valid &= ~exclude_mask
        if self._size != (frame.width, frame.height):
            depth = cv2.resize(depth, self._size, interpolation=cv2.INTER_NEAREST)
            gray = cv2.resize(gray, self._size, interpolation=cv2.INTER_AREA)
            valid = cv2.resize(valid.astype(np.uint8), self._size, interpolation=cv2.INTER_NEAREST) > 0
        return cv2.OdometryFrame(depth, gray, valid.astype(np.uint8) * 255)

    def update(self, frame: Frame, exclude_mask: np.ndarray | None = None) -> CameraEstimate:
        if frame.depth_m is None:
            raise InputError(f"scene {self.name}: frame {frame.index} has no depth; add a depth topic or choose "
                             "the SpatialTrackerV2 scene backend")
        if self._odo is None:
            self._setup(frame)
        cfg = self.config
        lost, score = False, 1.0
        if self._count == 0:
            self._T = np.eye(4)
            self._prev = (self._odometry_frame(frame, exclude_mask), self._T.copy())
        elif self._static is True:
            self._T = np.eye(4)
        else:
            cur = self._odometry_frame(frame, exclude_mask)
            prev_frame, T_prev = self._prev
            self._odo.prepareFrames(prev_frame, cur)
            ok, Rt = self._odo.compute(prev_frame, cur)  # Rt = T_cur_prev
            step = np.linalg.inv(Rt) if ok else None
            if step is None or motion_magnitude(step)[0] > cfg.max_step_translation_m:
                lost, score = True, 0.0  # keep the last pose
                self._T = T_prev.copy()
            else:
                self._T = T_prev @ step
            if self._count % max(1, cfg.keyframe_every) == 0 and not lost:
                self._prev = (cur, self._T.copy())
            if self._static is None:
                tr, rot = motion_magnitude(self._T)
                self._max_motion = (max(self._max_motion[0], tr), max(self._max_motion[1], rot))
                small = self._max_motion[0] < cfg.static_translation_m and self._max_motion[1] < cfg.static_rotation_deg
                if not small:
                    self._static = False
                elif self._count + 1 >= cfg.static_check_frames:
                    self._static = True
                if small:
                    self._T = np.eye(4)  # within the static tolerance so far
        self._count += 1
        T = self._T.copy()
        if self._count == 1 or (self._count - 1) % max(1, cfg.cloud_every) == 0:
            st = max(1, cfg.cloud_stride_px)  # subsample first: pixel u' = u / st, so fx' = fx / st, cx' = cx / st
            K = frame.intrinsics.K.copy()
            K[:2] /= st
            keep = None if exclude_mask is None else ~exclude_mask[::st, ::st]
            p, _, c = depth_to_points(frame.depth_m[::st, ::st], K, T, mask=keep, colors=frame.rgb[::st, ::st])
            ok = (np.linalg.norm(p - T[:3, 3], axis=-1) < cfg.max_depth_m)
            self._pts.append(p[ok])
            self._cols.append(c[ok])
            self._cloud = None
            if sum(len(x) for x in self._pts) > 400_000:
                self._compact()
        return CameraEstimate(frame.index, T, frame.depth_m, frame.intrinsics, static=bool(self._static),
                              score=score, lost=lost)

    def _compact(self) -> None:
        if not self._pts:
            return
        p, c = voxel_downsample(np.concatenate(self._pts), self.config.cloud_voxel_m, np.concatenate(self._cols))
        self._pts, self._cols = [p], [c]

    def cloud(self) -> tuple[np.ndarray, np.ndarray]:
        if self._cloud is None:
            self._compact()
            self._cloud = (self._pts[0], self._cols[0]) if self._pts else (np.zeros((0, 3)), np.zeros((0, 3)))
        return self._cloud

    def support_plane(self) -> tuple[np.ndarray, float] | None:
        pts, _ = self.cloud()
        if len(pts) < 50:
            return None
        return fit_support_plane(pts, self.config.plane_distance_m, towards=np.zeros(3))
