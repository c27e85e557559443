"""The offline perception driver: runs the configured stage backends over a list of frames -> PerceptionSequence.

Used by tests, benchmarks and the in-process mode; it calls the same backends the ROS nodes wrap, in the same
order per frame (hands, mask with the hand region excluded, scene with the moving pixels excluded, object
model), then the pose tracker once the
object model exists.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field

import numpy as np

from ..errors import InputError
from ..types import (CameraEstimate, Frame, HandEstimate, MaskEstimate, ObjectModel, ObjectObservations, ObjectPrompt,
                     PerceptionSequence, PoseEstimate, hand_observations_from_estimates)
from .backends import (Backends, build_backends, require_depth_source, require_object_model_without_depth,
                       rgb_only_config)
from .config import PerceptionConfig
from ..hand.joints import MANO21_PARENTS


@dataclass
class PerceptionRun:
    """Everything a run produced, per stage and per frame, plus wall-clock time per stage (seconds per frame)."""

    sequence: PerceptionSequence
    masks: list[MaskEstimate]
    cameras: list[CameraEstimate]
    poses: list[PoseEstimate]
    hands: list[list[HandEstimate]]
    model: ObjectModel
    backends: dict[str, str | None]
    timings_s: dict[str, list[float]] = field(default_factory=dict)
    warnings: list[str] = field(default_factory=list)


def hand_exclusion_mask(hands: list[HandEstimate], shape: tuple[int, int], width_frac: float = 0.1,
                        forearm_frac: float = 1.5) -> np.ndarray:
    """Pixels covered by the detected hands: every bone of the 21 2D keypoints drawn as a line a finger wide
    (``width_frac`` of the hand's pixel size), the palm (the polygon of the wrist and the five finger bases), and
    a forearm stub leaving the wrist away from the middle finger's base (``forearm_frac`` palm lengths long, a
    palm wide). Not the keypoints' hull: a grasping hand's hull covers the object it holds. Moving pixels for the
    odometry, not-object pixels for the mask tracker (so a hand holding the object is not fused into its mesh)."""
    import cv2

    out = np.zeros(shape, dtype=np.uint8)
    for h in hands:
        if not h.valid:
            continue
        kp = h.keypoints_2d
        ok = np.isfinite(kp).all(-1)
        if ok.sum() < 3:
            continue
        w = int(max(2, width_frac * np.ptp(kp[ok], axis=0).max()))
        for j, p in enumerate(MANO21_PARENTS):
            if p >= 0 and ok[j] and ok[p]:
                cv2.line(out, tuple(int(x) for x in np.round(kp[j])), tuple(int(x) for x in np.round(kp[p])), 1, w)
        palm = [j for j in _PALM if ok[j]]
        if len(palm) >= 3:
            cv2.fillPoly(out, [np.round(kp[palm]).astype(np.int32).reshape(-1, 1, 2)], 1)
        if forearm_frac > 0 and ok[0] and ok[_MIDDLE_BASE]:
            axis = kp[0] - kp[_MIDDLE_BASE]  # from the middle finger's base to the wrist: along the forearm
            length = float(np.linalg.norm(axis))
            bases = [j for j in _PALM[2:] if ok[j]]
            width = max(w, int(np.ptp(kp[bases], axis=0).max())) if len(bases) >= 2 else 2 * w
            if length > 1.0:
                end = kp[0] + forearm_frac * axis
                cv2.line(out, tuple(int(x) for x in np.round(kp[0])), tuple(int(x) for x in np.round(end)), 1,
                         max(2, width))
    return out.astype(bool)


# MANO21: wrist, then the bases of index, middle, pinky, ring and the thumb's CMC (reisom_core.hand.joints)
_PALM = (0, 13, 1, 4, 10, 7)  # around the palm: wrist, thumb CMC, index, middle, ring, pinky bases
_MIDDLE_BASE = 4


def exclude_hand(estimate: MaskEstimate, hand_px: np.ndarray) -> MaskEstimate:
    """The mask without the hand's pixels (any tracker, the prompt's frame included: a hand already holding the
    object there must not enter the fused mesh)."""
    if hand_px is None or not hand_px.any() or estimate.lost:
        return estimate
    import dataclasses

    return dataclasses.replace(estimate, mask=estimate.mask & ~hand_px)


def _mask_box(mask: np.ndarray) -> np.ndarray:
    ys, xs = np.nonzero(mask)
    return np.array([xs.min(), ys.min(), xs.max() + 1, ys.max() + 1], float)


def _prompt_box(prompt: ObjectPrompt, shape: tuple[int, int]) -> np.ndarray | None:
    if prompt.box_xyxy is not None:
        return np.asarray(prompt.box_xyxy, float)
    if prompt.mask is not None and prompt.mask.any():
        return _mask_box(prompt.mask)
    if prompt.points_uv is not None and len(prompt.points_uv):
        c = prompt.points_uv.mean(0)
        half = 0.1 * max(shape)
        return np.array([c[0] - half, c[1] - half, c[0] + half, c[1] + half])
    return None


def search_hands_backwards(estimator, frames: list[Frame], hands: list[list[HandEstimate]],
                           box_scale: float = 2.0, max_misses: int = 2) -> int:
    """Find each hand as early as it is visible: from its first detection, step back frame by frame, re-detecting
    on an upscaled crop around where it was one frame later, until ``max_misses`` frames in a row give nothing.
    Adds the estimates to ``hands`` in place; returns how many frames gained a hand."""
    added = 0
    for side in ("right", "left"):
        first = next((t for t, per in enumerate(hands) if any(h.valid and h.side == side for h in per)), None)
        if not first:
            continue
        ref = next(h for h in hands[first] if h.valid and h.side == side)
        kp = ref.keypoints_2d
        misses = 0
        for t in range(first - 1, -1, -1):
            ok = np.isfinite(kp).all(-1)
            c, half = kp[ok].mean(0), 0.5 * box_scale * float(np.ptp(kp[ok], axis=0).max())
            dets = estimator.detect_in_box(frames[t].rgb, np.array([c[0] - half, c[1] - half, c[0] + half,
                                                                    c[1] + half]))
            # the detection nearest to the hand one frame later (the crop may hold the other hand too)
            dets = sorted(dets, key=lambda d: np.linalg.norm(d.keypoints_px.mean(0) - c))
            if not dets or np.linalg.norm(dets[0].keypoints_px.mean(0) - c) > half:
                misses += 1
                if misses >= max_misses:
                    break
                continue
            misses = 0
            d = dets[0]
            d.side = side  # the same physical hand as the one tracked forward
            est = estimator.estimate(d, frames[t], None)
            hands[t] = [h for h in hands[t] if h.side != side] + [est]
            kp = est.keypoints_2d
            added += 1
    return added


def choose_hand_side(hands: list[list[HandEstimate]], side: str, poses: list[PoseEstimate] | None = None,
                     model: ObjectModel | None = None) -> tuple[str, str]:
    """(side, why): the configured side, or with "auto" the hand that manipulates the object (nearest to it over
    time, ``hand.manipulating``), never the side labelled most often."""
    from ..hand.manipulating import choose_manipulating_side

    if side in ("right", "left"):
        return side, f"hand.side is {side}"
    T_cam_obj = np.stack([p.T_cam_obj for p in poses]) if poses else None
    valid = np.array([not p.lost for p in poses]) if poses else None
    choice = choose_manipulating_side(hands, T_cam_obj, valid, model.vertices_obj if model is not None else None)
    return choice.side, choice.reason


def run_perception_detailed(frames: Iterable[Frame], prompt: ObjectPrompt, config: PerceptionConfig | None = None,
                            backends: Backends | None = None, with_hands: bool = True,
                            progress: Callable[[str, int, int], None] | None = None) -> PerceptionRun:
    """Run masks, scene, object model, object pose and hands over ``frames`` (a finite, ordered iterable)."""
    config = config or PerceptionConfig()
    frames = list(frames)
    if not frames:
        raise InputError("run_perception: no frames")
    if frames[0].depth_m is None:  # RGB-only: the stages left on "cpu" take their RGB-only CPU backends
        config = rgb_only_config(config)
        if backends is None or backends.object_model is None:
            require_object_model_without_depth(config, where=f"frame {frames[0].index}")
    require_depth_source(config, has_depth=frames[0].depth_m is not None, where=f"frame {frames[0].index}")
    stages = ("mask", "scene", "object_model", "pose") + (("hand",) if with_hands else ())
    backends = backends or build_backends(config, stages=stages)
    start = next((i for i, f in enumerate(frames) if f.index == prompt.frame_index), None)
    if start is None:
        raise InputError(f"run_perception: the prompt's frame {prompt.frame_index} is not among the frames "
                         f"({frames[0].index}..{frames[-1].index})")
    T = len(frames)
    H, W = frames[0].height, frames[0].width
    prompt_box = _prompt_box(prompt, (H, W))
    timings: dict[str, list[float]] = {k: [] for k in stages}
    masks: list[MaskEstimate] = []
    cameras: list[CameraEstimate] = []
    hands: list[list[HandEstimate]] = []
    model: ObjectModel | None = None
    if with_hands and hasattr(backends.hand, "keep_history"):
        backends.hand.keep_history = True  # offline: relabel_tracks revisits a track's early frames at the end
    # the hand detection runs a frame ahead in its worker process (hand_pipeline) while this frame is fitted and
    # its other stages run
    prefetch = getattr(backends.hand, "prefetch", None) if with_hands else None
    try:
        if prefetch is not None:
            prefetch(frames[0])
        for i, frame in enumerate(frames):
            t0 = time.perf_counter()
            per_hands: list[HandEstimate] = []
            if with_hands:
                if hasattr(backends.hand, "search_box"):  # where to look again when no hand is found: the object
                    last = next((m for m in reversed(masks) if not m.lost and m.mask.any()), None)
                    backends.hand.search_box = (_mask_box(last.mask) if last is not None else prompt_box)
                if prefetch is not None and i + 1 < T:
                    prefetch(frames[i + 1])  # detected in the worker while this frame is fitted and staged
                per_hands = backends.hand.update_all(frame)
                timings["hand"].append(time.perf_counter() - t0)
            hand_px = hand_exclusion_mask(per_hands, (H, W))
            t1 = time.perf_counter()
            if i < start:
                m = MaskEstimate(frame.index, np.zeros((H, W), bool), lost=True, score=0.0)
            elif i == start:
                m = exclude_hand(backends.mask.reset(frame, prompt), hand_px)
            else:
                m = exclude_hand(backends.mask.update(frame, exclude_mask=hand_px if hand_px.any() else None), hand_px)
            t2 = time.perf_counter()
            timings["mask"].append(t2 - t1)
            exclude = m.mask | hand_px
            cam = backends.scene.update(frame, exclude_mask=exclude)
            t3 = time.perf_counter()
            timings["scene"].append(t3 - t2)
            if model is None and i >= start and not m.lost:
                model = backends.object_model.update(frame, m, cam)
            timings["object_model"].append(time.perf_counter() - t3)
            if hand_px.any() and not m.lost:
                import dataclasses

                m = dataclasses.replace(m, occluded=hand_px)
            masks.append(m)
            cameras.append(cam)
            hands.append(per_hands)
            if progress:
                progress("frames", i + 1, T)
    finally:
        if prefetch is not None:
            backends.hand.stop_pipeline()
    backward = relabelled = 0
    if with_hands and hasattr(backends.hand, "relabel_tracks"):
        relabelled = backends.hand.relabel_tracks(frames, hands)
    if with_hands and hasattr(backends.hand, "detect_in_box"):
        backward = search_hands_backwards(backends.hand, frames, hands)
    smoothed = 0
    if with_hands and hasattr(backends.hand, "smooth_tracks"):
        smoothed = backends.hand.smooth_tracks(frames, hands)  # each track's fits along time (temporal_smoothing)
    if model is None:
        model = backends.object_model.model()
    poses: list[PoseEstimate] = []
    for i, frame in enumerate(frames):
        t0 = time.perf_counter()
        if i < start:
            poses.append(PoseEstimate(frame.index, np.eye(4), lost=True, score=0.0))
        else:
            poses.append(backends.pose.update(frame, masks[i], model, cameras[i]))
        timings["pose"].append(time.perf_counter() - t0)
        if progress:
            progress("pose", i + 1, T)

    warnings = list(model.warnings)
    if relabelled:
        warnings.append(f"hand: {relabelled} estimate(s) refitted with their track's settled side")
    if backward:
        warnings.append(f"hand: {backward} earlier frame(s) found by searching backwards from the first detection")
    if smoothed:
        warnings.append(f"hand: {smoothed} estimate(s) smoothed along their track (hand.mediapipe.temporal_smoothing)")
    if any(c.static for c in cameras[-1:]):
        warnings.append("scene: the camera was detected as static; T_scene_cam fixed to identity")
    side, why = choose_hand_side(hands, config.hand.side, poses, model)
    warnings.append(f"hand: took the {side} hand: {why}")
    per_frame_hand = []
    for per, frame in zip(hands, frames):
        same = [h for h in per if h.valid and h.side == side]
        per_frame_hand.append(max(same, key=lambda h: h.confidence) if same
                              else HandEstimate.invalid(frame.index, side, backends.names()["hand"] or "none"))
    hand_obs = hand_observations_from_estimates(per_frame_hand, side, source=backends.names()["hand"] or "none")
    pts, cols = backends.scene.cloud()
    seq = PerceptionSequence(
        stamps_s=np.array([f.stamp_s for f in frames], dtype=np.float64),
        intrinsics=cameras[0].intrinsics,
        T_scene_cam=np.stack([c.T_scene_cam for c in cameras]),
        hand=hand_obs,
        obj=ObjectObservations(
            vertices_obj=model.vertices_obj, faces=model.faces,
            T_cam_obj=np.stack([p.T_cam_obj for p in poses]),
            valid=np.array([not p.lost for p in poses], dtype=bool), object_id=prompt.object_id,
            vertex_colors=model.vertex_colors, source=f"{model.source}+{backends.names()['pose']}"),
        scene_points=pts, scene_colors=cols,
        masks=np.stack([m.mask for m in masks]),
    )
    return PerceptionRun(seq, masks, cameras, poses, hands, model, backends.names(), timings, warnings)


def run_perception(frames: Iterable[Frame], prompt: ObjectPrompt, config: PerceptionConfig | None = None,
                   **kwargs) -> PerceptionSequence:
    """The perception stages over an offline video -> the PerceptionSequence the optimizer takes."""
    return run_perception_detailed(frames, prompt, config, **kwargs).sequence
