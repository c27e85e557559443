"""CPU scene for RGB-only input: a static camera, checked on the image background, and no scene cloud.

Without depth the CPU has no way to measure camera motion in metres, so the CPU RGB-only default takes the camera
as static (T_scene_cam = I, the scene frame is the camera frame) and checks that it is: corners of the first
frame's background (outside the moving pixels, when given) are tracked into every frame by pyramidal Lucas-Kanade
against the first frame, and when the median displacement of the ones still found exceeds
``max_background_shift_px`` (or too few are still found) the camera moved and the run stops with an InputError
naming the ways out: the foundation scene backend (SpatialTrackerV2 estimates depth and camera poses from RGB) or
a recording with depth. The scene cloud is empty: the support plane comes from the object's resting pose
(``geometry.resting_plane``, used for the world frame).
"""

from __future__ import annotations

import cv2
import numpy as np

from ..errors import InputError
from .config import StaticCameraConfig
from ..types import CameraEstimate, Frame


class CameraMovedError(InputError):
    """The RGB-only input's camera is not static (the CPU RGB-only path cannot follow it)."""


class StaticCameraScene:
    """SceneReconstructor for RGB-only input from a static camera (the CPU RGB-only default)."""

    def __init__(self, config: StaticCameraConfig | None = None) -> None:
        self.config = config or StaticCameraConfig()
        self.name = "static_camera"
        self._ref: np.ndarray | None = None  # first frame, grey, downscaled
        self._pts: np.ndarray | None = None  # its background corners (downscaled px)
        self._scale = 1.0
        self._count = 0
        self.max_shift_px = 0.0  # largest median background shift seen (full-resolution px)
        self.checked = False  # False: too little background texture to check

    @property
    def static(self) -> bool:
        return True

    def _grey(self, frame: Frame) -> np.ndarray:
        g = cv2.cvtColor(frame.rgb, cv2.COLOR_RGB2GRAY)
        if self._scale != 1.0:
            g = cv2.resize(g, (int(round(frame.width * self._scale)), int(round(frame.height * self._scale))),
                           interpolation=cv2.INTER_AREA)
        return g

    def background_shift(self, frame: Frame, exclude_mask: np.ndarray | None = None) -> tuple[float, float]:
        """(median displacement in full-resolution px, fraction found) of the first frame's background corners
        in ``frame`` (0, 1 on the first frame)."""
        cfg = self.config
        if self._ref is None:
            self._scale = min(1.0, cfg.work_width / frame.width) if cfg.work_width else 1.0
            self._ref = self._grey(frame)
            keep = None
            if exclude_mask is not None and exclude_mask.any():
                small = cv2.resize(exclude_mask.astype(np.uint8), self._ref.shape[::-1],
                                   interpolation=cv2.INTER_NEAREST)
                keep = (cv2.dilate(small, np.ones((7, 7), np.uint8)) == 0).astype(np.uint8) * 255
            pts = cv2.goodFeaturesToTrack(self._ref, cfg.max_corners, 0.01, 5, mask=keep)
            self._pts = pts if pts is not None else np.zeros((0, 1, 2), np.float32)
            self.checked = len(self._pts) >= cfg.min_corners
            return 0.0, 1.0
        if not self.checked:
            return 0.0, 1.0
        grey = self._grey(frame)
        nxt, ok, _ = cv2.calcOpticalFlowPyrLK(self._ref, grey, self._pts, None, winSize=(21, 21), maxLevel=3)
        back, ok2, _ = cv2.calcOpticalFlowPyrLK(grey, self._ref, nxt, None, winSize=(21, 21), maxLevel=3)
        good = ok.reshape(-1).astype(bool) & ok2.reshape(-1).astype(bool) & \
            (np.linalg.norm((back - self._pts).reshape(-1, 2), axis=1) < 1.0)
        frac = float(good.mean()) if len(good) else 0.0
        if not good.any():
            return float("inf"), 0.0
        shift = float(np.median(np.linalg.norm((nxt - self._pts).reshape(-1, 2)[good], axis=1))) / self._scale
        return shift, frac

    def update(self, frame: Frame, exclude_mask: np.ndarray | None = None) -> CameraEstimate:
        cfg = self.config
        if self._count == 0 or self._count % max(1, cfg.check_every) == 0:
            shift, frac = self.background_shift(frame, exclude_mask)
            if np.isfinite(shift):
                self.max_shift_px = max(self.max_shift_px, shift)
            if shift > cfg.max_background_shift_px or frac < cfg.min_tracked_fraction:
                what = (f"the background moved by {shift:.1f} px (median) from the first frame"
                        if np.isfinite(shift) else "the first frame's background is no longer found")
                raise CameraMovedError(
                    f"scene {self.name}: RGB-only input from a moving camera at frame {frame.index}: {what} "
                    f"({100 * frac:.0f}% of its corners tracked; a static camera stays within "
                    f"{cfg.max_background_shift_px:g} px). Without depth the CPU pipeline needs a static camera: "
                    "choose the foundation scene backend, which estimates depth and camera poses from RGB "
                    "(--backend scene=spatracker_v2, SpatialTrackerV2), or record with a depth camera")
        self._count += 1
        return CameraEstimate(frame.index, np.eye(4), np.zeros((frame.height, frame.width), np.float32),
                              frame.intrinsics, static=True, score=1.0 if self.checked else 0.5)

    def cloud(self) -> tuple[np.ndarray, np.ndarray]:
        return np.zeros((0, 3)), np.zeros((0, 3))

    def support_plane(self) -> tuple[np.ndarray, float] | None:
        return None
