"""CPU mask tracker without depth: GrabCut (OpenCV's colour-model graph cut) carried from frame to frame.

RGB-only input (the CPU RGB-only default). On the prompt frame the object is cut out of its box (or the prompt
mask is taken as given, or the clicked points seed it). On each later frame the last mask, moved by the median
sparse optical flow of its corners, is the probable foreground of a GrabCut inside a search window around it (the
last mask's box grown by ``search_margin``); everything outside the window and the hand's pixels (the hand stage's
exclusion mask) are certain background. The connected components lying mostly inside the moved mask are kept.
The part of the object the hand hides stays in the reference as last seen (moved), so its shape survives a grasp;
a cut much smaller than the moved mask's visible part (object colours like the hand's beside it) gives way to the
moved mask itself. A mask that vanishes, or whose area jumps by more than ``max_area_ratio``, is lost (the last
mask stays the reference).
"""

from __future__ import annotations

import cv2
import numpy as np
from jaxtyping import Bool

from ..errors import InputError
from .config import GrabCutMaskConfig
from ..types import Frame, MaskEstimate, ObjectPrompt


def _box_of(mask: np.ndarray) -> np.ndarray:
    ys, xs = np.nonzero(mask)
    return np.array([xs.min(), ys.min(), xs.max() + 1, ys.max() + 1], np.float64)


def _window(box: np.ndarray, margin: float, W: int, H: int) -> tuple[int, int, int, int]:
    w, h = box[2] - box[0], box[3] - box[1]
    g = margin * max(w, h)
    return (int(max(0, np.floor(box[0] - g))), int(max(0, np.floor(box[1] - g))),
            int(min(W, np.ceil(box[2] + g))), int(min(H, np.ceil(box[3] + g))))


def _largest_overlapping(mask: np.ndarray, ref: np.ndarray | None, keep_frac: float = 0.5) -> np.ndarray:
    """The connected components of ``mask`` lying mostly (``keep_frac`` of their pixels) inside ``ref`` (a hand
    across the object splits it in parts), else the one overlapping ``ref`` most; the largest when ``ref`` is
    None."""
    n, labels = cv2.connectedComponents(mask.astype(np.uint8), connectivity=8)
    if n <= 2:
        return mask.astype(bool)
    sizes = np.bincount(labels.ravel(), minlength=n)[1:]
    if ref is not None and ref.any():
        score = np.bincount(labels[ref], minlength=n)[1:]
        if score.max() > 0:
            keep = np.nonzero((score >= keep_frac * sizes) & (score > 0))[0] + 1
            if len(keep) == 0:
                keep = [int(np.argmax(score)) + 1]
            return np.isin(labels, keep)
    return labels == int(np.argmax(sizes)) + 1


class GrabCutMaskTracker:
    """MaskTracker for RGB-only frames (the CPU RGB-only default)."""

    def __init__(self, config: GrabCutMaskConfig | None = None) -> None:
        self.config = config or GrabCutMaskConfig()
        self.name = "grabcut"
        self._mask: np.ndarray | None = None
        self._grey: np.ndarray | None = None

    def _cut(self, rgb: np.ndarray, init: np.ndarray, window: tuple[int, int, int, int], iterations: int) -> np.ndarray:
        """GrabCut of ``init`` (GC_* labels, full image) inside ``window``; True where foreground."""
        x0, y0, x1, y1 = window
        out = np.zeros(init.shape, bool)
        sub = np.ascontiguousarray(init[y0:y1, x0:x1])
        if not ((sub == cv2.GC_FGD) | (sub == cv2.GC_PR_FGD)).any() or \
                not ((sub == cv2.GC_BGD) | (sub == cv2.GC_PR_BGD)).any():
            return out
        bgd, fgd = np.zeros((1, 65), np.float64), np.zeros((1, 65), np.float64)
        bgr = cv2.cvtColor(np.ascontiguousarray(rgb[y0:y1, x0:x1]), cv2.COLOR_RGB2BGR)
        cv2.grabCut(bgr, sub, None, bgd, fgd, iterations, cv2.GC_INIT_WITH_MASK)
        fg = (sub == cv2.GC_FGD) | (sub == cv2.GC_PR_FGD)
        k = self.config.morph_kernel_px
        if k > 1:
            fg = cv2.morphologyEx(fg.astype(np.uint8), cv2.MORPH_OPEN, np.ones((k, k), np.uint8)) > 0
        out[y0:y1, x0:x1] = fg
        return out

    def reset(self, frame: Frame, prompt: ObjectPrompt) -> MaskEstimate:
        cfg = self.config
        H, W = frame.height, frame.width
        self._grey = cv2.cvtColor(frame.rgb, cv2.COLOR_RGB2GRAY)
        if prompt.mask is not None:
            if prompt.mask.shape != (H, W):
                raise InputError(f"prompt mask shape {prompt.mask.shape} != frame {frame.index} ({H}, {W})")
            self._mask = prompt.mask.astype(bool).copy()
            return MaskEstimate(frame.index, self._mask.copy(), lost=not self._mask.any(), score=1.0,
                                box_xyxy=_box_of(self._mask) if self._mask.any() else None)
        box = np.asarray(prompt.bbox(), np.float64)
        s = cfg.box_shrink * np.array([box[2] - box[0], box[3] - box[1]])
        box = np.array([box[0] + s[0], box[1] + s[1], box[2] - s[0], box[3] - s[1]])
        x0, y0 = int(max(0, np.floor(box[0]))), int(max(0, np.floor(box[1])))
        x1, y1 = int(min(W, np.ceil(box[2]))), int(min(H, np.ceil(box[3])))
        if x1 - x0 < 4 or y1 - y0 < 4:
            raise InputError(f"mask tracker {self.name}: the prompt box {np.round(box, 1).tolist()} on frame "
                             f"{frame.index} is too small or outside the {W}x{H} image")
        init = np.full((H, W), cv2.GC_BGD, np.uint8)
        init[y0:y1, x0:x1] = cv2.GC_PR_FGD
        if prompt.points_uv is not None:
            labels = prompt.point_labels if prompt.point_labels is not None else np.ones(len(prompt.points_uv))
            for (u, v), lab in zip(np.round(prompt.points_uv).astype(int), labels):
                if 0 <= u < W and 0 <= v < H:
                    cv2.circle(init, (int(u), int(v)), 3, int(cv2.GC_FGD if lab > 0 else cv2.GC_BGD), -1)
        window = _window(np.array([x0, y0, x1, y1], float), cfg.search_margin, W, H)
        mask = _largest_overlapping(self._cut(frame.rgb, init, window, cfg.iterations_first), None)
        lost = int(mask.sum()) < cfg.min_area_px
        self._mask = None if lost else mask
        return MaskEstimate(frame.index, mask if not lost else np.zeros((H, W), bool), lost=lost, score=1.0,
                            box_xyxy=np.array([x0, y0, x1, y1], np.float64))

    def _moved(self, grey: np.ndarray) -> np.ndarray:
        """The last mask moved by the median Lucas-Kanade displacement of corners inside it."""
        prev, mask = self._grey, self._mask
        pts = cv2.goodFeaturesToTrack(prev, self.config.flow_corners, 0.01, 3, mask=mask.astype(np.uint8) * 255)
        if pts is None or len(pts) < 4:
            return mask
        nxt, ok, _ = cv2.calcOpticalFlowPyrLK(prev, grey, pts, None, winSize=(21, 21), maxLevel=3)
        ok = ok.reshape(-1).astype(bool)
        if ok.sum() < 4:
            return mask
        d = np.median((nxt - pts).reshape(-1, 2)[ok], axis=0)
        M = np.float32([[1, 0, d[0]], [0, 1, d[1]]])
        return cv2.warpAffine(mask.astype(np.uint8), M, (mask.shape[1], mask.shape[0]),
                              flags=cv2.INTER_NEAREST) > 0

    def update(self, frame: Frame, exclude_mask: Bool[np.ndarray, "H W"] | None = None) -> MaskEstimate:
        cfg = self.config
        H, W = frame.height, frame.width
        if self._grey is None:
            raise InputError(f"mask tracker {self.name}: update() before reset() (frame {frame.index})")
        grey = cv2.cvtColor(frame.rgb, cv2.COLOR_RGB2GRAY)
        if self._mask is None or not self._mask.any():
            self._grey = grey
            return MaskEstimate(frame.index, np.zeros((H, W), bool), lost=True, score=0.0)
        moved = self._moved(grey)
        if not moved.any():
            moved = self._mask
        box = _box_of(moved)
        window = _window(box, cfg.search_margin, W, H)
        init = np.full((H, W), cv2.GC_BGD, np.uint8)
        x0, y0, x1, y1 = window
        size = max(box[2] - box[0], box[3] - box[1])
        # the flow moved the mask: the object is at most a band beyond it (a wider band lets the cut leak into
        # background of the object's colours, frame after frame)
        band = int(max(3, cfg.band_frac * size))
        near = cv2.dilate(moved.astype(np.uint8), np.ones((2 * band + 1, 2 * band + 1), np.uint8)) > 0
        init[y0:y1, x0:x1][near[y0:y1, x0:x1]] = cv2.GC_PR_BGD
        init[moved] = cv2.GC_PR_FGD
        k = int(cfg.sure_erode_frac * size)
        if k >= 1:
            sure = cv2.erode(moved.astype(np.uint8), np.ones((2 * k + 1, 2 * k + 1), np.uint8)) > 0
            init[sure] = cv2.GC_FGD
        if exclude_mask is not None:
            init[exclude_mask] = cv2.GC_BGD
        mask = _largest_overlapping(self._cut(frame.rgb, init, window, cfg.iterations), moved)
        hidden = moved & exclude_mask if exclude_mask is not None else np.zeros_like(moved)
        if exclude_mask is not None:
            mask &= ~exclude_mask
        expected = moved & ~hidden
        carried = int(mask.sum()) < cfg.min_cut_fraction * int(expected.sum())
        if carried:  # the cut lost the object (colours like the hand's next to it): the moved mask carries it
            mask = expected
        # the reference keeps the part the hand hides (as last seen, moved), so the object's shape survives a grasp
        full = mask | hidden
        area, last = int(full.sum()), int(self._mask.sum())
        self._grey = grey
        overlap = float((full & moved).sum()) / max(1.0, float((full | moved).sum()))
        if int(mask.sum()) < cfg.min_area_px or area > cfg.max_area_ratio * last or area < last / cfg.max_area_ratio \
                or overlap < cfg.min_overlap:  # vanished, exploded, or drifted off the object's moved mask
            return MaskEstimate(frame.index, np.zeros((H, W), bool), lost=True, score=0.0,
                                box_xyxy=np.array(window, np.float64))
        self._mask = full
        score = 0.5 if carried else float(min(1.0, mask.sum() / max(area, 1)))
        return MaskEstimate(frame.index, mask, lost=False, score=score, box_xyxy=_box_of(mask))
