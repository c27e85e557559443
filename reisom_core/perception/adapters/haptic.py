"""HaPTIC adapter (JudyYe/haptic): temporally coherent MANO hands from RGB, in 8-frame windows overlapping by 1.

Conversions (pure functions, tested): rotation matrices -> axis-angle hand_pose (48), camera-frame joints in
MANO21 order (HaPTIC, built on HaMeR, outputs OpenPose/MediaPipe order), default intrinsics f = sqrt(W^2 + H^2)
with the principal point at the centre when none are known, window layout, depth chaining across windows (each
window's depths re-based on the last depth of the previous one, as its demo does), and left hands (predicted as
right hands in the x-flipped image: box centre u -> W - u, joints x -> -x, MANO parameters mirrored).
HaPTIC runs as its own program over whole clips on a GPU; ``HapticHandEstimator`` reads the per-frame results
its demo.py saves.
"""

from __future__ import annotations

import numpy as np

from ...errors import ModelUnavailableError
from ...geometry import so3
from ...hand.joints import MEDIAPIPE_TO_MANO21
from ...types import CameraEstimate, CameraIntrinsics, Frame, HandEstimate
from ..config import HapticConfig
from ...upstream import import_upstream
from ...hand.frames import mirror_hand_params

INSTALL = ("git clone https://github.com/JudyYe/haptic, install it (pytorch3d, hydra) on a CUDA machine and set "
           "hand.haptic.repo_dir; put MANO_RIGHT.pkl in hand.haptic.mano_dir")
WEIGHTS_HINT = "download the HaPTIC checkpoint (see its README) and set hand.haptic.checkpoint"


def default_intrinsics(width: int, height: int) -> CameraIntrinsics:
    """HaPTIC's fallback camera: f = sqrt(W^2 + H^2), principal point at the image centre."""
    f = float(np.sqrt(width ** 2 + height ** 2))
    return CameraIntrinsics(f, f, width / 2.0, height / 2.0, int(width), int(height))


def rotmats_to_hand_pose(global_orient: np.ndarray, hand_pose: np.ndarray) -> np.ndarray:
    """(B, 1, 3, 3) global orientation + (B, 15, 3, 3) joint rotations -> (B, 48) axis-angle."""
    R = np.concatenate([np.asarray(global_orient).reshape(-1, 1, 3, 3), np.asarray(hand_pose).reshape(-1, 15, 3, 3)],
                       1)
    B = R.shape[0]
    return so3.matrix_to_axis_angle(R.reshape(-1, 3, 3).astype(np.float64)).reshape(B, 48)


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
    j = np.asarray(joints_cam, dtype=np.float64).copy()
    j[..., 0] *= -1.0
    hp = np.asarray(hand_pose, dtype=np.float64)
    tr = np.zeros((hp.shape[0], 3)) if transl is None else np.asarray(transl, dtype=np.float64)
    hp_m, tr_m = mirror_hand_params(hp.reshape(-1, 48), tr.reshape(-1, 3))
    return j, hp_m.reshape(hp.shape), tr_m


def openpose_to_mano21(joints: np.ndarray) -> np.ndarray:
    """HaPTIC/HaMeR keypoints in OpenPose (= MediaPipe) order -> MANO21 order."""
    return np.asarray(joints)[..., MEDIAPIPE_TO_MANO21, :]


def load_frame_result(path) -> dict:
    """One per-frame pickle written by HaPTIC's demo.py (``save_as_frames``) as numpy arrays."""
    import pickle

    import torch  # noqa: F401  (the pickles hold torch tensors)

    with open(path, "rb") as fh:
        d = pickle.load(fh)
    out = {}
    for k, v in d.items():
        if hasattr(v, "detach"):
            v = v.detach().cpu().numpy()
        elif isinstance(v, list) and v and hasattr(v[0], "detach"):
            v = np.stack([x.detach().cpu().numpy() for x in v])
        out[k] = v
    return out


def haptic_result_to_estimate(result: dict, index: int, fitter_for_side) -> HandEstimate:
    """A HaPTIC per-frame result -> HandEstimate (camera frame, MANO21 joints, axis-angle hand_pose, transl).

    ``cJoints`` (1, 21, 3) are camera-frame joints in OpenPose order, already x-flipped back for left hands;
    ``global_orient`` / ``hand_pose`` are rotation matrices of the right hand predicted in the flipped image, so
    left hands get mirrored parameters. HaPTIC saves no MANO translation (its camera translation applies to its
    own MANO wrapper): ``transl`` is the least-squares one putting our hand model's joints on ``cJoints``.
    """
    import torch

    right = bool(np.asarray(result.get("right", [True])).reshape(-1)[0])
    side = "right" if right else "left"
    joints = openpose_to_mano21(np.asarray(result["cJoints"], dtype=np.float64).reshape(21, 3))
    hand_pose = rotmats_to_hand_pose(result["global_orient"], result["hand_pose"])  # (1, 48)
    if not right:
        _, hand_pose, _ = unflip_left(joints, hand_pose)
    betas = np.asarray(result.get("betas", np.zeros((1, 10))), dtype=np.float64).reshape(-1)[:10]
    model = fitter_for_side(side)
    with torch.no_grad():
        j0 = model(torch.as_tensor(hand_pose, dtype=torch.float32), torch.as_tensor(betas, dtype=torch.float32),
                   torch.zeros(1, 3)).joints[0].double().numpy()
    transl = (joints - j0).mean(0)
    K = np.asarray(result.get("intr", np.eye(3)), dtype=np.float64).reshape(-1, 3)[-3:] if "intr" in result else None
    kp = np.full((21, 2), np.nan)
    if K is not None and K.shape == (3, 3):
        uvz = joints @ K.T
        kp = uvz[:, :2] / uvz[:, 2:]
    return HandEstimate(index, side, True, 1.0, hand_pose[0], betas, transl, joints, kp,
                        hand_model=model.name, source="haptic")


class HapticHandEstimator:
    """HandEstimator reading HaPTIC's results. HaPTIC runs as its own program on a GPU over whole clips (8-frame
    windows, overlap 1): run its demo.py on the video, then point ``hand.haptic.results_dir`` at the folder of
    per-frame pickles it wrote (sorted file names = frame order); this estimator converts them per frame."""

    def __init__(self, config: HapticConfig | None = None, side: str = "auto", weights_dir: str | None = None) -> None:
        from pathlib import Path

        self.config = config or HapticConfig()
        cfg = self.config
        if not cfg.results_dir:
            import_upstream("haptic.models.haptic", "hand backend haptic", INSTALL, cfg.repo_dir)
            raise ModelUnavailableError(
                "hand backend haptic: HaPTIC runs over whole clips on a GPU (python demo.py in its repo, with its "
                "checkpoint and MANO_RIGHT.pkl); then set hand.haptic.results_dir to the folder of per-frame .pkl "
                "results it wrote")
        d = Path(cfg.results_dir)
        self._files = sorted(d.rglob("*.pkl")) if d.is_dir() else []
        if not self._files:
            raise ModelUnavailableError(f"hand backend haptic: no HaPTIC .pkl results in {d}")
        self.side = side
        self.name = "haptic"
        self._models: dict[str, object] = {}

    def _model(self, side: str):
        if side not in self._models:
            from ...hand import load_hand_model

            self._models[side] = load_hand_model(side, kind="auto", mano_dir=self.config.mano_dir)
        return self._models[side]

    def update_all(self, frame: Frame, camera: CameraEstimate | None = None) -> list[HandEstimate]:
        if frame.index >= len(self._files):
            return []
        return [haptic_result_to_estimate(load_frame_result(self._files[frame.index]), frame.index, self._model)]

    def update(self, frame: Frame, camera: CameraEstimate | None = None) -> HandEstimate:
        hands = [h for h in self.update_all(frame, camera) if self.side not in ("right", "left") or h.side == self.side]
        if not hands:
            return HandEstimate.invalid(frame.index, self.side if self.side in ("right", "left") else "right",
                                        self.name)
        return hands[0]
