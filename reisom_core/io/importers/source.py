"""What every import source kind provides: its frames (colour + optional raw depth, with stamps when it has them)
and what it knows about its cameras; the common options of ``reisom import``."""

from __future__ import annotations

import abc
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Iterator

import numpy as np
from jaxtyping import Float, UInt8

from reisom_core.io.importers.calibration import Calibration
from reisom_core.io.importers.prompt import PromptSpec


@dataclass
class ImportOptions:
    """The user's choices of ``reisom import`` (and of ``reconstruct``/``perceive`` given a non-bag SRC)."""

    fps: float | None = None  # frame rate when the source has no stamps (video without pts, image folders)
    intrinsics: str | None = None  # "fx,fy,cx,cy" or a calibration file (overrides the source's)
    depth_intrinsics: str | None = None  # the separate depth camera's ("fx,fy,cx,cy" or a file)
    extrinsics: str | None = None  # T_color_depth: "x,y,z,qx,qy,qz,qw", 12/16 numbers or a file
    depth_scale: float | None = None  # metres per stored depth unit (default: 16-bit = mm, float = m)
    topic_map: dict[str, str] = field(default_factory=dict)  # bag role (color, depth, color_info, ...) -> topic
    camera: str | None = None  # which camera of a multi-camera dataset sequence (DexYCB serial)
    prompt: PromptSpec | None = None
    mesh: Any = None  # reisom_core.io.convert.ObjectMesh, loaded (units checked) by the caller
    mesh_path: str = ""
    side: str = "auto"  # the hand to reconstruct: left, right, auto
    undistort: bool = True  # undistort distorted images (else: refuse them)
    max_frames: int | None = None
    no_depth: bool = False  # import RGB only (drop the source's depth)
    debug_dir: Path | None = None  # registration check images
    progress: bool = True


@dataclass
class SourceFrame:
    """One frame of a source: colour (RGB uint8), raw depth (source units) or None, stamp (ns) or None."""

    index: int
    rgb: UInt8[np.ndarray, "H W 3"]
    depth_raw: np.ndarray | None = None
    stamp_ns: int | None = None
    where: str = ""  # "file ...", "frame N of ...": for error messages


@dataclass
class Source(abc.ABC):
    """A recording opened for import. ``frames()`` yields SourceFrames in order. Calibrations are None when the
    source has none; ``depth_aligned`` = depth is already registered to colour (same pixels)."""

    kind: str
    path: Path
    num_frames: int | None = None  # None: not known before reading (estimated)
    width: int = 0
    height: int = 0
    has_depth: bool = False
    color: Calibration | None = None
    depth: Calibration | None = None
    T_color_depth: Float[np.ndarray, "4 4"] | None = None
    depth_aligned: bool = True
    depth_scale: float | None = None  # metres per unit the source states (e.g. a RealSense depth-units option)
    depth_size: tuple[int, int] | None = None  # (width, height) of raw depth images, when known
    side: str | None = None  # the hand side the source states (datasets)
    prompt: PromptSpec | None = None  # a prompt the source provides (datasets), used when none is given
    notes: list[str] = field(default_factory=list)
    details: dict[str, Any] = field(default_factory=dict)  # kind-specific facts for the metadata (topics, ...)

    @abc.abstractmethod
    def frames(self) -> Iterator[SourceFrame]:
        """The source's frames in order, each read when it is reached (a recording can exceed memory)."""

    def write_extras(self, bag: Path, report: Any) -> dict[str, str]:
        """Files a source writes beside the bag (e.g. a dataset's ground truth); name -> path."""
        return {}
