"""Content hashes that decide whether a batch item is already done: the recording's bytes, the item's options, the
batch configuration and the reisom version. A result folder counts as done only when its marker holds the same key."""

from __future__ import annotations

import hashlib
import json
import os
from pathlib import Path
from typing import Any

from reisom_core import __version__
from reisom_core.errors import InputError

_CHUNK = 1 << 20


def _update_with_file(h: "hashlib._Hash", path: Path) -> None:
    with open(path, "rb") as fh:
        while chunk := fh.read(_CHUNK):
            h.update(chunk)


def content_digest(path: str | Path) -> str:
    """sha256 of a file's bytes, or of a folder's files (relative paths and bytes, sorted; hidden files skipped)."""
    path = Path(path)
    h = hashlib.sha256()
    try:
        if path.is_dir():
            for root, dirs, files in os.walk(path):
                dirs[:] = sorted(d for d in dirs if not d.startswith("."))
                for name in sorted(f for f in files if not f.startswith(".")):
                    p = Path(root, name)
                    rel = p.relative_to(path).as_posix().encode()
                    h.update(len(rel).to_bytes(8, "little") + rel)
                    h.update(p.stat().st_size.to_bytes(8, "little"))
                    _update_with_file(h, p)
        else:
            _update_with_file(h, path)
    except OSError as exc:
        raise InputError(f"cannot read {exc.filename or path} to fingerprint it: {exc.strerror or exc}") from exc
    return h.hexdigest()


def item_key(input_digest: str, item_options: dict[str, Any], batch_settings: dict[str, Any],
             version: str = __version__) -> str:
    """The key a finished item's marker must hold to be skipped on a rerun."""
    doc = {"input": input_digest, "item": item_options, "batch": batch_settings, "reisom": version}
    return hashlib.sha256(json.dumps(doc, sort_keys=True, default=str).encode()).hexdigest()


__all__ = ["content_digest", "item_key"]
