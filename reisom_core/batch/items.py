"""What a batch runs: one ``BatchItem`` per recording, from command-line inputs or manifests (CSV / JSONL).

An input is a recording ``reisom reconstruct`` accepts (an mcap bag, a rosbag2 folder, a video, a frame folder, a
RealSense bag, a dataset sequence) or a manifest whose rows name such recordings with per-item options. Manifest
columns (CSV header / JSONL keys; only ``input`` is required, relative paths are relative to the manifest):

==============  ==========================================================================================
column          meaning
==============  ==========================================================================================
input           the recording
id              result folder name under ``DIR/items/`` (default: the recording's name + a hash of its path)
gt              ground truth npz for ``reisom evaluate`` (default: ``NAME.gt.npz`` or ``gt.npz`` beside it)
task            the LeRobot task string of this episode (default: the batch's ``--task``)
side            ``left``, ``right`` or ``auto`` (``reisom reconstruct --side``)
mesh            object mesh file (``--mesh``)
box             ``x0,y0,x1,y1`` prompt box in pixels (``--box``)
points          ``u,v[,label];...`` prompt points (``--points``)
mask            prompt mask PNG (``--mask``)
prompt_frame    frame index the prompt refers to (``--prompt-frame``)
camera          the view of a multi-camera dataset sequence, e.g. a DexYCB serial (``--camera``)
intrinsics      ``fx,fy,cx,cy`` or a calibration file (``--intrinsics``; also ``depth_intrinsics``,
                ``extrinsics``, ``depth_scale``, ``topic_map``)
fps             frame rate of sources without stamps (``--fps``); ``max_frames`` (``--max-frames``)
no_depth        ``true``: import colour only, the RGB-only path (``--no-depth``)
set             ReconstructConfig overrides ``key=value`` separated by ``;`` (``--set``, repeated)
==============  ==========================================================================================
"""

from __future__ import annotations

import csv
import hashlib
import json
import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from reisom_core.errors import InputError

MANIFEST_SUFFIXES = (".csv", ".jsonl")
# manifest column -> reisom reconstruct flag (columns whose value is a path are resolved against the manifest)
OPTION_FLAGS: dict[str, str] = {
    "side": "--side", "mesh": "--mesh", "box": "--box", "points": "--points", "mask": "--mask",
    "prompt_frame": "--prompt-frame", "intrinsics": "--intrinsics", "depth_intrinsics": "--depth-intrinsics",
    "extrinsics": "--extrinsics", "depth_scale": "--depth-scale", "topic_map": "--topic-map", "camera": "--camera",
    "fps": "--fps", "max_frames": "--max-frames",
}
FLAG_COLUMNS: dict[str, str] = {"no_depth": "--no-depth"}  # true/false columns -> a flag without value
PATH_COLUMNS = ("input", "gt", "mesh", "mask")
_TRUE, _FALSE = ("1", "true", "yes", "y"), ("0", "false", "no", "n")
COLUMNS = ("input", "id", "gt", "task", "set", *OPTION_FLAGS, *FLAG_COLUMNS)
_GENERIC_STEMS = {"input", "result", "video", "color", "rgb", "recording", "bag", "data"}
_ID_RE = re.compile(r"[^A-Za-z0-9_.-]+")


@dataclass(frozen=True)
class BatchItem:
    """One recording of a batch and the per-item options given for it."""

    item_id: str  # unique, filesystem-safe: the result folder DIR/items/<item_id>
    input: Path  # absolute
    gt: Path | None = None  # ground truth for `reisom evaluate`, when there is one
    task: str | None = None  # LeRobot task string (None: the batch's)
    options: dict[str, str] = field(default_factory=dict)  # manifest column -> value (see OPTION_FLAGS)
    overrides: tuple[str, ...] = ()  # ReconstructConfig KEY=VALUE
    source: str = ""  # where the item was named: "argv" or "MANIFEST:LINE"

    def reconstruct_flags(self) -> list[str]:
        """The per-item ``reisom reconstruct`` flags."""
        flags: list[str] = []
        for column, flag in OPTION_FLAGS.items():
            if column in self.options:
                flags += [flag, self.options[column]]
        for column, flag in FLAG_COLUMNS.items():
            if self.options.get(column) == "true":
                flags.append(flag)
        for override in self.overrides:
            flags += ["--set", override]
        return flags

    def to_json(self) -> dict[str, Any]:
        return {"id": self.item_id, "input": str(self.input), "gt": str(self.gt) if self.gt else None,
                "task": self.task, "options": dict(self.options), "set": list(self.overrides),
                "source": self.source}


def default_item_id(path: Path) -> str:
    """``NAME-HASH8``: a readable name (the parent folder joins generic names such as ``input.mcap``) and the first
    8 hex digits of the sha256 of the absolute path, so two recordings never share a result folder."""
    path = path.resolve()
    name = path.stem if path.is_file() else path.name
    if name.lower() in _GENERIC_STEMS and path.parent.name:
        name = f"{path.parent.name}_{name}"
    name = _ID_RE.sub("_", name).strip("._") or "item"
    return f"{name[:80]}-{hashlib.sha256(str(path).encode()).hexdigest()[:8]}"


def find_gt(path: Path) -> Path | None:
    """Ground truth beside a recording: ``NAME.gt.npz`` (bags/ convention) or ``gt.npz`` in its folder (synth)."""
    folder = path if path.is_dir() else path.parent
    stem = path.name if path.is_dir() else path.stem
    for candidate in (folder / f"{stem}.gt.npz", path.parent / f"{stem}.gt.npz", folder / "gt.npz"):
        if candidate.is_file():
            return candidate.resolve()
    return None


def _resolve(value: str, base: Path, where: str, column: str) -> Path:
    p = Path(value).expanduser()
    p = p if p.is_absolute() else base / p
    if not p.exists():
        raise InputError(f"{where}: {column} {value!r} not found (looked for {p})")
    return p.resolve()


def _item_from_row(row: dict[str, Any], base: Path, where: str) -> BatchItem:
    unknown = sorted(set(row) - set(COLUMNS))
    if unknown:
        raise InputError(f"{where}: unknown column(s) {', '.join(unknown)}; known: {', '.join(COLUMNS)}")
    values = {k: str(v).strip() for k, v in row.items() if v is not None and str(v).strip() != ""}
    if "input" not in values:
        raise InputError(f"{where}: no input given")
    path = _resolve(values["input"], base, where, "input")
    options = {}
    for column in OPTION_FLAGS:
        if column in values:
            named = column in PATH_COLUMNS and not values[column].startswith("ycb:")  # --mesh ycb:NAME: no file
            options[column] = str(_resolve(values[column], base, where, column)) if named else values[column]
    for column in FLAG_COLUMNS:
        if column in values:
            if values[column].lower() not in _TRUE + _FALSE:
                raise InputError(f"{where}: {column} must be true or false, got {values[column]!r}")
            options[column] = "true" if values[column].lower() in _TRUE else "false"
    if "side" in options and options["side"] not in ("left", "right", "auto"):
        raise InputError(f"{where}: side must be left, right or auto, got {options['side']!r}")
    overrides = tuple(s.strip() for s in values.get("set", "").split(";") if s.strip())
    bad = [s for s in overrides if "=" not in s]
    if bad:
        raise InputError(f"{where}: set entries must be KEY=VALUE, got {bad}")
    item_id = values.get("id") or default_item_id(path)
    if _ID_RE.search(item_id) or item_id.startswith("."):
        raise InputError(f"{where}: id {item_id!r} may only use letters, digits, '_', '-', '.' and not start with '.'")
    gt = _resolve(values["gt"], base, where, "gt") if "gt" in values else find_gt(path)
    return BatchItem(item_id=item_id, input=path, gt=gt, task=values.get("task"), options=options,
                     overrides=overrides, source=where)


def read_manifest(path: str | Path) -> list[BatchItem]:
    """The items of a CSV (header row) or JSONL (one object a line) manifest."""
    path = Path(path)
    base = path.resolve().parent
    items: list[BatchItem] = []
    try:
        text = path.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        raise InputError(f"manifest {path}: cannot read it ({exc})") from exc
    if path.suffix.lower() == ".jsonl":
        for n, line in enumerate(text.splitlines(), start=1):
            if not line.strip() or line.lstrip().startswith("#"):
                continue
            where = f"{path}:{n}"
            try:
                row = json.loads(line)
            except json.JSONDecodeError as exc:
                raise InputError(f"{where}: not a JSON object ({exc.msg})") from exc
            if not isinstance(row, dict):
                raise InputError(f"{where}: not a JSON object")
            if isinstance(row.get("set"), list):
                row["set"] = ";".join(str(s) for s in row["set"])
            items.append(_item_from_row(row, base, where))
    else:
        reader = csv.DictReader(line for line in text.splitlines() if not line.lstrip().startswith("#"))
        if not reader.fieldnames or "input" not in [f.strip() for f in reader.fieldnames]:
            raise InputError(f"manifest {path}: the first row must be a header naming an 'input' column")
        for n, row in enumerate(reader, start=2):
            if None in row:
                raise InputError(f"{path}:{n}: more values than header columns")
            items.append(_item_from_row({k.strip(): v for k, v in row.items()}, base, f"{path}:{n}"))
    if not items:
        raise InputError(f"manifest {path} names no recording")
    return items


def load_items(inputs: list[str | Path]) -> list[BatchItem]:
    """Items of every input (manifests expanded), in the given order; ids must be unique (one recording may appear twice with other options)."""
    items: list[BatchItem] = []
    for raw in inputs:
        path = Path(raw).expanduser()
        if path.suffix.lower() in MANIFEST_SUFFIXES and path.is_file():
            items += read_manifest(path)
            continue
        if not path.exists():
            raise InputError(f"batch input not found: {raw}")
        path = path.resolve()
        items.append(BatchItem(item_id=default_item_id(path), input=path, gt=find_gt(path), source="argv"))
    if not items:
        raise InputError("no batch inputs given")
    seen: dict[str, BatchItem] = {}
    for item in items:
        if item.item_id in seen:
            other = seen[item.item_id]
            raise InputError(f"two items share the id {item.item_id!r}: {other.input} ({other.source}) and "
                             f"{item.input} ({item.source}); give each an 'id' in the manifest")
        seen[item.item_id] = item
    return items


__all__ = ["BatchItem", "COLUMNS", "OPTION_FLAGS", "default_item_id", "find_gt", "load_items", "read_manifest"]
