"""reisom_msgs/HandEstimate(Array) <-> per-frame hand rows (``HandFrame``) <-> HandObservations.

Unknown joints / 2-D keypoints travel as NaN (the fixed-size message fields cannot be empty); a frame without
a detection is a HandEstimate with ``valid = false`` carrying the observation's (finite) row unchanged.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Sequence

import numpy as np
from jaxtyping import Float

from reisom_core.errors import InputError
from reisom_core.io.convert._buffers import as_array
from reisom_core.io.convert.stamps import header
from reisom_core.io.messages import new_msg
from reisom_core.topics import FRAME_CAMERA
from reisom_core.types import HandObservations

SIDES = ("right", "left")


@dataclass
class HandFrame:
    """One hand in one image, camera optical frame (m, rad, px), as a HandEstimate carries it."""

    side: str
    valid: bool
    confidence: float
    hand_pose: Float[np.ndarray, "48"]
    betas: Float[np.ndarray, "10"]
    transl_cam: Float[np.ndarray, "3"]
    joints_cam: Float[np.ndarray, "21 3"] | None = None  # MANO21 order
    keypoints_2d: Float[np.ndarray, "21 2"] | None = None
    source: str = "unknown"
    hand_model: str = "mano"


def _fixed(values: np.ndarray | None, size: int, name: str) -> np.ndarray:
    if values is None:
        return np.full(size, np.nan, dtype=np.float32)
    flat = np.asarray(values, dtype=np.float32).reshape(-1)
    if flat.size != size:
        raise InputError(f"hand {name} has {flat.size} values, expected {size}")
    return flat


def hand_frame_to_msg(hand: HandFrame, stamp_ns: int, frame_id: str = FRAME_CAMERA) -> Any:
    """reisom_msgs/HandEstimate of one HandFrame."""
    if hand.side not in SIDES:
        raise InputError(f"hand side must be 'right' or 'left', got {hand.side!r}")
    t = _fixed(hand.transl_cam, 3, "transl_cam").astype(np.float64)
    return new_msg("reisom_msgs/msg/HandEstimate", header=header(stamp_ns, frame_id), side=hand.side,
                   valid=bool(hand.valid), confidence=float(hand.confidence), hand_model=str(hand.hand_model),
                   hand_pose=_fixed(hand.hand_pose, 48, "hand_pose"), betas=_fixed(hand.betas, 10, "betas"),
                   transl=new_msg("geometry_msgs/msg/Vector3", x=float(t[0]), y=float(t[1]), z=float(t[2])),
                   joints=_fixed(hand.joints_cam, 63, "joints_cam"),
                   keypoints_2d=_fixed(hand.keypoints_2d, 42, "keypoints_2d"), source=str(hand.source))


def msg_to_hand_frame(msg: Any, where: str = "") -> HandFrame:
    """HandFrame of a HandEstimate (rosbags or rclpy); all-NaN joints / keypoints become None."""
    side = str(msg.side)
    if side not in SIDES:
        raise InputError(f"HandEstimate{' on ' + where if where else ''} has side {side!r}; expected right or left")
    joints = as_array(msg.joints, np.float32)
    keypoints = as_array(msg.keypoints_2d, np.float32)
    pose, betas = as_array(msg.hand_pose, np.float32), as_array(msg.betas, np.float32)
    if pose.size != 48 or betas.size != 10 or joints.size != 63 or keypoints.size != 42:
        raise InputError(f"HandEstimate{' on ' + where if where else ''} has wrong array sizes")
    return HandFrame(side=side, valid=bool(msg.valid), confidence=float(msg.confidence), hand_pose=pose,
                     betas=betas, transl_cam=np.array([msg.transl.x, msg.transl.y, msg.transl.z], dtype=np.float64),
                     joints_cam=None if np.all(np.isnan(joints)) else joints.reshape(21, 3),
                     keypoints_2d=None if np.all(np.isnan(keypoints)) else keypoints.reshape(21, 2),
                     source=str(msg.source), hand_model=str(msg.hand_model))


def hand_estimates_to_msg(hands: Sequence[HandFrame], stamp_ns: int, frame_id: str = FRAME_CAMERA) -> Any:
    """reisom_msgs/HandEstimateArray of the hands seen in one image."""
    return new_msg("reisom_msgs/msg/HandEstimateArray", header=header(stamp_ns, frame_id),
                   hands=[hand_frame_to_msg(h, stamp_ns, frame_id) for h in hands])


def msg_to_hand_estimates(msg: Any, where: str = "") -> list[HandFrame]:
    return [msg_to_hand_frame(h, where) for h in msg.hands]


def hand_frame_from_observations(obs: HandObservations, t: int, hand_model: str = "mano") -> HandFrame:
    """Row ``t`` of HandObservations as a HandFrame."""
    confidence = float(obs.confidence[t]) if obs.confidence is not None else (1.0 if obs.valid[t] else 0.0)
    return HandFrame(side=obs.side, valid=bool(obs.valid[t]), confidence=confidence,
                     hand_pose=np.asarray(obs.hand_pose[t]), betas=np.asarray(obs.betas),
                     transl_cam=np.asarray(obs.transl_cam[t]),
                     joints_cam=None if obs.joints_cam is None else np.asarray(obs.joints_cam[t]),
                     keypoints_2d=None if obs.keypoints_2d is None else np.asarray(obs.keypoints_2d[t]),
                     source=obs.source, hand_model=hand_model)


def _finite(hand: HandFrame) -> bool:
    return bool(np.all(np.isfinite(hand.hand_pose)) and np.all(np.isfinite(hand.transl_cam))
                and np.all(np.isfinite(hand.betas)) and np.isfinite(hand.confidence))


def _pick(hands: Sequence[HandFrame], side: str) -> HandFrame | None:
    same = [h for h in hands if h.side == side and (not h.valid or _finite(h))]
    if not same:
        return None
    valid = [h for h in same if h.valid]
    pool = valid or same
    return max(pool, key=lambda h: h.confidence)


def hand_observations_from_frames(frames: Sequence[Sequence[HandFrame]], side: str = "right",
                                  source: str | None = None) -> HandObservations:
    """HandObservations of per-frame hand lists: per frame the most confident valid hand of ``side``.

    ``betas`` is the mean over valid frames (the first frame's when none is valid); frames with no hand of
    that side, or whose parameters are not finite (NaN = lost), become invalid zero rows. joints / keypoints are None when no frame carries them."""
    if side not in SIDES:
        raise InputError(f"hand side must be 'right' or 'left', got {side!r}")
    T = len(frames)
    hand_pose = np.zeros((T, 48))
    transl = np.zeros((T, 3))
    valid = np.zeros(T, dtype=bool)
    confidence = np.zeros(T)
    joints = np.full((T, 21, 3), np.nan)
    keypoints = np.full((T, 21, 2), np.nan)
    betas_rows: list[np.ndarray] = []
    first_betas: np.ndarray | None = None
    sources: list[str] = []
    for t, hands in enumerate(frames):
        hand = _pick(hands, side)
        if hand is None or not _finite(hand):  # none of that side, or NaN parameters (a lost track): invalid
            continue
        hand_pose[t], transl[t], valid[t], confidence[t] = hand.hand_pose, hand.transl_cam, hand.valid, hand.confidence
        if hand.joints_cam is not None:
            joints[t] = hand.joints_cam
        if hand.keypoints_2d is not None:
            keypoints[t] = hand.keypoints_2d
        if first_betas is None:
            first_betas = np.asarray(hand.betas, dtype=np.float64)
        if hand.valid:
            betas_rows.append(np.asarray(hand.betas, dtype=np.float64))
        sources.append(hand.source)
    betas = np.mean(betas_rows, axis=0) if betas_rows else (first_betas if first_betas is not None else np.zeros(10))
    return HandObservations(side=side, hand_pose=hand_pose, betas=betas, transl_cam=transl, valid=valid,
                            confidence=confidence,
                            joints_cam=None if np.all(np.isnan(joints)) else joints,
                            keypoints_2d=None if np.all(np.isnan(keypoints)) else keypoints,
                            source=source or (max(sorted(set(sources)), key=sources.count) if sources else "unknown"))
