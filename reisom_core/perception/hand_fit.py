"""Fitting the hand model (MANO or the open hand) to one image's hand evidence: a converged Levenberg-Marquardt fit.

Evidence, each an optional residual block (units in the names of the weights, MediaPipeHandConfig):
- 2D keypoints (px): the 21 detected keypoints against the projected model joints;
- relative 3D (cm): MediaPipe's metric hand-centred landmarks against the model's joints about their palm centre
  (finger articulation, and orientation unless ``relative3d_free_rotation``; carries no absolute depth). Its frame
  is often tens of degrees off on real views; held as given, it both turns the hand and bends the fingers to make
  up the turn. Where the sensor's hand surface is in the fit (``relative3d_free_rotation`` "depth"), it is compared after its
  own best rotation onto the model's joints (Kabsch, each evaluation), so it shapes the articulation only and the
  orientation comes from the keypoints, the surface and the wrist point; its frame (its palm's rotation onto the
  model's) comes back as an orientation term only where it agrees with the surface's frame within
  ``relative3d_frame_gate_deg`` (decided per fit after the first rigid surface round);
- sensor depth points (cm, point-to-plane): back-projected depth pixels of the hand itself (near its 2D skeleton,
  in a depth band about the hand) against the nearest camera-facing model surface point, correspondences refound
  each outer iteration, the worst ones trimmed (they are the object, the background, the other hand). This is what
  makes the wrist depth and the palm's out-of-plane orientation observable; without depth (RGB-only input) the
  absolute depth comes from the 2D fit alone, with the hand model's own size (perspective, not MediaPipe's
  relative depths);
- the wrist's sensor point (cm): the wrist joint on its keypoint's ray at the depth the sensor sees there (+ the
  skin-to-joint offset), in stage 1, then kept only if the surface fit without it agrees (a gate). MediaPipe's relative depth of the wrist against the knuckles is its
  weakest output (on real DexYCB views the fit's wrist sat 14-32 mm too deep, the hand tilted 10-30 deg), and the
  wrist is seldom hidden by a held object;
- priors: finger pose toward the flat hand, joint limits (hinge on each joint's axis-angle components in MANO's
  rest frame: flexion about z, spread about y, twist about x, mirrored for a left hand), a temporal term to the
  previous frame's solution (warm start).
Iterations stop when the cost falls (or the linear model predicts it to fall) by less than ``fit_tolerance``
(relative) or after ``fit_max_iterations``. The Jacobian is in closed form for a hand model without pose
correctives (the open hand; ``PointSkeleton.jacobian``), else forward differences. A warm start carries only the
articulation and orientation over from the previous frame; the position comes from the frame's own evidence, and a
warm fit whose evidence residual rises is redone cold.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch
from jaxtyping import Float

from ..geometry import so3
from ..geometry.se3 import fit_rigid
from .config import MediaPipeHandConfig

MP_PALM = np.array([0, 5, 9, 13, 17])  # wrist + index/middle/ring/pinky MCPs (MediaPipe order)
MANO21_PALM = np.array([0, 1, 4, 10, 7])  # the same joints in MANO21 order

# Joint limits of the 15 finger joints (MANO order: index 1-3, middle 4-6, pinky 7-9, ring 10-12, thumb 13-15),
# right-hand convention, radians, per axis (x twist, y spread, z flexion). The thumb's axes are oblique: loose box.
_MCP = ((-0.25, 0.25), (-0.5, 0.5), (-0.6, 1.8))
_PIP = ((-0.15, 0.15), (-0.2, 0.2), (-0.15, 2.0))
_DIP = ((-0.15, 0.15), (-0.2, 0.2), (-0.25, 1.6))
_THUMB = ((-1.2, 1.2), (-1.2, 1.2), (-1.2, 1.2))
JOINT_LIMITS_RIGHT = np.array([_MCP, _PIP, _DIP] * 4 + [_THUMB] * 3, dtype=np.float64)  # (15, 3, 2)


def joint_limits(side: str) -> tuple[np.ndarray, np.ndarray]:
    """(lo, hi) (45,) of the finger pose for ``side``; a left hand's y and z components change sign."""
    lim = JOINT_LIMITS_RIGHT.copy()
    if side == "left":
        lim[:, 1:] = -lim[:, 1:, ::-1]
    return lim[..., 0].reshape(-1), lim[..., 1].reshape(-1)


def ray_rotation(uv: np.ndarray, K: np.ndarray) -> np.ndarray:
    """The rotation (3, 3) taking the optical axis onto the viewing ray through pixel ``uv``: a hand-centred 3D
    estimate made from a crop (axes of a camera looking straight at the hand) maps into the camera frame by it."""
    d = np.linalg.solve(K, np.array([uv[0], uv[1], 1.0]))
    d /= np.linalg.norm(d)
    axis = np.cross([0.0, 0.0, 1.0], d)
    s = float(np.linalg.norm(axis))
    if s < 1e-12:
        return np.eye(3)
    return so3.axis_angle_to_matrix(axis / s * np.arctan2(s, d[2]))


def patch_median_depth(depth_m: np.ndarray, uv: np.ndarray, half: int) -> np.ndarray:
    """Median valid depth in a (2 half + 1)^2 patch around each pixel (NaN when none): (N,)."""
    H, W = depth_m.shape
    out = np.full(len(uv), np.nan)
    for i, (u, v) in enumerate(np.round(uv).astype(int)):
        if not (0 <= u < W and 0 <= v < H):
            continue
        p = depth_m[max(0, v - half):v + half + 1, max(0, u - half):u + half + 1]
        p = p[np.isfinite(p) & (p > 0)]
        if len(p):
            out[i] = np.median(p)
    return out


def lift_keypoints(keypoints_px: np.ndarray, world_m: np.ndarray, K: np.ndarray,
                   depth_m: np.ndarray | None, patch_half: int = 5,
                   palm: np.ndarray = MP_PALM, joint_depth_offset_m: float = 0.0,
                   size_m: float | None = None) -> tuple[np.ndarray, bool]:
    """Camera-frame 3D keypoints (N, 3) from pixels + metric relative 3D + depth; returns (points, used_depth).

    Root depth z0 = median_k (D(u_k) - z_rel_k) + ``joint_depth_offset_m`` over the ``palm`` keypoints with valid
    depth (the skin seen at a joint's pixel is nearer than the joint inside the hand by about half the palm's
    thickness: the offset; the median is robust to pixels that miss the hand). Without depth, z0 comes from the
    hand's metric size (``size_m``, default MediaPipe's) against its pixel size (weak perspective).
    """
    z_rel = world_m[:, 2] - world_m[palm, 2].mean()
    z0 = np.nan
    used_depth = False
    if depth_m is not None:
        d = patch_median_depth(depth_m, keypoints_px[palm], patch_half)
        ok = np.isfinite(d)
        if ok.sum() >= 2:
            z0 = float(np.median(d[ok] - z_rel[palm][ok])) + joint_depth_offset_m
            used_depth = True
    if not np.isfinite(z0):
        f = 0.5 * (K[0, 0] + K[1, 1])
        if size_m is None:
            size_m = np.linalg.norm(world_m[:, None, :2] - world_m[None, :, :2], axis=-1).max()
        size_px = np.linalg.norm(keypoints_px[:, None] - keypoints_px[None], axis=-1).max()
        z0 = float(f * size_m / max(size_px, 1e-6))
    z = z0 + z_rel
    x = (keypoints_px[:, 0] - K[0, 2]) / K[0, 0] * z
    y = (keypoints_px[:, 1] - K[1, 2]) / K[1, 1] * z
    return np.stack([x, y, z], -1), used_depth


class JointSkeleton(torch.nn.Module):
    """The 21 MANO21 joints of a HandModel (and optionally a subset of its vertices) without skinning the mesh.

    Built from the model's buffers as a small LBS: the 16 rest joints, each skinned rigidly to itself (a point at
    joint j's rest position moves exactly to posed joint j), then the 5 fingertip vertices and ``vertex_ids``
    with their own skinning weights, shape and pose correctives. Output rows: 21 joints (as
    ``hand_model(...).joints``), then the vertices.
    """

    def __init__(self, hand_model, vertex_ids: np.ndarray | None = None) -> None:
        super().__init__()
        m = hand_model
        Jr = m.J_regressor.to_dense() if m.J_regressor.is_sparse else m.J_regressor
        tips = m.fingertip_vertex_ids
        if vertex_ids is not None:
            tips = torch.cat([tips, torch.as_tensor(np.asarray(vertex_ids), dtype=torch.long)])
        J = Jr.shape[0]
        V = m.v_template.shape[0]
        P = m.posedirs.shape[0]
        self.register_buffer("v_template", torch.cat([Jr @ m.v_template, m.v_template[tips]]), persistent=False)
        self.register_buffer("shapedirs", torch.cat([torch.einsum("jv,vcs->jcs", Jr, m.shapedirs),
                                                     m.shapedirs[tips]]), persistent=False)
        pd = m.posedirs.reshape(P, V, 3)[:, tips]
        self.register_buffer("posedirs", torch.cat([torch.zeros(P, J, 3, dtype=pd.dtype), pd], 1).reshape(P, -1),
                             persistent=False)
        self.register_buffer("J_regressor", torch.cat([torch.eye(J, dtype=Jr.dtype),
                                                       torch.zeros(J, len(tips), dtype=Jr.dtype)], 1),
                             persistent=False)
        self.register_buffer("weights", torch.cat([torch.eye(J, dtype=m.weights.dtype), m.weights[tips]]),
                             persistent=False)
        self.has_pose_correctives = m.has_pose_correctives
        self._parents = list(m._parents)
        self._levels = m._levels

    def forward(self, hand_pose: torch.Tensor, betas: torch.Tensor, transl: torch.Tensor) -> torch.Tensor:
        """(B, 21 + n_vertices, 3): MANO21 joints, then the chosen vertices."""
        from ..hand.lbs import lbs

        B = hand_pose.shape[0]
        b = betas[None].expand(B, -1) if betas.ndim == 1 else betas
        out = lbs(hand_pose, b, transl, self.v_template, self.shapedirs,
                  self.posedirs if self.has_pose_correctives else None, self.J_regressor, self.weights,
                  self._parents, self._levels)
        return out.vertices


@dataclass
class HandEvidence:
    """One image's evidence for one hand (MANO21 order, camera frame, metres / pixels)."""

    keypoints_px: Float[np.ndarray, "21 2"]
    relative_m: Float[np.ndarray, "21 3"] | None  # MediaPipe's metric hand-centred landmarks (camera-aligned axes)
    K: Float[np.ndarray, "3 3"]
    depth_points: Float[np.ndarray, "N 3"] | None  # sensor points on the hand's surface (camera frame)
    init_joints: Float[np.ndarray, "21 3"]  # a 3D guess (lifted keypoints) for a cold start
    wrist_m: Float[np.ndarray, "3"] | None = None  # the wrist joint as the sensor sees it (sensor_wrist_point)


@dataclass
class FitResult:
    hand_pose: Float[np.ndarray, "48"]
    transl: Float[np.ndarray, "3"]
    joints: Float[np.ndarray, "21 3"]  # fitted model joints, MANO21 order
    iterations: int
    cost: float  # final weighted cost
    reproj_px: float  # mean 2D keypoint error
    depth_rmse_m: float  # RMS point-to-plane distance of the kept depth points (NaN without depth)
    evidence_cost: float  # the observations' residual alone, at the fit's weights: w_reproj x mean px^2 of the
    #   keypoints + w_depth x mean cm^2 of the kept depth points (no MediaPipe relative 3D, no priors); comparable
    #   between fits of one evidence with different shapes (hand_shape.py)


def sensor_wrist_point(depth_m: np.ndarray, keypoints_px: np.ndarray, K: np.ndarray, patch_half: int,
                       joint_depth_offset_m: float, tol_m: float) -> np.ndarray | None:
    """The wrist joint (3,) as an RGB-D sensor sees it: on its keypoint's ray (MANO21 keypoint 0) at the depth seen
    in a patch there + ``joint_depth_offset_m`` (the joint lies behind the skin). None when that pixel has no valid
    depth or its depth is more than ``tol_m`` from the palm keypoints' median depth (it sees past the hand)."""
    d = patch_median_depth(depth_m, keypoints_px[MANO21_PALM], patch_half)
    if not np.isfinite(d[0]) or np.isfinite(d[1:]).sum() < 2 or abs(d[0] - np.nanmedian(d[1:])) > tol_m:
        return None
    z = float(d[0]) + joint_depth_offset_m
    return np.array([(keypoints_px[0, 0] - K[0, 2]) / K[0, 0] * z, (keypoints_px[0, 1] - K[1, 2]) / K[1, 1] * z, z])


def hand_depth_points(depth_m: np.ndarray, keypoints_px: np.ndarray, K: np.ndarray, z_guess: float,
                      band_m: float = 0.08, width_frac: float = 0.12, stride: int = 2,
                      max_points: int = 200) -> np.ndarray:
    """Sensor points on the hand: depth pixels under the 2D skeleton (bones drawn ``width_frac`` of the hand's
    pixel size wide), within ``band_m`` of ``z_guess``; subsampled to at most ``max_points``. (N, 3) camera frame."""
    import cv2

    from ..hand.joints import MANO21_PARENTS

    H, W = depth_m.shape
    ok = np.isfinite(keypoints_px).all(-1)
    if ok.sum() < 5 or not np.isfinite(z_guess):
        return np.zeros((0, 3))
    lo = np.floor(keypoints_px[ok].min(0)).astype(int) - 20
    hi = np.ceil(keypoints_px[ok].max(0)).astype(int) + 20
    x0, y0 = max(0, lo[0]), max(0, lo[1])
    x1, y1 = min(W, hi[0]), min(H, hi[1])
    if x1 <= x0 or y1 <= y0:
        return np.zeros((0, 3))
    m = np.zeros((y1 - y0, x1 - x0), np.uint8)
    w = int(max(3, width_frac * np.ptp(keypoints_px[ok], axis=0).max()))
    for j, p in enumerate(MANO21_PARENTS):
        if p >= 0 and ok[j] and ok[p]:
            a = tuple(int(v) for v in np.round(keypoints_px[j] - [x0, y0]))
            b = tuple(int(v) for v in np.round(keypoints_px[p] - [x0, y0]))
            cv2.line(m, a, b, 1, w)
    palm = np.round(keypoints_px[MANO21_PALM] - [x0, y0]).astype(np.int32)
    if ok[MANO21_PALM].all():
        cv2.fillConvexPoly(m, cv2.convexHull(palm), 1)
    d = depth_m[y0:y1, x0:x1]
    sel = (m > 0) & np.isfinite(d) & (d > 0) & (np.abs(d - z_guess) < band_m)
    sel[1::stride] = False
    sel[:, 1::stride] = False
    ys, xs = np.nonzero(sel)
    if len(xs) > max_points:
        keep = np.linspace(0, len(xs) - 1, max_points).astype(int)
        ys, xs = ys[keep], xs[keep]
    z = d[ys, xs].astype(np.float64)
    u, v = xs + x0, ys + y0
    return np.stack([(u - K[0, 2]) / K[0, 0] * z, (v - K[1, 2]) / K[1, 1] * z, z], -1)


def kabsch_rotations(src: np.ndarray, dst: np.ndarray) -> np.ndarray:
    """(B, 3, 3) the rotations R minimising sum_i |R src_i - dst[b, i]|^2 for centred point sets src (N, 3) and
    dst (B, N, 3) (SVD, reflections excluded)."""
    H = np.swapaxes(dst, 1, 2) @ src  # (B, 3, 3): sum_i dst_i src_i^T
    U, _, Vt = np.linalg.svd(H)
    R = U @ Vt
    flip = np.linalg.det(R) < 0
    if flip.any():
        U = U.copy()
        U[flip, :, 2] *= -1.0
        R = U @ Vt
    return R


def _rel_target(ev: dict, jc: np.ndarray) -> np.ndarray:
    """The relative-3D targets (B, 21, 3) for the model's palm-centred joints ``jc`` (B, 21, 3): MediaPipe's
    palm-centred landmarks ``ev["rel"]`` as given, or (``ev["rel_free"]``) turned by their best rotation onto the
    model's joints, so that they constrain the articulation only and not the hand's global orientation."""
    rel = ev["rel"]
    if not ev.get("rel_free"):
        return np.broadcast_to(rel, jc.shape)
    return np.swapaxes(kabsch_rotations(rel, jc) @ rel.T, 1, 2)


def _rotation_span(q: np.ndarray) -> np.ndarray:
    """(N x 3, 3): column k = the motion of the points q (N, 3) under an infinitesimal rotation about axis e_k
    (e_k x q_i)."""
    A = np.zeros((len(q), 3, 3))  # A[i, :, k] = e_k x q_i
    A[:, 1, 0], A[:, 2, 0] = -q[:, 2], q[:, 1]
    A[:, 0, 1], A[:, 2, 1] = q[:, 2], -q[:, 0]
    A[:, 0, 2], A[:, 1, 2] = -q[:, 1], q[:, 0]
    return A.reshape(-1, 3)


def rotation_angle(R: np.ndarray) -> np.ndarray:
    """(..., 3, 3) rotations -> (...) their angles (rad)."""
    return np.arccos(np.clip((np.trace(R, axis1=-2, axis2=-1) - 1.0) / 2.0, -1.0, 1.0))


def palm_frame_rotation(rel: np.ndarray, jc: np.ndarray) -> np.ndarray:
    """(B, 3, 3) the rotation taking MediaPipe's palm (the MANO21_PALM rows of its palm-centred landmarks ``rel``
    (21, 3)) onto the model's (of the palm-centred joints ``jc`` (B, 21, 3)): how far MediaPipe's frame is from the
    fitted hand's. The palm joints move with the global rotation alone, so the articulation does not enter."""
    return kabsch_rotations(rel[MANO21_PALM], jc[:, MANO21_PALM])


def _palm_frame_jacobian(rel: np.ndarray, jc: np.ndarray, Dc: np.ndarray) -> np.ndarray:
    """The derivative (3, n) of the palm frame rotation R = ``palm_frame_rotation(rel, jc)`` as R -> exp([w]) R:
    w per parameter, from the palm-centred joints ``jc`` (21, 3) and their Jacobian ``Dc`` (21, 3, n). Kabsch's R
    maximises tr(R^T H), H = sum_i jc_i rel_i^T over the palm; with S = R^T H (symmetric at the optimum), a change
    dH turns R by w = R (tr(S) I - S)^-1 vee(E - E^T), E = R^T dH."""
    p = MANO21_PALM
    R = palm_frame_rotation(rel, jc[None])[0]
    S = R.T @ np.einsum("ic,id->cd", jc[p], rel[p])
    E = np.einsum("ca,ick,id->adk", R, Dc[p], rel[p])  # R^T dH, (3, 3, n)
    v = np.stack([E[2, 1] - E[1, 2], E[0, 2] - E[2, 0], E[1, 0] - E[0, 1]])  # vee(E - E^T)
    M = np.trace(S) * np.eye(3) - S
    return R @ np.linalg.solve(M + 1e-12 * np.eye(3), v)


def _without_rotation(D: np.ndarray, q: np.ndarray) -> np.ndarray:
    """The Jacobian D (N x 3, n) of palm-centred joints with its rigid-rotation part removed (projected off the
    span of the infinitesimal rotations of the points q (N, 3)): the Jacobian of the free-rotation residual
    jc - R* rel, whose rotation R* follows the joints. Its residual is orthogonal to that span at R*'s optimum, so
    the cost's gradient is unchanged; the Gauss-Newton curvature no longer counts the relative 3D against a turn."""
    A = _rotation_span(q)
    return D - A @ np.linalg.solve(A.T @ A + 1e-12 * np.eye(3), A.T @ D)


def rodrigues(aa: np.ndarray) -> np.ndarray:
    """(..., 3) axis-angle -> (..., 3, 3) rotations in plain numpy (so3.axis_angle_to_matrix's formula, Taylor
    terms below so3.SMALL_ANGLE), without the torch round trip: the fit calls it ~50 times per frame."""
    th2 = (aa * aa).sum(-1)
    small = th2 < so3.SMALL_ANGLE ** 2
    th2s = np.where(small, 1.0, th2)
    th = np.sqrt(th2s)
    a = np.where(small, 1.0 - th2 / 6.0, np.sin(th) / th)
    b = np.where(small, 0.5 - th2 / 24.0, (1.0 - np.cos(th)) / th2s)
    x, y, z = aa[..., 0], aa[..., 1], aa[..., 2]
    o = np.zeros_like(x)
    K = np.stack([o, -z, y, z, o, -x, -y, x, o], -1).reshape(aa.shape[:-1] + (3, 3))
    K2 = K @ K
    return np.eye(3) + a[..., None, None] * K + b[..., None, None] * K2


def _cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """np.cross over the last axis, broadcast, without its axis bookkeeping (it is called every iteration)."""
    a0, a1, a2 = a[..., 0], a[..., 1], a[..., 2]
    b0, b1, b2 = b[..., 0], b[..., 1], b[..., 2]
    return np.stack([a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0], -1)


def left_jacobian(aa: np.ndarray) -> np.ndarray:
    """(..., 3) axis-angle -> (..., 3, 3) the left Jacobian of SO(3): R(aa + d) ~ exp([J_l(aa) d]x) R(aa)."""
    th2 = (aa * aa).sum(-1)
    small = th2 < so3.SMALL_ANGLE ** 2
    th2s = np.where(small, 1.0, th2)
    th = np.sqrt(th2s)
    b = np.where(small, 0.5 - th2 / 24.0, (1.0 - np.cos(th)) / th2s)
    c = np.where(small, 1.0 / 6.0 - th2 / 120.0, (th - np.sin(th)) / (th2s * th))
    x, y, z = aa[..., 0], aa[..., 1], aa[..., 2]
    o = np.zeros_like(x)
    K = np.stack([o, -z, y, z, o, -x, -y, x, o], -1).reshape(aa.shape[:-1] + (3, 3))
    return np.eye(3) + b[..., None, None] * K + c[..., None, None] * (K @ K)


class PointSkeleton:
    """The hand model's 21 MANO21 joints and a subset of its surface vertices as a numpy function of (pose,
    transl) for a fixed shape: the same LBS as ``HandModel.forward`` (checked by a test), without torch's
    per-operation overhead (the fit evaluates it ~50 times per iteration)."""

    def __init__(self, hand_model, vertex_ids: np.ndarray) -> None:
        m = hand_model
        f = lambda t: t.detach().double().cpu().numpy()  # noqa: E731
        Jr = m.J_regressor.to_dense() if m.J_regressor.is_sparse else m.J_regressor
        self.Jr = f(Jr)
        self.ids = np.concatenate([f(m.fingertip_vertex_ids).astype(np.int64), np.asarray(vertex_ids, np.int64)])
        self.v_template, self.shapedirs, self.weights = f(m.v_template), f(m.shapedirs), f(m.weights)
        V = self.v_template.shape[0]
        self.posedirs = None
        if m.has_pose_correctives:
            P = m.posedirs.shape[0]
            self.posedirs = f(m.posedirs).reshape(P, V, 3)[:, self.ids].reshape(P, -1)
        self.parents = [int(p) for p in m._parents]
        self.levels = [np.asarray(l) for l in m._levels]
        self.level_parents = [np.array([self.parents[j] for j in l]) for l in self.levels]
        W = self.weights[self.ids]  # (P, 16)
        k = int(max(1, (W > 0).sum(1).max()))
        self.Jk = np.argsort(-W, axis=1)[:, :k]  # each point's k most weighted joints (all its nonzero ones)
        self.Wk = np.take_along_axis(W, self.Jk, 1)
        self.W = W
        J = len(self.parents)
        anc = np.zeros((J, J), bool)  # anc[b, a]: joint a is b itself or one of its ancestors
        for b in range(J):
            a = b
            while a >= 0:
                anc[b, a] = True
                a = self.parents[a]
        self.ancestors = anc.astype(np.float64)
        self.strict_ancestors = (anc & ~np.eye(J, dtype=bool)).astype(np.float64)
        self.set_betas(np.zeros(self.shapedirs.shape[-1]))

    def set_betas(self, betas: np.ndarray) -> None:
        self.betas = np.asarray(betas, np.float64).copy()
        v = self.v_template + np.einsum("vcs,s->vc", self.shapedirs, self.betas)
        self.J_rest = self.Jr @ v  # (16, 3)
        self.pts_rest = v[self.ids]  # (P, 3)

    def __call__(self, X: np.ndarray, sel: np.ndarray | None = None) -> np.ndarray:
        """(B, 51) [pose 48, transl 3] -> (B, 21 + n, 3): joints (MANO21), then the vertex subset (its rows
        ``sel`` only, when given)."""
        B = X.shape[0]
        J = len(self.parents)
        rows = None if sel is None else np.concatenate([np.arange(5), 5 + np.asarray(sel, np.int64)])
        pts_rest = self.pts_rest if rows is None else self.pts_rest[rows]
        R = rodrigues(X[:, :48].reshape(B, J, 3))
        pts = np.broadcast_to(pts_rest, (B, *pts_rest.shape))
        if self.posedirs is not None:
            pd = self.posedirs if rows is None else \
                self.posedirs.reshape(len(self.posedirs), -1, 3)[:, rows].reshape(len(self.posedirs), -1)
            pts = pts + ((R[:, 1:] - np.eye(3)).reshape(B, -1) @ pd).reshape(B, -1, 3)
        Rg = np.empty_like(R)
        Pg = np.empty((B, J, 3))
        for lvl, par in zip(self.levels, self.level_parents):
            if par[0] < 0:
                Rg[:, lvl], Pg[:, lvl] = R[:, lvl], self.J_rest[lvl]
            else:
                Rp = Rg[:, par]
                Rg[:, lvl] = Rp @ R[:, lvl]
                Pg[:, lvl] = Pg[:, par] + (Rp @ (self.J_rest[lvl] - self.J_rest[par])[None, :, :, None])[..., 0]
        t_all = Pg - (Rg @ self.J_rest[None, :, :, None])[..., 0]
        W = self.W if rows is None else self.W[rows]
        # blend the bones' [rotation | translation] over each point's weights in one einsum (no BLAS call: its
        # threads contend on a busy machine; 2.6x faster than gathering each point's bones)
        Mb = np.einsum("pj,bjc->bpc", W, np.concatenate([Rg.reshape(B, J, 9), t_all], -1))
        v = np.einsum("bpij,bpj->bpi", Mb[..., :9].reshape(B, -1, 3, 3), pts) + Mb[..., 9:]  # (B, n, 3)
        return np.concatenate([Pg, v], 1) + X[:, None, 48:]


    @property
    def has_analytic_jacobian(self) -> bool:
        """``jacobian`` is exact without pose correctives (the open hand); MANO's are left to finite differences."""
        return self.posedirs is None

    def jacobian(self, x: np.ndarray, sel: np.ndarray | None = None,
                 rigid_only: bool = False) -> tuple[np.ndarray, np.ndarray]:
        """The points of ``__call__`` at one parameter vector x (51,) and their derivatives: ((21 + n, 3),
        (21 + n, 3, 51)). A point skinned to bone b moves, for a change of joint a's axis-angle (a = b or an
        ancestor), about joint a's position: d q / d theta_a,k = w_a,k x (q - P_a), where w_a,k = R_parent(a)
        J_l(theta_a) e_k is that change's rotation axis in the camera frame; skinned points blend this over their
        bones; joints move with their strict ancestors only; translation moves everything. ``rigid_only``: only
        the columns of the global rotation (0-2) and translation (48-50) are filled (the rest are left 0)."""
        if self.posedirs is not None:
            raise ValueError("PointSkeleton.jacobian: this skeleton has pose correctives (MANO), which the closed "
                             "form leaves out; check has_analytic_jacobian (the fit then uses finite differences)")
        J = len(self.parents)
        rows = None if sel is None else np.concatenate([np.arange(5), 5 + np.asarray(sel, np.int64)])
        pts_rest = self.pts_rest if rows is None else self.pts_rest[rows]
        W = self.W if rows is None else self.W[rows]
        aa = x[:48].reshape(J, 3)
        R = rodrigues(aa)
        Rg = np.empty_like(R)
        Pg = np.empty((J, 3))
        for lvl, par in zip(self.levels, self.level_parents):
            if par[0] < 0:
                Rg[lvl], Pg[lvl] = R[lvl], self.J_rest[lvl]
            else:
                Rp = Rg[par]
                Rg[lvl] = Rp @ R[lvl]
                Pg[lvl] = Pg[par] + (Rp @ (self.J_rest[lvl] - self.J_rest[par])[..., None])[..., 0]
        t_all = Pg - (Rg @ self.J_rest[..., None])[..., 0]
        D = np.zeros((J + len(pts_rest), 3, 51))
        D[:, :, 48:] = np.eye(3)
        if rigid_only:  # every point turns about the root joint
            Mb = np.einsum("pj,jc->pc", W, np.concatenate([Rg.reshape(J, 9), t_all], -1))
            v = np.einsum("pij,pj->pi", Mb[:, :9].reshape(-1, 3, 3), pts_rest) + Mb[:, 9:]
            pts = np.concatenate([Pg, v], 0) + x[48:]
            axes = left_jacobian(aa[0]).T  # row k = the axis of theta_0,k
            cr = _cross(axes[None], (pts - pts[0])[:, None, :])  # (n, k, 3)
            D[:, :, :3] = cr.transpose(0, 2, 1)
            return pts, D
        q = np.einsum("bij,pj->pbi", Rg, pts_rest) + t_all[None]  # (n, J, 3): each point moved by each bone
        v = np.einsum("pb,pbi->pi", W, q)
        pts = np.concatenate([Pg, v], 0) + x[48:]
        Rpar = np.concatenate([np.eye(3)[None], Rg[[max(p, 0) for p in self.parents[1:]]]], 0)
        axes = np.swapaxes(Rpar @ left_jacobian(aa), 1, 2)  # (J, k, 3): row k = the axis of theta_a,k
        arm_j = (Pg[:, None, :] - Pg[None, :, :]) * self.strict_ancestors[..., None]  # (joint, a, 3)
        arm_v = np.einsum("pb,ba,pbc->pac", W, self.ancestors, q) - (W @ self.ancestors)[..., None] * Pg[None]
        for lo, arm in ((0, arm_j), (J, arm_v)):
            cr = _cross(axes[None], arm[:, :, None, :])  # (n, a, k, 3)
            D[lo:lo + len(arm), :, :48] = cr.transpose(0, 3, 1, 2).reshape(len(arm), 3, 48)
        return pts, D


class HandFitter:
    """Fits hand_pose (48) and transl (3) of one hand model (betas fixed, settable per sequence) to HandEvidence."""

    def __init__(self, hand_model, config: MediaPipeHandConfig) -> None:
        self.model = hand_model
        self.config = config
        self.side = getattr(hand_model, "side", "right")
        V = hand_model.v_template.shape[0]
        self.skeleton = PointSkeleton(hand_model, np.arange(V))  # evaluated on the matched vertices only
        from scipy.sparse import csr_matrix

        self._faces = hand_model.faces.detach().cpu().numpy().astype(np.int64)
        F = len(self._faces)
        self._vertex_faces = csr_matrix((np.ones(3 * F), (self._faces.T.reshape(-1), np.tile(np.arange(F), 3))),
                                        shape=(V, F))  # vertex-face incidence: sums adjacent face normals
        self._none = np.zeros(0, np.int64)
        self.lim_lo, self.lim_hi = joint_limits(self.side)
        self.prev: np.ndarray | None = None  # last solution [pose 48, transl 3]
        self.prev_evidence = 0.0  # its evidence residual (FitResult.evidence_cost)
        self.restarts = 0  # warm fits redone cold (their residual rose, or they turned from the frame's own start)
        self.turn_restarts = 0  # ... of which because they turned (fit_warm_max_turn_deg)
        self.wrist_used = self.wrist_refused = 0  # fits that took / refused the sensor's wrist point (the gate)
        self.frame_used = self.frame_refused = 0  # fits that kept / refused MediaPipe's frame (its gate)
        self.last_frame_angle = float("nan")  # the last gated fit's angle (rad) of MediaPipe's frame from the surface's
        self.set_betas(np.zeros(hand_model.num_betas))

    def set_betas(self, betas: np.ndarray) -> None:
        self.betas = np.asarray(betas, np.float64).copy()
        self.skeleton.set_betas(self.betas)
        self.rest_joints = self.skeleton(np.zeros((1, 51)), self._none)[0, :21]
        self.root = self.rest_joints[0]

    def reset(self) -> None:
        self.prev = None

    def init_from_joints(self, joints_cam: np.ndarray) -> np.ndarray:
        """x (51) whose flat hand's palm joints align (Kabsch) to ``joints_cam``'s."""
        ok = np.isfinite(joints_cam[MANO21_PALM]).all(-1)
        R, t = fit_rigid(self.rest_joints[MANO21_PALM][ok], joints_cam[MANO21_PALM][ok])
        from scipy.spatial.transform import Rotation

        x = np.zeros(51)
        x[:3] = Rotation.from_matrix(R).as_rotvec()  # the SO(3) log in numpy (so3's goes through torch: 2 ms)
        x[48:] = t - self.root + R @ self.root  # MANO rotates about the root joint
        return x

    def _surface(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """All mesh vertices and their unit outward normals (area-weighted face normals) at parameters x: the
        numpy skeleton on every vertex and one sparse product, no torch call (a full torch forward cost ~10x)."""
        v = self.skeleton(x[None])[0, 21:]  # rows: 21 joints (16 + the 5 fingertip vertices), then every vertex
        f = self._faces
        fn = np.cross(v[f[:, 1]] - v[f[:, 0]], v[f[:, 2]] - v[f[:, 0]])  # length = 2 x area
        n = self._vertex_faces @ fn
        return v, n / np.maximum(np.linalg.norm(n, axis=1, keepdims=True), 1e-12)

    def _match(self, x: np.ndarray, pts: np.ndarray, max_m: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Correspondences: each depth point -> its nearest camera-facing mesh vertex; the farthest trimmed
        (they are the object, the background, the other hand). -> (point idx, vertex ids, their normals)."""
        from scipy.spatial import cKDTree

        v, nrm = self._surface(x)
        facing = (nrm * v).sum(-1) < 0  # normal toward the camera (at the origin)
        cand = np.flatnonzero(facing) if facing.sum() >= 10 else np.arange(len(v))
        dist, k = cKDTree(v[cand]).query(pts)
        vid = cand[k]
        cut = max(float(np.quantile(dist, self.config.fit_depth_keep)), 0.005)
        keep = dist <= min(cut, max_m)
        return np.flatnonzero(keep), vid[keep], nrm[vid[keep]]

    def _residuals(self, X: np.ndarray, ev: dict, prev: np.ndarray | None) -> np.ndarray:
        """Stacked weighted residuals (B, R) of parameter rows X (B, 51)."""
        cfg = self.config
        B = X.shape[0]
        out = self.skeleton(X, ev.get("sel", self._none))
        j = out[:, :21]
        parts = []
        uvz = j @ ev["K"].T
        uv = uvz[..., :2] / np.maximum(uvz[..., 2:3], 1e-3)
        parts.append(np.sqrt(cfg.w_reproj) * ((uv - ev["px"]) * ev["px_ok"]).reshape(B, -1))
        if ev.get("rel") is not None:
            jc = j - j[:, MANO21_PALM].mean(1, keepdims=True)
            parts.append(np.sqrt(cfg.w_relative3d) * ((jc - _rel_target(ev, jc)) / 0.01).reshape(B, -1))
            if ev.get("frame"):
                Rp = palm_frame_rotation(ev["rel"], jc)
                parts.append(np.sqrt(cfg.w_relative3d) * ((ev["rel"] @ np.swapaxes(Rp, 1, 2) - ev["rel"]) /
                                                          0.01).reshape(B, -1))
        if ev.get("abs") is not None:
            w = ev.get("abs_w", 1.0)
            parts.append(np.sqrt(cfg.w_joint3d) * ((j - ev["abs"]) * w / 0.01).reshape(B, -1))
        if ev.get("wrist") is not None:
            parts.append(np.sqrt(cfg.w_wrist_depth) * (j[:, 0] - ev["wrist"]) / 0.01)
        if ev.get("pts") is not None:
            v = out[:, 21:][:, ev["vpos"]]
            r = ((v - ev["pts"]) * ev["nrm"]).sum(-1) / 0.01
            parts.append(np.sqrt(cfg.w_depth / max(len(ev["vid"]), 1) * 21) * r)
        fingers = X[:, 3:48]
        parts.append(np.sqrt(cfg.w_pose_prior) * fingers)
        parts.append(np.sqrt(cfg.w_joint_limits) * (np.maximum(fingers - self.lim_hi, 0) +
                                                    np.maximum(self.lim_lo - fingers, 0)))
        if prev is not None:
            parts.append(np.sqrt(cfg.w_temporal) * (X[:, :48] - prev[:48]))
        return np.concatenate(parts, 1)

    def _residuals_jacobian(self, x: np.ndarray, ev: dict, prev: np.ndarray | None,
                            rigid_only: bool = False) -> tuple[np.ndarray, np.ndarray]:
        """``_residuals`` of one parameter vector (R,) and its Jacobian, transposed (51, R), analytically (the
        skeleton's point Jacobian through each residual block; the same blocks in the same order)."""
        cfg = self.config
        out, D = self.skeleton.jacobian(x, ev.get("sel", self._none), rigid_only)
        j, Dj = out[:21], D[:21]
        r, jac = [], []
        K = ev["K"]
        uvz = j @ K.T
        z = np.maximum(uvz[:, 2:3], 1e-3)
        uv = uvz[:, :2] / z
        dz = np.einsum("ic,jcn->jin", K, Dj)
        duv = (dz[:, :2] - uv[..., None] * dz[:, 2:3]) / z[..., None]
        s = np.sqrt(cfg.w_reproj)
        r.append(s * ((uv - ev["px"]) * ev["px_ok"]).reshape(-1))
        jac.append(s * (duv * ev["px_ok"][..., None]).reshape(-1, 51))
        if ev.get("rel") is not None:
            s = np.sqrt(cfg.w_relative3d) / 0.01
            jc = j - j[MANO21_PALM].mean(0)
            # with rel_free the target turns with the joints (the cost's minimiser over rotations): the Jacobian
            # is the joints' without its rotation part (_without_rotation)
            q = _rel_target(ev, jc[None])[0]
            r.append(s * (jc - q).reshape(-1))
            Dc = (Dj - Dj[MANO21_PALM].mean(0)).reshape(-1, 51)
            jac.append(s * (_without_rotation(Dc, q) if ev.get("rel_free") else Dc))
            if ev.get("frame"):
                # MediaPipe's frame (relative3d_frame_gate_deg): its landmarks' displacement by the palm rotation
                # onto the model, (R - I) rel; R -> exp([w]) R moves them by w x (R rel_i)
                rel = ev["rel"]
                Rp = palm_frame_rotation(rel, jc[None])[0]
                q = rel @ Rp.T
                r.append(s * (q - rel).reshape(-1))
                jac.append(s * (_rotation_span(q) @ _palm_frame_jacobian(rel, jc, Dc.reshape(21, 3, -1))))
        if ev.get("abs") is not None:
            w = np.broadcast_to(np.asarray(ev.get("abs_w", 1.0), np.float64), (21, 1))
            s = np.sqrt(cfg.w_joint3d) / 0.01
            r.append(s * ((j - ev["abs"]) * w).reshape(-1))
            jac.append(s * (Dj * w[..., None]).reshape(-1, 51))
        if ev.get("wrist") is not None:
            s = np.sqrt(cfg.w_wrist_depth) / 0.01
            r.append(s * (j[0] - ev["wrist"]))
            jac.append(s * Dj[0])
        if ev.get("pts") is not None:
            v, dv = out[21:][ev["vpos"]], D[21:][ev["vpos"]]
            s = np.sqrt(cfg.w_depth / max(len(ev["vid"]), 1) * 21) / 0.01
            r.append(s * ((v - ev["pts"]) * ev["nrm"]).sum(-1))
            jac.append(s * np.einsum("pc,pcn->pn", ev["nrm"], dv))
        eye = np.eye(51)
        fingers = x[3:48]
        s = np.sqrt(cfg.w_pose_prior)
        r.append(s * fingers)
        jac.append(s * eye[3:48])
        s = np.sqrt(cfg.w_joint_limits)
        r.append(s * (np.maximum(fingers - self.lim_hi, 0) + np.maximum(self.lim_lo - fingers, 0)))
        jac.append(s * ((fingers > self.lim_hi).astype(np.float64) - (fingers < self.lim_lo))[:, None] * eye[3:48])
        if prev is not None:
            s = np.sqrt(cfg.w_temporal)
            r.append(s * (x[:48] - prev[:48]))
            jac.append(s * eye[:48])
        return np.concatenate(r), np.concatenate(jac, 0).T

    def _linearize(self, x: np.ndarray, ev: dict, prev: np.ndarray | None, free: np.ndarray,
                   E: np.ndarray, eps: float) -> tuple[np.ndarray, np.ndarray]:
        """(residuals (R,), Jacobian transposed over the free parameters (n_free, R)): analytic where the skeleton
        allows (``fit_analytic_jacobian``), else forward differences as one batch of 1 + n_free evaluations."""
        if self.config.fit_analytic_jacobian and self.skeleton.has_analytic_jacobian:
            rigid = len(free) == 6 and set(free.tolist()) == {0, 1, 2, 48, 49, 50}
            r, Jt = self._residuals_jacobian(x, ev, prev, rigid)
            return r, Jt[free]
        R = self._residuals(np.concatenate([x[None], x[None] + E]), ev, prev)
        return R[0], (R[1:] - R[0]) / eps

    def _lm(self, x: np.ndarray, ev: dict, prev: np.ndarray | None, iters: int,
            free: np.ndarray | None = None) -> tuple[np.ndarray, int, float]:
        """Levenberg-Marquardt from x over the parameters ``free`` (default all 51), the Jacobian from
        ``_linearize``; a trial step costs one evaluation. Stops at ``fit_tolerance`` relative decrease or after
        ``iters`` accepted steps."""
        cfg = self.config
        eps = 1e-6
        free = np.arange(51) if free is None else np.asarray(free)
        E = np.eye(51)[free] * eps
        I = np.eye(len(free))
        lam = cfg.ik_damping
        it = 0
        r, Jt = self._linearize(x, ev, prev, free, E, eps)  # Jt (n_free, R): the Jacobian, transposed
        cost = float((r ** 2).sum())
        while it < iters:
            # normal equations by einsum, not BLAS: OpenBLAS threads contend badly on a busy 2-core machine
            A = np.einsum("ir,jr->ij", Jt, Jt)
            g = np.einsum("ir,r->i", Jt, r)
            c_new, nu = float("inf"), 2.0
            for _ in range(8):
                step = np.linalg.solve(A + lam * (np.diag(np.diagonal(A)) + I), g)
                # the linear model's decrease ||r||^2 - ||r - J step||^2: below the tolerance, no step is worth
                # trying (converged; this skips the rejected trials that would otherwise end every run)
                pred = 2.0 * (g @ step) - step @ (A @ step)
                if pred < cfg.fit_tolerance * cost:
                    break
                x_new = x.copy()
                x_new[free] -= step
                c_new = float((self._residuals(x_new[None], ev, prev)[0] ** 2).sum())
                if c_new < cost:
                    break
                lam, nu = lam * nu, 2.0 * nu  # Nielsen's damping update (fewer rejected trials than x4 / 3)
            if not c_new < cost:
                break
            it += 1
            rel = (cost - c_new) / max(cost, 1e-12)
            rho = (cost - c_new) / max(pred, 1e-300)  # actual over predicted decrease
            x, cost = x_new, c_new
            lam = max(lam * max(1.0 / 3.0, 1.0 - (2.0 * rho - 1.0) ** 3), 1e-7)
            if rel < cfg.fit_tolerance:
                break
            r, Jt = self._linearize(x, ev, prev, free, E, eps)
        return x, it, cost

    def fit(self, ev: HandEvidence, warm: bool = True) -> FitResult:
        """Fit to ``ev``; ``warm`` starts from (and regularises toward) the previous frame's solution, with the
        hand's position re-anchored on this frame's own lifted palm (nothing but the articulation and orientation
        carries over, so depth cannot drift from frame to frame). A warm fit whose evidence residual rises above
        ``fit_warm_restart_ratio`` x the previous frame's (at least 1 px^2 of keypoint error's worth) is redone cold
        and the better of the two (lower evidence residual) kept."""
        cfg = self.config
        warm = warm and self.prev is not None
        res = self._fit(ev, warm)
        turned = warm and cfg.fit_warm_max_turn_deg > 0 and self.turn_from_own_start(res, ev) > np.radians(
            cfg.fit_warm_max_turn_deg)
        if warm and (turned or cfg.fit_warm_restart_ratio > 0 and res.evidence_cost > cfg.fit_warm_restart_ratio * max(
                self.prev_evidence, cfg.w_reproj)):
            cold = self._fit(ev, False)
            self.restarts += 1
            self.turn_restarts += int(turned)
            # a turned warm fit is the suspect one: the cold fit is kept unless it explains the frame clearly worse
            limit = res.evidence_cost * (max(cfg.fit_warm_restart_ratio, 1.0) if turned else 1.0)
            if cold.evidence_cost < limit:
                res = cold
        self.prev = np.concatenate([res.hand_pose, res.transl])
        self.prev_evidence = res.evidence_cost
        return res

    def turn_from_own_start(self, res: FitResult, ev: HandEvidence) -> float:
        """The angle (rad) between a fit's global orientation and this frame's own cold start (the flat hand's palm
        aligned to the lifted palm joints): how far a warm start carried the hand from what the frame shows."""
        ok = np.isfinite(ev.init_joints[MANO21_PALM]).all(-1)
        if ok.sum() < 3:
            return 0.0
        R = rodrigues(res.hand_pose[:3]) @ rodrigues(self.init_from_joints(ev.init_joints)[:3]).T
        return float(np.arccos(np.clip((np.trace(R) - 1.0) / 2.0, -1.0, 1.0)))

    def fit_detached(self, ev: HandEvidence) -> FitResult:
        """A cold fit that leaves the warm-start state (the previous frame's solution) as it was: for side and
        shape checks beside the sequence's own fits."""
        return self._fit(ev, False)

    def _fit(self, ev: HandEvidence, warm: bool) -> FitResult:
        cfg = self.config
        px_ok = np.isfinite(ev.keypoints_px).all(-1)
        e: dict = {"K": np.asarray(ev.K, np.float64), "px": np.nan_to_num(ev.keypoints_px),
                   "px_ok": px_ok[:, None].astype(np.float64)}
        if ev.relative_m is not None and cfg.w_relative3d > 0:
            rel = ev.relative_m - ev.relative_m[MANO21_PALM].mean(0)
            if cfg.relative3d_ray_correction and px_ok[MANO21_PALM].all():
                rel = rel @ ray_rotation(ev.keypoints_px[MANO21_PALM].mean(0), ev.K).T
            e["rel"] = rel
        use_depth = ev.depth_points is not None and len(ev.depth_points) >= cfg.fit_min_depth_points
        mode = cfg.relative3d_free_rotation
        if mode not in ("off", "depth", "always"):
            raise ValueError(f"hand.mediapipe.relative3d_free_rotation: {mode!r} is not one of 'off', 'depth', "
                             "'always'")
        # MediaPipe's relative 3D for the articulation only, where the sensor's surface can give the orientation
        e["rel_free"] = mode == "always" or (mode == "depth" and use_depth)
        wrist = np.asarray(ev.wrist_m, np.float64) if ev.wrist_m is not None and cfg.w_wrist_depth > 0 else None

        gate_done: list = []
        frame_done: list = []

        def gate_frame(x: np.ndarray) -> bool:
            """MediaPipe's frame (its palm's orientation) joins the fit (stage 2's later rounds and stage 3) if it
            is within ``relative3d_frame_gate_deg`` of the frame the sensor's surface gave (stage 2's first round,
            which ran without it): nearer, the two agree within their noise and the frame is worth keeping; farther,
            MediaPipe's frame is the suspect one (it is 20-40 deg off on hard views) and the free rotation stays."""
            if not e.get("rel_free") or e.get("rel") is None or cfg.relative3d_frame_gate_deg <= 0 or frame_done:
                return False
            frame_done.append(True)
            j = self.skeleton(x[None], self._none)[0, :21]
            theta = float(rotation_angle(palm_frame_rotation(e["rel"], (j - j[MANO21_PALM].mean(0))[None])[0]))
            self.last_frame_angle = theta
            if theta <= np.radians(cfg.relative3d_frame_gate_deg):
                e["frame"] = True
                self.frame_used += 1
                return True
            self.frame_refused += 1
            return False

        def gate_wrist(x: np.ndarray) -> bool:
            """The sensor's wrist point stays in the fit (after stage 1, which used it) if the rigid fit to the
            hand's surface points without it (stage 2's first round) keeps the wrist within
            ``wrist_depth_gate_m`` of it: farther, the surface disagrees, and the pixel saw something in front of
            the wrist (its own forearm seen end-on, the held object), not the wrist."""
            if wrist is None or gate_done:
                return False
            gate_done.append(True)
            if np.linalg.norm(self.skeleton(x[None], self._none)[0, 0] - wrist) <= cfg.wrist_depth_gate_m:
                e["wrist"] = wrist
                self.wrist_used += 1
                return True
            self.wrist_refused += 1
            return False

        if warm:
            x = self.prev.copy()
            j = self.skeleton(x[None], self._none)[0, :21]
            # re-anchored on this frame's lifted palm (its 2D keypoints + depth): the last frame's position, depth
            # included, is not carried over (it drifted when it was)
            ok = np.isfinite(ev.init_joints[MANO21_PALM]).all(-1)
            if ok.any():
                x[48:] += ev.init_joints[MANO21_PALM][ok].mean(0) - j[MANO21_PALM][ok].mean(0)
            prev, iters = self.prev.copy(), cfg.fit_max_iterations_warm
        else:
            x = self.init_from_joints(ev.init_joints)
            prev, iters = None, cfg.fit_max_iterations
        # stage 1, every parameter on the joints alone (cheap): keypoints + relative 3D (+ with depth, this frame's
        # depth-lifted joints as an anchor, warm or cold; the palm's only with fit_anchor_palm_only)
        palm_w = np.zeros((21, 1))
        palm_w[MANO21_PALM] = 1.0
        e["abs"] = np.nan_to_num(ev.init_joints) if ev.depth_points is not None else None
        if e["abs"] is not None and cfg.fit_anchor_palm_only:
            # the lifted finger joints are MediaPipe's relative depths (its out-of-plane frame, its guesses where the
            # fingers are hidden) placed at the palm's depth: only the palm's anchor the pose
            e["abs_w"] = palm_w
        if wrist is not None:
            e["wrist"] = wrist  # stage 1 with it; then its gate decides (stage 2's first round runs without it)
        x, n_total, cost = self._lm(x, e, prev, iters if not use_depth else max(3, iters // 2))
        e.pop("wrist", None)
        if not use_depth and gate_wrist(x):
            x, n, cost = self._lm(x, e, prev, iters)
            n_total += n
        depth_rmse = float("nan")
        if use_depth:
            # stage 2, the hand's rigid pose (global orientation + translation) on the sensor's hand surface points
            # as well: fingers stay as the keypoints put them; correspondences refound each round
            e["abs"] = None
            e.pop("abs_w", None)
            px_ok_all = e["px_ok"]
            if cfg.fit_rigid_palm_keypoints:
                # the global pose from the palm's keypoints and the surface; the finger keypoints (MediaPipe's worst,
                # under occlusion) set the articulation in stages 1 and 3, not the hand's turn
                e["px_ok"] = px_ok_all * palm_w
            rigid = np.r_[0:3, 48:51]
            pts = np.asarray(ev.depth_points, np.float64)
            rounds = cfg.fit_depth_rounds if prev is None else cfg.fit_depth_rounds_warm
            for k in range(rounds):
                # the first round matches loosely (the lifted depth may be centimetres off), then tighter
                pi, vid, nrm = self._match(x, pts, cfg.fit_depth_max_m * (2.5 if k == 0 else 1.0))
                if len(pi) < cfg.fit_min_depth_points:
                    break
                sel, vpos = np.unique(vid, return_inverse=True)
                e.update(pts=pts[pi], vid=vid, nrm=nrm, sel=sel, vpos=vpos)
                x, n, cost = self._lm(x, e, prev, cfg.fit_max_iterations, free=rigid)
                n_total += n
                if k == 0 and (gate_wrist(x) | gate_frame(x)) and rounds == 1:
                    x, n, cost = self._lm(x, e, prev, cfg.fit_max_iterations, free=rigid)
                    n_total += n
            gate_wrist(x)  # (no depth round ran: decided on the joints alone)
            e["px_ok"] = px_ok_all
            if "vid" in e:
                # stage 3, the fingers again on the joints alone, the palm held where the surface put it
                matched = {k: e[k] for k in ("sel", "vpos", "pts", "nrm")}
                e.update(abs=self.skeleton(x[None], self._none)[0, :21], abs_w=palm_w, pts=None)
                e.pop("sel")  # the joints alone: no surface vertices to evaluate
                x, n, cost = self._lm(x, e, prev, iters)
                n_total += n
                v = self.skeleton(x[None], matched["sel"])[0, 21:][matched["vpos"]]
                depth_rmse = float(np.sqrt(((((v - matched["pts"]) * matched["nrm"]).sum(-1)) ** 2).mean()))
        j = self.skeleton(x[None], self._none)[0, :21]
        uvz = j @ e["K"].T
        uv = uvz[:, :2] / uvz[:, 2:3]
        err_px = np.linalg.norm(uv - e["px"], axis=-1)[px_ok]
        reproj = float(err_px.mean()) if px_ok.any() else float("nan")
        evidence = cfg.w_reproj * float((err_px ** 2).mean()) if px_ok.any() else 0.0
        if np.isfinite(depth_rmse):
            evidence += cfg.w_depth * (depth_rmse / 0.01) ** 2
        return FitResult(x[:48].copy(), x[48:].copy(), j.copy(), n_total, cost, reproj, depth_rmse, evidence)


def bone_lengths(joints: np.ndarray) -> np.ndarray:
    """(..., 20) lengths of the MANO21 bones (each joint to its parent)."""
    from ..hand.joints import MANO21_PARENTS

    child = np.array([j for j, p in enumerate(MANO21_PARENTS) if p >= 0])
    parent = np.array([p for p in MANO21_PARENTS if p >= 0])
    return np.linalg.norm(joints[..., child, :] - joints[..., parent, :], axis=-1)


def fit_betas_to_bones(skeleton: PointSkeleton, target_bones: np.ndarray, prior: float = 0.05,
                       iterations: int = 8, bound: float = np.inf) -> np.ndarray:
    """Betas whose rest skeleton has the bone lengths ``target_bones`` (20,) (Gauss-Newton on relative errors,
    ``prior`` per unit beta^2 toward the template, each beta kept within +-``bound``: projected steps). The
    skeleton's own betas are left as they were."""
    S = skeleton.shapedirs.shape[-1]
    b = np.zeros(S)
    before = skeleton.betas.copy()

    def res(betas):
        skeleton.set_betas(betas)
        L = bone_lengths(skeleton(np.zeros((1, 51)), np.zeros(0, np.int64))[0, :21])
        return np.concatenate([(L - target_bones) / np.maximum(target_bones, 1e-3), np.sqrt(prior) * betas])

    for _ in range(iterations):
        r = res(b)
        Jm = np.stack([(res(b + 1e-4 * e) - r) / 1e-4 for e in np.eye(S)], 1)
        step = np.linalg.lstsq(Jm, -r, rcond=None)[0]
        b_new = np.clip(b + step, -bound, bound)
        moved = np.abs(b_new - b).max()
        b = b_new
        if moved < 1e-3:
            break
    skeleton.set_betas(before)
    return b
