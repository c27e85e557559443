"""The object trajectory the optimizer trusts: lost poses filled, a stationary mean before the grasp, One-Euro after.

All poses here are ``T_scene_obj`` (T, 4, 4): the object in the scene frame, where a resting object is at rest
even when the camera moves (``T_scene_obj = T_scene_cam @ T_cam_obj``).
"""

from __future__ import annotations

import math

import numpy as np
from jaxtyping import Bool, Float

from reisom_core.errors import InputError
from reisom_core.geometry import so3

from .config import OneEuroConfig


def fill_invalid_poses(
    T_scene_obj: Float[np.ndarray, "T 4 4"], valid: Bool[np.ndarray, "T"], what: str = "object pose"
) -> Float[np.ndarray, "T 4 4"]:
    """Replace poses at ``valid == False`` (tracker lost) by interpolation between the nearest valid frames.

    Translation is linear and rotation geodesic (slerp) in the frame index; frames before the first / after the
    last valid pose hold that pose. Raises InputError when no pose is valid.
    """
    T_scene_obj = np.asarray(T_scene_obj, dtype=np.float64)
    valid = np.asarray(valid, dtype=bool)
    idx = np.flatnonzero(valid)
    if idx.size == 0:
        raise InputError(f"{what}: no valid frame (the tracker lost the object in all {valid.size} frames)")
    out = T_scene_obj.copy()
    for t in np.flatnonzero(~valid):
        after = idx[idx > t]
        before = idx[idx < t]
        if before.size == 0:
            out[t] = T_scene_obj[after[0]]
        elif after.size == 0:
            out[t] = T_scene_obj[before[-1]]
        else:
            a, b = before[-1], after[0]
            s = (t - a) / (b - a)
            out[t] = np.eye(4)
            out[t, :3, :3] = so3.slerp(T_scene_obj[a, :3, :3], T_scene_obj[b, :3, :3], float(s))
            out[t, :3, 3] = (1 - s) * T_scene_obj[a, :3, 3] + s * T_scene_obj[b, :3, 3]
    return out


def stationary_pose(T_scene_obj: Float[np.ndarray, "N 4 4"]) -> Float[np.ndarray, "4 4"]:
    """The paper's average of the poses before the grasp: mean translation and chordal L2 rotation mean."""
    T_scene_obj = np.asarray(T_scene_obj, dtype=np.float64)
    out = np.eye(4)
    out[:3, :3] = so3.rotation_mean(T_scene_obj[:, :3, :3])
    out[:3, 3] = T_scene_obj[:, :3, 3].mean(0)
    return out


def _alpha(f: float | np.ndarray, dt: float) -> float | np.ndarray:
    """The supplementary's smoothing factor alpha(f, dt) = dt / (dt + 1 / (2 pi f))."""
    return dt / (dt + 1.0 / (2.0 * math.pi * f))


def one_euro_filter(
    T_scene_obj: Float[np.ndarray, "T 4 4"], config: OneEuroConfig, stamps_s: Float[np.ndarray, "T"] | None = None
) -> Float[np.ndarray, "T 4 4"]:
    """One-Euro filter (Casiez et al. 2012, the supplementary's recursion) of a pose sequence; frame 0 is kept.

    Translation o_k: g_k = (o_k - o^_{k-1}) / dt, g^_k = a(f_d) g_k + (1 - a(f_d)) g^_{k-1},
    f_c = f_min + beta |g^_k|, o^_k = a(f_c) o_k + (1 - a(f_c)) o^_{k-1} (rotation: ``beta_rotation``).
    Rotation, on the manifold: the same recursion in the tangent space at the previous filtered rotation,
    w_k = log(R^_{k-1}^T R_k) (so g_k = w_k / dt is an angular velocity in the body frame),
    R^_k = R^_{k-1} exp(a(f_c) w_k); the result is always a rotation and no quaternion sign flips can occur.
    ``dt`` is 1 / rate_hz (paper) or the stamp differences (``dt_source: stamps``).
    """
    T_scene_obj = np.asarray(T_scene_obj, dtype=np.float64)
    n = T_scene_obj.shape[0]
    out = T_scene_obj.copy()
    if n < 2 or not config.enabled:
        return out
    if config.dt_source == "stamps" and stamps_s is not None:
        dts = np.diff(np.asarray(stamps_s, dtype=np.float64))
        dts = np.where(dts > 0, dts, 1.0 / config.rate_hz)
    else:
        dts = np.full(n - 1, 1.0 / config.rate_hz)
    o_hat = T_scene_obj[0, :3, 3].copy()
    go_hat = np.zeros(3)
    R_hat = T_scene_obj[0, :3, :3].copy()
    gr_hat = np.zeros(3)
    for k in range(1, n):
        dt = float(dts[k - 1])
        a_d = _alpha(config.f_d, dt)
        # translation
        o = T_scene_obj[k, :3, 3]
        go = (o - o_hat) / dt
        go_hat = a_d * go + (1 - a_d) * go_hat
        a_c = _alpha(config.f_min + config.beta * float(np.linalg.norm(go_hat)), dt)
        o_hat = a_c * o + (1 - a_c) * o_hat
        # rotation (tangent space at the previous estimate)
        w = so3.matrix_to_axis_angle(R_hat.T @ T_scene_obj[k, :3, :3])
        gr = w / dt
        gr_hat = a_d * gr + (1 - a_d) * gr_hat
        a_cr = _alpha(config.f_min + config.beta_rotation * float(np.linalg.norm(gr_hat)), dt)
        R_hat = R_hat @ so3.axis_angle_to_matrix(a_cr * w)
        out[k, :3, :3] = R_hat
        out[k, :3, 3] = o_hat
    return out


def smooth_object_trajectory(
    T_scene_obj: Float[np.ndarray, "T 4 4"],
    grasp_frame: int | None,
    config: OneEuroConfig,
    stamps_s: Float[np.ndarray, "T"] | None = None,
) -> Float[np.ndarray, "T 4 4"]:
    """The paper's object trajectory: frames 0..t* get the stationary mean pose, t*..T-1 the One-Euro output.

    The filter is initialised at t* with g^_{t*} = 0 and, by ``config.start``, the stationary pose ("stationary":
    the trajectory is continuous at the grasp) or the tracked o_{t*} ("tracked": the supplementary's
    o^_{t*} = o_{t*}); frame t* itself keeps the stationary pose either way. With ``zero_phase`` the filtered segment
    is filtered once more in reverse time (offline forward-backward filtering, as scipy's filtfilt does for
    linear filters): a causal low-pass lags a moving object by about (1 - alpha) / alpha frames of motion
    (13 mm at 12 cm/s with the paper's values), the reverse pass cancels that lag. With no grasp (``None``)
    every frame gets the stationary mean.
    """
    T_scene_obj = np.asarray(T_scene_obj, dtype=np.float64)
    n = T_scene_obj.shape[0]
    if grasp_frame is None:
        return np.repeat(stationary_pose(T_scene_obj)[None], n, axis=0)
    t = int(grasp_frame)
    rest = stationary_pose(T_scene_obj[: t + 1])
    out = T_scene_obj.copy()
    out[: t + 1] = rest
    start = rest if config.start == "stationary" else T_scene_obj[t]
    seg = np.concatenate([start[None], T_scene_obj[t + 1 :]], axis=0)
    st = None if stamps_s is None else np.asarray(stamps_s, dtype=np.float64)[t:]
    if config.zero_phase and seg.shape[0] > 2:
        filt = _zero_phase(seg, config, st)
    else:
        filt = one_euro_filter(seg, config, st)
    out[t + 1 :] = filt[1:]  # frame t* keeps the stationary pose (the grasping stage's object)
    return out


_PAD_FRAMES = 10  # > 5 time constants (1 - alpha) / alpha = 1.6 frames of the paper's filter


def _odd_extension(T: np.ndarray, n: int) -> np.ndarray:
    """n poses continuing the end of T by point reflection about its last pose (translation 2 x_e - x_{e-k},
    rotation R_e R_{e-k}^T R_e): the local trend goes on, as scipy's filtfilt pads a signal."""
    e = T[-1]
    k = np.clip(np.arange(1, n + 1), 1, T.shape[0] - 1)
    src = T[-1 - k]
    out = np.tile(np.eye(4), (n, 1, 1))
    out[:, :3, 3] = 2 * e[:3, 3] - src[:, :3, 3]
    out[:, :3, :3] = e[:3, :3] @ np.swapaxes(src[:, :3, :3], 1, 2) @ e[:3, :3]
    return out


def _zero_phase(seg: np.ndarray, config: OneEuroConfig, stamps_s: np.ndarray | None) -> np.ndarray:
    """Forward-backward One-Euro over the segment (first pose = the rest pose at t*), padded at both ends:
    before t* with the rest pose (the object was at rest), after the end with its odd extension."""
    n = seg.shape[0]
    P = _PAD_FRAMES
    ext = np.concatenate([np.repeat(seg[:1], P, 0), seg, _odd_extension(seg, P)], 0)
    st = None
    if stamps_s is not None and config.dt_source == "stamps":
        dt = np.diff(stamps_s)
        dt0 = float(np.median(dt)) if dt.size else 1.0 / config.rate_hz
        st = np.concatenate([stamps_s[0] - dt0 * np.arange(P, 0, -1), stamps_s, stamps_s[-1] + dt0 * np.arange(1, P + 1)])
    fwd = one_euro_filter(ext, config, st)
    bwd = one_euro_filter(fwd[::-1].copy(), config, None if st is None else -st[::-1])[::-1]
    out = bwd[P : P + n].copy()
    out[0] = seg[0]  # continuity with the stationary pose
    return out
