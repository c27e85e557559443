"""SpatialTrackerV2 adapter (henry123-boy/SpaTrackerV2): metric depth and camera poses from RGB only.

Its front end (VGGT4Track) takes frames preprocessed to width 518, height rounded to a multiple of 14 and centre
cropped to at most 518; outputs are at that resolution: intrinsics are mapped back to the frames
(``intrinsics_to_frame``), depth is resampled back with cropped-away rows invalid (``depth_to_frame``), depth with
confidence < 0.5 is set to 0 (its saved convention), and camera-to-world poses become T_scene_cam with the scene
frame = the first frame's camera (``c2w_to_T_scene_cam``). Streaming runs the front end on a sliding window and
chains the poses through the overlap.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ...errors import InputError
from ...types import CameraEstimate, CameraIntrinsics, Frame
from ..config import OdometryConfig, SpaTrackerV2Config
from ...upstream import import_upstream, resolve_hf_weights, torch_device
from ...geometry.camera import voxel_downsample
from ..scene_odometry import fit_support_plane

INSTALL = ("git clone https://github.com/henry123-boy/SpaTrackerV2, install its requirements on a CUDA machine "
           "(keep torch), and set scene.spatracker.repo_dir to the clone")
WEIGHTS_HINT = ("put the Hugging Face snapshots Yuxihenry/SpatialTrackerV2_Front and Yuxihenry/SpatialTrackerV2-Offline "
                "in <weights_dir>/spatracker_v2/ (or the HF cache) and set scene.spatracker.front_weights")
PRE_WIDTH = 518
PATCH = 14


@dataclass(frozen=True)
class PreprocessGeometry:
    """How a W x H frame maps to SpatialTrackerV2's input: resized to (PRE_WIDTH, resized_h), then rows
    [crop_top, crop_top + out_h) kept."""

    width: int
    height: int
    resized_h: int
    crop_top: int
    out_h: int

    @property
    def sx(self) -> float:
        return PRE_WIDTH / self.width

    @property
    def sy(self) -> float:
        return self.resized_h / self.height


def preprocess_geometry(width: int, height: int) -> PreprocessGeometry:
    """VGGT's "crop" preprocessing: width -> 518, height -> round(H * 518 / W / 14) * 14, centre crop to 518."""
    resized_h = int(round(height * (PRE_WIDTH / width) / PATCH) * PATCH)
    out_h = min(resized_h, PRE_WIDTH)
    crop_top = (resized_h - out_h) // 2
    return PreprocessGeometry(width, height, resized_h, crop_top, out_h)


def intrinsics_to_frame(K_pre: np.ndarray, geom: PreprocessGeometry) -> CameraIntrinsics:
    """Intrinsics of the preprocessed image -> the original frame (pixel-centre convention u' + .5 = s (u + .5))."""
    fx, fy = K_pre[0, 0] / geom.sx, K_pre[1, 1] / geom.sy
    cx = (K_pre[0, 2] + 0.5) / geom.sx - 0.5
    cy = (K_pre[1, 2] + geom.crop_top + 0.5) / geom.sy - 0.5
    return CameraIntrinsics(float(fx), float(fy), float(cx), float(cy), geom.width, geom.height)


def intrinsics_to_pre(intr: CameraIntrinsics, geom: PreprocessGeometry) -> np.ndarray:
    """The inverse of ``intrinsics_to_frame``: known frame intrinsics expressed in the preprocessed image."""
    K = np.eye(3)
    K[0, 0], K[1, 1] = intr.fx * geom.sx, intr.fy * geom.sy
    K[0, 2] = (intr.cx + 0.5) * geom.sx - 0.5
    K[1, 2] = (intr.cy + 0.5) * geom.sy - 0.5 - geom.crop_top
    return K


def depth_to_frame(depth_pre: np.ndarray, conf_pre: np.ndarray | None, geom: PreprocessGeometry,
                   conf_threshold: float = 0.5) -> np.ndarray:
    """Preprocessed depth (out_h, 518) -> frame depth (H, W) float32; low confidence and cropped rows -> 0."""
    import cv2

    d = np.asarray(depth_pre, dtype=np.float32).copy()
    if d.shape != (geom.out_h, PRE_WIDTH):
        raise InputError(f"spatracker depth shape {d.shape} != preprocessed ({geom.out_h}, {PRE_WIDTH})")
    if conf_pre is not None:
        d[np.asarray(conf_pre) < conf_threshold] = 0.0
    d[~np.isfinite(d)] = 0.0
    full = np.zeros((geom.resized_h, PRE_WIDTH), np.float32)
    full[geom.crop_top:geom.crop_top + geom.out_h] = d
    return cv2.resize(full, (geom.width, geom.height), interpolation=cv2.INTER_NEAREST)


def c2w_to_T_scene_cam(c2w: np.ndarray, T_scene_world: np.ndarray | None = None) -> np.ndarray:
    """Camera-to-world poses (T, 4, 4) -> T_scene_cam with the scene frame = the first camera (or T_scene_world)."""
    c2w = np.asarray(c2w, dtype=np.float64)
    if T_scene_world is None:
        T_scene_world = np.linalg.inv(c2w[0])
    return T_scene_world @ c2w


class SpaTrackerV2Scene:
    """SceneReconstructor from RGB only (the paper's scene stage)."""

    def __init__(self, config: SpaTrackerV2Config | None = None, weights_dir: str | None = None,
                 cloud_config: OdometryConfig | None = None) -> None:
        self.config = config or SpaTrackerV2Config()
        cfg = self.config
        what = "scene backend spatracker_v2"
        vggt = import_upstream("models.SpaTrackV2.models.vggt4track.models.vggt_moe", what, INSTALL, cfg.repo_dir)
        load_fn = import_upstream("models.SpaTrackV2.models.vggt4track.utils.load_fn", what, INSTALL, cfg.repo_dir)
        self._preprocess_image = load_fn.preprocess_image
        self._device = torch_device(what, cfg.device)
        front = resolve_hf_weights(what, cfg.front_weights, weights_dir, "spatracker_v2", WEIGHTS_HINT)
        self._front = vggt.VGGT4Track.from_pretrained(front).eval().to(self._device)
        self.name = "spatracker_v2"
        self._cloud_cfg = cloud_config or OdometryConfig()
        self._window: list[Frame] = []
        self._T_prev: np.ndarray | None = None
        self._c2w_prev_in_window: np.ndarray | None = None
        self._pts: list[np.ndarray] = []
        self._cols: list[np.ndarray] = []
        self._count = 0

    def _run_front(self, frames: list[Frame]):
        import torch

        video = torch.from_numpy(np.stack([f.rgb for f in frames])).permute(0, 3, 1, 2).float()
        video = self._preprocess_image(video)[None].to(self._device)
        with torch.no_grad(), torch.autocast(device_type=self._device.type, dtype=torch.bfloat16):
            pred = self._front(video / 255.0)
        c2w = pred["poses_pred"][0].float().cpu().numpy()
        K = pred["intrs"][0].float().cpu().numpy()
        depth = pred["points_map"][0, ..., 2].float().cpu().numpy()
        conf = pred["unc_metric"][0].float().cpu().numpy()
        return c2w, K, depth, conf

    def update(self, frame: Frame, exclude_mask: np.ndarray | None = None) -> CameraEstimate:
        self._window.append(frame)
        self._window = self._window[-max(2, self.config.window):]
        c2w, K, depth, conf = self._run_front(self._window)
        geom = preprocess_geometry(frame.width, frame.height)
        intr = intrinsics_to_frame(K[-1], geom)
        d = depth_to_frame(depth[-1], conf[-1], geom, self.config.conf_threshold)
        if self._T_prev is None:
            T = np.eye(4)
        else:  # chain through the previous frame, which is in this window too
            T = self._T_prev @ np.linalg.inv(c2w[-2]) @ c2w[-1]
        self._T_prev = T
        if self._count % max(1, self._cloud_cfg.cloud_every) == 0:
            from ...geometry.camera import depth_to_points

            keep = None if exclude_mask is None else ~exclude_mask
            p, _, c = depth_to_points(d, intr, T, mask=keep, colors=frame.rgb, stride=self._cloud_cfg.cloud_stride_px)
            self._pts.append(p)
            self._cols.append(c)
        self._count += 1
        return CameraEstimate(frame.index, T, d, intr, static=False, score=float(np.mean(conf[-1] >= 0.5)))

    def cloud(self) -> tuple[np.ndarray, np.ndarray]:
        if not self._pts:
            return np.zeros((0, 3)), np.zeros((0, 3))
        p, c = voxel_downsample(np.concatenate(self._pts), self._cloud_cfg.cloud_voxel_m, np.concatenate(self._cols))
        self._pts, self._cols = [p], [c]
        return p, c

    def support_plane(self):
        p, _ = self.cloud()
        return fit_support_plane(p, self._cloud_cfg.plane_distance_m) if len(p) >= 50 else None
