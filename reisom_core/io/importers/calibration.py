"""Camera calibration of an imported recording: intrinsics from ``fx,fy,cx,cy`` or a file (OpenCV YAML, ROS
camera_info YAML/JSON, with distortion), the source's own, or an estimate (with a loud warning); depth->colour
extrinsics from ``x,y,z,qx,qy,qz,qw``, a 4x4/3x4 matrix file, or the source.

Everything here is pinhole in pixels; distortion coefficients are OpenCV's (k1, k2, p1, p2[, k3, ...]), which is
also ROS's ``plumb_bob`` / ``rational_polynomial`` order.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from jaxtyping import Float

from reisom_core.errors import InputError
from reisom_core.types import CameraIntrinsics

# The estimate when nothing gives intrinsics: a 60 degree horizontal field of view (common webcams/phones are
# 55-70 deg), principal point at the image centre. Always reported as an estimate.
ESTIMATE_HFOV_DEG = 60.0


@dataclass
class Calibration:
    """Intrinsics of one camera with its distortion and where they came from ("source", "flag", "file",
    "estimated"). ``distortion`` empty or all zero = already rectified."""

    intrinsics: CameraIntrinsics
    distortion: Float[np.ndarray, "N"] = field(default_factory=lambda: np.zeros(0))
    origin: str = "source"

    @property
    def distorted(self) -> bool:
        return bool(self.distortion.size and np.any(np.abs(self.distortion) > 1e-9))

    def at_size(self, width: int, height: int, what: str) -> "Calibration":
        """The same calibration checked against an image of ``width`` x ``height``: a flag/file calibration made
        for another resolution of the same aspect is scaled (said in ``origin``); another aspect is an error."""
        K = self.intrinsics
        if (K.width, K.height) == (width, height):
            return self
        if abs(K.width / K.height - width / height) > 1e-3:
            raise InputError(f"{what}: the intrinsics are for {K.width}x{K.height} but the images are "
                             f"{width}x{height} (another aspect ratio: wrong calibration for this stream)")
        return Calibration(K.scaled(width, height), self.distortion,
                           f"{self.origin} (scaled from {K.width}x{K.height})")


def estimate_intrinsics(width: int, height: int) -> Calibration:
    """A pinhole guess: ESTIMATE_HFOV_DEG horizontal field of view, principal point at the centre."""
    f = 0.5 * width / math.tan(math.radians(ESTIMATE_HFOV_DEG) / 2)
    return Calibration(CameraIntrinsics(f, f, (width - 1) / 2, (height - 1) / 2, width, height), origin="estimated")


def estimate_warning(width: int, height: int, calibration: Calibration) -> str:
    K = calibration.intrinsics
    return (f"NO CAMERA INTRINSICS: estimated fx=fy={K.fx:.1f} px, cx={K.cx:.1f}, cy={K.cy:.1f} for {width}x{height} "
            f"(a {ESTIMATE_HFOV_DEG:.0f} deg horizontal field of view guess). Metric results depend on them: give the "
            "real ones with --intrinsics fx,fy,cx,cy or --intrinsics FILE (OpenCV or ROS camera_info YAML/JSON)")


def _floats(text: str, n: int | tuple[int, ...], what: str) -> list[float]:
    try:
        values = [float(v) for v in text.replace(";", ",").split(",") if v.strip()]
    except ValueError as exc:
        raise InputError(f"{what}: {text!r} is not a comma-separated list of numbers") from exc
    counts = (n,) if isinstance(n, int) else n
    if len(values) not in counts:
        raise InputError(f"{what}: expected {' or '.join(map(str, counts))} numbers, got {len(values)} in {text!r}")
    if not all(math.isfinite(v) for v in values):
        raise InputError(f"{what}: {text!r} has a non-finite value")
    return values


def parse_intrinsics(spec: str, width: int | None = None, height: int | None = None) -> Calibration:
    """``fx,fy,cx,cy`` (pixels; the image size comes from the images) or a calibration file path."""
    path = Path(spec)
    if path.suffix.lower() in (".yaml", ".yml", ".json", ".txt") or path.is_file():
        return load_calibration_file(path)
    fx, fy, cx, cy = _floats(spec, 4, "--intrinsics")
    if fx <= 0 or fy <= 0:
        raise InputError(f"--intrinsics {spec!r}: focal lengths must be positive pixels")
    if width is None or height is None:
        raise InputError("--intrinsics fx,fy,cx,cy needs the image size (from the images)")
    return Calibration(CameraIntrinsics(fx, fy, cx, cy, int(width), int(height)), origin="flag")


def _opencv_matrix(node: Any, what: str) -> np.ndarray:
    """An OpenCV FileStorage matrix node ({rows, cols, data}) or a plain list."""
    if isinstance(node, dict) and "data" in node:
        data = np.asarray(node["data"], np.float64)
        rows, cols = int(node.get("rows", 1)), int(node.get("cols", data.size))
        if data.size != rows * cols:
            raise InputError(f"{what}: {data.size} values for a {rows}x{cols} matrix")
        return data.reshape(rows, cols)
    return np.asarray(node, np.float64)


def _read_structured(path: Path) -> dict:
    if not path.is_file():
        raise InputError(f"calibration file not found: {path}")
    text = path.read_text(errors="replace")
    if path.suffix.lower() == ".json":
        try:
            data = json.loads(text)
        except json.JSONDecodeError as exc:
            raise InputError(f"calibration file {path}: not valid JSON ({exc})") from exc
    else:
        import yaml

        # OpenCV FileStorage YAML starts with a %YAML:1.0 directive and tags matrices !!opencv-matrix
        body = "\n".join(line for line in text.splitlines() if not line.startswith("%YAML"))
        body = body.replace("!!opencv-matrix", "")
        try:
            data = yaml.safe_load(body)
        except yaml.YAMLError as exc:
            raise InputError(f"calibration file {path}: not valid YAML ({exc})") from exc
    if not isinstance(data, dict):
        raise InputError(f"calibration file {path}: expected a mapping at the top level")
    return data


def load_calibration_file(path: str | Path) -> Calibration:
    """Intrinsics + distortion from an OpenCV YAML (camera_matrix/K + distortion_coefficients/D +
    image_width/height) or a ROS camera_info YAML/JSON (k/K or camera_matrix.data, d/D, width/height or
    image_width/image_height)."""
    p = Path(path)
    data = _read_structured(p)
    low = {str(k).lower(): v for k, v in data.items()}
    K = None
    for key in ("camera_matrix", "k", "intrinsic_matrix", "cameramatrix"):
        if key in low:
            K = _opencv_matrix(low[key], f"{p}: {key}").reshape(-1)
            break
    if K is None and all(k in low for k in ("fx", "fy")):
        cx, cy = low.get("cx", low.get("ppx")), low.get("cy", low.get("ppy"))
        K = np.array([low["fx"], 0, cx, 0, low["fy"], cy, 0, 0, 1], np.float64)
    if K is None or K.size != 9:
        raise InputError(f"calibration file {p}: no 3x3 camera matrix (camera_matrix, K or k, or fx/fy/cx/cy)")
    K = K.reshape(3, 3)
    D = np.zeros(0)
    for key in ("distortion_coefficients", "d", "dist_coeffs", "distortion"):
        if key in low and low[key] is not None:
            D = _opencv_matrix(low[key], f"{p}: {key}").reshape(-1)
            break
    model = str(low.get("distortion_model", "plumb_bob")).lower()
    if D.size and np.any(D != 0) and model not in ("plumb_bob", "rational_polynomial", "radtan", "brown_conrady",
                                                     "inverse_brown_conrady"):
        raise InputError(f"calibration file {p}: distortion model {model!r} is not supported (plumb_bob / "
                         "rational_polynomial); rectify the images first")
    width = low.get("image_width", low.get("width"))
    height = low.get("image_height", low.get("height"))
    if width is None or height is None:
        raise InputError(f"calibration file {p}: no image size (image_width/image_height or width/height)")
    if K[0, 0] <= 0 or K[1, 1] <= 0 or not np.all(np.isfinite(K)):
        raise InputError(f"calibration file {p}: camera matrix {K.reshape(-1).tolist()} is not a calibration")
    return Calibration(CameraIntrinsics.from_K(K, int(width), int(height)), D.astype(np.float64), origin=f"file {p}")


def calibration_from_camera_info(msg: Any, origin: str = "source") -> Calibration:
    """Calibration of a sensor_msgs/CameraInfo (ROS 1 ``K``/``D`` or ROS 2 ``k``/``d`` fields)."""
    K = np.asarray(getattr(msg, "k", getattr(msg, "K", None)), np.float64).reshape(-1)
    D = np.asarray(getattr(msg, "d", getattr(msg, "D", [])), np.float64).reshape(-1)
    if K.size != 9 or K[0] <= 0 or K[4] <= 0:
        raise InputError(f"camera_info ({origin}) is not calibrated: K = {K.tolist()}")
    return Calibration(CameraIntrinsics.from_K(K.reshape(3, 3), int(msg.width), int(msg.height)), D, origin)


def parse_extrinsics(spec: str) -> Float[np.ndarray, "4 4"]:
    """T_color_depth (maps depth-camera points to colour-camera points) from ``x,y,z,qx,qy,qz,qw`` (metres,
    quaternion xyzw), 12/16 row-major numbers, or a file holding a 3x4/4x4 matrix (YAML/JSON key
    T_color_depth / extrinsics / matrix, or plain text)."""
    from scipy.spatial.transform import Rotation

    path = Path(spec)
    if path.is_file():
        if path.suffix.lower() in (".yaml", ".yml", ".json"):
            data = _read_structured(path)
            low = {str(k).lower(): v for k, v in data.items()}
            node = next((low[k] for k in ("t_color_depth", "extrinsics", "matrix", "transform") if k in low), None)
            if node is None:
                raise InputError(f"extrinsics file {path}: no T_color_depth / extrinsics / matrix key")
            values = _opencv_matrix(node, str(path)).reshape(-1).tolist()
        else:
            values = [float(v) for v in path.read_text().replace(",", " ").split()]
    else:
        values = _floats(spec, (7, 12, 16), "--extrinsics")
    T = np.eye(4)
    if len(values) == 7:
        T[:3, :3] = Rotation.from_quat(values[3:]).as_matrix()
        T[:3, 3] = values[:3]
    elif len(values) in (12, 16):
        T[:3] = np.asarray(values[:12]).reshape(3, 4)
    else:
        raise InputError(f"extrinsics {spec!r}: expected 7, 12 or 16 numbers, got {len(values)}")
    R = T[:3, :3]
    if not np.allclose(R @ R.T, np.eye(3), atol=1e-4) or np.linalg.det(R) < 0:
        raise InputError(f"extrinsics {spec!r}: the rotation part is not a rotation matrix")
    if np.linalg.norm(T[:3, 3]) > 1.0:
        raise InputError(f"extrinsics {spec!r}: translation {np.linalg.norm(T[:3, 3]):.2f} > 1 m between the depth "
                         "and colour cameras: give it in metres")
    return T
