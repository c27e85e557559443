"""EgoAllo adapter (brentyi/egoallo) as a MotionPrior: a head (central pupil frame, CPF) trajectory synthesised
from third-person camera poses, as the paper's supplementary describes.

Conversions (pure functions, tested): CPF from the camera (Aria's CPF axes: x left, y up, z forward; the optical
camera's x right, y down, z forward: a 180 deg turn about z), turned about world z toward the grasping hand by at
most 30 deg, in EgoAllo's ``wxyz_xyz`` layout with T + 1 poses; EgoAllo's hand rotations (T, 30, 3, 3: 15 left then
15 right) -> the side's 45 finger axis-angles. EgoAllo itself needs Python >= 3.12, JAX and the SMPL-H model: it
runs where those are installed.
"""

from __future__ import annotations

import numpy as np

from ...errors import InputError
from ...geometry import so3
from ..config import EgoAlloConfig
from ._common import import_upstream

INSTALL = ("EgoAllo needs Python >= 3.12: git clone https://github.com/brentyi/egoallo, pip install -e it (with "
           "jax, jaxls), download its checkpoint and the SMPL-H model (smplh/neutral/model.npz), and set "
           "motion_prior.egoallo.repo_dir / checkpoint_dir / smplh_path")

T_CAM_CPF = np.diag([-1.0, -1.0, 1.0, 1.0])  # CPF (x left, y up, z forward) in the optical camera frame


def cpf_from_camera(T_world_cam: np.ndarray) -> np.ndarray:
    """T_world_cpf (T, 4, 4) of a virtual head at the camera."""
    return np.asarray(T_world_cam, dtype=np.float64) @ T_CAM_CPF


def turn_toward(T_world_cpf: np.ndarray, target_world: np.ndarray, max_turn_deg: float = 30.0) -> np.ndarray:
    """Rotate each CPF about the world z axis (through its own origin) so that its heading (forward z projected
    onto the world xy plane) turns toward ``target_world`` (T, 3) or (3,), by at most ``max_turn_deg``."""
    T = np.array(T_world_cpf, dtype=np.float64, copy=True)
    tgt = np.broadcast_to(np.asarray(target_world, dtype=np.float64), (T.shape[0], 3))
    fwd = T[:, :3, 2]
    to = tgt - T[:, :3, 3]
    a_f = np.arctan2(fwd[:, 1], fwd[:, 0])
    a_t = np.arctan2(to[:, 1], to[:, 0])
    delta = (a_t - a_f + np.pi) % (2 * np.pi) - np.pi
    delta = np.clip(delta, -np.radians(max_turn_deg), np.radians(max_turn_deg))
    Rz = so3.axis_angle_to_matrix(np.stack([np.zeros_like(delta), np.zeros_like(delta), delta], -1))
    T[:, :3, :3] = Rz @ T[:, :3, :3]
    return T


def to_wxyz_xyz(T: np.ndarray) -> np.ndarray:
    """(T, 4, 4) -> (T, 7) [qw, qx, qy, qz, x, y, z] (EgoAllo's SE3 layout), qw >= 0."""
    q = so3.matrix_to_quaternion(np.asarray(T[:, :3, :3], dtype=np.float64))  # wxyz, w >= 0
    return np.concatenate([q, T[:, :3, 3]], 1)


def head_trajectory(T_world_cam: np.ndarray, hand_world: np.ndarray, max_turn_deg: float = 30.0) -> np.ndarray:
    """EgoAllo's conditioning Ts_world_cpf (T + 1, 7): CPF at the camera, turned toward the grasping hand; the
    first pose is repeated once at the front (EgoAllo takes T + 1 poses for T output frames)."""
    T = turn_toward(cpf_from_camera(T_world_cam), hand_world, max_turn_deg)
    traj = to_wxyz_xyz(T)
    return np.concatenate([traj[:1], traj], 0)


def hand_rotmats_to_finger_pose(hand_rotmats: np.ndarray, side: str) -> np.ndarray:
    """EgoAllo's (T, 30, 3, 3) hand joint rotations (15 left, then 15 right) -> (T, 45) axis-angle of ``side``."""
    R = np.asarray(hand_rotmats, dtype=np.float64)
    if R.shape[1:] != (30, 3, 3):
        raise InputError(f"egoallo: hand_rotmats must be (T, 30, 3, 3), got {R.shape}")
    sel = R[:, 15:] if side == "right" else R[:, :15]
    return so3.matrix_to_axis_angle(sel.reshape(-1, 3, 3)).reshape(R.shape[0], 45)


class EgoAlloMotionPrior:
    """MotionPrior running EgoAllo's guided sampler; needs ``set_context`` with the camera poses first."""

    name = "egoallo"

    def __init__(self, config=None, weights_dir: str | None = None) -> None:
        cfg = config if isinstance(config, EgoAlloConfig) else EgoAlloConfig()
        self.config = cfg
        self._inference = import_upstream("egoallo.inference_utils", "motion prior egoallo", INSTALL, cfg.repo_dir)
        self._sampling = import_upstream("egoallo.sampling", "motion prior egoallo", INSTALL, cfg.repo_dir)
        self._fncsmpl = import_upstream("egoallo.fncsmpl", "motion prior egoallo", INSTALL, cfg.repo_dir)
        if not cfg.checkpoint_dir or not cfg.smplh_path:
            from ...errors import ModelUnavailableError

            raise ModelUnavailableError(f"motion prior egoallo: set checkpoint_dir and smplh_path. {INSTALL}")
        self._T_world_cam: np.ndarray | None = None
        self._side = "right"

    def set_context(self, T_world_cam: np.ndarray, side: str = "right") -> None:
        self._T_world_cam = np.asarray(T_world_cam, dtype=np.float64)
        self._side = side

    def complete(self, observed_mask, hand_pose, transl, initial_pose=None, stamps_s=None, approach_dir=None):
        import torch

        if self._T_world_cam is None or len(self._T_world_cam) != len(hand_pose):
            raise InputError("motion prior egoallo: call set_context(T_world_cam, side) with one camera pose per "
                             "frame before complete()")
        obs = np.asarray(observed_mask, bool)
        if not obs.any():
            raise InputError("motion prior egoallo: no observed hand frame to guide the sampler")
        hand_world = transl.copy()
        idx = np.flatnonzero(obs)
        hand_world[~obs] = transl[idx[np.clip(np.searchsorted(idx, np.flatnonzero(~obs)), 0, len(idx) - 1)]]
        Ts = torch.from_numpy(head_trajectory(self._T_world_cam, hand_world, self.config.max_turn_deg)).float()
        denoiser = self._inference.load_denoiser(self.config.checkpoint_dir)
        body = self._fncsmpl.SmplhModel.load(self.config.smplh_path)
        traj = self._sampling.run_sampling_with_stitching(denoiser, body_model=body, guidance_mode=
                                                          self.config.guidance_mode, Ts_world_cpf=Ts,
                                                          num_samples=1, device=torch.device("cuda"))
        fingers = hand_rotmats_to_finger_pose(traj.hand_rotmats[0].cpu().numpy(), self._side)
        out_pose = np.array(hand_pose, dtype=np.float64, copy=True)
        out_pose[~obs, 3:] = fingers[~obs]
        return out_pose, np.array(transl, dtype=np.float64, copy=True)
