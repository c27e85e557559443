"""Human hand -> robot hand joint trajectories with dex-retargeting's position retargeting (its mode for video).

The robot gets a 6-DoF floating base (dex-retargeting's dummy free joint), so each frame yields the robot's joint
positions and the world pose of its wrist link. Human keypoints (MediaPipe order, world frame, metres) are first
scaled about the human wrist by ``scale`` (1.0 = dex-retargeting's position retargeting as is: robot fingertips
go where the human's were, which keeps object contacts; ``"auto"`` = robot hand length / human hand length, which
matches hand sizes instead). The reported fingertip error is the distance between each robot fingertip link
(forward kinematics with pinocchio, after clipping to the joint limits) and the *scaled* human fingertip.
"""

from __future__ import annotations

import contextlib
import io
import time
import warnings
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from jaxtyping import Float

from reisom_core.errors import InputError, ModelUnavailableError
from reisom_core.export.robots import RobotHand
from reisom_core.geometry import so3
from reisom_core.geometry.se3 import fit_rigid
from reisom_core.io.atomic import atomic_write_npz

DUMMY_PREFIX = "dummy_"
# MediaPipe chain wrist -> middle MCP -> PIP -> DIP -> tip: the human hand length for scale="auto".
_MIDDLE_CHAIN = (0, 9, 10, 11, 12)


@dataclass
class RetargetResult:
    """One retargeted trajectory (world frame, metres, radians)."""

    robot: str
    urdf_path: str
    joint_names: list[str]  # the robot's movable joints (the floating base excluded)
    qpos: Float[np.ndarray, "T J"]
    joint_limits: Float[np.ndarray, "J 2"]
    wrist_link: str
    T_world_robot_wrist: Float[np.ndarray, "T 4 4"]  # world pose of wrist_link
    tip_links: list[str]
    tips_robot_world: Float[np.ndarray, "T K 3"]
    tips_human_world: Float[np.ndarray, "T K 3"]  # after scaling
    fingertip_error_m: Float[np.ndarray, "T K"]
    scale: float
    seconds_per_frame: float
    extra: dict = field(default_factory=dict)

    @property
    def mean_fingertip_error_m(self) -> float:
        return float(np.mean(self.fingertip_error_m))


def _require():
    try:
        import pinocchio  # noqa: F401
        from dex_retargeting.retargeting_config import RetargetingConfig
    except ImportError as exc:
        raise ModelUnavailableError(
            f"retargeting needs dex-retargeting and pinocchio ({exc}): `make install` installs both "
            "(requirements/export.in, export-nodeps.in, from the lock)") from exc
    return RetargetingConfig


def human_hand_length(keypoints_mp: Float[np.ndarray, "T 21 3"]) -> float:
    """Median over frames of the wrist -> middle fingertip chain length (bone lengths summed)."""
    seg = np.diff(keypoints_mp[:, _MIDDLE_CHAIN], axis=1)
    return float(np.median(np.linalg.norm(seg, axis=-1).sum(-1)))


def robot_hand_length(robot: RobotHand) -> float:
    """Distance from the wrist link to the middle (else the mean non-thumb) fingertip at the mid-range pose."""
    import pinocchio as pin

    model = pin.buildModelFromUrdf(str(robot.urdf_path))
    data = model.createData()
    q = np.clip(pin.neutral(model), model.lowerPositionLimit, model.upperPositionLimit)
    pin.forwardKinematics(model, data, q)
    pin.updateFramePlacements(model, data)
    wrist = data.oMf[model.getFrameId(robot.wrist_link_name)].translation
    tips = [data.oMf[model.getFrameId(t)].translation for t in robot.tip_link_names[1:]]
    target = tips[1] if len(tips) >= 3 else np.mean(tips, axis=0)
    return float(np.linalg.norm(target - wrist))


def retarget_keypoints(keypoints_mp_world: Float[np.ndarray, "T 21 3"], robot: RobotHand,
                       scale: float | str = 1.0, warm_up_iterations: int = 10,
                       passes_per_frame: int = 1, ftol_abs: float | None = 1e-8) -> RetargetResult:
    """Retarget a human keypoint trajectory (MediaPipe order, world frame) to ``robot``.

    ``passes_per_frame`` optimizer runs per frame (each restarting from the last solution) and ``ftol_abs``
    (nlopt's absolute tolerance on the loss) trade time for fingertip precision.
    """
    with warnings.catch_warnings():  # dex-retargeting 0.5 uses members pinocchio 4 marks deprecated
        warnings.simplefilter("ignore", DeprecationWarning)
        return _retarget(keypoints_mp_world, robot, scale, warm_up_iterations, passes_per_frame, ftol_abs)


def _retarget(keypoints_mp_world, robot: RobotHand, scale, warm_up_iterations: int, passes_per_frame: int,
              ftol_abs: float | None) -> RetargetResult:
    RetargetingConfig = _require()
    import pinocchio as pin

    kp = np.asarray(keypoints_mp_world, dtype=np.float64)
    if kp.ndim != 3 or kp.shape[1:] != (21, 3) or kp.shape[0] == 0:
        raise InputError(f"keypoints must be (T>0, 21, 3) in MediaPipe order, got {kp.shape}")
    if not np.all(np.isfinite(kp)):
        raise InputError(f"keypoints have non-finite values at frames {np.flatnonzero(~np.isfinite(kp).all((1, 2)))}")
    s = robot_hand_length(robot) / human_hand_length(kp) if scale == "auto" else float(scale)
    if not s > 0:
        raise InputError(f"retargeting scale must be positive, got {scale!r}")
    kp_scaled = kp[:, :1] + s * (kp - kp[:, :1])

    cfg_dict = dict(type="position", urdf_path=str(robot.urdf_path), target_link_names=list(robot.target_link_names),
                    target_link_human_indices=np.asarray(robot.target_human_indices), add_dummy_free_joint=True,
                    target_joint_names=list(robot.target_joint_names) if robot.target_joint_names else None,
                    low_pass_alpha=-1.0, **robot.extra_config)  # alpha outside [0, 1]: no temporal filter
    with contextlib.redirect_stdout(io.StringIO()):
        try:
            retargeting = RetargetingConfig.from_dict(cfg_dict).build()
        except ValueError as exc:
            raise InputError(f"dex-retargeting rejected {robot.urdf_path}: {exc}") from exc
    opt = retargeting.optimizer
    if ftol_abs is not None:
        opt.opt.set_ftol_abs(ftol_abs)  # dex-retargeting's default (1e-5) stops a few mm short of reachable targets
    wrapper = opt.robot
    names = wrapper.dof_joint_names
    limits = wrapper.joint_limits.copy()
    human_idx = np.asarray(robot.target_human_indices)
    link_ids = {name: wrapper.get_link_index(name)
                for name in set(robot.target_link_names) | set(robot.tip_link_names) | {robot.wrist_link_name}}

    def fk(q: np.ndarray, links: list[str]) -> np.ndarray:
        wrapper.compute_forward_kinematics(q)
        return np.stack([wrapper.get_link_pose(link_ids[name]) for name in links])

    # Initial floating-base pose: rigid fit of the robot's target links (mid-range joints, base at identity) to
    # the first frame's human targets, then a few optimizer passes on that frame.
    q0 = retargeting.get_qpos(np.zeros(len(opt.idx_pin2fixed)) if len(opt.idx_pin2fixed) else None)
    dummy = np.array([n.startswith(DUMMY_PREFIX) for n in names])
    q0[dummy] = 0.0
    robot_pts = fk(q0, robot.target_link_names)[:, :3, 3]
    R, t = fit_rigid(robot_pts, kp_scaled[0, human_idx])
    quat = np.asarray(so3.matrix_to_quaternion(R))  # wxyz, as pytransform3d (dex-retargeting) expects
    with contextlib.redirect_stdout(io.StringIO()):
        retargeting.warm_start(t, quat)  # sets the URDF root link's pose (the child of the dummy joints)
        for _ in range(warm_up_iterations):
            retargeting.retarget(kp_scaled[0, human_idx])

    T = kp.shape[0]
    qpos_all = np.zeros((T, len(names)))
    tic = time.perf_counter()
    with contextlib.redirect_stdout(io.StringIO()):
        for i in range(T):
            for _ in range(passes_per_frame):  # each pass restarts from the last solution: finer convergence
                qpos_all[i] = retargeting.retarget(kp_scaled[i, human_idx])
    per_frame = (time.perf_counter() - tic) / T
    qpos_all = np.clip(qpos_all, limits[:, 0], limits[:, 1])

    wrist_pose = np.zeros((T, 4, 4))
    tips_robot = np.zeros((T, len(robot.tip_link_names), 3))
    for i in range(T):
        poses = fk(qpos_all[i], [robot.wrist_link_name] + list(robot.tip_link_names))
        wrist_pose[i] = poses[0]
        tips_robot[i] = poses[1:, :3, 3]
    tips_human = kp_scaled[:, robot.tip_human_indices]
    err = np.linalg.norm(tips_robot - tips_human, axis=-1)
    keep = ~dummy
    return RetargetResult(robot=robot.name, urdf_path=str(robot.urdf_path),
                          joint_names=[n for n, k in zip(names, keep) if k], qpos=qpos_all[:, keep],
                          joint_limits=limits[keep], wrist_link=robot.wrist_link_name,
                          T_world_robot_wrist=wrist_pose, tip_links=list(robot.tip_link_names),
                          tips_robot_world=tips_robot, tips_human_world=tips_human, fingertip_error_m=err,
                          scale=float(s), seconds_per_frame=per_frame,
                          extra={"pinocchio": pin.__version__})


def save_retarget_npz(path: str | Path, res: RetargetResult, stamps_s: np.ndarray | None = None,
                      observed: np.ndarray | None = None, frame_index: np.ndarray | None = None,
                      frame_valid: np.ndarray | None = None) -> Path:
    """OUT.npz with the keys of :class:`RetargetResult` (strings as unicode arrays), written atomically."""
    arrays = dict(robot=np.array(res.robot), urdf_path=np.array(res.urdf_path),
                  joint_names=np.array(res.joint_names), qpos=res.qpos, joint_limits=res.joint_limits,
                  wrist_link=np.array(res.wrist_link), T_world_robot_wrist=res.T_world_robot_wrist,
                  tip_links=np.array(res.tip_links), tips_robot_world=res.tips_robot_world,
                  tips_human_world=res.tips_human_world, fingertip_error_m=res.fingertip_error_m,
                  scale=np.array(res.scale), mean_fingertip_error_m=np.array(res.mean_fingertip_error_m))
    if stamps_s is not None:
        arrays["stamps_s"] = np.asarray(stamps_s, dtype=np.float64)
    if observed is not None:  # False: the human hand was not seen, its pose is the reconstruction's completion
        arrays["observed"] = np.asarray(observed, dtype=bool)
    if frame_index is not None:  # index of each frame in the input video (an export cut to valid frames)
        arrays["frame_index"] = np.asarray(frame_index, dtype=np.int64)
    if frame_valid is not None:  # the frame passed the reconstruction's per-frame quality checks
        arrays["frame_valid"] = np.asarray(frame_valid, dtype=bool)
    return atomic_write_npz(path, **arrays)
