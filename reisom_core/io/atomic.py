"""Atomic file output: write under a temporary name in the target directory, then ``os.replace`` it into place,
so an interrupted run never leaves a file that looks complete. Byte-reproducible: an .npz carries no time stamp
(the same arrays give the same bytes), JSON keys keep the given order."""

from __future__ import annotations

import contextlib
import io
import json
import os
import tempfile
import zipfile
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


# np.savez stamps every member with the time of writing; a fixed stamp makes equal arrays equal bytes.
_ZIP_EPOCH = (1980, 1, 1, 0, 0, 0)


def npz_bytes(arrays: dict[str, Any], compressed: bool = True) -> bytes:
    """The bytes of an .npz holding ``arrays`` (what ``np.load`` reads, like ``np.savez[_compressed]``), in the
    given key order and with a fixed member time stamp: the same arrays always give the same bytes."""
    method = zipfile.ZIP_DEFLATED if compressed else zipfile.ZIP_STORED
    buffer = io.BytesIO()
    with zipfile.ZipFile(buffer, "w", compression=method, allowZip64=True) as zf:
        for name, value in arrays.items():
            info = zipfile.ZipInfo(f"{name}.npy", date_time=_ZIP_EPOCH)
            info.compress_type = method
            info.external_attr = 0o644 << 16
            with zf.open(info, "w", force_zip64=True) as fh:
                np.lib.format.write_array(fh, np.asanyarray(value), allow_pickle=True)
    return buffer.getvalue()


def atomic_write_npz(path: str | os.PathLike, compressed: bool = True, **arrays: Any) -> Path:
    """An .npz of ``arrays`` written atomically and byte-reproducibly (``npz_bytes``; ``path`` is used as given,
    no '.npz' is appended)."""
    return atomic_write_bytes(path, npz_bytes(arrays, compressed))
