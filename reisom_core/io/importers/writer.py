"""Write an opened import Source into a reisom input bag: calibration resolved (flag > file > source > estimate,
the estimate warned about loudly), images undistorted when needed, depth converted to metres, unit-checked and
registered to colour, the prompt / mesh / hand side stored, progress shown, and a ``reisom.import`` metadata
record saying how every piece was obtained (``reisom reconstruct`` copies it into summary.json)."""

from __future__ import annotations

import json
import logging
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from reisom_core import topics as T
from reisom_core.errors import InputError
from reisom_core.io import convert
from reisom_core.io.bag_writer import BagWriter
from reisom_core.io.importers.calibration import (Calibration, estimate_intrinsics, estimate_warning,
                                                  parse_extrinsics, parse_intrinsics)
from reisom_core.io.importers.depth import DepthRegistration, Undistorter, check_units, to_metres
from reisom_core.io.importers.source import ImportOptions, Source, SourceFrame
from reisom_core.io.sequence_bag import write_raw_frame
from reisom_core.types import CameraIntrinsics

log = logging.getLogger("reisom.import")
SIDES = ("auto", "left", "right")
UNIT_CHECK_EVERY = 30  # frames between depth unit checks (the first frame with depth is always checked)


@dataclass
class ImportReport:
    """What an import wrote and how (also stored as the bag's ``reisom.import`` metadata)."""

    bag: Path
    kind: str
    source: str
    frames: int
    width: int
    height: int
    intrinsics: CameraIntrinsics
    intrinsics_origin: str
    depth: str  # "none", "aligned" (source-registered), "registered" (reprojected here)
    side: str
    prompt: dict | None
    mesh: str
    fps: float | None
    stamps_origin: str
    warnings: list[str] = field(default_factory=list)
    notes: list[str] = field(default_factory=list)
    details: dict[str, Any] = field(default_factory=dict)
    extras: dict[str, str] = field(default_factory=dict)
    size_bytes: int = 0
    estimated_bytes: int = 0
    seconds: float = 0.0

    def metadata(self) -> dict[str, str]:
        K = self.intrinsics
        return {"source": self.source, "kind": self.kind, "frames": str(self.frames),
                "size": f"{self.width}x{self.height}",
                "intrinsics": json.dumps([K.fx, K.fy, K.cx, K.cy]), "intrinsics_origin": self.intrinsics_origin,
                "depth": self.depth, "side": self.side, "prompt": json.dumps(self.prompt),
                "mesh": self.mesh, "fps": "" if self.fps is None else f"{self.fps:.6g}",
                "stamps_origin": self.stamps_origin, "warnings": json.dumps(self.warnings),
                "notes": json.dumps(self.notes), "details": json.dumps(self.details, default=str)}

    def summary(self) -> dict[str, Any]:
        """The block ``reisom reconstruct`` puts into summary.json under ``input``."""
        K = self.intrinsics
        return {"source": self.source, "kind": self.kind, "frames": self.frames,
                "intrinsics": {"fx": K.fx, "fy": K.fy, "cx": K.cx, "cy": K.cy, "width": K.width,
                               "height": K.height, "origin": self.intrinsics_origin},
                "depth": self.depth, "side": self.side, "prompt": self.prompt, "mesh": self.mesh,
                "stamps_origin": self.stamps_origin, "warnings": self.warnings, "notes": self.notes,
                "extras": self.extras}


def read_import_metadata(bag: str | Path) -> dict[str, Any] | None:
    """The decoded ``reisom.import`` record of a bag (None when it was not written by ``reisom import``)."""
    from reisom_core.io.bag_reader import BagReader

    with BagReader(bag, verify=False) as reader:
        raw = reader.metadata(T.IMPORT_METADATA)
    if raw is None:
        return None
    out: dict[str, Any] = dict(raw)
    for key in ("intrinsics", "prompt", "warnings", "notes", "details"):
        if key in out:
            try:
                out[key] = json.loads(out[key])
            except json.JSONDecodeError:
                pass
    return out


def _color_calibration(source: Source, options: ImportOptions, warnings: list[str]) -> Calibration:
    W, H = source.width, source.height
    if options.intrinsics:
        cal = parse_intrinsics(options.intrinsics, W, H)
    elif source.color is not None:
        cal = source.color
    else:
        cal = estimate_intrinsics(W, H)
        warnings.append(estimate_warning(W, H, cal))
        log.warning("%s", "!" * 100)
        log.warning("%s", warnings[-1])
        log.warning("%s", "!" * 100)
    return cal.at_size(W, H, f"{source.kind} {source.path}")


def _registration(source: Source, options: ImportOptions, color: CameraIntrinsics,
                  notes: list[str]) -> DepthRegistration | None:
    """The depth->colour reprojection when depth is not already in the colour image (None when it is)."""
    explicit = bool(options.extrinsics or options.depth_intrinsics)
    if source.depth_aligned and not explicit:
        if source.depth_size is not None and source.depth_size != (color.width, color.height):
            dw, dh = source.depth_size
            raise InputError(f"{source.kind} {source.path}: depth images are {dw}x{dh} but colour is "
                             f"{color.width}x{color.height}: the depth is not registered to colour. Give an "
                             "aligned depth stream, or --depth-intrinsics and --extrinsics to register it")
        return None
    depth_cal = None
    if options.depth_intrinsics:
        w, h = source.depth_size or (color.width, color.height)
        depth_cal = parse_intrinsics(options.depth_intrinsics, w, h)
    elif source.depth is not None:
        depth_cal = source.depth
    T_cd = parse_extrinsics(options.extrinsics) if options.extrinsics else source.T_color_depth
    missing = [n for n, v in (("depth intrinsics (--depth-intrinsics)", depth_cal),
                              ("depth->colour extrinsics (--extrinsics)", T_cd)) if v is None]
    if missing:
        raise InputError(f"{source.kind} {source.path}: depth comes from a separate camera; to register it to "
                         f"colour reisom needs the {' and the '.join(missing)}")
    if source.depth_size is not None:
        depth_cal = depth_cal.at_size(*source.depth_size, f"depth of {source.path}")
    notes.append(f"depth registered to colour by reprojection (T_color_depth translation "
                 f"{np.round(T_cd[:3, 3], 4).tolist()} m)")
    return DepthRegistration(depth_cal, color, np.asarray(T_cd, np.float64))


def _debug_image(out_dir: Path, rgb: np.ndarray, depth_m: np.ndarray) -> Path:
    """A registration check: depth edges drawn over the colour image (they should follow the colour edges)."""
    import cv2

    from reisom_core.io.atomic import atomic_write_bytes

    d = depth_m.copy()
    valid = d > 0
    lo, hi = (np.percentile(d[valid], [2, 98]) if valid.any() else (0.0, 1.0))
    norm = np.clip((d - lo) / max(hi - lo, 1e-6), 0, 1)
    colour = cv2.applyColorMap((norm * 255).astype(np.uint8), cv2.COLORMAP_TURBO)
    colour[~valid] = 0
    edges = cv2.Canny((norm * 255).astype(np.uint8), 30, 90) > 0
    bgr = cv2.cvtColor(rgb, cv2.COLOR_RGB2BGR)
    blend = cv2.addWeighted(bgr, 0.6, colour, 0.4, 0)
    blend[edges] = (255, 255, 255)
    path = out_dir / "registration_check.png"
    ok, buf = cv2.imencode(".png", np.concatenate([bgr, blend], axis=1))
    if not ok:
        raise InputError(f"cannot encode the registration check image {path}")
    out_dir.mkdir(parents=True, exist_ok=True)
    atomic_write_bytes(path, buf.tobytes())
    return path


def write_import(source: Source, out: str | Path, options: ImportOptions | None = None) -> ImportReport:
    """Write ``source`` to the bag ``out`` (atomically: nothing under that name unless it completes)."""
    options = options or ImportOptions()
    out = Path(out)
    t0 = time.monotonic()
    warnings: list[str] = []
    notes = list(source.notes)
    if options.side not in SIDES:
        raise InputError(f"--side {options.side!r}: expected one of {', '.join(SIDES)}")
    cal = _color_calibration(source, options, warnings)
    undistort = None
    if cal.distorted:
        if not options.undistort:
            raise InputError(f"{source.path}: the images are distorted (D = {cal.distortion.tolist()}); reisom needs "
                             "rectified images: drop --no-undistort to undistort them on import")
        undistort = Undistorter(cal)
        notes.append(f"colour undistorted on import (D = {np.round(cal.distortion, 6).tolist()}, K kept)")
    K = cal.intrinsics
    with_depth = source.has_depth and not options.no_depth
    registration = _registration(source, options, K, notes) if with_depth else None
    prompt = options.prompt or source.prompt
    if prompt is not None:
        prompt.check(K.width, K.height, source.num_frames)
    side = options.side if options.side != "auto" else (source.side or "auto")
    scale = options.depth_scale if options.depth_scale is not None else source.depth_scale
    total = source.num_frames if options.max_frames is None or source.num_frames is None else \
        min(source.num_frames, options.max_frames)
    per_frame = K.width * K.height * (3 + (4 if with_depth else 0))
    estimated = per_frame * (total or 0)
    if total:
        log.info("importing %s %s: %d frames %dx%d%s, about %.0f MB of raw images (zstd-compressed in the bag)",
                 source.kind, source.path, total, K.width, K.height, " RGB-D" if with_depth else " RGB",
                 estimated / 1e6)
    bar = None
    if options.progress:
        from tqdm import tqdm

        bar = tqdm(total=total, desc="import", unit="frame", leave=False, mininterval=0.5)
    stamps_origin = "source"
    count = 0
    debug_written = False
    depth_kind = "none"
    try:
        with BagWriter(out) as writer:
            last = -1
            checked = -UNIT_CHECK_EVERY
            for frame in source.frames():
                if options.max_frames is not None and count >= options.max_frames:
                    break
                stamp = _stamp_of(frame, options, source, count)
                if frame.stamp_ns is None:
                    stamps_origin = f"--fps {options.fps:g}" if options.fps else "30 fps (assumed)"
                if stamp <= last:
                    raise InputError(f"{frame.where or source.path}: stamp {stamp} ns of frame {count} does not "
                                     f"follow the previous frame's {last} ns (timestamps must increase)")
                last = stamp
                rgb = _check_rgb(frame, K, count)
                depth = None
                encoding = "32FC1"
                if with_depth:
                    if frame.depth_raw is None:
                        raise InputError(f"{frame.where or source.path}: frame {count} has no depth image (the "
                                         "others have); give every frame its depth or import with --no-depth")
                    raw = np.asarray(frame.depth_raw)
                    depth = to_metres(raw, frame.where or f"depth of frame {count}", scale)
                    if count - checked >= UNIT_CHECK_EVERY and np.any(depth > 0):
                        check_units(depth, frame.where or f"depth of frame {count}", raw.dtype, scale is not None)
                        checked = count
                    if registration is not None:
                        depth = registration(depth, frame.where or f"depth of frame {count}")
                        depth_kind = "registered"
                    else:
                        if depth.shape != (K.height, K.width):
                            raise InputError(f"{frame.where or source.path}: depth {depth.shape[1]}x{depth.shape[0]}"
                                             f" but colour {K.width}x{K.height} at frame {count}: the depth is not "
                                             "registered to colour (give --depth-intrinsics and --extrinsics)")
                        depth_kind = "aligned"
                        if undistort is not None:
                            depth = undistort.depth(depth)
                        if np.issubdtype(raw.dtype, np.integer) and (scale is None or abs(scale - 1e-3) < 1e-12):
                            encoding = "16UC1"  # millimetres stay lossless
                if undistort is not None:
                    rgb = undistort.rgb(rgb)
                if options.debug_dir is not None and depth is not None and not debug_written and np.any(depth > 0):
                    notes.append(f"registration check image: {_debug_image(Path(options.debug_dir), rgb, depth)}")
                    debug_written = True
                if count == 0 and options.mesh is not None:
                    writer.add(T.OBJECT_MODEL.name, T.OBJECT_MODEL.msgtype,
                               convert.object_model_to_msg(options.mesh, stamp), stamp)
                here = prompt is not None and prompt.frame == count
                prompt_data = convert.PromptData(box=prompt.bag_box(),
                                                 points=np.zeros((0, 2)) if prompt.points is None else prompt.points,
                                                 labels=np.zeros(0, np.int8) if prompt.labels is None else
                                                 prompt.labels, stamp_ns=stamp) if here else None
                write_raw_frame(writer, count, stamp, rgb, depth, K, prompt_data, encoding,
                                prompt_mask=prompt.mask if here else None)
                count += 1
                if bar is not None:
                    bar.update(1)
            if count == 0:
                raise InputError(f"{source.kind} {source.path}: no frames to import")
            if prompt is not None and prompt.frame >= count:
                raise InputError(f"--prompt-frame {prompt.frame}: the import has only {count} frames")
            report = ImportReport(
                bag=out, kind=source.kind, source=str(source.path), frames=count, width=K.width, height=K.height,
                intrinsics=K, intrinsics_origin=cal.origin, depth=depth_kind if with_depth else "none", side=side,
                prompt=None if prompt is None else prompt.describe(), mesh=options.mesh_path,
                fps=options.fps, stamps_origin=stamps_origin, warnings=warnings, notes=notes,
                details=dict(source.details), estimated_bytes=estimated)
            if stamps_origin.endswith("(assumed)"):
                warnings.append(f"{source.path} has no timestamps: assumed 30 fps (give --fps)")
            writer.add_metadata(T.IMPORT_METADATA, report.metadata())
    finally:
        if bar is not None:
            bar.close()
    report.extras = source.write_extras(out, report)
    report.size_bytes = out.stat().st_size
    report.seconds = time.monotonic() - t0
    return report


def _stamp_of(frame: SourceFrame, options: ImportOptions, source: Source, count: int) -> int:
    if frame.stamp_ns is not None:
        return int(frame.stamp_ns)
    fps = options.fps or 30.0
    if fps <= 0:
        raise InputError(f"--fps {fps}: must be positive")
    return int(round(count * 1e9 / fps))


def _check_rgb(frame: SourceFrame, K: CameraIntrinsics, count: int) -> np.ndarray:
    rgb = np.asarray(frame.rgb)
    if rgb.dtype != np.uint8 or rgb.ndim != 3 or rgb.shape[2] != 3:
        raise InputError(f"{frame.where}: frame {count} is not an 8-bit colour image ({rgb.dtype} {rgb.shape})")
    if rgb.shape[:2] != (K.height, K.width):
        raise InputError(f"{frame.where}: frame {count} is {rgb.shape[1]}x{rgb.shape[0]}, the recording "
                         f"{K.width}x{K.height} (every frame must have the same size)")
    return rgb
