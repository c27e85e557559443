"""CPU object pose without depth: the given mesh aligned to the object's mask silhouette (render-and-compare).

RGB-only input from a static camera with a known mesh (the CPU RGB-only default). The pose is the one whose
projected mesh fills the mask and nothing else, found by robust least squares over the 6 pose parameters on two
distance-transform residuals (pixels, so smooth in the pose, unlike an IoU):

- every sample point of the mesh surface must project inside the mask: its distance (bilinear, from the mask's
  outside distance transform) to the mask;
- every point of the mask's boundary must be covered: its distance to the nearest point of the projected mesh's
  outline (points every ``rim_spacing_m`` along the contour edges, the mesh edges between a face turned towards
  the camera and one turned away: dense, so the term has no sampling bias; found again each round).

The metric depth comes from the mesh's own size against the silhouette's (perspective), as the hand's comes from
the hand model's size. Registration (first frame, and again after a loss) starts from the mask's centroid at the
depth where the mesh's projected extent matches the mask's, under ``register_rotations`` spread rotations; the best
``register_keep`` are refined and the lowest cost wins. Tracking refines the previous pose, with a small prior
towards it (a symmetric object's rotation about its axis is not seen in a silhouette). Pixels known to hide the
object (``MaskEstimate.occluded``: the hand region) take no penalty and the mask's edge along them is no outline.
The result is checked by
rendering the mesh's silhouette (``geometry.rasterize.render_mask``): too little of the mask covered, or too little
overlap, marks the frame lost (the last good pose is reported with ``lost=True``).
"""

from __future__ import annotations

import cv2
import numpy as np
from jaxtyping import Bool, Float
from scipy.optimize import least_squares
from scipy.spatial import cKDTree
from scipy.spatial.transform import Rotation

from ..errors import InputError
from .config import SilhouettePoseConfig
from ..types import CameraEstimate, CameraIntrinsics, Frame, MaskEstimate, ObjectModel, PoseEstimate
from .pose_icp import start_rotations


def mask_contour(mask: Bool[np.ndarray, "H W"], n: int) -> Float[np.ndarray, "N 2"]:
    """About ``n`` points (u, v) evenly spaced along the outer boundaries of the mask's components."""
    contours, _ = cv2.findContours(mask.astype(np.uint8), cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_NONE)
    if not contours:
        return np.zeros((0, 2))
    pts = np.concatenate([c.reshape(-1, 2) for c in contours]).astype(np.float64)
    if len(pts) > n:
        pts = pts[np.linspace(0, len(pts) - 1, n).astype(int)]
    return pts


def _bilinear(img: np.ndarray, u: np.ndarray, v: np.ndarray) -> np.ndarray:
    """``img`` sampled at (u, v) (pixel centres at integers), clamped at the border."""
    H, W = img.shape
    u = np.clip(u, 0.0, W - 1.001)
    v = np.clip(v, 0.0, H - 1.001)
    u0, v0 = np.floor(u).astype(int), np.floor(v).astype(int)
    a, b = u - u0, v - v0
    return ((1 - a) * (1 - b) * img[v0, u0] + a * (1 - b) * img[v0, u0 + 1] + (1 - a) * b * img[v0 + 1, u0]
            + a * b * img[v0 + 1, u0 + 1])


class SilhouetteTarget:
    """What one mask offers the alignment: its outside distance transform and its boundary points."""

    def __init__(self, mask: Bool[np.ndarray, "H W"], K: Float[np.ndarray, "3 3"], contour_points: int,
                 dist_out: np.ndarray | None = None, occluded: Bool[np.ndarray, "H W"] | None = None) -> None:
        self.mask = mask
        self.occluded = occluded if occluded is not None and occluded.any() else None
        self.K = np.asarray(K, np.float64)
        # mesh points may project where something in front hides the object (the hand): no penalty there
        free = mask if self.occluded is None else mask | self.occluded
        self.dist_out = dist_out if dist_out is not None else \
            cv2.distanceTransform((~free).astype(np.uint8), cv2.DIST_L2, 5).astype(np.float64)
        # the silhouette's edge lies half a pixel beyond the mask's boundary pixels (pixel centres): the contour
        # points are moved out by that much along the outward normal (the signed distance's gradient)
        contour = mask_contour(mask, contour_points)
        if len(contour):
            inside = cv2.distanceTransform(mask.astype(np.uint8), cv2.DIST_L2, 5).astype(np.float64)
            gy, gx = np.gradient(cv2.GaussianBlur(self.dist_out - inside, (5, 5), 0))
            iu, iv = contour[:, 0].astype(int), contour[:, 1].astype(int)
            g = np.stack([gx[iv, iu], gy[iv, iu]], -1)
            contour = contour + 0.5 * g / np.maximum(np.linalg.norm(g, axis=1, keepdims=True), 1e-9)
            if self.occluded is not None:  # the mask's edge along the hand is the hand's outline, not the object's
                near = cv2.dilate(self.occluded.astype(np.uint8), np.ones((5, 5), np.uint8)) > 0
                contour = contour[~near[iv, iu]]
        self.contour = contour
        vv, uu = np.nonzero(mask)
        self.centroid = np.array([uu.mean(), vv.mean()]) if len(uu) else np.zeros(2)
        self.extent_px = float(max(np.ptp(uu), np.ptp(vv))) + 1.0 if len(uu) else 0.0
        self.area = int(len(uu))

    def project(self, p_cam: np.ndarray) -> np.ndarray:
        z = np.maximum(p_cam[:, 2], 1e-4)
        return np.stack([self.K[0, 0] * p_cam[:, 0] / z + self.K[0, 2], self.K[1, 1] * p_cam[:, 1] / z + self.K[1, 2]],
                        -1)

    def residuals(self, p_cam: np.ndarray, robust_px: float, cover_cam: np.ndarray | None = None) -> np.ndarray:
        """Inside term (per model point) and coverage term (per boundary point), each a robust distance (soft L1
        at ``robust_px``: about the distance below it, growing as its square root above) scaled to a mean (px).
        ``cover_cam``: denser mesh points for the coverage term (sparse ones leave gaps that bias it), else
        ``p_cam``."""
        uv = self.project(p_cam)
        H, W = self.mask.shape
        inside = np.maximum(0.0, _bilinear(self.dist_out, uv[:, 0], uv[:, 1]) - 0.5)  # 0.5: the edge, not centres
        # beyond the image border the distance keeps growing (the clamped lookup alone would flatten it)
        over = np.hypot(np.maximum(0, -uv[:, 0]) + np.maximum(0, uv[:, 0] - (W - 1)),
                        np.maximum(0, -uv[:, 1]) + np.maximum(0, uv[:, 1] - (H - 1)))
        behind = np.where(p_cam[:, 2] > 1e-3, 0.0, 1e3)
        r_in = _soft_l1(inside + over + behind, robust_px) / np.sqrt(len(uv))
        if len(self.contour):
            d, _ = cKDTree(uv if cover_cam is None else self.project(cover_cam)).query(self.contour, k=1)
            r_cov = _soft_l1(d, robust_px) / np.sqrt(len(self.contour))
        else:
            r_cov = np.zeros(0)
        return np.concatenate([r_in, r_cov])


def _soft_l1(d: np.ndarray, scale: float) -> np.ndarray:
    """A residual whose square is the soft-L1 cost of distance ``d``: ~d below ``scale``, ~sqrt(2 scale d) above."""
    return scale * np.sqrt(2.0 * (np.sqrt(1.0 + (d / scale) ** 2) - 1.0))


def _pose(x: np.ndarray, R0: np.ndarray, t0: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Pose of parameters x = (rotation vector applied on the left of R0, translation offset)."""
    return Rotation.from_rotvec(x[:3]).as_matrix() @ R0, t0 + x[3:]


def _T(R: np.ndarray, t: np.ndarray) -> np.ndarray:
    T = np.eye(4)
    T[:3, :3], T[:3, 3] = R, t
    return T


class _ContourEdges:
    """Points along the mesh edges (object frame), and which of them lie on the silhouette's outline at a pose."""

    def __init__(self, vertices: np.ndarray, faces: np.ndarray, spacing_m: float) -> None:
        import trimesh

        mesh = trimesh.Trimesh(vertices, faces, process=True)  # merged vertices: edge adjacency
        self.adjacent = np.asarray(mesh.face_adjacency)
        edges = np.asarray(mesh.face_adjacency_edges)
        self.normals = np.asarray(mesh.face_normals, np.float64)
        self.centres = np.asarray(mesh.triangles_center, np.float64)
        V = np.asarray(mesh.vertices, np.float64)
        a, b = V[edges[:, 0]], V[edges[:, 1]]
        n = np.maximum(1, np.ceil(np.linalg.norm(b - a, axis=1) / spacing_m).astype(int))
        self.edge_of = np.repeat(np.arange(len(edges)), n)
        k = np.arange(len(self.edge_of)) - np.repeat(np.cumsum(n) - n, n)
        s = ((k + 0.5) / n[self.edge_of])[:, None]
        self.samples = a[self.edge_of] * (1 - s) + b[self.edge_of] * s

    def outline(self, R: np.ndarray, t: np.ndarray, stride: int = 1) -> np.ndarray:
        """The samples (object frame) on the contour edges at pose (R, t): (N, 3), every ``stride``-th."""
        front = np.einsum("ij,ij->i", self.normals @ R.T, self.centres @ R.T + t) < 0
        contour = front[self.adjacent[:, 0]] != front[self.adjacent[:, 1]]
        pts = self.samples[contour[self.edge_of]]
        return pts[::max(1, stride)] if len(pts) >= 8 * stride else pts


class SilhouettePoseTracker:
    """ObjectPoseTracker for RGB-only input with a given mesh (the CPU RGB-only default)."""

    def __init__(self, config: SilhouettePoseConfig | None = None) -> None:
        self.config = config or SilhouettePoseConfig()
        self.name = "silhouette"
        self._model: ObjectModel | None = None
        self._points: np.ndarray | None = None
        self._edges: _ContourEdges | None = None
        self._T: np.ndarray | None = None  # last good T_cam_obj
        self._lost_frames = 0

    def _set_model(self, model: ObjectModel) -> None:
        import trimesh

        if len(model.faces) == 0:
            raise InputError(f"pose tracker {self.name}: the object model has no faces (a mesh is needed)")
        mesh = trimesh.Trimesh(model.vertices_obj, model.faces, process=False)
        pts, _ = trimesh.sample.sample_surface_even(mesh, self.config.model_points, seed=0)
        if len(pts) < self.config.model_points // 2:
            pts, _ = trimesh.sample.sample_surface(mesh, self.config.model_points, seed=0)
        self._model, self._T = model, None
        self._points = np.asarray(pts, np.float64)
        self._edges = _ContourEdges(model.vertices_obj, model.faces, self.config.rim_spacing_m)

    # -- alignment ------------------------------------------------------------------------------------------------
    def _fit(self, target: SilhouetteTarget, R0: np.ndarray, t0: np.ndarray, iterations: int,
             prior: bool, points: np.ndarray | None = None, rounds: int = 2,
             rim_stride: int = 1) -> tuple[np.ndarray, float]:
        """Refine (R0, t0) on ``target`` with ``points`` (inside term; by default the model's) and the outline
        (coverage term; every ``rim_stride``-th point, found again at the start of each of ``rounds``); returns
        (T_cam_obj, cost = mean squared residual, px^2)."""
        cfg = self.config
        P = self._points if points is None else points
        z = max(float(t0[2]), 0.05)
        R_start, t_start = R0, t0
        cost = float("inf")
        for _ in range(max(1, rounds)):
            C = self._edges.outline(R0, t0, rim_stride)
            if len(C) == 0:
                C = P

            def res(x: np.ndarray, R0=R0, t0=t0, C=C) -> np.ndarray:
                R, t = _pose(x, R0, t0)
                r = target.residuals(P @ R.T + t, cfg.robust_px, C @ R.T + t)
                if prior:  # towards the previous frame's pose (the start of the first round)
                    dr = Rotation.from_matrix(R @ R_start.T).as_rotvec()
                    r = np.concatenate([r, cfg.prior_rotation_px_per_rad * dr,
                                        cfg.prior_translation_px_per_m * (t - t_start)])
                return r

            sol = least_squares(res, np.zeros(6), x_scale=np.array([0.05, 0.05, 0.05, 0.005, 0.005, 0.02 * z]),
                                max_nfev=iterations * 7 + 1, method="trf")
            R0, t0 = _pose(sol.x, R0, t0)
            cost = float(2.0 * sol.cost)
        return _T(R0, t0), cost

    def _start(self, target: SilhouetteTarget, R: np.ndarray) -> np.ndarray:
        """The translation that puts the mesh (rotated by R) at the mask's centroid, at the depth where its
        projected extent equals the mask's (perspective, from the mesh's metric size)."""
        K = target.K
        p = self._points @ R.T
        extent_m = float(max(np.ptp(p[:, 0]), np.ptp(p[:, 1])))
        f = 0.5 * (K[0, 0] + K[1, 1])
        z = f * extent_m / max(target.extent_px, 1.0)
        u, v = target.centroid
        ray = np.array([(u - K[0, 2]) / K[0, 0], (v - K[1, 2]) / K[1, 1], 1.0])
        return ray * z

    def register(self, target: SilhouetteTarget, intrinsics: CameraIntrinsics) -> tuple[np.ndarray, float]:
        """Global registration on one mask: multi-start alignment -> (T_cam_obj, cost)."""
        cfg = self.config
        coarse = []
        def subset(P: np.ndarray, n: int) -> np.ndarray:
            return P[np.linspace(0, len(P) - 1, min(n, len(P))).astype(int)]

        few = subset(self._points, cfg.register_points)
        small = SilhouetteTarget(target.mask, target.K, cfg.register_contour_points, dist_out=target.dist_out,
                                 occluded=target.occluded)
        for R in start_rotations(cfg.register_rotations):
            T, cost = self._fit(small, R, self._start(target, R), cfg.register_iterations, prior=False, points=few,
                                rounds=1, rim_stride=cfg.register_rim_stride)
            coarse.append((cost, T))
        coarse.sort(key=lambda c: c[0])
        best = None
        for _, T in coarse[:max(1, cfg.register_keep)]:
            T2, cost = self._fit(target, T[:3, :3], T[:3, 3], cfg.refine_iterations, prior=False)
            covered, iou = self.silhouette_agreement(T2, target.mask, intrinsics, target.occluded)
            if best is None or covered + iou > best[2]:  # the rendered silhouette decides (no sampling bias)
                best = (T2, cost, covered + iou)
        return best[0], best[1]

    def silhouette_agreement(self, T_cam_obj: np.ndarray, mask: np.ndarray, intrinsics: CameraIntrinsics,
                             occluded: np.ndarray | None = None) -> tuple[float, float]:
        """(fraction of the mask inside the rendered silhouette, IoU) of the mesh at ``T_cam_obj``; rendered
        pixels that are ``occluded`` (the hand in front) count neither way."""
        from ..geometry.rasterize import render_mask
        from ..geometry.se3 import transform_points

        sil = render_mask(transform_points(T_cam_obj, self._model.vertices_obj), self._model.faces, intrinsics,
                          cull_back_faces=self._model.watertight)
        if occluded is not None:
            sil = sil & ~(occluded & ~mask)
        inter = float((sil & mask).sum())
        union = float((sil | mask).sum())
        return inter / max(float(mask.sum()), 1.0), inter / max(union, 1.0)

    def estimate(self, mask: np.ndarray, intrinsics: CameraIntrinsics, previous: np.ndarray | None = None,
                 occluded: np.ndarray | None = None) -> tuple[np.ndarray, float, bool]:
        """The pose for one mask (``occluded``: pixels hiding the object, e.g. the hand): (T_cam_obj, cost px^2,
        registered afresh)."""
        cfg = self.config
        target = SilhouetteTarget(mask, intrinsics.K, cfg.contour_points, occluded=occluded)
        if previous is None:
            T, cost = self.register(target, intrinsics)
            return T, cost, True
        T, cost = self._fit(target, previous[:3, :3], previous[:3, 3], cfg.refine_iterations, prior=True)
        return T, cost, False

    def update(self, frame: Frame, mask: MaskEstimate, model: ObjectModel,
               camera: CameraEstimate | None = None) -> PoseEstimate:
        cfg = self.config
        if self._model is not model:
            self._set_model(model)
        last = self._T if self._T is not None else np.eye(4)
        if mask.lost or int(mask.mask.sum()) < cfg.min_mask_px:
            self._lost_frames += 1
            return PoseEstimate(frame.index, last.copy(), lost=True, score=0.0)
        previous = self._T
        if self._lost_frames > 0 and self._lost_frames % max(1, cfg.reregister_every) == 0:
            previous = None  # lost for a while: register afresh
        elif previous is None and self._lost_frames > 0:  # no pose yet, the last registration failed: wait
            self._lost_frames += 1
            return PoseEstimate(frame.index, last.copy(), lost=True, score=0.0)
        T, cost, registered = self.estimate(mask.mask, frame.intrinsics, previous, mask.occluded)
        covered, iou = self.silhouette_agreement(T, mask.mask, frame.intrinsics, mask.occluded)
        lost = covered < cfg.lost_mask_coverage or iou < cfg.lost_iou
        if lost:
            self._lost_frames += 1
            return PoseEstimate(frame.index, last.copy(), lost=True, score=iou, reregistered=registered)
        self._lost_frames = 0
        self._T = T
        return PoseEstimate(frame.index, T.copy(), lost=False, score=iou, reregistered=registered)
