"""The estimated camera track before the optimizer uses it: a static camera snapped to one pose, a moving one
smoothed on SE(3) without smearing its jumps.

The scene stage's camera poses ``T_scene_cam`` carry frame-to-frame noise (odometry or a video depth model's
pose head). Everything the optimizer puts in the scene frame (object poses, the observed hand) is mapped by them,
so that noise becomes hand and object jitter (jerk) the images never showed. ``process_camera_track`` decides
from the track's own evidence what the camera did and returns the track the optimizer should use:

- **Noise.** The track's frame-to-frame noise is the robust scale (median absolute deviation) of its second
  differences, divided by sqrt(6): white pose noise of sigma per axis gives second differences of sigma * sqrt(6),
  while smooth camera motion at video rates adds little to them. Rotations are measured as rotation vectors
  relative to the track's mean rotation (chordal L2 mean).
- **Static.** The camera is static when the track's RMS deviation from its mean pose is within
  ``static_noise_ratio`` noise sigmas (plus ``noise_floor_*``, the resolution below which a deviation is not
  motion) in translation and in rotation, i.e. the noise alone explains how far it wanders, AND it never leaves
  that pose by more than ``static_max_translation_m`` / ``static_max_rotation_rad`` (so a snap can never erase
  more than that). A static track is replaced by its mean pose (median translation, chordal mean rotation) in
  every frame.
- **Moving.** The track is split at jumps: a frame-to-frame step whose excess over the median of its neighbours'
  steps (two each side) is more than ``jump_ratio`` times the median excess and more than ``jump_min_m`` /
  ``jump_min_rad`` (a real, sudden camera move, not noise). Each piece is smoothed on its own with a
  Gaussian-weighted local-linear fit in time (``smoothing_sigma_s``): translations directly, rotations on the
  manifold (a local-linear fit of the rotation vectors log(R_k^T R_j) of the neighbours j, applied as
  R_k exp(delta)). A local-linear fit reproduces constant-velocity motion exactly, at the ends too.

The decision, its measures and thresholds are one record (``CameraTrackDecision.as_dict``): summary.json's
``quality.measures.camera``. ``enabled: false`` keeps the track as it came (the decision is still measured).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any, Literal

import numpy as np
from jaxtyping import Float

from . import so3

# second differences of white noise with sigma per axis have sigma * sqrt(6); MAD -> sigma of a normal
_SECOND_DIFF_GAIN = math.sqrt(6.0)
_MAD_TO_SIGMA = 1.4826


@dataclass
class CameraTrackConfig:
    """How the estimated camera track is processed before the optimizer stages (not in the paper).

    Defaults: a static camera's track may wander by 2 noise sigmas (RMS) around its mean pose, never more than
    2 cm / 1 deg (the quality report's former static rule); a moving camera is smoothed with a 0.05 s Gaussian
    (1.5 frames at 30 fps: it removes the frame-to-frame noise, not head motion); a jump is a step 8 times the
    typical step excess and at least 5 mm / 1 deg beyond its neighbours' motion in one frame (0.15 m/s, 30 deg/s
    of sudden extra speed at 30 fps).
    """

    enabled: bool = True
    min_frames: int = 5  # shorter tracks are kept as they are (no noise estimate)
    static_noise_ratio: float = 2.0  # RMS deviation from the mean pose within this many noise sigmas: static
    noise_floor_m: float = 0.0002  # deviations below these are not motion (a noise-free track is static)
    noise_floor_rad: float = math.radians(0.02)
    static_max_translation_m: float = 0.02  # a static track never leaves its mean pose by more than these
    static_max_rotation_rad: float = math.radians(1.0)
    smoothing_sigma_s: float = 0.05  # Gaussian sigma of the moving camera's local-linear smoothing (0: off)
    jump_ratio: float = 8.0  # a step excess this many times the median excess ...
    jump_min_m: float = 0.005  # ... and above these is a jump (not smoothed across)
    jump_min_rad: float = math.radians(1.0)


@dataclass
class CameraTrackDecision:
    """What was decided about one camera track, with the measures it was decided on (SI units)."""

    static: bool
    action: Literal["snapped", "smoothed", "kept"]
    reason: str
    noise_m: float  # frame-to-frame noise sigma per axis (translation)
    noise_rad: float  # (rotation)
    rms_deviation_m: float  # from the mean pose, per axis
    rms_deviation_rad: float
    max_deviation_m: float  # largest distance from the mean pose
    max_deviation_rad: float
    max_displacement_m: float  # largest distance from the first pose (the input track)
    max_rotation_rad: float  # largest rotation from the first pose
    path_m: float  # length of the input track
    path_out_m: float  # length of the processed track
    max_change_m: float  # largest change of one frame's camera position by the processing
    max_change_rad: float
    jumps: list[int] = field(default_factory=list)  # frames a jump leads into (moving)
    config: dict[str, Any] = field(default_factory=dict)

    def as_dict(self) -> dict[str, Any]:
        """The record of summary.json ``quality.measures.camera`` (lengths m, angles deg, rounded)."""
        r = lambda x, nd=6: round(float(x), nd)  # noqa: E731
        deg = lambda x: round(math.degrees(float(x)), 4)  # noqa: E731
        return {"static": bool(self.static), "action": self.action, "reason": self.reason,
                "noise_m": r(self.noise_m), "noise_deg": deg(self.noise_rad),
                "rms_deviation_m": r(self.rms_deviation_m), "rms_deviation_deg": deg(self.rms_deviation_rad),
                "max_deviation_m": r(self.max_deviation_m), "max_deviation_deg": deg(self.max_deviation_rad),
                "max_displacement_m": r(self.max_displacement_m), "max_rotation_deg": deg(self.max_rotation_rad),
                "path_m": r(self.path_m), "path_out_m": r(self.path_out_m),
                "max_change_m": r(self.max_change_m), "max_change_deg": deg(self.max_change_rad),
                "jumps": [int(j) for j in self.jumps], "thresholds": dict(self.config)}


def _noise_sigma(x: Float[np.ndarray, "T D"]) -> float:
    """Robust per-axis noise sigma of a track (RMS over the axes) from its second differences."""
    if len(x) < 3:
        return 0.0
    d2 = x[2:] - 2.0 * x[1:-1] + x[:-2]
    mad = np.median(np.abs(d2 - np.median(d2, axis=0)), axis=0)
    return float(np.sqrt(np.mean((_MAD_TO_SIGMA * mad / _SECOND_DIFF_GAIN) ** 2)))


def _step_excess(x: Float[np.ndarray, "T D"]) -> Float[np.ndarray, "T-1"]:
    """Per step k (frame k -> k+1): distance of the step from the median of the neighbouring steps (two each side)."""
    v = np.diff(x, axis=0)
    n = len(v)
    out = np.zeros(n)
    for k in range(n):
        nb = [j for j in (k - 2, k - 1, k + 1, k + 2) if 0 <= j < n]
        if nb:
            out[k] = float(np.linalg.norm(v[k] - np.median(v[nb], axis=0)))
    return out


def _local_linear(times: Float[np.ndarray, "N"], values: Float[np.ndarray, "N D"], sigma_s: float
                  ) -> Float[np.ndarray, "N D"]:
    """Gaussian-weighted local-linear fit of ``values`` over ``times``, evaluated at each time (window 3 sigma)."""
    out = values.copy()
    n = len(times)
    if n < 3 or sigma_s <= 0:
        return out
    for k in range(n):
        dt = times - times[k]
        near = np.abs(dt) <= 3.0 * sigma_s
        w = np.exp(-0.5 * (dt[near] / sigma_s) ** 2)
        d = dt[near]
        s0, s1, s2 = w.sum(), (w * d).sum(), (w * d * d).sum()
        den = s0 * s2 - s1 * s1
        if near.sum() < 3 or den <= 1e-12 * max(s0 * s2, 1e-300):
            continue
        y = values[near]
        out[k] = (s2 * (w[:, None] * y).sum(0) - s1 * ((w * d)[:, None] * y).sum(0)) / den
    return out


def _smooth_rotations(times: np.ndarray, R: Float[np.ndarray, "N 3 3"], sigma_s: float) -> Float[np.ndarray, "N 3 3"]:
    """Local-linear smoothing on SO(3): per frame k, the neighbours' rotation vectors log(R_k^T R_j) fitted
    linearly in time, the fit at k applied as R_k exp(delta)."""
    out = R.copy()
    n = len(times)
    if n < 3 or sigma_s <= 0:
        return out
    for k in range(n):
        near = np.flatnonzero(np.abs(times - times[k]) <= 3.0 * sigma_s)
        if near.size < 3:
            continue
        w = so3.matrix_to_axis_angle(np.swapaxes(R[k], -1, -2)[None] @ R[near])
        delta = _local_linear(times[near], w, sigma_s)[int(np.flatnonzero(near == k)[0])]
        out[k] = R[k] @ so3.axis_angle_to_matrix(delta)
    return out


def _mean_pose(T_scene_cam: Float[np.ndarray, "T 4 4"]) -> Float[np.ndarray, "4 4"]:
    M = np.eye(4)
    M[:3, :3] = so3.rotation_mean(T_scene_cam[:, :3, :3])
    M[:3, 3] = np.median(T_scene_cam[:, :3, 3], axis=0)
    return M


def _rotvecs_from(R0: np.ndarray, R: np.ndarray) -> np.ndarray:
    return so3.matrix_to_axis_angle(R0.T[None] @ R)


def process_camera_track(T_scene_cam: Float[np.ndarray, "T 4 4"], stamps_s: Float[np.ndarray, "T"],
                         config: CameraTrackConfig | None = None
                         ) -> tuple[Float[np.ndarray, "T 4 4"], CameraTrackDecision]:
    """(the processed T_scene_cam, the decision); see the module docstring."""
    cfg = config or CameraTrackConfig()
    T_in = np.asarray(T_scene_cam, dtype=np.float64)
    stamps = np.asarray(stamps_s, dtype=np.float64)
    n = len(T_in)
    t = T_in[:, :3, 3]
    R = T_in[:, :3, :3]
    thresholds = {"static_noise_ratio": cfg.static_noise_ratio, "noise_floor_m": cfg.noise_floor_m,
                  "noise_floor_deg": round(math.degrees(cfg.noise_floor_rad), 4),
                  "static_max_translation_m": cfg.static_max_translation_m,
                  "static_max_rotation_deg": round(math.degrees(cfg.static_max_rotation_rad), 4),
                  "smoothing_sigma_s": cfg.smoothing_sigma_s, "jump_ratio": cfg.jump_ratio,
                  "jump_min_m": cfg.jump_min_m, "jump_min_deg": round(math.degrees(cfg.jump_min_rad), 4)}
    path = float(np.linalg.norm(np.diff(t, axis=0), axis=1).sum()) if n > 1 else 0.0
    reach = float(np.linalg.norm(t - t[0], axis=1).max()) if n else 0.0
    turn = float(np.linalg.norm(_rotvecs_from(R[0], R), axis=1).max()) if n else 0.0
    mean = _mean_pose(T_in) if n else np.eye(4)
    dev_t = t - mean[:3, 3]
    dev_r = _rotvecs_from(mean[:3, :3], R) if n else np.zeros((0, 3))
    sig_t, sig_r = _noise_sigma(t), _noise_sigma(dev_r)
    rms_t = float(np.sqrt(np.mean(dev_t ** 2))) if n else 0.0  # per axis
    rms_r = float(np.sqrt(np.mean(dev_r ** 2))) if n else 0.0
    max_t = float(np.linalg.norm(dev_t, axis=1).max()) if n else 0.0
    max_r = float(np.linalg.norm(dev_r, axis=1).max()) if n else 0.0
    explained = (rms_t <= cfg.static_noise_ratio * sig_t + cfg.noise_floor_m
                 and rms_r <= cfg.static_noise_ratio * sig_r + cfg.noise_floor_rad)
    bounded = max_t <= cfg.static_max_translation_m and max_r <= cfg.static_max_rotation_rad
    static = bool(explained and bounded)
    if static:
        why = (f"static: the track stays within {max_t * 1000:.1f} mm / {math.degrees(max_r):.2f} deg of its mean "
               f"pose, RMS {rms_t * 1000:.2f} mm / {math.degrees(rms_r):.3f} deg against its frame-to-frame noise "
               f"{sig_t * 1000:.2f} mm / {math.degrees(sig_r):.3f} deg")
    elif not bounded:
        why = (f"moving: the track leaves its mean pose by {max_t * 1000:.1f} mm / {math.degrees(max_r):.2f} deg "
               f"(static: at most {cfg.static_max_translation_m * 1000:.0f} mm / "
               f"{math.degrees(cfg.static_max_rotation_rad):.1f} deg)")
    else:
        why = (f"moving: RMS deviation from the mean pose {rms_t * 1000:.2f} mm / {math.degrees(rms_r):.3f} deg is "
               f"more than {cfg.static_noise_ratio:g}x its frame-to-frame noise ({sig_t * 1000:.2f} mm / "
               f"{math.degrees(sig_r):.3f} deg)")
    T_out = T_in.copy()
    jumps: list[int] = []
    if not cfg.enabled or n < cfg.min_frames:
        action = "kept"
        why += ("; kept as it came (camera_track.enabled is false)" if not cfg.enabled
                else f"; kept as it came (fewer than {cfg.min_frames} frames)")
    elif static:
        action = "snapped"
        T_out[:] = mean
    else:
        action = "smoothed" if cfg.smoothing_sigma_s > 0 else "kept"
        rv = np.zeros((n, 3))  # rotation as a continuous path of rotation vectors (frame to frame) for the jump test
        for k in range(1, n):
            rv[k] = rv[k - 1] + so3.matrix_to_axis_angle(R[k - 1].T @ R[k])
        ex_t, ex_r = _step_excess(t), _step_excess(rv)
        jump = ((ex_t > cfg.jump_ratio * np.median(ex_t)) & (ex_t > cfg.jump_min_m)) | \
               ((ex_r > cfg.jump_ratio * np.median(ex_r)) & (ex_r > cfg.jump_min_rad))
        jumps = [int(k) + 1 for k in np.flatnonzero(jump)]
        bounds = [0, *jumps, n]
        for a, b in zip(bounds[:-1], bounds[1:]):
            T_out[a:b, :3, 3] = _local_linear(stamps[a:b], t[a:b], cfg.smoothing_sigma_s)
            T_out[a:b, :3, :3] = _smooth_rotations(stamps[a:b], R[a:b], cfg.smoothing_sigma_s)
        if jumps:
            why += f"; not smoothed across the jump(s) into frame(s) {jumps}"
    change_t = float(np.linalg.norm(T_out[:, :3, 3] - t, axis=1).max()) if n else 0.0
    change_r = float(np.max(so3.geodesic_angle(T_out[:, :3, :3], R))) if n else 0.0
    t_out = T_out[:, :3, 3]
    path_out = float(np.linalg.norm(np.diff(t_out, axis=0), axis=1).sum()) if n > 1 else 0.0
    return T_out, CameraTrackDecision(static, action, why, sig_t, sig_r, rms_t, rms_r, max_t, max_r, reach, turn,
                                      path, path_out, change_t, change_r, jumps, thresholds)


__all__ = ["CameraTrackConfig", "CameraTrackDecision", "process_camera_track"]
