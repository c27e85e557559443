"""HO-3D (v2/v3) sequences as an import source: one sequence folder of the release layout
``<split>/<SEQ>/rgb/NNNN.jpg`` (v3; .png in v2), ``depth/NNNN.png``, ``meta/NNNN.pkl``.

The format, as the public HO-3D toolkit (github.com/shreyashampali/ho3d: vis_HO3D.py, utils/vis_utils.py) reads it:
- depth PNG: an 8-bit colour image holding depth in two channels, ``depth_m = (R + 256 G) * DEPTH_SCALE_M``
  (the toolkit reads BGR with OpenCV and takes channel 2 + 256 x channel 1);
- meta pkl: a dict with ``camMat`` (3x3 intrinsics), ``handJoints3D`` ((21, 3) in MANO order in the training split,
  only the (3,) root in the evaluation split, None in unannotated frames), ``handPose`` (48), ``handTrans`` (3),
  ``handBeta`` (10), ``objRot`` (Rodrigues, 3), ``objTrans`` (3), ``objName`` (a YCB name), ``objLabel``,
  ``objCorners3D`` / ``objCorners3DRest`` (8 x 3 box corners, posed / in the object frame);
- 3D values are in an OpenGL camera frame (the hand lies along -z): ``GL_TO_CV`` = diag(1, -1, -1) maps them to
  reisom's OpenCV camera frame.
- HO-3D's joint order is the MANO order with the fingertips appended (thumb, index, middle, ring, pinky tips at
  16..20, as the toolkit's ``jointsMapManoToSimple`` shows), which is reisom's MANO21 order: no reordering.

The metas are pickles from the internet: they are read with the MANO loader's restricted unpickler (pickle builds
only inert stand-ins; arrays are rebuilt from validated primitives), never with ``pickle.load``. HO-3D is right
hands only; stamps come from ``--fps`` (the release states no frame rate; 30 fps assumed with a warning). The
prompt, unless given, is the box of the annotated object's projected 3D corners in the first annotated frame."""

from __future__ import annotations

import re
from pathlib import Path
from typing import Any, Iterator

import numpy as np

from reisom_core.errors import InputError
from reisom_core.io.importers.calibration import Calibration
from reisom_core.io.importers.prompt import PromptSpec
from reisom_core.io.importers.source import ImportOptions, Source, SourceFrame
from reisom_core.types import CameraIntrinsics

DEPTH_SCALE_M = 0.00012498664727900177  # metres per unit of R + 256 G (the toolkit's depth_scale)
GL_TO_CV = np.diag([1.0, -1.0, -1.0])
META_MAX_BYTES = 8 << 20  # a meta pkl is a few kB
PROMPT_MARGIN_PX = 4
RGB_SUFFIXES = (".jpg", ".png")
_STEM = re.compile(r"^\d+$")


def is_ho3d(path: Path) -> bool:
    """An HO-3D sequence folder: rgb/ with numbered frames and meta/ with .pkl files."""
    return path.is_dir() and (path / "rgb").is_dir() and (path / "meta").is_dir() and \
        any((path / "meta").glob("*.pkl"))


def read_meta(path: Path) -> dict[str, Any]:
    """One meta pkl as plain values: numpy arrays (validated), str, int/float or None; InputError naming the file."""
    from reisom_core.hand.mano_loader import ARRAY_STANDINS, read_restricted_pickle, rebuild_array

    raw = read_restricted_pickle(path, META_MAX_BYTES, what="HO-3D meta")
    out: dict[str, Any] = {}
    for key, value in raw.items():
        key = str(key)
        if isinstance(value, ARRAY_STANDINS):
            out[key] = rebuild_array(path, key, value)
        elif value is None or isinstance(value, (str, bytes, int, float, bool)):
            out[key] = value.decode("latin-1") if isinstance(value, bytes) else value
        # other values (lists of stand-ins, nested dicts) are not used by the importer: dropped, never built
    return out


def meta_array(meta: dict[str, Any], key: str, shape: tuple[int, ...], path: Path) -> np.ndarray | None:
    value = meta.get(key)
    if value is None:
        return None
    arr = np.asarray(value, np.float64)
    if arr.size != int(np.prod(shape)):
        raise InputError(f"HO-3D: {path}: {key} has shape {arr.shape}, expected {shape}")
    arr = arr.reshape(shape)
    if not np.all(np.isfinite(arr)):
        raise InputError(f"HO-3D: {path}: {key} has non-finite values")
    return arr


class Ho3dSource(Source):
    def __init__(self, path: Path, options: ImportOptions) -> None:
        rgb = sorted((p for p in (path / "rgb").iterdir() if p.suffix.lower() in RGB_SUFFIXES and _STEM.match(p.stem)),
                     key=lambda p: int(p.stem))
        if not rgb:
            raise InputError(f"HO-3D: {path / 'rgb'} has no numbered .jpg/.png frames")
        metas = [path / "meta" / f"{p.stem}.pkl" for p in rgb]
        missing = [m for m in metas if not m.is_file()]
        if missing:
            raise InputError(f"HO-3D: {missing[0]} is missing ({len(missing)} of {len(rgb)} frames lack a meta pkl)")
        depth = [path / "depth" / f"{p.stem}.png" for p in rgb]
        has_depth = (path / "depth").is_dir()
        if has_depth and not all(d.is_file() for d in depth):
            gone = next(d for d in depth if not d.is_file())
            raise InputError(f"HO-3D: {gone} is missing; import RGB only with --no-depth")
        first = _read_rgb(rgb[0], 0)
        super().__init__(kind="ho3d", path=path, num_frames=len(rgb), width=first.shape[1], height=first.shape[0],
                         has_depth=has_depth, depth_scale=DEPTH_SCALE_M, side="right",
                         notes=[f"HO-3D sequence {path.name} ({path.parent.name} split)"])
        self.rgb_files, self.depth_files, self.meta_files = rgb, depth, metas
        meta0 = read_meta(metas[0])
        self.object_name = str(meta0.get("objName") or "")
        if not options.intrinsics:
            K = meta_array(meta0, "camMat", (3, 3), metas[0])
            if K is None:
                raise InputError(f"HO-3D: {metas[0]} has no camMat; give --intrinsics fx,fy,cx,cy")
            self.color = Calibration(CameraIntrinsics(float(K[0, 0]), float(K[1, 1]), float(K[0, 2]), float(K[1, 2]),
                                                      self.width, self.height), origin=f"source ({metas[0]} camMat)")
        if has_depth:
            self.depth_size = (self.width, self.height)
        self.details = {"object": self.object_name, "sequence": path.name, "split": path.parent.name}
        if options.prompt is None:
            self.prompt = self._corner_prompt(meta0, metas[0])

    def _corner_prompt(self, meta: dict[str, Any], where: Path) -> PromptSpec | None:
        corners = meta_array(meta, "objCorners3D", (8, 3), where)
        K = meta_array(meta, "camMat", (3, 3), where)
        if corners is None or K is None:
            return None
        p = corners @ GL_TO_CV.T
        if np.any(p[:, 2] <= 0):
            return None
        uv = (p @ K.T)[:, :2] / p[:, 2:3]
        box = np.array([max(0.0, uv[:, 0].min() - PROMPT_MARGIN_PX), max(0.0, uv[:, 1].min() - PROMPT_MARGIN_PX),
                        min(self.width, uv[:, 0].max() + PROMPT_MARGIN_PX),
                        min(self.height, uv[:, 1].max() + PROMPT_MARGIN_PX)])
        if box[2] - box[0] < 2 or box[3] - box[1] < 2:
            return None
        return PromptSpec(frame=0, box=box, origin=f"HO-3D objCorners3D of {self.object_name}, frame 0")

    def frames(self) -> Iterator[SourceFrame]:
        for i, c in enumerate(self.rgb_files):
            d = self.depth_files[i] if self.has_depth else None
            yield SourceFrame(i, _read_rgb(c, i), None if d is None else decode_depth(d, i), None, str(d or c))

    def annotation(self, t: int) -> dict[str, np.ndarray | None]:
        """Frame ``t``'s GT in reisom's OpenCV camera frame: ``joints_cam`` (21, 3) MANO21 (None when the frame has
        no full hand annotation: evaluation-split root-only or None), ``T_cam_obj`` (4, 4) or None."""
        import cv2

        path = self.meta_files[t]
        meta = read_meta(path)
        out: dict[str, np.ndarray | None] = {"joints_cam": None, "T_cam_obj": None}
        joints = meta.get("handJoints3D")
        if joints is not None and np.asarray(joints).size == 63:
            out["joints_cam"] = meta_array(meta, "handJoints3D", (21, 3), path) @ GL_TO_CV.T
        rot, trans = meta_array(meta, "objRot", (3,), path), meta_array(meta, "objTrans", (3,), path)
        if rot is not None and trans is not None:
            T = np.eye(4)
            T[:3, :3] = GL_TO_CV @ cv2.Rodrigues(rot.reshape(3, 1))[0]
            T[:3, 3] = GL_TO_CV @ trans
            out["T_cam_obj"] = T
        return out


def decode_depth(path: Path, i: int) -> np.ndarray:
    """The raw depth units (uint16, x DEPTH_SCALE_M = metres) of an HO-3D two-channel depth PNG."""
    import cv2

    image = cv2.imread(str(path), cv2.IMREAD_COLOR)  # BGR, as the toolkit reads it
    if image is None:
        raise InputError(f"HO-3D: depth {path} (frame {i}) cannot be read")
    return image[..., 2].astype(np.uint16) + image[..., 1].astype(np.uint16) * np.uint16(256)


def _read_rgb(path: Path, i: int) -> np.ndarray:
    import cv2

    image = cv2.imread(str(path), cv2.IMREAD_COLOR)
    if image is None:
        raise InputError(f"HO-3D: {path} (frame {i}) cannot be read as an image")
    return cv2.cvtColor(image, cv2.COLOR_BGR2RGB)


def open_ho3d(path: Path, options: ImportOptions) -> Ho3dSource:
    return Ho3dSource(path, options)
