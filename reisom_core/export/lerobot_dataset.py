"""A LeRobot v3.0 dataset of one or several demonstrations, written with pyarrow + PyAV, and a loader that
validates it.

LeRobot itself (0.4.x) pins torch < 2.11 and imports torchvision, so it cannot be installed beside this project's
torch; the dataset is therefore written to LeRobot's documented v3.0 layout directly:
``meta/info.json``, ``meta/stats.json``, ``meta/tasks.parquet`` (index = task string, column ``task_index``),
``meta/episodes/chunk-000/file-000.parquet``, ``data/chunk-CCC/file-FFF.parquet`` and
``videos/<video_key>/chunk-CCC/file-FFF.mp4`` (one data and one video file per episode).
``load_lerobot_dataset`` re-reads it and checks it against that schema (features, dtypes, shapes, index/timestamp
consistency, video frame count and size).
"""

from __future__ import annotations

import json
import shutil
import tempfile
from collections.abc import Iterable
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from reisom_core.errors import InputError
from reisom_core.viz.video import write_video

CODEBASE_VERSION = "v3.0"
DATA_PATH = "data/chunk-{chunk_index:03d}/file-{file_index:03d}.parquet"
VIDEO_PATH = "videos/{video_key}/chunk-{chunk_index:03d}/file-{file_index:03d}.mp4"
EPISODES_PATH = "meta/episodes/chunk-{chunk_index:03d}/file-{file_index:03d}.parquet"
QUANTILES = (0.01, 0.10, 0.50, 0.90, 0.99)
CHUNKS_SIZE = 1000  # files per chunk folder (LeRobot's default)
DEFAULT_FEATURES = {
    "timestamp": {"dtype": "float32", "shape": [1], "names": None},
    "frame_index": {"dtype": "int64", "shape": [1], "names": None},
    "episode_index": {"dtype": "int64", "shape": [1], "names": None},
    "index": {"dtype": "int64", "shape": [1], "names": None},
    "task_index": {"dtype": "int64", "shape": [1], "names": None},
}


@dataclass
class LeRobotEpisode:
    """One episode to write: per-frame vectors, the camera frames and the task."""

    state: np.ndarray  # (T, D) float32 -> observation.state
    action: np.ndarray  # (T, A) float32 -> action
    state_names: list[str]
    action_names: list[str]
    frames: np.ndarray | None  # (T, H, W, 3) uint8 RGB -> observation.images.<camera>
    fps: int
    task: str
    camera: str = "camera"
    robot_type: str | None = None


@dataclass
class LoadedLeRobotDataset:
    """What ``load_lerobot_dataset`` read (all validated)."""

    root: Path
    info: dict
    stats: dict
    tasks: list[str]
    episodes: dict[str, np.ndarray]
    data: dict[str, np.ndarray]
    video_frames: dict[str, int]  # video key -> decoded frame count

    @property
    def num_frames(self) -> int:
        return int(self.info["total_frames"])


def _stats(x: np.ndarray, axis) -> dict[str, list]:
    x = np.asarray(x, dtype=np.float64)
    out = {"min": x.min(axis), "max": x.max(axis), "mean": x.mean(axis), "std": x.std(axis),
           "count": np.array([x.shape[0]])}
    for q in QUANTILES:
        out[f"q{int(round(q * 100)):02d}"] = np.quantile(x, q, axis=axis)
    return {k: np.asarray(v).tolist() for k, v in out.items()}


def _image_stats(frames: np.ndarray, max_samples: int = 100) -> dict[str, list]:
    """Per-channel stats of frames scaled to [0, 1], shaped (3, 1, 1) as LeRobot stores them."""
    idx = np.linspace(0, len(frames) - 1, min(len(frames), max_samples)).round().astype(int)
    chw = frames[idx].transpose(0, 3, 1, 2).astype(np.float32) / 255.0  # (N, 3, H, W)
    s = _stats(chw.transpose(1, 0, 2, 3).reshape(3, -1).T, axis=0)
    s = {k: (np.asarray(v).reshape(3, 1, 1).tolist() if k != "count" else [len(idx)]) for k, v in s.items()}
    return s


def encode_video(path: Path, frames: np.ndarray, fps: int) -> dict:
    """H.264 yuv420p mp4 of RGB frames with a short GOP (random access, as LeRobot encodes); returns LeRobot's
    ``info`` block of the video feature."""
    T, H, W, _ = frames.shape
    write_video(path, frames, fps, gop=2)
    return {"video.height": H, "video.width": W, "video.codec": "h264", "video.pix_fmt": "yuv420p",
            "video.is_depth_map": False, "video.fps": int(fps), "video.channels": 3, "has_audio": False}


def _check_episode(ep: LeRobotEpisode, e: int) -> tuple[np.ndarray, np.ndarray]:
    state = np.asarray(ep.state, dtype=np.float32)
    action = np.asarray(ep.action, dtype=np.float32)
    T = state.shape[0] if state.ndim == 2 else -1
    where = f"episode {e}: " if e else ""
    if state.ndim != 2 or action.ndim != 2 or action.shape[0] != T or T < 2:
        raise InputError(f"{where}state (T, D) and action (T, A) with T >= 2 needed, got {state.shape}, "
                         f"{action.shape}")
    if len(ep.state_names) != state.shape[1] or len(ep.action_names) != action.shape[1]:
        raise InputError(f"{where}state/action names do not match their widths")
    if not np.all(np.isfinite(state)) or not np.all(np.isfinite(action)):
        raise InputError(f"{where}state/action have non-finite values")
    if ep.frames is not None and (ep.frames.shape[0] != T or ep.frames.ndim != 4 or ep.frames.dtype != np.uint8):
        raise InputError(f"{where}frames must be ({T}, H, W, 3) uint8, got {ep.frames.shape} {ep.frames.dtype}")
    if not ep.task:
        raise InputError(f"{where}a LeRobot episode needs a task string (--task)")
    return state, action


def _schema(ep: LeRobotEpisode) -> tuple:
    return (list(ep.state_names), list(ep.action_names), int(ep.fps), ep.camera, ep.robot_type,
            None if ep.frames is None else tuple(ep.frames.shape[1:]))


def _check_same_schema(ep: LeRobotEpisode, first: LeRobotEpisode, e: int) -> None:
    """Every episode of one dataset has the same features: names, widths, camera, image size, fps, robot."""
    if _schema(ep) != _schema(first):
        raise InputError(f"episode {e} does not match episode 0 (state/action names, fps, camera, image size and "
                         f"robot type must agree in one dataset): {_schema(ep)} vs {_schema(first)}")


def _combine_image_stats(parts: list[dict[str, list]]) -> dict[str, list]:
    """Dataset image stats from per-episode ones (as LeRobot aggregates them): min of mins, max of maxes,
    count-weighted means and quantiles, and the pooled standard deviation."""
    counts = np.array([p["count"][0] for p in parts], dtype=np.float64)
    w = (counts / counts.sum()).reshape(-1, 1, 1, 1)
    stack = {k: np.array([p[k] for p in parts], dtype=np.float64) for k in parts[0] if k != "count"}
    mean = (stack["mean"] * w).sum(0)
    var = ((stack["std"] ** 2 + (stack["mean"] - mean) ** 2) * w).sum(0)
    out = {"min": stack["min"].min(0), "max": stack["max"].max(0), "mean": mean, "std": np.sqrt(var)}
    for k in stack:
        if k.startswith("q"):
            out[k] = (stack[k] * w).sum(0)
    result = {k: v.tolist() for k, v in out.items()}
    result["count"] = [int(counts.sum())]
    return result


def write_lerobot_dataset(root: str | Path, episodes: LeRobotEpisode | Iterable[LeRobotEpisode],
                          overwrite: bool = False) -> Path:
    """Write ``episodes`` (one, or an iterable of several with one schema, consumed one at a time so their frames
    need not fit in memory together) as a new LeRobot v3.0 dataset at ``root`` (built in a temp dir, then moved).
    Episode ``e`` is data/video file ``e % chunks_size`` of chunk ``e // chunks_size``; each episode row carries its
    own stats, the dataset's cover every frame (image stats combined from the episodes')."""
    import pandas as pd
    import pyarrow as pa
    import pyarrow.parquet as pq

    root = Path(root)
    episodes = iter([episodes] if isinstance(episodes, LeRobotEpisode) else episodes)
    if root.exists() and not overwrite:
        raise InputError(f"{root} exists; choose a new --out or pass --overwrite")
    root.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=f".{root.name}.", dir=root.parent))
    first: LeRobotEpisode | None = None
    try:
        features: dict = {}
        tasks: list[str] = []
        image_stats: list[dict] = []
        rows: dict[str, list] = {}
        columns: dict[str, list[np.ndarray]] = {k: [] for k in ("observation.state", "action", "timestamp",
                                                                "frame_index", "episode_index", "index",
                                                                "task_index")}
        start = 0
        e = -1
        for e, ep in enumerate(episodes):
            state, action = _check_episode(ep, e)
            if first is None:
                first = ep
                fps = int(ep.fps)
                video_key = f"observation.images.{ep.camera}"
                if ep.frames is not None:
                    H, W = ep.frames.shape[1:3]
                    features[video_key] = {"dtype": "video", "shape": [int(H), int(W), 3],
                                           "names": ["height", "width", "channels"]}
                features["observation.state"] = {"dtype": "float32", "shape": [state.shape[1]],
                                                 "names": list(ep.state_names)}
                features["action"] = {"dtype": "float32", "shape": [action.shape[1]],
                                      "names": list(ep.action_names)}
                features.update(DEFAULT_FEATURES)
            _check_same_schema(ep, first, e)
            if ep.task not in tasks:
                tasks.append(ep.task)
            T = state.shape[0]
            chunk, file = divmod(e, CHUNKS_SIZE)
            frame_index = np.arange(T, dtype=np.int64)
            timestamp = (frame_index / fps).astype(np.float32)
            episode_index = np.full(T, e, np.int64)
            index = start + frame_index
            task_index = np.full(T, tasks.index(ep.task), np.int64)
            cols = {
                "observation.state": pa.FixedSizeListArray.from_arrays(pa.array(state.ravel()), state.shape[1]),
                "action": pa.FixedSizeListArray.from_arrays(pa.array(action.ravel()), action.shape[1]),
                "timestamp": pa.array(timestamp), "frame_index": pa.array(frame_index),
                "episode_index": pa.array(episode_index), "index": pa.array(index),
                "task_index": pa.array(task_index),
            }
            data_path = tmp / DATA_PATH.format(chunk_index=chunk, file_index=file)
            data_path.parent.mkdir(parents=True, exist_ok=True)
            pq.write_table(pa.table(cols), data_path)
            for k, v in (("observation.state", state), ("action", action), ("timestamp", timestamp[:, None]),
                         ("frame_index", frame_index[:, None]), ("episode_index", episode_index[:, None]),
                         ("index", index[:, None]), ("task_index", task_index[:, None])):
                columns[k].append(v)
            ep_stats = {"observation.state": _stats(state, 0), "action": _stats(action, 0),
                        "timestamp": _stats(timestamp[:, None], 0), "frame_index": _stats(frame_index[:, None], 0),
                        "episode_index": _stats(episode_index[:, None], 0), "index": _stats(index[:, None], 0),
                        "task_index": _stats(task_index[:, None], 0)}
            row = {"episode_index": e, "tasks": [ep.task], "length": T, "data/chunk_index": chunk,
                   "data/file_index": file, "dataset_from_index": start, "dataset_to_index": start + T}
            if ep.frames is not None:
                video_path = tmp / VIDEO_PATH.format(video_key=video_key, chunk_index=chunk, file_index=file)
                video_path.parent.mkdir(parents=True, exist_ok=True)
                features[video_key]["info"] = encode_video(video_path, ep.frames, fps)
                ep_stats[video_key] = _image_stats(ep.frames)
                image_stats.append(ep_stats[video_key])
                row.update({f"videos/{video_key}/chunk_index": chunk, f"videos/{video_key}/file_index": file,
                            f"videos/{video_key}/from_timestamp": 0.0,
                            f"videos/{video_key}/to_timestamp": T / fps})
            row.update({"meta/episodes/chunk_index": 0, "meta/episodes/file_index": 0})
            for key, st in ep_stats.items():
                for name, value in st.items():
                    row[f"stats/{key}/{name}"] = np.asarray(value, dtype=np.float64).ravel().tolist()
            for k, v in row.items():
                rows.setdefault(k, []).append(v)
            start += T
        if first is None:
            raise InputError("a LeRobot dataset needs at least one episode")
        total, n_episodes = start, e + 1
        stats = {k: _stats(np.concatenate(v, axis=0), 0) for k, v in columns.items()}
        if image_stats:
            stats[video_key] = _combine_image_stats(image_stats)
        ep_path = tmp / EPISODES_PATH.format(chunk_index=0, file_index=0)
        ep_path.parent.mkdir(parents=True)
        pq.write_table(pa.table(rows), ep_path)
        pd.DataFrame({"task_index": list(range(len(tasks)))},
                     index=pd.Index(tasks, name=None)).to_parquet(tmp / "meta/tasks.parquet")
        info = {"codebase_version": CODEBASE_VERSION, "robot_type": first.robot_type,
                "total_episodes": n_episodes, "total_frames": total, "total_tasks": len(tasks),
                "chunks_size": CHUNKS_SIZE, "data_files_size_in_mb": 100, "video_files_size_in_mb": 200,
                "fps": fps, "splits": {"train": f"0:{n_episodes}"},
                "data_path": DATA_PATH, "video_path": VIDEO_PATH if first.frames is not None else None,
                "features": features}
        (tmp / "meta/info.json").write_text(json.dumps(info, indent=4) + "\n")
        (tmp / "meta/stats.json").write_text(json.dumps(stats, indent=4) + "\n")
        if root.exists():
            shutil.rmtree(root)
        tmp.rename(root)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    return root


def _fail(root: Path, why: str) -> InputError:
    return InputError(f"LeRobot dataset {root}: {why}")


def _column(table, name: str, root: Path) -> np.ndarray:
    if name not in table.column_names:
        raise _fail(root, f"data parquet lacks column {name!r}")
    col = table.column(name).combine_chunks()
    import pyarrow as pa

    if pa.types.is_fixed_size_list(col.type) or pa.types.is_list(col.type):
        return np.stack([np.asarray(v, dtype=np.float64) for v in col.to_pylist()]) if len(col) else np.zeros((0, 0))
    return col.to_numpy(zero_copy_only=False)


def load_lerobot_dataset(root: str | Path, decode_video: bool = True) -> LoadedLeRobotDataset:
    """Read a LeRobot v3.0 dataset and validate it against the format (raises InputError naming the problem)."""
    import pandas as pd
    import pyarrow as pa
    import pyarrow.parquet as pq

    root = Path(root)
    try:
        info = json.loads((root / "meta/info.json").read_text())
        stats = json.loads((root / "meta/stats.json").read_text())
    except (OSError, ValueError) as exc:
        raise _fail(root, f"cannot read meta/info.json or meta/stats.json: {exc}") from exc
    if info.get("codebase_version") != CODEBASE_VERSION:
        raise _fail(root, f"codebase_version {info.get('codebase_version')!r} is not {CODEBASE_VERSION}")
    for key in ("fps", "features", "total_frames", "total_episodes", "data_path"):
        if key not in info:
            raise _fail(root, f"info.json lacks {key!r}")
    features, fps = info["features"], info["fps"]
    for key in DEFAULT_FEATURES:
        if features.get(key, {}).get("dtype") != DEFAULT_FEATURES[key]["dtype"]:
            raise _fail(root, f"feature {key!r} missing or not {DEFAULT_FEATURES[key]['dtype']}")
    tasks_df = pd.read_parquet(root / "meta/tasks.parquet")
    tasks = [str(t) for t in tasks_df.index]
    if list(tasks_df["task_index"]) != list(range(len(tasks))) or len(tasks) != info.get("total_tasks"):
        raise _fail(root, "tasks.parquet task_index is not 0..N-1 or disagrees with total_tasks")
    ep_table = pq.read_table(root / EPISODES_PATH.format(chunk_index=0, file_index=0))
    episodes = {name: ep_table.column(name).to_pylist() for name in ep_table.column_names}
    if len(episodes["episode_index"]) != info["total_episodes"]:
        raise _fail(root, "episode count disagrees with total_episodes")
    files = sorted({(int(c), int(f)) for c, f in zip(episodes["data/chunk_index"], episodes["data/file_index"])})
    tables = []
    for chunk, file in files:
        path = root / info["data_path"].format(chunk_index=chunk, file_index=file)
        if not path.is_file():
            raise _fail(root, f"data file missing: {path}")
        tables.append(pq.read_table(path))
    data_table = pa.concat_tables(tables) if len(tables) > 1 else tables[0]
    T = data_table.num_rows
    if T != info["total_frames"] or sum(episodes["length"]) != T:
        raise _fail(root, f"{T} data rows, total_frames {info['total_frames']}, episode lengths {episodes['length']}")
    data = {}
    for key, ft in features.items():
        if ft["dtype"] == "video":
            continue
        arr = _column(data_table, key, root)
        want = tuple(ft["shape"])
        got = arr.shape[1:] if arr.ndim > 1 else (1,)
        if got != want:
            raise _fail(root, f"feature {key!r} has shape {got}, info says {want}")
        if ft.get("names") is not None and len(ft["names"]) != want[0]:
            raise _fail(root, f"feature {key!r} has {len(ft['names'])} names for width {want[0]}")
        if not np.all(np.isfinite(arr.astype(np.float64))):
            raise _fail(root, f"feature {key!r} has non-finite values")
        data[key] = arr
        if key not in stats:
            raise _fail(root, f"stats.json lacks feature {key!r}")
    for e, (start, stop) in enumerate(zip(episodes["dataset_from_index"], episodes["dataset_to_index"])):
        sel = slice(start, stop)
        if not np.array_equal(data["episode_index"][sel], np.full(stop - start, episodes["episode_index"][e])):
            raise _fail(root, f"episode {e}: episode_index column disagrees with dataset_from/to_index")
        if not np.array_equal(data["frame_index"][sel], np.arange(stop - start)):
            raise _fail(root, f"episode {e}: frame_index is not 0..length-1")
        if not np.allclose(data["timestamp"][sel], np.arange(stop - start) / fps, atol=1e-4):
            raise _fail(root, f"episode {e}: timestamps are not frame_index / fps")
    if not np.array_equal(data["index"], np.arange(T)):
        raise _fail(root, "index column is not 0..total_frames-1")
    video_frames = {}
    for key, ft in features.items():
        if ft["dtype"] != "video":
            continue
        n_total = 0
        for e, length in enumerate(episodes["length"]):
            chunk, file = episodes[f"videos/{key}/chunk_index"][e], episodes[f"videos/{key}/file_index"][e]
            path = root / info["video_path"].format(video_key=key, chunk_index=chunk, file_index=file)
            if not path.is_file():
                raise _fail(root, f"video file missing for {key!r}, episode {e}: {path}")
            if not decode_video:
                continue
            import av

            n = 0
            with av.open(str(path)) as container:
                for frame in container.decode(video=0):
                    if (frame.height, frame.width) != tuple(ft["shape"][:2]):
                        raise _fail(root, f"{key!r} episode {e} frame {n} is {frame.width}x{frame.height}, info "
                                          f"says {ft['shape'][1]}x{ft['shape'][0]}")
                    n += 1
            from_ts = episodes[f"videos/{key}/from_timestamp"][e]
            to_ts = episodes[f"videos/{key}/to_timestamp"][e]
            if n != length or abs(to_ts - from_ts - n / fps) > 1e-6:
                raise _fail(root, f"{key!r} episode {e} has {n} frames ({from_ts}..{to_ts} s), the data {length} "
                                  f"frames at {fps} fps")
            n_total += n
        if decode_video:
            video_frames[key] = n_total
    return LoadedLeRobotDataset(root=root, info=info, stats=stats, tasks=tasks, episodes=episodes, data=data,
                                video_frames=video_frames)
