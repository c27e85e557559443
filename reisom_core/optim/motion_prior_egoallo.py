"""EgoAllo adapter (brentyi/egoallo) as a MotionPrior: a head (central pupil frame, CPF) trajectory synthesised
from third-person camera poses, as the paper's supplementary describes.

Built by ``motion_prior.build_motion_prior`` for ``motion_prior.kind: egoallo`` with the optimizer's
``MotionContext`` (camera trajectory, hand side, scene cloud). The wrist (global orientation and translation) of
unobserved frames is completed kinematically (EgoAllo's body output has no MANO wrist here); EgoAllo's sampled
hand joint rotations replace the fingers of the unobserved frames.

Conversions (pure functions, tested): CPF from the camera (Aria's CPF axes: x left, y up, z forward; the optical
camera's x right, y down, z forward: a 180 deg turn about z), turned about world z toward the grasping hand by at
most 30 deg, in EgoAllo's ``wxyz_xyz`` layout with T + 1 poses; EgoAllo's hand rotations (T, 30, 3, 3: 15 left then
15 right) -> the side's 45 finger axis-angles. EgoAllo itself needs Python >= 3.12, JAX and the SMPL-H model: it
runs where those are installed.
"""

from __future__ import annotations

import numpy as np

from reisom_core.errors import InputError, ModelUnavailableError
from reisom_core.geometry import se3, so3
from reisom_core.upstream import import_upstream, torch_device

from .config import MotionPriorConfig, WorldFrameConfig
from .world_frame import world_from_scene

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


def load_egoallo(config: MotionPriorConfig):
    """EgoAllo's (inference_utils, sampling, fncsmpl) modules; ModelUnavailableError naming what to install or set
    when its code is not importable or its checkpoint / SMPL-H model are not configured."""
    cfg = config.egoallo
    modules = tuple(import_upstream(f"egoallo.{m}", "motion prior egoallo", INSTALL, cfg.repo_dir)
                    for m in ("inference_utils", "sampling", "fncsmpl"))
    if not cfg.checkpoint_dir or not cfg.smplh_path:
        raise ModelUnavailableError("motion prior egoallo: set motion_prior.egoallo.checkpoint_dir and "
                                    f"motion_prior.egoallo.smplh_path. {INSTALL}")
    return modules


class EgoAlloMotionPrior:
    """MotionPrior running EgoAllo's guided sampler, conditioned on the camera trajectory of ``context``.

    ``config`` is the whole MotionPriorConfig (its ``egoallo`` section says where EgoAllo is; the kinematic
    settings complete the wrist); ``wrist_completion`` is the MotionPrior that fills the wrist (the kinematic one).
    """

    name = "egoallo"

    def __init__(self, config: MotionPriorConfig, context, wrist_completion) -> None:
        self.config = config
        cfg = config.egoallo
        self._inference, self._sampling, self._fncsmpl = load_egoallo(config)
        if context is None:
            raise InputError("motion prior egoallo: it needs the camera trajectory (a MotionContext); "
                             "reisom_core.optim.reconstruct passes it")
        self.device = torch_device("motion prior egoallo", cfg.device)
        self.context = context
        self.wrist_completion = wrist_completion
        self.T_world_scene = scene_world_frame(context.T_scene_cam[0], context.scene_points)

    def complete(self, observed_mask, hand_pose, transl, initial_pose=None, stamps_s=None, approach_dir=None):
        import torch

        obs = np.asarray(observed_mask, bool)
        n = obs.shape[0]
        T_scene_cam = np.asarray(self.context.T_scene_cam, dtype=np.float64)
        if len(T_scene_cam) < n:
            raise InputError(f"motion prior egoallo: {n} frames to complete but the camera trajectory has only "
                             f"{len(T_scene_cam)} poses")
        if not obs.any():
            raise InputError("motion prior egoallo: no observed hand frame to guide the sampler")
        out_pose, out_transl = self.wrist_completion.complete(obs, hand_pose, transl, initial_pose, stamps_s,
                                                              approach_dir)
        T_world_cam = self.T_world_scene @ T_scene_cam[:n]
        hand_world = se3.transform_points(self.T_world_scene, np.asarray(out_transl, dtype=np.float64))
        Ts = torch.from_numpy(head_trajectory(T_world_cam, hand_world, self.config.egoallo.max_turn_deg)).float()
        denoiser = self._inference.load_denoiser(self.config.egoallo.checkpoint_dir)
        body = self._fncsmpl.SmplhModel.load(self.config.egoallo.smplh_path)
        traj = self._sampling.run_sampling_with_stitching(denoiser, body_model=body,
                                                          guidance_mode=self.config.egoallo.guidance_mode,
                                                          Ts_world_cpf=Ts, num_samples=1, device=self.device)
        fingers = hand_rotmats_to_finger_pose(np.asarray(traj.hand_rotmats[0].cpu().numpy()), self.context.side)
        if fingers.shape[0] != n:
            raise InputError(f"motion prior egoallo: the sampler returned {fingers.shape[0]} frames for {n}")
        out_pose = np.array(out_pose, dtype=np.float64, copy=True)
        out_pose[~obs, 3:] = fingers[~obs]
        return out_pose, np.array(out_transl, dtype=np.float64, copy=True)


def scene_world_frame(T_scene_cam0: np.ndarray, scene_points: np.ndarray | None) -> np.ndarray:
    """A gravity-aligned (z up) frame for EgoAllo, T_world_scene: the optimizer's world frame rule (support plane,
    else the first camera's up direction), with its origin at the scene origin."""
    T_world_scene, _ = world_from_scene(T_scene_cam0, np.zeros(3), scene_points, WorldFrameConfig())
    return T_world_scene
