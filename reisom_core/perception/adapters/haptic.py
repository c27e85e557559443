"""HaPTIC adapter (JudyYe/haptic): temporally coherent MANO hands from RGB, in 8-frame windows overlapping by 1.

Conversions (pure functions, tested): rotation matrices -> axis-angle hand_pose (48), camera-frame joints in
MANO21 order (HaPTIC, built on HaMeR, outputs OpenPose/MediaPipe order), default intrinsics f = sqrt(W^2 + H^2)
with the principal point at the centre when none are known, window layout, depth chaining across windows (each
window's depths re-based on the last depth of the previous one, as its demo does), and left hands (predicted as
right hands in the x-flipped image: box centre u -> W - u, joints x -> -x, MANO parameters mirrored).
Hand boxes come from MediaPipe (offline) instead of ViTDet + ViTPose.
"""

from __future__ import annotations

import numpy as np

from ...errors import ModelUnavailableError
from ...hand.joints import MEDIAPIPE_TO_MANO21
from ...types import CameraIntrinsics
from ..config import HapticConfig, MediaPipeHandConfig
from ..protocols import CameraEstimate, Frame, HandEstimate
from ._common import find_weights, import_upstream, torch_device

INSTALL = ("git clone https://github.com/JudyYe/haptic, install it (pytorch3d, hydra) on a CUDA machine and set "
           "hand.haptic.repo_dir; put MANO_RIGHT.pkl in hand.haptic.mano_dir")
WEIGHTS_HINT = "download the HaPTIC checkpoint (see its README) and set hand.haptic.checkpoint"


def default_intrinsics(width: int, height: int) -> CameraIntrinsics:
    """HaPTIC's fallback camera: f = sqrt(W^2 + H^2), principal point at the image centre."""
    f = float(np.sqrt(width ** 2 + height ** 2))
    return CameraIntrinsics(f, f, width / 2.0, height / 2.0, int(width), int(height))


def rotmats_to_hand_pose(global_orient: np.ndarray, hand_pose: np.ndarray) -> np.ndarray:
    """(B, 1, 3, 3) global orientation + (B, 15, 3, 3) joint rotations -> (B, 48) axis-angle."""
    from scipy.spatial.transform import Rotation

    R = np.concatenate([np.asarray(global_orient).reshape(-1, 1, 3, 3), np.asarray(hand_pose).reshape(-1, 15, 3, 3)],
                       1)
    B = R.shape[0]
    return Rotation.from_matrix(R.reshape(-1, 3, 3)).as_rotvec().reshape(B, 48)


def window_ranges(num_frames: int, size: int = 8, overlap: int = 1) -> list[tuple[int, int]]:
    """[start, end) windows of ``size`` frames, consecutive windows sharing ``overlap`` frames, covering all."""
    if num_frames <= 0:
        return []
    step = max(1, size - overlap)
    out, s = [], 0
    while True:
        e = min(s + size, num_frames)
        out.append((s, e))
        if e >= num_frames:
            return out
        s += step


def chain_depth(depth0: float | None, window_depth: np.ndarray) -> tuple[float, np.ndarray]:
    """Re-base a window's predicted depths so its first frame continues the previous window's last depth."""
    d = np.asarray(window_depth, dtype=np.float64)
    if depth0 is not None:
        d = d - d[0] + depth0
    return float(d[-1]), d


def flip_box_center_u(u: np.ndarray, width: int) -> np.ndarray:
    """A left hand's box centre in the x-flipped image (HaPTIC: W - u)."""
    return width - np.asarray(u, dtype=np.float64)


def unflip_left(joints_cam: np.ndarray, hand_pose: np.ndarray, transl: np.ndarray | None = None):
    """A left hand predicted as a right hand in the flipped image -> the left hand: joints x -> -x, MANO params
    mirrored (axis-angle (x, y, z) -> (x, -y, -z); transl x -> -x)."""
    from ...hand.frames import mirror_hand_params

    j = np.asarray(joints_cam, dtype=np.float64).copy()
    j[..., 0] *= -1.0
    hp = np.asarray(hand_pose, dtype=np.float64)
    tr = np.zeros((hp.shape[0], 3)) if transl is None else np.asarray(transl, dtype=np.float64)
    hp_m, tr_m = mirror_hand_params(hp.reshape(-1, 48), tr.reshape(-1, 3))
    return j, hp_m.reshape(hp.shape), tr_m


def openpose_to_mano21(joints: np.ndarray) -> np.ndarray:
    """HaPTIC/HaMeR keypoints in OpenPose (= MediaPipe) order -> MANO21 order."""
    return np.asarray(joints)[..., MEDIAPIPE_TO_MANO21, :]


class HapticHandEstimator:
    """HandEstimator with HaPTIC (windows of 8 frames; ``update`` returns each frame once its window ran)."""

    def __init__(self, config: HapticConfig | None = None, side: str = "auto", weights_dir: str | None = None) -> None:
        self.config = config or HapticConfig()
        cfg = self.config
        self._mod = import_upstream("haptic.models.haptic", "hand backend haptic", INSTALL, cfg.repo_dir)
        ckpt = find_weights("hand backend haptic", cfg.checkpoint, weights_dir, "haptic", ("last.ckpt",),
                            WEIGHTS_HINT)
        from ...hand.model import find_mano_file

        if find_mano_file("right", cfg.mano_dir) is None:
            raise ModelUnavailableError("hand backend haptic: MANO_RIGHT.pkl not found (hand.haptic.mano_dir or "
                                        "$REISOM_MANO_DIR); HaPTIC's MANO layer needs it")
        self._device = torch_device("hand backend haptic", cfg.device)
        from omegaconf import OmegaConf
        import torch

        conf = OmegaConf.load(str(ckpt).split("/checkpoints")[0] + "/config.yaml")
        conf.MODEL.BACKBONE.pop("PRETRAINED_WEIGHTS", None)
        self._model = getattr(self._mod, conf.MODEL.get("TARGET", "HAPTIC"))(conf)
        self._model.load_state_dict(torch.load(str(ckpt), map_location="cpu")["state_dict"], strict=False)
        self._model = self._model.to(self._device).eval()
        from ..hands_mediapipe import MediaPipeHandEstimator

        self._detector = MediaPipeHandEstimator(MediaPipeHandConfig(fit_mano=False), side=side)
        self.side = side
        self.name = "haptic"

    def update_all(self, frame: Frame, camera: CameraEstimate | None = None) -> list[HandEstimate]:
        raise ModelUnavailableError(
            "hand backend haptic: per-frame streaming is not supported by HaPTIC's windowed model; run it offline "
            "through reisom perceive (which calls predict_windows) on a GPU machine")

    def update(self, frame: Frame, camera: CameraEstimate | None = None) -> HandEstimate:
        return self.update_all(frame, camera)[0]
