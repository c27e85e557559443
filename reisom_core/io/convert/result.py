"""ReconstructionResult <-> reisom_msgs ManoTrajectory (whole sequence), HandState (per frame), GraspEvent."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
from jaxtyping import Float

from reisom_core.errors import InputError
from reisom_core.io.convert._buffers import as_array
from reisom_core.io.convert.geometry import T_to_pose, pose_to_T
from reisom_core.io.convert.stamps import header, ns_to_stamp, seconds_to_ns, stamp_to_ns
from reisom_core.io.messages import new_msg
from reisom_core.topics import FRAME_WORLD
from reisom_core.types import HandTrajectory, ReconstructionResult


def result_to_trajectory_msg(result: ReconstructionResult, object_id: str = "object", stamp_ns: int | None = None,
                             frame_id: str = FRAME_WORLD) -> Any:
    """ManoTrajectory of a result (header stamp: the last frame's unless given)."""
    T = result.num_frames
    hand = result.hand
    stamps = [seconds_to_ns(s) for s in result.stamps_s]
    joints = np.zeros(0, dtype=np.float32) if hand.joints is None else \
        np.asarray(hand.joints, dtype=np.float32).reshape(T * 63)
    return new_msg(
        "reisom_msgs/msg/ManoTrajectory",
        header=header(stamps[-1] if stamp_ns is None and stamps else (stamp_ns or 0), frame_id),
        side=hand.side, hand_model=result.hand_model, betas=np.asarray(hand.betas, dtype=np.float32).reshape(10),
        stamps=[ns_to_stamp(s) for s in stamps],
        hand_pose=np.asarray(hand.hand_pose, dtype=np.float32).reshape(T * 48),
        transl=np.asarray(hand.transl, dtype=np.float32).reshape(T * 3), joints=joints,
        stage=np.asarray(result.stage, dtype=np.uint8).reshape(T),
        observed=np.asarray(result.observed, dtype=bool).reshape(T),
        grasp_frame=-1 if result.grasp_frame is None else int(result.grasp_frame),
        object_poses=[T_to_pose(T_) for T_ in np.asarray(result.T_world_obj)], object_id=str(object_id))


def trajectory_msg_to_result(msg: Any, T_world_cam: Float[np.ndarray, "T 4 4"] | None = None,
                             T_world_scene: Float[np.ndarray, "4 4"] | None = None,
                             where: str = "") -> ReconstructionResult:
    """ReconstructionResult of a ManoTrajectory. The message carries neither camera poses nor the world->scene
    transform: pass them (e.g. from /tf and /tf_static); otherwise they are NaN and a warning says so."""
    w = f" on {where}" if where else ""
    stamps = np.array([stamp_to_ns(s) for s in msg.stamps], dtype=np.int64)
    T = len(stamps)
    arrays = {"hand_pose": (as_array(msg.hand_pose, np.float32), 48), "transl": (as_array(msg.transl, np.float32), 3),
              "stage": (as_array(msg.stage, np.int64), 1), "observed": (as_array(msg.observed, bool), 1)}
    for name, (values, per_frame) in arrays.items():
        if values.size != T * per_frame:
            raise InputError(f"ManoTrajectory{w}: {name} has {values.size} values, expected {T} x {per_frame}")
    joints = as_array(msg.joints, np.float32)
    if joints.size not in (0, T * 63):
        raise InputError(f"ManoTrajectory{w}: joints has {joints.size} values, expected 0 or {T} x 63")
    if len(msg.object_poses) != T:
        raise InputError(f"ManoTrajectory{w}: {len(msg.object_poses)} object poses for {T} stamps")
    warnings = []
    if T_world_cam is None:
        T_world_cam = np.full((T, 4, 4), np.nan)
        warnings.append("T_world_cam unknown (not in ManoTrajectory)")
    if T_world_scene is None:
        T_world_scene = np.full((4, 4), np.nan)
        warnings.append("T_world_scene unknown (not in ManoTrajectory)")
    grasp = int(msg.grasp_frame)
    hand = HandTrajectory(side=str(msg.side), hand_pose=arrays["hand_pose"][0].reshape(T, 48),
                          betas=as_array(msg.betas, np.float32), transl=arrays["transl"][0].reshape(T, 3),
                          frame=str(msg.header.frame_id), joints=joints.reshape(T, 21, 3) if joints.size else None)
    return ReconstructionResult(
        stamps_s=stamps / 1e9, hand=hand,
        T_world_obj=np.stack([pose_to_T(p, where) for p in msg.object_poses]) if T else np.zeros((0, 4, 4)),
        T_world_cam=np.asarray(T_world_cam), T_world_scene=np.asarray(T_world_scene),
        grasp_frame=None if grasp < 0 else grasp, stage=arrays["stage"][0], observed=arrays["observed"][0],
        hand_model=str(msg.hand_model), warnings=warnings)


@dataclass
class HandStateFrame:
    """One hand state as a HandState message carries it, in ``frame_id`` (the world frame unless a live state
    published before the world frame says otherwise: reisom_core.live.hand_stream)."""

    stamp_ns: int
    side: str
    hand_model: str
    hand_pose: Float[np.ndarray, "48"]
    betas: Float[np.ndarray, "10"]
    transl: Float[np.ndarray, "3"]
    joints: Float[np.ndarray, "21 3"] | None
    stage: int
    observed: bool
    frame_id: str = FRAME_WORLD


def hand_state_to_msg(result: ReconstructionResult, t: int, frame_id: str = FRAME_WORLD) -> Any:
    """HandState of frame ``t`` of a result (joints NaN when the result has none)."""
    hand = result.hand
    return hand_state_frame_to_msg(HandStateFrame(
        seconds_to_ns(result.stamps_s[t]), hand.side, result.hand_model, hand.hand_pose[t], hand.betas,
        hand.transl[t], None if hand.joints is None else hand.joints[t], int(result.stage[t]),
        bool(result.observed[t]), frame_id))


def hand_state_frame_to_msg(state: HandStateFrame) -> Any:
    """The HandState message of a HandStateFrame (joints NaN when None); ``msg_to_hand_state`` is its inverse."""
    joints = np.full(63, np.nan, dtype=np.float32) if state.joints is None else \
        np.asarray(state.joints, dtype=np.float32).reshape(63)
    x, y, z = (float(v) for v in np.asarray(state.transl).reshape(3))
    return new_msg("reisom_msgs/msg/HandState", header=header(int(state.stamp_ns), state.frame_id), side=state.side,
                   hand_model=state.hand_model, hand_pose=np.asarray(state.hand_pose, dtype=np.float32).reshape(48),
                   betas=np.asarray(state.betas, dtype=np.float32).reshape(10),
                   transl=new_msg("geometry_msgs/msg/Vector3", x=x, y=y, z=z), joints=joints,
                   stage=int(state.stage), observed=bool(state.observed))


def msg_to_hand_state(msg: Any) -> HandStateFrame:
    """The HandStateFrame of a HandState message (joints None when NaN); inverse of ``hand_state_frame_to_msg``."""
    joints = as_array(msg.joints, np.float32)
    return HandStateFrame(stamp_to_ns(msg.header.stamp), str(msg.side), str(msg.hand_model),
                          as_array(msg.hand_pose, np.float32), as_array(msg.betas, np.float32),
                          np.array([msg.transl.x, msg.transl.y, msg.transl.z]),
                          None if np.all(np.isnan(joints)) else joints.reshape(21, 3), int(msg.stage),
                          bool(msg.observed), str(msg.header.frame_id))


@dataclass
class GraspEventData:
    stamp_ns: int
    object_id: str
    event: str  # "grasp", "release" or "none"
    frame_index: int
    translation_threshold_m: float
    rotation_threshold_rad: float


def grasp_event_to_msg(result: ReconstructionResult, object_id: str = "object", translation_threshold_m: float = 0.0,
                       rotation_threshold_rad: float = 0.0, frame_id: str = FRAME_WORLD) -> Any:
    """GraspEvent "grasp" at t* (stamped with frame t*), or "none" (frame -1, first stamp) when the object never
    moves."""
    t = result.grasp_frame
    stamp = seconds_to_ns(result.stamps_s[t if t is not None else 0]) if result.num_frames else 0
    return new_msg("reisom_msgs/msg/GraspEvent", header=header(stamp, frame_id), object_id=str(object_id),
                   event="none" if t is None else "grasp", frame_index=-1 if t is None else int(t),
                   translation_threshold_m=float(translation_threshold_m),
                   rotation_threshold_rad=float(rotation_threshold_rad))


def msg_to_grasp_event(msg: Any) -> GraspEventData:
    return GraspEventData(stamp_to_ns(msg.header.stamp), str(msg.object_id), str(msg.event), int(msg.frame_index),
                          float(msg.translation_threshold_m), float(msg.rotation_threshold_rad))
