"""Depth of an imported recording in metres: units from the file kind (16-bit integer = millimetres, float =
metres, or an explicit scale), a plausibility check that names a unit mistake, registration of a separate depth
camera into the colour image (z-buffered reprojection), and undistortion of colour and registered depth."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from jaxtyping import Float

from reisom_core.errors import InputError
from reisom_core.io.importers.calibration import Calibration
from reisom_core.types import CameraIntrinsics

# Plausible median depth of a hand-object scene (m); outside it the unit is wrong (named in the error).
PLAUSIBLE_MEDIAN_M = (0.05, 20.0)
MM = 1e-3


def to_metres(raw: np.ndarray, what: str, scale: float | None = None) -> Float[np.ndarray, "H W"]:
    """Depth in metres (float32, 0 = invalid) of a raw depth array: ``scale`` x raw when given, else integer
    images are millimetres and float images metres. InputError for multi-channel or implausible depth."""
    raw = np.asarray(raw)
    if raw.ndim == 3 and raw.shape[2] == 1:
        raw = raw[..., 0]
    if raw.ndim != 2:
        raise InputError(f"{what}: depth must be a single-channel image, got shape {raw.shape}")
    if scale is None:
        if np.issubdtype(raw.dtype, np.integer):
            if raw.dtype.itemsize < 2:
                raise InputError(f"{what}: 8-bit depth cannot hold metric depth (expected 16-bit PNG in mm or "
                                 "float metres); is this a colour or visualisation image?")
            scale = MM
        elif np.issubdtype(raw.dtype, np.floating):
            scale = 1.0
        else:
            raise InputError(f"{what}: depth of dtype {raw.dtype} is not supported")
    depth = raw.astype(np.float32) * np.float32(scale)
    depth[~np.isfinite(depth) | (depth < 0)] = 0.0
    return depth


def check_units(depth_m: np.ndarray, what: str, raw_dtype: np.dtype, scale_given: bool) -> None:
    """InputError when the median valid depth is outside PLAUSIBLE_MEDIAN_M, naming the likely unit mistake."""
    valid = depth_m[depth_m > 0]
    if valid.size < 0.01 * depth_m.size:
        return  # (nearly) empty depth: nothing to judge; the stages report missing depth themselves
    med = float(np.median(valid))
    lo, hi = PLAUSIBLE_MEDIAN_M
    if lo <= med <= hi:
        return
    how = "--depth-scale (metres per stored unit)" if not scale_given else "a different --depth-scale"
    if med > hi:
        guess = ("millimetres stored as float (use --depth-scale 0.001)" if np.issubdtype(raw_dtype, np.floating)
                 else f"a finer unit than mm (e.g. 0.1 mm or RealSense L515's 0.25 mm: use {how})")
    else:
        guess = ("metres or centimetres stored as integers (use --depth-scale 1 or 0.01)"
                 if np.issubdtype(raw_dtype, np.integer) else f"another unit (use {how})")
    raise InputError(f"{what}: median depth {med:.4g} m is implausible for a hand-object scene "
                     f"({lo}-{hi} m): the values look like {guess}")


@dataclass
class DepthRegistration:
    """Maps depth images of a separate depth camera into the colour image: ``T_color_depth`` maps depth-camera
    points to colour-camera points (metres)."""

    depth: Calibration
    color: CameraIntrinsics
    T_color_depth: Float[np.ndarray, "4 4"]

    def __post_init__(self) -> None:
        import cv2

        K = self.depth.intrinsics
        u, v = np.meshgrid(np.arange(K.width, dtype=np.float64), np.arange(K.height, dtype=np.float64))

        def rays(du: float) -> np.ndarray:
            pix = np.stack([u.ravel() + du, v.ravel() + du], -1).reshape(-1, 1, 2)
            if self.depth.distorted:
                xy = cv2.undistortPoints(pix, K.K, self.depth.distortion).reshape(-1, 2)
            else:
                xy = np.stack([(pix[:, 0, 0] - K.cx) / K.fx, (pix[:, 0, 1] - K.cy) / K.fy], -1)
            return np.concatenate([xy, np.ones((len(xy), 1))], 1)  # (N, 3) at z = 1

        # each depth pixel covers the colour pixels between its two projected corners (as librealsense's align)
        self._corners = (rays(-0.5), rays(0.5))

    def _project(self, rays: np.ndarray, z: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        q = (rays * z[:, None]) @ self.T_color_depth[:3, :3].T + self.T_color_depth[:3, 3]
        C = self.color
        zc = np.maximum(q[:, 2], 1e-9)
        return C.fx * q[:, 0] / zc + C.cx, C.fy * q[:, 1] / zc + C.cy, q[:, 2]

    def __call__(self, depth_m: np.ndarray, what: str) -> Float[np.ndarray, "H W"]:
        K = self.depth.intrinsics
        if depth_m.shape != (K.height, K.width):
            raise InputError(f"{what}: depth image is {depth_m.shape[1]}x{depth_m.shape[0]} but the depth camera's "
                             f"calibration is {K.width}x{K.height}")
        z = depth_m.reshape(-1).astype(np.float64)
        ok = z > 0
        ua, va, za = self._project(self._corners[0][ok], z[ok])
        ub, vb, zb = self._project(self._corners[1][ok], z[ok])
        front = (za > 1e-6) & (zb > 1e-6)
        u0 = np.round(np.minimum(ua, ub)[front]).astype(np.int64)
        u1 = np.round(np.maximum(ua, ub)[front]).astype(np.int64)
        v0 = np.round(np.minimum(va, vb)[front]).astype(np.int64)
        v1 = np.round(np.maximum(va, vb)[front]).astype(np.int64)
        zc = (0.5 * (za + zb))[front]
        C = self.color
        span = int(min(4, max(1, (u1 - u0).max(initial=0) + 1, (v1 - v0).max(initial=0) + 1)))
        flat, depth = [], []
        for dv in range(span):
            for du in range(span):
                uu, vv = u0 + du, v0 + dv
                m = (uu <= np.maximum(u1, u0)) & (vv <= np.maximum(v1, v0)) & (uu >= 0) & (uu < C.width) & \
                    (vv >= 0) & (vv < C.height)
                flat.append(vv[m] * C.width + uu[m])
                depth.append(zc[m])
        flat_all, z_all = np.concatenate(flat), np.concatenate(depth)
        order = np.lexsort((z_all, flat_all))  # by pixel, nearest first: the z-buffer keeps the nearest surface
        f_sorted = flat_all[order]
        first = np.r_[True, f_sorted[1:] != f_sorted[:-1]] if f_sorted.size else np.zeros(0, bool)
        out = np.zeros(C.height * C.width, np.float32)
        out[f_sorted[first]] = z_all[order][first]
        out = out.reshape(C.height, C.width)
        return out


class Undistorter:
    """Undistorts colour (bilinear) and registered depth (nearest) images of a distorted calibration, keeping its
    camera matrix: the output is the pinhole camera with the same K and zero distortion."""

    def __init__(self, calibration: Calibration) -> None:
        import cv2

        K = calibration.intrinsics
        self.maps = cv2.initUndistortRectifyMap(K.K, calibration.distortion, None, K.K, (K.width, K.height),
                                                cv2.CV_32FC1)

    def rgb(self, image: np.ndarray) -> np.ndarray:
        import cv2

        return cv2.remap(image, *self.maps, interpolation=cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT)

    def depth(self, depth_m: np.ndarray) -> np.ndarray:
        import cv2

        return cv2.remap(depth_m, *self.maps, interpolation=cv2.INTER_NEAREST, borderMode=cv2.BORDER_CONSTANT)
