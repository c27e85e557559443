"""Support-plane estimation: RANSAC plane fit with a least-squares refit, and the rotation taking its normal to +z.

A plane is (normal n (unit), offset d) with n . p + d = 0; signed height of a point is n . p + d.
"""

from __future__ import annotations

import numpy as np
from jaxtyping import Bool, Float

from ..errors import InputError
from . import so3


def _refit(points: np.ndarray) -> tuple[np.ndarray, float]:
    c = points.mean(0)
    _, _, Vt = np.linalg.svd(points - c, full_matrices=False)
    n = Vt[-1]
    return n, float(-n @ c)


def fit_plane_ransac(
    points: Float[np.ndarray, "N 3"],
    threshold_m: float = 0.01,
    up_hint: Float[np.ndarray, "3"] | None = None,
    iterations: int = 500,
    seed: int = 0,
    max_points: int = 50_000,
    return_inliers: bool = False,
) -> tuple[Float[np.ndarray, "3"], float] | tuple[Float[np.ndarray, "3"], float, Bool[np.ndarray, "N"]]:
    """Dominant plane of a cloud: (normal, offset) with normal . p + offset = 0 for its inliers.

    RANSAC over ``iterations`` random triples (on at most ``max_points`` points), inliers within
    ``threshold_m``, then an SVD refit on the inliers (twice). The normal points toward ``up_hint`` when given
    (e.g. the direction from the table to the camera); otherwise its sign is arbitrary but deterministic.
    ``return_inliers`` adds the inlier mask over all input points.
    """
    p = np.asarray(points, dtype=np.float64)
    p_all = p[np.isfinite(p).all(1)] if p.ndim == 2 else p
    if p.ndim != 2 or p.shape[1] != 3 or len(p_all) < 3:
        raise InputError(f"fit_plane_ransac: need >= 3 finite points (N,3), got shape {p.shape}")
    rng = np.random.default_rng(seed)
    sub = p_all if len(p_all) <= max_points else p_all[rng.choice(len(p_all), max_points, replace=False)]
    best_count, best = -1, None
    idx = rng.integers(0, len(sub), size=(iterations, 3))
    a, b, c = sub[idx[:, 0]], sub[idx[:, 1]], sub[idx[:, 2]]
    normals = np.cross(b - a, c - a)
    nn = np.linalg.norm(normals, axis=1)
    ok = nn > 1e-12
    normals, a = normals[ok] / nn[ok, None], a[ok]
    if len(normals) == 0:
        raise InputError("fit_plane_ransac: all sampled point triples are degenerate (collinear cloud?)")
    offsets = -np.einsum("ij,ij->i", normals, a)
    # Score hypotheses in chunks: (H, N) residuals.
    for s in range(0, len(normals), 64):
        res = np.abs(sub @ normals[s:s + 64].T + offsets[s:s + 64])
        counts = (res < threshold_m).sum(0)
        k = int(np.argmax(counts))
        if counts[k] > best_count:
            best_count, best = int(counts[k]), (normals[s + k], offsets[s + k])
    n, d = best
    for _ in range(2):
        inl = np.abs(sub @ n + d) < threshold_m
        if inl.sum() >= 3:
            n, d = _refit(sub[inl])
    if up_hint is not None:
        if float(n @ np.asarray(up_hint, dtype=np.float64)) < 0:
            n, d = -n, -d
    else:
        k = int(np.argmax(np.abs(n)))
        if n[k] < 0:
            n, d = -n, -d
    if return_inliers:
        inliers = np.zeros(len(p), bool)
        fin = np.isfinite(p).all(1)
        inliers[fin] = np.abs(p[fin] @ n + d) < threshold_m
        return n, float(d), inliers
    return n, float(d)


def rotation_normal_to_z(normal: Float[np.ndarray, "3"]) -> Float[np.ndarray, "3 3"]:
    """The smallest rotation R with R @ unit(normal) == +z."""
    return so3.rotation_between_vectors(np.asarray(normal, dtype=np.float64), np.array([0.0, 0.0, 1.0]))
