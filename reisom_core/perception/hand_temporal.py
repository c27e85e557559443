"""Offline temporal smoothing of a fitted hand track: each frame's hand parameters from its neighbours' fits.

The hand stage fits every frame on its own evidence (a warm start carries the articulation, but each frame's fit
answers to that frame's keypoints, relative 3D and depth), so the fitted hand carries MediaPipe's per-frame noise
in full: its joints jitter from frame to frame (jerk) and each frame pays the noise of one detection. Offline, once
every frame is seen, each frame's parameters are re-estimated from the fits of the frames around it:
- local linear regression in time (a line through the neighbours, Gaussian weights of ``sigma_s``), so a steady
  motion is not flattened and a track's first and last frames are not pulled toward its inside;
- per joint rotation (global orientation and the 15 finger joints): the weighted rotation matrices, projected back
  onto SO(3) (the chordal mean); the translation (the root joint's position) alike, linearly;
- robust (LOWESS-style bisquare reweighting): a frame whose joints lie far from its neighbours' smooth path (a
  wrong fit, a side switch) loses its weight, so it neither pulls its neighbours nor keeps its own value;
- within segments only: frames farther apart than ``max_gap_s`` are not smoothed together (the hand may have left
  and come back).
The betas stay each frame's own; the joints are recomputed from the smoothed parameters by the caller's skeleton.
"""

from __future__ import annotations

import numpy as np
from jaxtyping import Float

from .hand_fit import rodrigues


def segments(stamps_s: np.ndarray, max_gap_s: float) -> list[np.ndarray]:
    """Index runs of ``stamps_s`` (sorted) with no gap above ``max_gap_s`` between consecutive stamps."""
    if len(stamps_s) == 0:
        return []
    cuts = np.flatnonzero(np.diff(stamps_s) > max_gap_s) + 1
    return np.split(np.arange(len(stamps_s)), cuts)


def neighbours(stamps_s: np.ndarray, reach_s: float) -> tuple[np.ndarray, np.ndarray]:
    """Each stamp's neighbours within ``reach_s`` (``stamps_s`` sorted): (indices (T, k), valid (T, k)), k the
    largest neighbourhood; memory O(T k), so a long recording is not a (T, T) matrix."""
    t = np.asarray(stamps_s, np.float64)
    lo = np.searchsorted(t, t - reach_s, "left")
    hi = np.searchsorted(t, t + reach_s, "right")
    k = int((hi - lo).max()) if len(t) else 0
    idx = lo[:, None] + np.arange(k)[None, :]
    valid = idx < hi[:, None]
    return np.minimum(idx, max(len(t) - 1, 0)), valid


def local_linear_weights(stamps_s: np.ndarray, sigma_s: float, robust: np.ndarray | None = None,
                         support: float = 3.0, degree: int = 1) -> tuple[np.ndarray, np.ndarray]:
    """Equivalent-kernel weights of a local polynomial fit (``degree`` 1: a line, 2: a parabola): (indices (T, k),
    weights L (T, k)) such that ``apply_weights(indices, L, y)`` is each stamp's local fit (Gaussian weights of
    ``sigma_s`` within ``support`` sigmas, times the per-frame ``robust`` weights) evaluated at that stamp. Rows sum
    to 1. Where the polynomial is not determined (too few neighbours with weight) the row falls back to a lower
    degree, down to the weighted mean; a frame with no weighted neighbour keeps its own value."""
    t = np.asarray(stamps_s, np.float64)
    idx, valid = neighbours(t, support * sigma_s)
    dt = (t[idx] - t[:, None]) / sigma_s  # (i, n): (t_j - t_i) / sigma of neighbour n = j
    w = np.exp(-0.5 * dt ** 2) * valid
    if robust is not None:
        w = w * np.asarray(robust, np.float64)[idx]
    L = np.zeros_like(w)
    done = np.zeros(len(t), bool)
    for deg in range(max(0, int(degree)), -1, -1):
        X = dt[..., None] ** np.arange(deg + 1)  # (T, k, deg + 1)
        A = np.einsum("in,inp,inq->ipq", w, X, X)
        if deg == 0:
            ok = ~done & (A[:, 0, 0] > 1e-12)
        else:
            ev = np.linalg.eigvalsh(A)
            ok = ~done & (ev[:, 0] > 1e-6 * np.maximum(ev[:, -1], 1e-300))
        if ok.any():
            c = np.linalg.solve(A[ok], np.eye(deg + 1)[None, :, :1].repeat(int(ok.sum()), 0))[..., 0]  # A^-1 e_0
            L[ok] = np.einsum("ip,inp->in", c, X[ok]) * w[ok]
            done |= ok
    empty = np.flatnonzero(~done)
    L[empty, np.argmax(idx[empty] == empty[:, None], axis=1)] = 1.0  # its own slot
    return idx, L


def apply_weights(idx: np.ndarray, L: np.ndarray, y: np.ndarray) -> np.ndarray:
    """sum_n L[i, n] y[idx[i, n]] for every row i: (T, ...)."""
    y = np.asarray(y, np.float64)
    return np.einsum("in,in...->i...", L, y[idx])


def _project_so3(M: np.ndarray) -> np.ndarray:
    """The nearest rotations (..., 3, 3) to matrices M (SVD, determinant +1)."""
    U, _, Vt = np.linalg.svd(M)
    d = np.sign(np.linalg.det(U @ Vt))
    U = U.copy()
    U[..., :, 2] *= d[..., None]
    return U @ Vt


def _log_so3(R: np.ndarray) -> np.ndarray:
    from scipy.spatial.transform import Rotation

    return Rotation.from_matrix(R.reshape(-1, 3, 3)).as_rotvec().reshape(*R.shape[:-2], 3)


def smooth_parameters(stamps_s: Float[np.ndarray, "T"], hand_pose: Float[np.ndarray, "T 48"],
                      transl: Float[np.ndarray, "T 3"], joints: Float[np.ndarray, "T 21 3"], sigma_s: float,
                      max_gap_s: float, robust_iterations: int = 2, robust_floor_m: float = 0.002,
                      support: float = 3.0, translation: str = "all", degree: int = 1
                      ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(hand_pose (T, 48), transl (T, 3), robust weight per frame (T,)) smoothed along time (module doc). ``joints``
    (the frames' own fitted joints, camera frame) set the robust weights: a frame's residual is its mean joint
    distance from the (weighted) local linear path of the joints, its weight the bisquare of residual / (6 x the
    median residual of its neighbourhood (``support`` sigmas), at least ``robust_floor_m``); a frame whose
    neighbourhood lost more than half its weight keeps the plain regression. ``translation``: "all" smooths the
    translation like the rotations; "depth" only the root joint's depth along its viewing ray (its pixel stays the
    frame's own); "none" keeps each frame's own translation."""
    t = np.asarray(stamps_s, np.float64)
    T = len(t)
    if not (sigma_s > 0 and np.isfinite(sigma_s)):
        raise ValueError(f"smooth_parameters: sigma_s must be a positive number of seconds, got {sigma_s!r}")
    for name, a, shape in (("hand_pose", hand_pose, (T, 48)), ("transl", transl, (T, 3)),
                           ("joints", joints, (T, 21, 3))):
        if np.shape(a) != shape:
            raise ValueError(f"smooth_parameters: {name} has shape {np.shape(a)}, expected {shape}")
    if translation not in ("all", "depth", "none"):
        raise ValueError(f"smooth_parameters: translation {translation!r} is not one of 'all', 'depth', 'none'")
    if T > 1 and np.any(np.diff(t) <= 0):
        raise ValueError("smooth_parameters: stamps_s must increase strictly")
    pose = np.asarray(hand_pose, np.float64)
    tr = np.asarray(transl, np.float64)
    J = np.asarray(joints, np.float64).reshape(T, -1)
    R = rodrigues(pose.reshape(T, 16, 3))  # (T, 16, 3, 3)
    out_pose, out_tr, out_w = pose.copy(), tr.copy(), np.ones(T)
    for idx in segments(t, max_gap_s):
        if len(idx) < 3:
            continue
        ts = t[idx]
        w = np.ones(len(idx))
        nb, nb_ok = neighbours(ts, support * sigma_s)  # each frame's neighbourhood
        for _ in range(max(0, robust_iterations)):
            Js = apply_weights(*local_linear_weights(ts, sigma_s, w, support, degree), J[idx])
            res = np.linalg.norm((J[idx] - Js).reshape(len(idx), 21, 3), axis=-1).mean(1)
            # the scale is the neighbourhood's own (the fit noise changes along a track: a fast approach is noisier
            # than a steady hold, and a track-wide scale would reject the whole approach)
            local = np.nanmedian(np.where(nb_ok, res[nb], np.nan), axis=1)
            scale = 6.0 * np.maximum(local, robust_floor_m)
            w = np.clip(1.0 - (res / scale) ** 2, 0.0, None) ** 2
        nbw, L = local_linear_weights(ts, sigma_s, w, support, degree)
        # a frame whose neighbourhood kept less than half its weight is not among isolated outliers: there the
        # neighbourhood is the motion, and the plain (unweighted) regression is kept
        g = np.exp(-0.5 * ((ts[nb] - ts[:, None]) / sigma_s) ** 2) * nb_ok
        thin = (g * w[nb]).sum(1) < 0.5 * g.sum(1)
        if thin.any():
            nbp, Lp = local_linear_weights(ts, sigma_s, None, support, degree)
            nbw, L = np.where(thin[:, None], nbp, nbw), np.where(thin[:, None], Lp, L)
        if translation == "all":
            out_tr[idx] = apply_weights(nbw, L, tr[idx])
        elif translation == "depth":
            root = J[idx, :3]  # the wrist joint (the root: the global rotation does not move it)
            z = apply_weights(nbw, L, root[:, 2])
            out_tr[idx] = tr[idx] + root * (z / root[:, 2] - 1.0)[:, None]
        M = apply_weights(nbw, L, R[idx])
        out_pose[idx] = _log_so3(_project_so3(M)).reshape(len(idx), 48)
        out_w[idx] = w
    return out_pose, out_tr, out_w
