"""Pose and trajectory accuracy (paper sec. 4.2): MPJPE (root-aligned joints) and MRPE (wrist trajectory after
aligning the first visible frame), both in millimetres over the frames where the hand is visible."""

from __future__ import annotations

import numpy as np
from jaxtyping import Bool, Float

from ..errors import InputError


def _visible(visible, T: int, where: str) -> np.ndarray:
    if visible is None:
        return np.ones(T, bool)
    vis = np.asarray(visible, bool).reshape(-1)
    if vis.shape != (T,):
        raise InputError(f"{where}: visible must have shape ({T},), got {vis.shape}")
    return vis


def per_frame_mpjpe_mm(
    pred_joints: Float[np.ndarray, "T J 3"], gt_joints: Float[np.ndarray, "T J 3"], root: int = 0
) -> Float[np.ndarray, "T"]:
    """Per-frame mean joint error (mm) after subtracting each hand's root joint (wrist, joint 0)."""
    p = np.asarray(pred_joints, np.float64)
    g = np.asarray(gt_joints, np.float64)
    if p.shape != g.shape or p.ndim != 3 or p.shape[-1] != 3:
        raise InputError(f"mpjpe: pred {p.shape} and gt {g.shape} joints must both be (T, J, 3)")
    pa = p - p[:, root:root + 1]
    ga = g - g[:, root:root + 1]
    return np.linalg.norm(pa - ga, axis=-1).mean(-1) * 1000.0


def mpjpe_mm(
    pred_joints: Float[np.ndarray, "T J 3"],
    gt_joints: Float[np.ndarray, "T J 3"],
    visible: Bool[np.ndarray, "T"] | None = None,
    root: int = 0,
) -> float:
    """Mean per-joint position error (mm): per-joint L2 after root (wrist) alignment, mean over joints and
    visible frames (HOLD's definition). NaN when no frame is visible."""
    e = per_frame_mpjpe_mm(pred_joints, gt_joints, root)
    vis = _visible(visible, len(e), "mpjpe_mm")
    return float(e[vis].mean()) if vis.any() else float("nan")


def _root_error_m(p: np.ndarray, g: np.ndarray, vis: np.ndarray) -> np.ndarray:
    """Per-frame wrist error (m) after translating the prediction onto the ground truth at the first visible
    frame (MRPE's alignment); ``vis`` must have a True entry."""
    t0 = int(np.argmax(vis))
    aligned = p + (g[t0] - p[t0])
    return np.linalg.norm(aligned - g, axis=-1)


def _wrists(pred_wrist, gt_wrist, where: str) -> tuple[np.ndarray, np.ndarray]:
    p = np.asarray(pred_wrist, np.float64)
    g = np.asarray(gt_wrist, np.float64)
    if p.shape != g.shape or p.ndim != 2 or p.shape[1] != 3:
        raise InputError(f"{where}: pred {p.shape} and gt {g.shape} wrists must both be (T, 3)")
    return p, g


def per_frame_root_error_mm(
    pred_wrist: Float[np.ndarray, "T 3"],
    gt_wrist: Float[np.ndarray, "T 3"],
    visible: Bool[np.ndarray, "T"] | None = None,
) -> Float[np.ndarray, "T"]:
    """MRPE's per-frame term (mm): the wrist error after aligning the first visible frame; NaN where not visible."""
    p, g = _wrists(pred_wrist, gt_wrist, "per_frame_root_error_mm")
    vis = _visible(visible, len(p), "per_frame_root_error_mm")
    err = np.full(len(p), np.nan)
    if vis.any():
        err[vis] = 1000.0 * _root_error_m(p, g, vis)[vis]
    return err


def mrpe_mm(
    pred_wrist: Float[np.ndarray, "T 3"],
    gt_wrist: Float[np.ndarray, "T 3"],
    visible: Bool[np.ndarray, "T"] | None = None,
) -> float:
    """Mean root (wrist) position error (mm) after aligning the first visible frame.

    With t0 the first visible frame, the predicted trajectory is translated by gt[t0] - pred[t0] (so the two
    wrists coincide at t0), then MRPE = mean over visible frames t (t0 included, where the error is 0) of
    ||pred[t] + (gt[t0] - pred[t0]) - gt[t]||. Only translation is aligned, no rotation or scale. NaN when no
    frame is visible.
    """
    p, g = _wrists(pred_wrist, gt_wrist, "mrpe_mm")
    vis = _visible(visible, len(p), "mrpe_mm")
    if not vis.any():
        return float("nan")
    return float(_root_error_m(p, g, vis)[vis].mean() * 1000.0)
