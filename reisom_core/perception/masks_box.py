"""CPU mask tracker: an OpenCV box tracker (CSRT or KCF, opencv-contrib) refined by a depth band and morphology.

Per frame the tracked box is grown a little, pixels within ``depth_band_m`` of the object's running median depth
are kept, pixels on the support plane around the box are dropped, morphology cleans the mask and the connected
large connected components are kept. Pixels whose hue-saturation is rare in the object's first-frame colours
(a hand touching the object at the same depth) are dropped, as are pixels in an optional exclusion mask (the
hand's region from the hand stage). The box tracker runs on a downscaled image (``track_width``). Loss of track (an empty mask or a depth jump) is reported in ``MaskEstimate.lost``; when the box tracker fails
or drifts off the refined mask, the mask is searched around the last mask and the tracker restarted on it.
"""

from __future__ import annotations

import cv2
import numpy as np
from jaxtyping import Bool, Float

from ..errors import ConfigError, InputError
from .config import BoxMaskConfig
from ..types import Frame, MaskEstimate, ObjectPrompt


def _create_tracker(kind: str):
    if kind == "csrt":
        return cv2.TrackerCSRT.create()
    if kind == "kcf":
        return cv2.TrackerKCF.create()
    raise ConfigError(f"mask.box.tracker: {kind!r} is not one of ['csrt', 'kcf']")


def _clip_box(box: np.ndarray, W: int, H: int) -> np.ndarray:
    x0, y0, x1, y1 = box
    return np.array([np.clip(x0, 0, W - 1), np.clip(y0, 0, H - 1), np.clip(x1, 1, W), np.clip(y1, 1, H)])


def _box_iou(a: np.ndarray, b: np.ndarray) -> float:
    ix = max(0.0, min(a[2], b[2]) - max(a[0], b[0]))
    iy = max(0.0, min(a[3], b[3]) - max(a[1], b[1]))
    inter = ix * iy
    union = (a[2] - a[0]) * (a[3] - a[1]) + (b[2] - b[0]) * (b[3] - b[1]) - inter
    return float(inter / union) if union > 0 else 0.0


def fit_plane_lstsq(points: Float[np.ndarray, "N 3"], iters: int = 40, thresh_m: float = 0.008,
                    rng: np.random.Generator | None = None) -> tuple[np.ndarray, float, float] | None:
    """A small vectorised RANSAC plane fit refined on its inliers: (unit normal, offset d with n.p + d = 0,
    inlier fraction), or None."""
    if len(points) < 20:
        return None
    rng = rng or np.random.default_rng(0)
    idx = rng.integers(0, len(points), size=(iters, 3))
    a, b, c = points[idx[:, 0]], points[idx[:, 1]], points[idx[:, 2]]
    n = np.cross(b - a, c - a)
    nn = np.linalg.norm(n, axis=1)
    ok = nn > 1e-9
    if not ok.any():
        return None
    n, a = n[ok] / nn[ok, None], a[ok]
    d = -np.einsum("ij,ij->i", n, a)
    frac = (np.abs(points @ n.T + d) < thresh_m).mean(0)
    k = int(np.argmax(frac))
    best = (n[k], float(d[k]), float(frac[k]))
    inl = points[np.abs(points @ best[0] + best[1]) < thresh_m]
    if len(inl) >= 3:  # refine on the inliers
        cen = inl.mean(0)
        nr = np.linalg.svd(inl - cen, full_matrices=False)[2][-1]
        best = (nr, -float(nr @ cen), best[2])
    return best


def refine_mask_by_depth(depth_m: Float[np.ndarray, "H W"], box: np.ndarray, median_depth_m: float,
                         cfg: BoxMaskConfig, K: np.ndarray | None = None, rgb: np.ndarray | None = None,
                         hist: np.ndarray | None = None,
                         exclude: np.ndarray | None = None) -> Bool[np.ndarray, "H W"]:
    """The object's pixels inside ``box``: within the depth band, off the support plane, of the object's colours
    (when ``hist`` is given), outside ``exclude`` (e.g. the hand), cleaned, the large components."""
    H, W = depth_m.shape
    x0, y0, x1, y1 = box
    mx, my = cfg.box_margin * (x1 - x0), cfg.box_margin * (y1 - y0)
    bx0, by0 = int(max(0, np.floor(x0 - mx))), int(max(0, np.floor(y0 - my)))
    bx1, by1 = int(min(W, np.ceil(x1 + mx))), int(min(H, np.ceil(y1 + my)))
    mask = np.zeros((H, W), dtype=bool)
    if bx1 <= bx0 or by1 <= by0:
        return mask
    d = depth_m[by0:by1, bx0:bx1]
    band = np.isfinite(d) & (d > 0) & (np.abs(d - median_depth_m) < cfg.depth_band_m)
    if K is not None and band.any():
        band &= ~_support_plane_pixels(depth_m, (bx0, by0, bx1, by1), K)
    if hist is not None and rgb is not None:
        band &= colour_likelihood(rgb, hist, (bx0, by0, bx1, by1)) >= cfg.colour_min_probability
    if exclude is not None:
        band &= ~exclude[by0:by1, bx0:bx1]
    sub = band.astype(np.uint8)
    k = max(1, int(cfg.morph_kernel_px))
    kernel = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (k, k))
    sub = cv2.morphologyEx(sub, cv2.MORPH_OPEN, kernel)
    sub = cv2.morphologyEx(sub, cv2.MORPH_CLOSE, kernel)
    n, labels, stats, cents = cv2.connectedComponentsWithStats(sub, connectivity=8)
    if n <= 1:
        return mask
    # keep the largest component, and any other large one (an object split by an occluding finger)
    areas = stats[1:, cv2.CC_STAT_AREA]
    keep = 1 + np.nonzero(areas >= max(cfg.min_area_px, 0.2 * areas.max()))[0]
    mask[by0:by1, bx0:bx1] = np.isin(labels, keep)
    return mask


def _support_plane_pixels(depth_m: np.ndarray, box: tuple[int, int, int, int], K: np.ndarray,
                          ring_px: int = 12, thresh_m: float = 0.008) -> np.ndarray:
    """Pixels of the box lying on the plane fitted to a ring of pixels just below and beside the box."""
    H, W = depth_m.shape
    bx0, by0, bx1, by1 = box
    rx0, ry0 = max(0, bx0 - ring_px), max(0, by0)
    rx1, ry1 = min(W, bx1 + ring_px), min(H, by1 + ring_px)
    ring = np.zeros((H, W), bool)
    ring[ry0:ry1, rx0:rx1] = True
    ring[by0:by1, bx0:bx1] = False
    vv, uu = np.nonzero(ring)
    if len(vv) > 2000:
        sel = np.linspace(0, len(vv) - 1, 2000).astype(int)
        vv, uu = vv[sel], uu[sel]
    z = depth_m[vv, uu]
    ok = np.isfinite(z) & (z > 0)
    vv, uu, z = vv[ok], uu[ok], z[ok]
    out = np.zeros((by1 - by0, bx1 - bx0), bool)
    if len(z) < 50:
        return out
    pts = np.stack([(uu - K[0, 2]) / K[0, 0] * z, (vv - K[1, 2]) / K[1, 1] * z, z], -1)
    fit = fit_plane_lstsq(pts, thresh_m=thresh_m)
    if fit is None or fit[2] < 0.5:
        return out
    n, d, _ = fit
    zz = depth_m[by0:by1, bx0:bx1].astype(np.float64)
    v, u = np.mgrid[by0:by1, bx0:bx1]
    P = np.stack([(u - K[0, 2]) / K[0, 0] * zz, (v - K[1, 2]) / K[1, 1] * zz, zz], -1)
    return np.abs(P @ n + d) < thresh_m


def colour_histogram(rgb: np.ndarray, mask: np.ndarray, bins: tuple[int, int] = (30, 32)) -> np.ndarray:
    """Normalised hue-saturation histogram of the masked pixels (float32, sums to 1), slightly blurred."""
    hsv = cv2.cvtColor(rgb, cv2.COLOR_RGB2HSV)
    hist = cv2.calcHist([hsv], [0, 1], mask.astype(np.uint8), list(bins), [0, 180, 0, 256]).astype(np.float32)
    hist = cv2.GaussianBlur(hist, (3, 3), 0)
    return hist / max(float(hist.sum()), 1e-9)


def colour_likelihood(rgb: np.ndarray, hist: np.ndarray, box: tuple[int, int, int, int]) -> np.ndarray:
    """Per-pixel histogram probability (mass of its hue-saturation bin) inside ``box``: (h, w) float32."""
    x0, y0, x1, y1 = box
    hsv = cv2.cvtColor(np.ascontiguousarray(rgb[y0:y1, x0:x1]), cv2.COLOR_RGB2HSV)
    hb = (hsv[..., 0].astype(np.int32) * hist.shape[0]) // 180
    sb = (hsv[..., 1].astype(np.int32) * hist.shape[1]) // 256
    return hist[np.clip(hb, 0, hist.shape[0] - 1), np.clip(sb, 0, hist.shape[1] - 1)]


def _median_depth(depth_m: np.ndarray, mask: np.ndarray) -> float:
    d = depth_m[mask]
    d = d[np.isfinite(d) & (d > 0)]
    return float(np.median(d)) if len(d) else float("nan")


class BoxDepthMaskTracker:
    """MaskTracker: CSRT/KCF box tracking + depth-band refinement (RGB-D frames)."""

    def __init__(self, config: BoxMaskConfig | None = None) -> None:
        self.config = config or BoxMaskConfig()
        self.name = f"{self.config.tracker}_depth_band"
        _create_tracker(self.config.tracker)  # fail on a bad name at build time
        self._tracker = None
        self._box: np.ndarray | None = None
        self._depth: float = float("nan")
        self._hist: np.ndarray | None = None
        self._mask_box: np.ndarray | None = None

    def _track_scale(self, frame: Frame) -> float:
        w = self.config.track_width
        return w / frame.width if (w and frame.width > w) else 1.0

    def _tracker_image(self, frame: Frame) -> np.ndarray:
        s = self._track_scale(frame)
        bgr = cv2.cvtColor(frame.rgb, cv2.COLOR_RGB2BGR)
        if s != 1.0:
            bgr = cv2.resize(bgr, (int(round(frame.width * s)), int(round(frame.height * s))),
                             interpolation=cv2.INTER_AREA)
        return bgr

    def _reinit_tracker(self, frame: Frame, box: np.ndarray) -> None:
        x0, y0, x1, y1 = box
        sc = self._track_scale(frame)
        self._tracker = _create_tracker(self.config.tracker)
        self._tracker.init(self._tracker_image(frame), (int(round(x0 * sc)), int(round(y0 * sc)),
                                                        max(1, int(round((x1 - x0) * sc))),
                                                        max(1, int(round((y1 - y0) * sc)))))
        self._box = box.copy()

    def _learn_colours(self, frame: Frame, mask: np.ndarray) -> None:
        self._hist = colour_histogram(frame.rgb, mask) if self.config.colour_gate and mask.sum() >= 30 else None

    def reset(self, frame: Frame, prompt: ObjectPrompt) -> MaskEstimate:
        if frame.depth_m is None:
            raise InputError(f"mask tracker {self.name}: frame {frame.index} has no depth (RGB-D needed)")
        H, W = frame.height, frame.width
        box = _clip_box(prompt.bbox(), W, H)
        self._tracker = _create_tracker(self.config.tracker)
        x0, y0, x1, y1 = box
        sc = self._track_scale(frame)
        self._tracker.init(self._tracker_image(frame), (int(round(x0 * sc)), int(round(y0 * sc)),
                                                        max(1, int(round((x1 - x0) * sc))),
                                                        max(1, int(round((y1 - y0) * sc)))))
        self._box = box
        if prompt.mask is not None:
            if prompt.mask.shape != (H, W):
                raise InputError(f"prompt mask shape {prompt.mask.shape} != frame {frame.index} ({H}, {W})")
            mask = prompt.mask.copy()
            self._depth = _median_depth(frame.depth_m, mask)
            self._learn_colours(frame, mask)
            self._mask_box = box.copy()
            return MaskEstimate(frame.index, mask, lost=False, score=1.0, box_xyxy=box)
        # seed depth: the nearest mode inside the box centre (objects stand in front of their background)
        cx0, cy0 = int(x0 + 0.3 * (x1 - x0)), int(y0 + 0.3 * (y1 - y0))
        cx1, cy1 = int(np.ceil(x1 - 0.3 * (x1 - x0))), int(np.ceil(y1 - 0.3 * (y1 - y0)))
        centre = np.zeros((H, W), bool)
        centre[cy0:max(cy1, cy0 + 1), cx0:max(cx1, cx0 + 1)] = True
        if prompt.points_uv is not None:
            for (u, v), lab in zip(prompt.points_uv, prompt.point_labels):
                if lab > 0:
                    centre[max(0, int(v) - 2):int(v) + 3, max(0, int(u) - 2):int(u) + 3] = True
        self._depth = _median_depth(frame.depth_m, centre)
        if not np.isfinite(self._depth):
            raise InputError(f"mask tracker: no valid depth inside the prompt box on frame {frame.index}")
        mask = refine_mask_by_depth(frame.depth_m, box, self._depth, self.config, frame.intrinsics.K)
        if mask.any():
            self._depth = _median_depth(frame.depth_m, mask)
        self._learn_colours(frame, mask)
        self._mask_box = box.copy() if mask.any() else None
        return MaskEstimate(frame.index, mask, lost=not mask.any(), score=1.0, box_xyxy=box)

    def update(self, frame: Frame, exclude_mask: Bool[np.ndarray, "H W"] | None = None) -> MaskEstimate:
        """The mask in ``frame``; ``exclude_mask`` (optional) marks pixels known not to be the object (hands)."""
        if self._tracker is None:
            raise InputError(f"mask tracker {self.name}: update() before reset() (frame {frame.index})")
        if frame.depth_m is None:
            raise InputError(f"mask tracker {self.name}: frame {frame.index} has no depth (RGB-D needed)")
        H, W = frame.height, frame.width
        ok, rect = self._tracker.update(self._tracker_image(frame))
        if ok:
            sc = self._track_scale(frame)
            x, y, w, h = (r / sc for r in rect)
            self._box = _clip_box(np.array([x, y, x + w, y + h], dtype=np.float64), W, H)
        search = self._box.copy()
        if not ok and self._mask_box is not None:  # tracker failure: search around the last mask only
            search = self._mask_box.copy()
        elif self._mask_box is not None:  # also search around the last mask (the box tracker may drift)
            mb = self._mask_box
            g = 0.15 * np.array([-(mb[2] - mb[0]), -(mb[3] - mb[1]), mb[2] - mb[0], mb[3] - mb[1]])
            mb = _clip_box(mb + g, W, H)
            search = np.array([min(search[0], mb[0]), min(search[1], mb[1]), max(search[2], mb[2]),
                               max(search[3], mb[3])])
        mask = refine_mask_by_depth(frame.depth_m, search, self._depth, self.config, frame.intrinsics.K,
                                    frame.rgb, self._hist, exclude_mask)
        area = int(mask.sum())
        new_depth = _median_depth(frame.depth_m, mask) if area else float("nan")
        jump = abs(new_depth - self._depth) if np.isfinite(new_depth) else np.inf
        lost = area < self.config.min_area_px or jump > self.config.max_depth_jump_m
        if not lost:
            self._depth = new_depth
            vv, uu = np.nonzero(mask)
            mb = np.array([uu.min(), vv.min(), uu.max() + 1, vv.max() + 1], dtype=np.float64)
            if not ok or (_box_iou(mb, self._box) < 0.5 and (exclude_mask is None or not exclude_mask.any())):
                self._reinit_tracker(frame, mb)  # the box tracker failed or drifted: restart it on the mask
            self._mask_box = mb
        box_area = max(1.0, float((self._box[2] - self._box[0]) * (self._box[3] - self._box[1])))
        score = 0.0 if lost else float(min(1.0, area / box_area / 0.5))
        return MaskEstimate(frame.index, mask if not lost else np.zeros((H, W), bool), lost=lost, score=score,
                            box_xyxy=self._box.copy())
