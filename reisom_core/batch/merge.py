"""One dataset out of a batch: a LeRobot v3.0 dataset with one episode per reconstructed item (robot-hand
actions when a robot is given) and ``index.npz``, the items' world-frame trajectories concatenated with offsets."""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from reisom_core.errors import InputError
from reisom_core.export.export_result import ExportOptions, lerobot_episode
from reisom_core.export.lerobot_dataset import LeRobotEpisode, write_lerobot_dataset
from reisom_core.io.export_source import load_export_source
from reisom_core.io.atomic import atomic_write_npz
from reisom_core.io.results import load_result

DATASET_DIR = "dataset"
INDEX_FILE = "index.npz"
# index.npz keys: per item (N) and per frame (sum of the items' frame counts), world frame, SI units
INDEX_PER_FRAME = ("stamps_s", "hand_pose", "transl", "joints_world", "observed", "stage", "T_world_obj",
                   "T_world_cam")


@dataclass(frozen=True)
class MergeEntry:
    """One finished item: its id, result folder and LeRobot task string."""

    item_id: str
    result_dir: Path
    task: str


def write_index(entries: list[MergeEntry], path: Path) -> Path:
    """``index.npz``: ``item_id``/``result_dir``/``side``/``hand_model``/``object_id``/``grasp_frame`` (N,),
    ``frame_offset`` (N + 1,) into the per-frame arrays, ``episode_index`` (F,) and the per-frame arrays
    ``stamps_s, hand_pose, transl, joints_world, observed, stage, T_world_obj, T_world_cam`` concatenated."""
    if not entries:
        raise InputError("no reconstructed item to index")
    per_frame: dict[str, list[np.ndarray]] = {k: [] for k in INDEX_PER_FRAME}
    meta: dict[str, list] = {k: [] for k in ("side", "hand_model", "object_id", "grasp_frame", "betas")}
    offsets = [0]
    for entry in entries:
        loaded = load_result(entry.result_dir)
        for k in INDEX_PER_FRAME:
            per_frame[k].append(loaded.arrays[k])
        for k in meta:
            meta[k].append(loaded.arrays[k])
        offsets.append(offsets[-1] + int(loaded.arrays["stamps_s"].shape[0]))
    arrays = {k: np.concatenate(v, axis=0) for k, v in per_frame.items()}
    arrays.update({k: np.stack(v) for k, v in meta.items()})
    arrays["item_id"] = np.array([e.item_id for e in entries])
    arrays["result_dir"] = np.array([str(e.result_dir) for e in entries])
    arrays["task"] = np.array([e.task for e in entries])
    arrays["frame_offset"] = np.asarray(offsets, dtype=np.int64)
    arrays["episode_index"] = np.repeat(np.arange(len(entries), dtype=np.int64), np.diff(offsets))
    return atomic_write_npz(path, **arrays)


def _episodes(entries: list[MergeEntry], options: ExportOptions) -> Iterator[LeRobotEpisode]:
    for entry in entries:
        try:
            src = load_export_source(entry.result_dir, with_vertices=False)
            episode, _ = lerobot_episode(src, options, task=entry.task)
        except InputError as exc:
            raise InputError(f"item {entry.item_id}: {exc}") from exc
        yield episode


def write_dataset(entries: list[MergeEntry], root: Path, options: ExportOptions | None = None) -> Path:
    """The merged LeRobot v3.0 dataset (episode i = entries[i]); replaces an earlier merge at ``root``."""
    if not entries:
        raise InputError("no reconstructed item to put in a dataset")
    return write_lerobot_dataset(root, _episodes(entries, options or ExportOptions()), overwrite=True)


__all__ = ["DATASET_DIR", "INDEX_FILE", "MergeEntry", "write_dataset", "write_index"]
