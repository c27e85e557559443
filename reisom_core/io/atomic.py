"""Atomic file output: write under a temporary name in the target directory, then ``os.replace`` it into place,
so an interrupted run never leaves a file that looks complete."""

from __future__ import annotations

import contextlib
import io
import json
import os
import tempfile
from pathlib import Path
from collections.abc import Callable
from typing import Any, BinaryIO, Iterator

import numpy as np


def temp_path_for(path: str | os.PathLike) -> Path:
    """A fresh temporary file next to ``path`` (same directory, so the final rename is atomic)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, name = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    os.close(fd)
    return Path(name)


@contextlib.contextmanager
def atomic_open(path: str | os.PathLike) -> Iterator[BinaryIO]:
    """Open a binary stream whose content appears at ``path`` only when the block exits without an exception."""
    path = Path(path)
    tmp = temp_path_for(path)
    try:
        with open(tmp, "wb") as stream:
            yield stream
            stream.flush()
            os.fsync(stream.fileno())
        os.chmod(tmp, 0o644)
        os.replace(tmp, path)
    except BaseException:
        with contextlib.suppress(FileNotFoundError):
            tmp.unlink()
        raise


def atomic_write(path: str | os.PathLike, write: Callable[[Path], None], suffix: str = "") -> Path:
    """Call ``write(tmp_path)`` (for writers that want a file name, e.g. video encoders), then move the temporary
    file onto ``path``; on failure the temporary file is removed and ``path`` is untouched. ``suffix`` (default: the
    suffix of ``path``) keeps writers that choose a format by extension working."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, name = tempfile.mkstemp(prefix=f".{path.name}.", suffix=suffix or path.suffix, dir=path.parent)
    os.close(fd)
    tmp = Path(name)
    try:
        write(tmp)
        os.chmod(tmp, 0o644)
        os.replace(tmp, path)
    except BaseException:
        with contextlib.suppress(FileNotFoundError):
            tmp.unlink()
        raise
    return path


def atomic_write_bytes(path: str | os.PathLike, data: bytes) -> Path:
    with atomic_open(path) as stream:
        stream.write(data)
    return Path(path)


def atomic_write_text(path: str | os.PathLike, text: str) -> Path:
    return atomic_write_bytes(path, text.encode("utf-8"))


def _json_default(value: Any) -> Any:
    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, Path):
        return str(value)
    raise TypeError(f"{type(value).__name__} is not JSON serializable")


def atomic_write_json(path: str | os.PathLike, obj: Any, indent: int = 2) -> Path:
    """JSON (numpy arrays/scalars and paths converted, keys in the given order) written atomically."""
    text = json.dumps(obj, indent=indent, default=_json_default, allow_nan=True) + "\n"
    return atomic_write_text(path, text)


def atomic_write_npz(path: str | os.PathLike, compressed: bool = True, **arrays: Any) -> Path:
    """An .npz of ``arrays`` written atomically (``path`` is used as given; no '.npz' is appended)."""
    buffer = io.BytesIO()
    (np.savez_compressed if compressed else np.savez)(buffer, **arrays)
    return atomic_write_bytes(path, buffer.getvalue())
