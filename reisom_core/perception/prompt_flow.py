"""Carry an object prompt from the frame it was given on to a later frame with sparse optical flow.

A live mask stage works on the newest frame it can take, so the frame a prompt names may be one it skipped. The
prompt is then moved to the frame the stage does process: corners inside the prompt's box (or mask) are tracked
with pyramidal Lucas-Kanade (forward and backward, keeping the points that come back within
``max_fb_error_px``), and the box, points and mask follow the median displacement, the box also the median
change of scale between point pairs. Too few trackable points (a textureless box, a scene change) is an
InputError naming the frames, never a silently wrong prompt.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import cv2
import numpy as np
from jaxtyping import UInt8

from reisom_core.errors import InputError
from reisom_core.types import ObjectPrompt


@dataclass
class PromptFlowConfig:
    """Sparse-flow settings (OpenCV goodFeaturesToTrack + calcOpticalFlowPyrLK)."""

    max_corners: int = 200
    quality_level: float = 0.01
    min_distance_px: float = 3.0
    window_px: int = 21
    pyramid_levels: int = 3
    max_fb_error_px: float = 1.5  # forward-backward consistency
    min_points: int = 6  # fewer tracked points than this: refuse


def _grey(rgb: np.ndarray) -> np.ndarray:
    return cv2.cvtColor(np.ascontiguousarray(rgb), cv2.COLOR_RGB2GRAY)


def _region(prompt: ObjectPrompt, shape: tuple[int, int]) -> np.ndarray:
    """uint8 mask of where to look for features: the prompt's mask, else its box (else around its points)."""
    H, W = shape
    region = np.zeros((H, W), np.uint8)
    if prompt.mask is not None:
        region[prompt.mask] = 255
        return region
    x0, y0, x1, y1 = prompt.bbox()
    x0, y0 = max(0, int(np.floor(x0))), max(0, int(np.floor(y0)))
    x1, y1 = min(W, int(np.ceil(x1))), min(H, int(np.ceil(y1)))
    region[y0:y1, x0:x1] = 255
    return region


def prompt_displacement(prompt: ObjectPrompt, rgb_from: UInt8[np.ndarray, "H W 3"],
                        rgb_to: UInt8[np.ndarray, "H W 3"], config: PromptFlowConfig | None = None,
                        where: str = "") -> tuple[np.ndarray, float, int]:
    """(median displacement (du, dv) in pixels, median scale change, tracked point count) of the prompt's region
    from ``rgb_from`` to ``rgb_to``."""
    cfg = config or PromptFlowConfig()
    if rgb_from.shape != rgb_to.shape:
        raise InputError(f"prompt flow{where}: image sizes differ ({rgb_from.shape} vs {rgb_to.shape})")
    a, b = _grey(rgb_from), _grey(rgb_to)
    corners = cv2.goodFeaturesToTrack(a, cfg.max_corners, cfg.quality_level, cfg.min_distance_px,
                                      mask=_region(prompt, a.shape))
    if corners is None or len(corners) < cfg.min_points:
        raise InputError(f"prompt flow{where}: only {0 if corners is None else len(corners)} trackable points in "
                         f"the prompt region (need {cfg.min_points}); give the prompt on a frame the stage processes")
    lk = {"winSize": (cfg.window_px, cfg.window_px), "maxLevel": cfg.pyramid_levels,
          "criteria": (cv2.TERM_CRITERIA_EPS | cv2.TERM_CRITERIA_COUNT, 30, 0.01)}
    p0 = corners.astype(np.float32)
    p1, st1, _ = cv2.calcOpticalFlowPyrLK(a, b, p0, None, **lk)
    p0b, st2, _ = cv2.calcOpticalFlowPyrLK(b, a, p1, None, **lk)
    fb = np.linalg.norm((p0 - p0b).reshape(-1, 2), axis=1)
    good = (st1.reshape(-1) == 1) & (st2.reshape(-1) == 1) & (fb < cfg.max_fb_error_px)
    if good.sum() < cfg.min_points:
        raise InputError(f"prompt flow{where}: {int(good.sum())} of {len(p0)} points tracked consistently (need "
                         f"{cfg.min_points}); the object moved too far or left the view")
    src, dst = p0.reshape(-1, 2)[good].astype(np.float64), p1.reshape(-1, 2)[good].astype(np.float64)
    shift = np.median(dst - src, axis=0)
    i, j = np.triu_indices(len(src), k=1)
    d_src = np.linalg.norm(src[i] - src[j], axis=1)
    d_dst = np.linalg.norm(dst[i] - dst[j], axis=1)
    keep = d_src > 4.0
    scale = float(np.median(d_dst[keep] / d_src[keep])) if keep.any() else 1.0
    return shift, scale, int(good.sum())


def move_prompt(prompt: ObjectPrompt, rgb_from: UInt8[np.ndarray, "H W 3"], rgb_to: UInt8[np.ndarray, "H W 3"],
                config: PromptFlowConfig | None = None, where: str = "") -> ObjectPrompt:
    """``prompt`` (given on ``rgb_from``) moved onto ``rgb_to``: box shifted by the median flow and scaled about
    its centre by the median scale change, points and mask shifted by the median flow."""
    shift, scale, _ = prompt_displacement(prompt, rgb_from, rgb_to, config, where)
    H, W = rgb_to.shape[:2]
    kwargs: dict = {}
    if prompt.box_xyxy is not None:
        x0, y0, x1, y1 = prompt.box_xyxy
        cx, cy = (x0 + x1) / 2 + shift[0], (y0 + y1) / 2 + shift[1]
        hw, hh = (x1 - x0) / 2 * scale, (y1 - y0) / 2 * scale
        box = np.array([max(0.0, cx - hw), max(0.0, cy - hh), min(float(W), cx + hw), min(float(H), cy + hh)])
        if not (box[2] > box[0] and box[3] > box[1]):
            raise InputError(f"prompt flow{where}: the moved box {box.round(1).tolist()} left the image")
        kwargs["box_xyxy"] = box
    if prompt.points_uv is not None:
        kwargs["points_uv"] = np.clip(prompt.points_uv + shift, 0, [W - 1, H - 1])
    if prompt.mask is not None:
        M = np.float32([[1, 0, shift[0]], [0, 1, shift[1]]])
        moved = cv2.warpAffine(prompt.mask.astype(np.uint8), M, (W, H), flags=cv2.INTER_NEAREST) > 0
        if not moved.any():
            raise InputError(f"prompt flow{where}: the moved mask left the image")
        kwargs["mask"] = moved
    return replace(prompt, **kwargs)


__all__ = ["PromptFlowConfig", "move_prompt", "prompt_displacement"]
