"""Which kind of recording a SRC path is, and the one entry point ``import_source`` that opens it with the right
source module and writes the reisom input bag. ``bag_ready`` says whether SRC is already a reisom input bag
(then ``reconstruct``/``perceive`` read it as it is)."""

from __future__ import annotations

from pathlib import Path
from typing import Callable

from reisom_core import topics as T
from reisom_core.errors import InputError
from reisom_core.io.importers.source import ImportOptions, Source
from reisom_core.io.importers.video import VIDEO_SUFFIXES
from reisom_core.io.importers.writer import ImportReport, write_import

KINDS = ("bag", "rosbag1", "rosbag2", "video", "folder", "dexycb", "ho3d")


def _is_dexycb(path: Path) -> bool:
    return path.is_dir() and (path / "meta.yml").is_file() and any(
        (d / "color_000000.jpg").is_file() for d in path.iterdir() if d.is_dir())


def _rosbag2_dir(path: Path) -> bool:
    return path.is_dir() and ((path / "metadata.yaml").is_file() or any(path.glob("*.db3")) or
                              any(path.glob("*.mcap")))


def mcap_of(path: Path) -> Path | None:
    """The single .mcap of SRC (the file, or the only .mcap of a rosbag2 folder), else None."""
    if path.is_file() and path.suffix == ".mcap":
        return path
    if path.is_dir():
        files = sorted(path.glob("*.mcap"))
        if len(files) == 1 and not any(path.glob("*.db3")):
            return files[0]
    return None


def bag_ready(path: Path) -> bool:
    """True when SRC is an mcap with reisom's own camera topics (colour + CameraInfo, and depth on reisom's depth
    topic if the bag has any depth stream), or with perception topics a run can replay."""
    from reisom_core.io.bag_reader import BagReader

    mcap = mcap_of(path)
    if mcap is None:
        return False
    with BagReader(mcap, verify=False) as reader:
        have = {t for t, info in reader.topics.items() if info.count}
        if {T.RGB.name, T.CAMERA_INFO.name} <= have:
            own = {t.name for t in T.ALL_TOPICS}
            other_depth = [t for t in have if "depth" in t.lower() and t not in own
                           and reader.topics[t].msgtype in ("sensor_msgs/msg/Image", "sensor_msgs/msg/CompressedImage")]
            return not other_depth or T.DEPTH.name in have
        return T.HAND_ESTIMATES.name in have  # a perception bag (replayed, no camera images needed)


def detect_kind(src: str | Path) -> str:
    """The kind of SRC (one of KINDS); InputError naming what SRC is when it is none of them."""
    path = Path(src)
    if not path.exists():
        raise InputError(f"input not found: {path}")
    if path.is_file():
        suffix = path.suffix.lower()
        if suffix == ".bag":
            return "rosbag1"
        if suffix == ".mcap":
            return "bag" if bag_ready(path) else "rosbag2"
        if suffix == ".db3":
            return "rosbag2"
        if suffix in VIDEO_SUFFIXES:
            return "video"
        raise InputError(f"input {path}: not a recording reisom can read (a video {', '.join(VIDEO_SUFFIXES)}, "
                         "a ROS 1 .bag, a ROS 2 .mcap/.db3 or rosbag2 folder, an image folder, a DexYCB or HO-3D sequence)")
    if _is_dexycb(path):
        return "dexycb"
    from reisom_core.io.importers.ho3d import is_ho3d

    if is_ho3d(path):
        return "ho3d"
    if _rosbag2_dir(path):
        return "bag" if bag_ready(path) else "rosbag2"
    return "folder"


def _openers() -> dict[str, Callable[[Path, ImportOptions], Source]]:
    from reisom_core.io.importers.dexycb import open_dexycb
    from reisom_core.io.importers.folder import open_folder
    from reisom_core.io.importers.ho3d import open_ho3d
    from reisom_core.io.importers.rosbag import open_rosbag
    from reisom_core.io.importers.video import open_video

    return {"video": open_video, "folder": open_folder, "rosbag1": open_rosbag, "rosbag2": open_rosbag,
            "dexycb": open_dexycb, "ho3d": open_ho3d, "bag": open_rosbag}


def open_source(src: str | Path, options: ImportOptions | None = None, kind: str | None = None) -> Source:
    """SRC opened by its kind's module (validated: frames, sizes, calibration found or not)."""
    options = options or ImportOptions()
    path = Path(src)
    kind = kind or detect_kind(path)
    if kind not in KINDS:
        raise InputError(f"unknown source kind {kind!r}; kinds: {', '.join(KINDS)}")
    if kind in ("rosbag2", "bag") and path.is_dir() and not (path / "metadata.yaml").is_file():
        files = sorted(list(path.glob("*.mcap")) + list(path.glob("*.db3")))
        if len(files) != 1:
            raise InputError(f"bag folder {path} holds {len(files)} bag files ({', '.join(f.name for f in files)}) "
                             "and no metadata.yaml: give one of the files as SRC")
        path = files[0]
    return _openers()[kind](path, options)


def import_source(src: str | Path, out: str | Path, options: ImportOptions | None = None,
                  kind: str | None = None) -> ImportReport:
    """``reisom import SRC --out BAG``: open SRC and write the reisom input bag (atomically)."""
    options = options or ImportOptions()
    out = Path(out)
    if out.suffix != ".mcap":
        raise InputError(f"--out {out}: the imported bag must be an .mcap file")
    if out.resolve() == Path(src).resolve():
        raise InputError(f"--out {out} is the input itself")
    out.parent.mkdir(parents=True, exist_ok=True)
    return write_import(open_source(src, options, kind), out, options)
