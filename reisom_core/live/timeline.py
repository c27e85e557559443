"""The live stages' outputs on the reconstruction's timeline (what a live window or the final run reconstructs).

Live, each perception stage processes the newest frame it can and skips the rest, so the stages cover different
frames. ``align_live_timeline`` puts them on one timeline: ``kind`` "camera" takes every camera frame from the
hand stage's first frame to its newest (those within ``max_gap_s`` of a hand-stage frame, as poses are
interpolated), "hand" only the frames the hand stage processed. On it: the camera pose of each frame
(``perception.stage_alignment.interpolate_poses``: interpolated, or held within ``hold_s``), the object pose
interpolated in the scene frame (lost where too far from a processed frame), the nearest camera calibration, and
whether the hand stage processed the frame (the others are completed like frames where it saw no hand). Frames
with no camera pose in reach are dropped. The notes say what was interpolated, completed, lost or dropped.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from jaxtyping import Bool, Float, Int

from reisom_core import topics as T
from reisom_core.errors import InputError
from reisom_core.geometry import se3
from reisom_core.perception.stage_alignment import AlignmentConfig, interpolate_poses

KINDS = ("camera", "hand")


@dataclass
class LiveTimeline:
    """The frames a live run reconstructs, with what each stage gave them (scene frame, SI units)."""

    stamps_ns: Int[np.ndarray, "K"]
    info_stamps_ns: Int[np.ndarray, "K"]  # the camera_info whose calibration each frame takes (the nearest)
    T_scene_cam: Float[np.ndarray, "K 4 4"]
    T_cam_obj: Float[np.ndarray, "K 4 4"]  # identity where ``object_valid`` is False
    object_valid: Bool[np.ndarray, "K"]
    hand_processed: Bool[np.ndarray, "K"]  # the hand stage processed this frame (else: completed, no hand)
    notes: list[str] = field(default_factory=list)


def _empty_T() -> np.ndarray:
    return np.zeros((0, 4, 4))


def align_live_timeline(hand_stamps_ns: Int[np.ndarray, "H"], info_stamps_ns: Int[np.ndarray, "I"],
                        camera_stamps_ns: Int[np.ndarray, "C"], T_scene_cam: Float[np.ndarray, "C 4 4"],
                        pose_stamps_ns: Int[np.ndarray, "P"], T_cam_obj: Float[np.ndarray, "P 4 4"],
                        kind: str = "camera", config: AlignmentConfig | None = None) -> LiveTimeline:
    """The live buffers on one timeline. Inputs by stamp, each increasing: the hand stage's frames, the camera_info
    stamps, the scene stage's camera poses, the pose stage's object poses (non-finite: lost). InputError when
    there is nothing to reconstruct (no hand frame, no calibration, no camera pose near any hand frame)."""
    config = config or AlignmentConfig()
    if kind not in KINDS:
        raise InputError(f"live timeline: kind must be one of {', '.join(KINDS)}, got {kind!r}")
    hand = np.asarray(hand_stamps_ns, dtype=np.int64)
    timeline = np.unique(hand)
    if timeline.size == 0:
        raise InputError(f"no frame on {T.HAND_ESTIMATES.name} yet: nothing to reconstruct")
    info = np.asarray(info_stamps_ns, dtype=np.int64)
    if info.size == 0:
        raise InputError(f"no {T.CAMERA_INFO.name} received: the camera's calibration is needed")
    if kind == "camera":  # the camera frames in reach of a hand-stage frame (as poses are interpolated)
        cams = info[(info >= timeline[0]) & (info <= timeline[-1])]
        _, near, _ = interpolate_poses(timeline, np.tile(np.eye(4), (timeline.size, 1, 1)), cams, config)
        timeline = np.union1d(timeline, cams[near])
    cam_stamps = np.asarray(camera_stamps_ns, dtype=np.int64)
    T_sc_all = np.asarray(T_scene_cam, dtype=np.float64).reshape(-1, 4, 4) if cam_stamps.size else _empty_T()
    T_sc, cam_ok, cam_exact = interpolate_poses(cam_stamps, T_sc_all, timeline, config)
    poses = np.asarray(T_cam_obj, dtype=np.float64).reshape(-1, 4, 4)
    pose_stamps = np.asarray(pose_stamps_ns, dtype=np.int64)
    finite = np.array([bool(np.all(np.isfinite(P))) for P in poses], dtype=bool)
    pose_stamps, poses = pose_stamps[finite], poses[finite]
    T_sc_at_pose, ok_at_pose, _ = interpolate_poses(cam_stamps, T_sc_all, pose_stamps, config)
    pose_stamps, T_sc_at_pose, poses = pose_stamps[ok_at_pose], T_sc_at_pose[ok_at_pose], poses[ok_at_pose]
    T_so = np.einsum("nij,njk->nik", T_sc_at_pose, poses) if pose_stamps.size else _empty_T()
    T_so_q, obj_ok, obj_exact = interpolate_poses(pose_stamps, T_so, timeline, config)
    keep = cam_ok
    kept = int(keep.sum())
    if kept == 0:
        raise InputError(f"none of the {timeline.size} hand frames has a camera pose within {config.max_gap_s} s "
                         f"on {T.TF.name}: the scene stage processed no frame near them")
    stamps = timeline[keep]
    nearest = info[np.argmin(np.abs(info[None, :] - stamps[:, None]), axis=1)]
    T_co = np.tile(np.eye(4), (kept, 1, 1))
    valid = obj_ok[keep]
    for k, i in enumerate(np.flatnonzero(keep)):
        if obj_ok[i]:
            T_co[k] = se3.invert_T(T_sc[i]) @ T_so_q[i]
    processed = np.isin(stamps, hand)
    notes = []
    if kept < timeline.size:
        notes.append(f"{timeline.size - kept} frames without a camera pose in reach: dropped")
    skipped = int((~processed).sum())
    if skipped:
        notes.append(f"hand stage skipped {skipped} of {kept} frames: their hand is completed")
    if (cam_ok & ~cam_exact).any():
        notes.append(f"camera pose interpolated on {int((cam_ok & ~cam_exact).sum())} of {kept} frames")
    if (cam_ok & obj_ok & ~obj_exact).any():
        notes.append(f"object pose interpolated on {int((cam_ok & obj_ok & ~obj_exact).sum())} of {kept} frames")
    if (cam_ok & ~obj_ok).any():
        notes.append(f"no object pose within {config.max_gap_s} s on {int((cam_ok & ~obj_ok).sum())} "
                     f"of {kept} frames: lost")
    return LiveTimeline(stamps, nearest, T_sc[keep], T_co, valid, processed, notes)


__all__ = ["KINDS", "LiveTimeline", "align_live_timeline"]
