"""Image folders as an import source: colour frames and optional depth frames, paired by the frame number in their
names (``color_000012.jpg`` + ``aligned_depth_to_color_000012.png``, ``rgb/0012.png`` + ``depth/0012.png``) or,
when names carry no number, by sorted order. Depth: 16-bit PNG/TIFF in millimetres, 32-bit float TIFF/EXR or
``.npy`` in metres (``--depth-scale`` otherwise). Files that are neither (masks, labels, text...) are ignored.
A single calibration file in the folder (OpenCV / ROS camera_info YAML or JSON) gives the intrinsics."""

from __future__ import annotations

import os
import re
from pathlib import Path
from typing import Iterator

import numpy as np

from reisom_core.errors import InputError
from reisom_core.io.importers.calibration import load_calibration_file
from reisom_core.io.importers.source import ImportOptions, Source, SourceFrame

COLOR_SUFFIXES = (".jpg", ".jpeg", ".png", ".bmp", ".webp", ".tif", ".tiff")
DEPTH_SUFFIXES = (".png", ".tif", ".tiff", ".exr", ".npy")
COLOR_WORDS = ("color", "colour", "rgb", "image", "img", "frame")
IGNORED_WORDS = ("mask", "seg", "label", "normal", "flow", "vis", "overlay", "preview", "thumb")
CALIBRATION_SUFFIXES = (".yaml", ".yml", ".json")
_NUMBER = re.compile(r"(\d+)(?!.*\d)")


def _index(path: Path) -> int | None:
    m = _NUMBER.search(path.stem)
    return int(m.group(1)) if m else None


def _natural(path: Path) -> list:
    return [int(t) if t.isdigit() else t for t in re.split(r"(\d+)", str(path))]


def _words(rel: Path) -> str:
    return str(rel).lower()


def _candidates(root: Path) -> list[Path]:
    out = []
    for dirpath, dirnames, filenames in os.walk(root):
        depth = len(Path(dirpath).relative_to(root).parts)
        dirnames[:] = sorted(d for d in dirnames if not d.startswith(".")) if depth < 2 else []
        out += [Path(dirpath) / f for f in filenames if not f.startswith(".")]
    return sorted(out, key=_natural)


def _pair_by_index(color: list[Path], depth: list[Path]) -> list[tuple[Path, Path | None]] | None:
    ci = [_index(p) for p in color]
    if None in ci or len(set(ci)) != len(ci):
        return None
    order = np.argsort(ci, kind="stable")
    color = [color[i] for i in order]
    if not depth:
        return [(c, None) for c in color]
    di = {_index(p): p for p in depth}
    if None in di or len(di) != len(depth):
        return None
    missing = [c for c in color if _index(c) not in di]
    if missing:
        raise InputError(f"image folder: colour frame {missing[0]} has no depth image with frame number "
                         f"{_index(missing[0])} ({len(missing)} colour frames lack depth; depth files look like "
                         f"{depth[0].name}); import RGB only with --no-depth")
    return [(c, di[_index(c)]) for c in color]


class FolderSource(Source):
    def __init__(self, path: Path, options: ImportOptions) -> None:
        files = _candidates(path)
        rel = {p: p.relative_to(path) for p in files}
        images = [p for p in files if p.suffix.lower() in COLOR_SUFFIXES + DEPTH_SUFFIXES]
        depth = [p for p in images if "depth" in _words(rel[p]) and p.suffix.lower() in DEPTH_SUFFIXES]
        aligned = [p for p in depth if "align" in _words(rel[p])]
        notes = []
        if aligned and len(aligned) != len(depth):
            notes.append(f"using the {len(aligned)} aligned depth images, ignoring {len(depth) - len(aligned)} raw "
                         "depth images")
            depth = aligned
        rest = [p for p in images if p not in depth and "depth" not in _words(rel[p])
                and p.suffix.lower() in COLOR_SUFFIXES and not any(w in _words(rel[p]) for w in IGNORED_WORDS)]
        named = [p for p in rest if any(w in _words(rel[p]) for w in COLOR_WORDS)]
        color = named or rest
        if not color:
            raise InputError(f"image folder {path}: no colour images found ({', '.join(COLOR_SUFFIXES)}; depth "
                             f"images found: {len(depth)})")
        pairs = _pair_by_index(color, depth)
        if pairs is None:
            if depth and len(depth) != len(color):
                raise InputError(f"image folder {path}: {len(color)} colour and {len(depth)} depth images, and the "
                                 "names carry no frame numbers to pair them by")
            pairs = list(zip(color, depth or [None] * len(color)))
        ignored = len([p for p in files if p not in color and p not in depth])
        if ignored:
            notes.append(f"{ignored} other files ignored")
        first = _read_color(pairs[0][0], 0)
        super().__init__(kind="folder", path=path, num_frames=len(pairs), width=first.shape[1],
                         height=first.shape[0], has_depth=bool(depth), notes=notes)
        self.pairs = pairs
        if depth:
            d0 = _read_depth(pairs[0][1], 0)
            self.depth_size = (d0.shape[1], d0.shape[0])
        calib = [p for p in files if p.suffix.lower() in CALIBRATION_SUFFIXES and p.parent == path]
        if len(calib) == 1 and not options.intrinsics:
            try:
                self.color = load_calibration_file(calib[0])
                self.notes.append(f"intrinsics from {calib[0].name}")
            except InputError as exc:
                self.notes.append(f"{calib[0].name} is not a calibration file ({exc}); ignored")
        self.details = {"color": str(pairs[0][0].relative_to(path)),
                        "depth": str(pairs[0][1].relative_to(path)) if depth else None}

    def frames(self) -> Iterator[SourceFrame]:
        for i, (c, d) in enumerate(self.pairs):
            rgb = _read_color(c, i)
            raw = _read_depth(d, i) if d is not None else None
            yield SourceFrame(i, rgb, raw, None, f"{c if d is None else d}")


def _read_color(path: Path, i: int) -> np.ndarray:
    import cv2

    image = cv2.imread(str(path), cv2.IMREAD_COLOR)
    if image is None:
        raise InputError(f"image folder: {path} (frame {i}) cannot be read as an image")
    return cv2.cvtColor(image, cv2.COLOR_BGR2RGB)


def _read_depth(path: Path, i: int) -> np.ndarray:
    if path.suffix.lower() == ".npy":
        try:
            return np.load(path, allow_pickle=False)
        except (OSError, ValueError) as exc:
            raise InputError(f"image folder: depth {path} (frame {i}) is not a readable .npy array ({exc})") from exc
    if path.suffix.lower() == ".exr":
        os.environ.setdefault("OPENCV_IO_ENABLE_OPENEXR", "1")
    import cv2

    image = cv2.imread(str(path), cv2.IMREAD_UNCHANGED | (cv2.IMREAD_ANYDEPTH if path.suffix.lower() == ".exr"
                                                          else 0))
    if image is None:
        raise InputError(f"image folder: depth {path} (frame {i}) cannot be read"
                         f"{' (OpenCV needs OPENCV_IO_ENABLE_OPENEXR=1 for EXR)' if path.suffix.lower() == '.exr' else ''}")
    if image.ndim == 3:
        if image.shape[2] > 1 and not np.allclose(image[..., 0], image[..., 1]):
            raise InputError(f"image folder: depth {path} (frame {i}) has {image.shape[2]} different channels; a "
                             "depth image has one (is it a colourised depth visualisation?)")
        image = image[..., 0]
    return image


def open_folder(path: Path, options: ImportOptions) -> Source:
    return FolderSource(path, options)
