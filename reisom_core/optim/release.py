"""The release at the end of the interaction stage (not in the paper): in place-type tasks the hand lets go of the
object, and holding it to the object in the trailing frames puts it where it never was.

The object's SDF finds a release (``detect_release``): trailing interaction frames where the estimator's hand is far
from the object at every depth along its camera ray (``trailing_ray_distance``, from
``surface_check.ray_surface_distance``; the estimator's depth error moves the hand along that ray only) have let go
of it. ``blend_released`` then gives those frames the estimator's hand moved by the held frames' correction, as the
approach is moved by one correction, instead of holding it to the object.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from jaxtyping import Bool, Float

from .continuity import min_jerk_profile, slerp_hand_pose, unwrap_hand_pose
from .fast_hand import FastHand
from .objectives import SdfFn
from .surface_check import ray_surface_distance


@dataclass(frozen=True)
class Release:
    """Trailing interaction frames where the hand has let go: from ``first`` (an index into the stage's frames)
    on, every observed frame is farther than the threshold from the object at any depth."""

    first: int | None  # None: no release
    frames: int
    min_distance_m: float  # the least ray-searched distance over the release's observed frames

    def as_dict(self) -> dict:
        return {"first": self.first, "frames": self.frames, "min_distance_mm": round(self.min_distance_m * 1000, 2)}


def detect_release(ray_distance: Float[np.ndarray, "B"], observed: Bool[np.ndarray, "B"], gap_m: float,
                   min_frames: int) -> Release:
    """The trailing run of frames whose observed ones all have ``ray_distance`` > ``gap_m`` (at least
    ``min_frames`` observed ones; unobserved frames at the end join it), extended back over the observed frames
    farther than ``gap_m`` / 3 (the hand leaving), else no release; NaN distances (frames not searched) count as
    touching."""
    obs = np.flatnonzero(np.asarray(observed, bool))
    far = np.asarray(ray_distance) > gap_m
    k = obs.size
    while k > 0 and far[obs[k - 1]]:
        k -= 1
    n = obs.size - k
    if n < max(1, int(min_frames)) or k == 0:  # a hand never near the object is not a release
        return Release(None, 0, float("nan"))
    # back to where the hand began to leave: observed frames more than a third of the gap away
    while k > 1 and np.asarray(ray_distance)[obs[k - 1]] > gap_m / 3.0:
        k -= 1
    first = int(obs[k])  # the first observed frame leaving the object
    return Release(first, int(len(ray_distance) - first), float(np.asarray(ray_distance)[obs[k:]].min()))


def trailing_ray_distance(fast: FastHand, pose: Float[np.ndarray, "B 48"], transl: Float[np.ndarray, "B 3"],
                          T_obj_scene: Float[np.ndarray, "B 4 4"], sdf: SdfFn, cam_centre: Float[np.ndarray, "B 3"],
                          observed: Bool[np.ndarray, "B"], reach_m: float, step_m: float, gap_m: float
                          ) -> Float[np.ndarray, "B"]:
    """``ray_surface_distance`` on the trailing frames only, in chunks from the end back to the first observed
    frame that touches (a release is at the end); NaN for the frames not searched."""
    B = pose.shape[0]
    out = np.full(B, np.nan)
    end = B
    while end > 0:
        lo = max(0, end - 8)
        out[lo:end] = ray_surface_distance(fast, pose[lo:end], transl[lo:end], T_obj_scene[lo:end], sdf,
                                           cam_centre[lo:end], reach_m, step_m)
        seen = observed[lo:end]
        if (out[lo:end][seen] <= gap_m).any():
            break
        end = lo
    return out


def blend_released(hand_pose: Float[np.ndarray, "B 48"], transl: Float[np.ndarray, "B 3"],
                   pose_in: Float[np.ndarray, "B 48"], transl_in: Float[np.ndarray, "B 3"],
                   observed: Bool[np.ndarray, "B"], first: int, blend_frames: int, shape: str = "linear"
                   ) -> tuple[Float[np.ndarray, "B 48"], Float[np.ndarray, "B 3"]]:
    """The stage's hand with the released frames (from ``first`` on) replaced by the estimator's hand
    (``pose_in``, ``transl_in``) moved by the held frames' correction, blended in over the ``blend_frames`` frames
    before ``first`` with the weight ``shape`` ("linear" ramp or "min_jerk" 10 s^3 - 15 s^4 + 6 s^5); new arrays."""
    k = int(first)
    # the correction of the held frames (their median: the last ones are already drawn toward the object by the
    # smoothness of the stage's frames after them)
    held = np.flatnonzero(observed[:k]) if observed[:k].any() else np.arange(k)
    corr = np.median(transl[held] - transl_in[held], axis=0)
    # blended in over the blend_frames frames before it (a step there was most of the jerk)
    beta = np.clip((np.arange(len(transl)) - (k - blend_frames - 1)) / (blend_frames + 1), 0.0, 1.0)[:, None]
    if shape == "min_jerk":
        beta = min_jerk_profile(beta)
    elif shape != "linear":
        raise ValueError(f"blend shape must be 'linear' or 'min_jerk', got {shape!r}")
    transl_out = (1 - beta) * transl + beta * (transl_in + corr[None])
    pose_out = unwrap_hand_pose(slerp_hand_pose(hand_pose, pose_in, beta[:, 0]))
    return pose_out, transl_out
