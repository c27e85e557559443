"""The user's object prompt for an import: ``--box x0,y0,x1,y1``, ``--points u,v[,label];...`` and/or
``--mask PNG`` on ``--prompt-frame N``, checked against the image size and turned into the bag's prompt
(reisom_msgs/ObjectPrompt on /reisom/prompt, plus the mask image on /reisom/prompt/mask)."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
from jaxtyping import Bool, Float, Int

from reisom_core.errors import InputError


@dataclass
class PromptSpec:
    """A prompt in pixels of frame ``frame``: a box, points with labels (1 object, 0 background), a mask."""

    frame: int = 0
    box: Float[np.ndarray, "4"] | None = None
    points: Float[np.ndarray, "N 2"] | None = None
    labels: Int[np.ndarray, "N"] | None = None
    mask: Bool[np.ndarray, "H W"] | None = None
    mask_path: str = ""
    origin: str = "flags"  # "flags" or where a dataset's automatic prompt came from

    @property
    def empty(self) -> bool:
        return self.box is None and self.points is None and self.mask is None

    def bag_box(self) -> np.ndarray | None:
        """The box written to the ObjectPrompt message: the given box, else the mask's bounding box."""
        if self.box is not None:
            return self.box
        if self.mask is not None:
            ys, xs = np.nonzero(self.mask)
            return np.array([xs.min(), ys.min(), xs.max() + 1, ys.max() + 1], np.float64)
        return None

    def describe(self) -> dict:
        out: dict = {"frame": self.frame, "origin": self.origin}
        if self.box is not None:
            out["box"] = [round(float(v), 2) for v in self.box]
        if self.points is not None:
            out["points"] = [[round(float(u), 2), round(float(v), 2), int(lab)]
                             for (u, v), lab in zip(self.points, self.labels)]
        if self.mask is not None:
            out["mask"] = {"file": self.mask_path, "pixels": int(self.mask.sum())}
        return out

    def check(self, width: int, height: int, num_frames: int | None) -> None:
        """InputError when the prompt falls outside the image or the sequence."""
        if num_frames is not None and not 0 <= self.frame < num_frames:
            raise InputError(f"--prompt-frame {self.frame} is outside the recording's frames 0..{num_frames - 1}")
        if self.box is not None:
            x0, y0, x1, y1 = self.box
            if not (0 <= x0 < x1 <= width and 0 <= y0 < y1 <= height):
                raise InputError(f"--box {self.box.tolist()} is not inside the {width}x{height} image "
                                 "(x0 < x1 <= width, y0 < y1 <= height, pixels of the prompt frame)")
        if self.points is not None:
            for (u, v) in self.points:
                if not (0 <= u < width and 0 <= v < height):
                    raise InputError(f"--points: ({u:g}, {v:g}) is outside the {width}x{height} image")
        if self.mask is not None:
            if self.mask.shape != (height, width):
                raise InputError(f"--mask {self.mask_path}: {self.mask.shape[1]}x{self.mask.shape[0]} but the images "
                                 f"are {width}x{height}")
            if not self.mask.any():
                raise InputError(f"--mask {self.mask_path}: the mask is empty (no non-zero pixel)")


def parse_box(text: str) -> np.ndarray:
    try:
        values = [float(v) for v in text.split(",")]
    except ValueError as exc:
        raise InputError(f"--box {text!r}: expected x0,y0,x1,y1 in pixels") from exc
    if len(values) != 4:
        raise InputError(f"--box {text!r}: expected 4 numbers x0,y0,x1,y1, got {len(values)}")
    box = np.asarray(values, np.float64)
    if not (box[2] > box[0] and box[3] > box[1]):
        raise InputError(f"--box {text!r}: needs x1 > x0 and y1 > y0")
    return box


def parse_points(text: str) -> tuple[np.ndarray, np.ndarray]:
    """``u,v[,label];u,v[,label]...`` -> (points (N, 2), labels (N,)); label 1 (default) object, 0 background."""
    points, labels = [], []
    for item in (s for s in text.split(";") if s.strip()):
        try:
            values = [float(v) for v in item.split(",")]
        except ValueError as exc:
            raise InputError(f"--points: {item!r} is not u,v or u,v,label") from exc
        if len(values) not in (2, 3) or (len(values) == 3 and values[2] not in (0.0, 1.0)):
            raise InputError(f"--points: {item!r} must be u,v or u,v,label with label 1 (object) or 0 (background)")
        points.append(values[:2])
        labels.append(int(values[2]) if len(values) == 3 else 1)
    if not points:
        raise InputError(f"--points {text!r}: no point given")
    if not any(labels):
        raise InputError("--points: at least one point must be on the object (label 1)")
    return np.asarray(points, np.float64), np.asarray(labels, np.int8)


def load_mask(path: str | Path) -> np.ndarray:
    import cv2

    p = Path(path)
    if not p.is_file():
        raise InputError(f"--mask: file not found: {p}")
    image = cv2.imread(str(p), cv2.IMREAD_UNCHANGED)
    if image is None:
        raise InputError(f"--mask {p}: not a readable image")
    if image.ndim == 3:
        image = image[..., :3].max(axis=2) if image.shape[2] >= 3 else image[..., 0]
    return np.asarray(image) > 0


def prompt_from_flags(box: str | None, points: str | None, mask: str | None, frame: int | None) -> PromptSpec | None:
    """The PromptSpec of the CLI flags, or None when none is given (``--prompt-frame`` alone is an error)."""
    if box is None and points is None and mask is None:
        if frame is not None:
            raise InputError("--prompt-frame needs --box, --points or --mask")
        return None
    spec = PromptSpec(frame=int(frame or 0))
    if frame is not None and frame < 0:
        raise InputError(f"--prompt-frame {frame}: must be >= 0")
    if box is not None:
        spec.box = parse_box(box)
    if points is not None:
        spec.points, spec.labels = parse_points(points)
    if mask is not None:
        spec.mask, spec.mask_path = load_mask(mask), str(mask)
    return spec
