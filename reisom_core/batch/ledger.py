"""Per-item outcomes and the "done" marker inside an item's result folder.

``reisom reconstruct`` moves a result folder into place only when it is complete; the batch then writes
``batch_item.json`` into it (atomically) with the item's key. An item is done on a rerun only when the folder has
its result files and a marker with the same key, so a worker that died before or during either step never leaves
something that counts as done."""

from __future__ import annotations

import json
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

from reisom_core.io.atomic import atomic_write_json

ITEM_MARKER = "batch_item.json"
RESULT_FILES = ("trajectory.npz", "summary.json")

# status -> meaning (the batch report's vocabulary)
STATUSES = {
    "done": "reconstructed in this run",
    "skipped": "already done by an earlier run with the same input, options, configuration and reisom version",
    "input_error": "the recording or its options cannot be used (not retried; the message says why)",
    "refused": "the input cannot support a result of the required quality (reisom reconstruct exit 3)",
    "failed": "reisom reconstruct failed (retried --retry times when the failure may be transient)",
    "lost": "the worker or its process died (killed, out of memory, node lost); retried --retry times",
    "interrupted": "the batch was stopped before this item finished; a rerun continues it",
}
RETRYABLE = ("failed", "lost")


@dataclass
class ItemOutcome:
    """What happened to one item (one row of batch.json)."""

    item_id: str
    input: str
    status: str
    message: str = ""
    exit_code: int | None = None
    attempts: int = 0
    seconds: float = 0.0
    frames: int | None = None
    result_dir: str | None = None
    log: str | None = None
    quality: dict[str, Any] | None = None
    metrics: dict[str, Any] | None = None
    key: str = ""
    extra: dict[str, Any] = field(default_factory=dict)

    def to_json(self) -> dict[str, Any]:
        return asdict(self)

    @classmethod
    def from_json(cls, doc: dict[str, Any]) -> "ItemOutcome":
        known = {f for f in cls.__dataclass_fields__}
        return cls(**{k: v for k, v in doc.items() if k in known})


def done_key(result_dir: str | Path) -> str | None:
    """The key of a complete item folder, or None when it is absent, partial or unmarked."""
    result_dir = Path(result_dir)
    if not all((result_dir / name).is_file() for name in RESULT_FILES):
        return None
    try:
        marker = json.loads((result_dir / ITEM_MARKER).read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return None
    key = marker.get("key") if isinstance(marker, dict) else None
    return key if isinstance(key, str) and key else None


def read_marker(result_dir: str | Path) -> ItemOutcome | None:
    try:
        doc = json.loads((Path(result_dir) / ITEM_MARKER).read_text(encoding="utf-8"))
        return ItemOutcome.from_json(doc["outcome"])
    except (OSError, ValueError, KeyError, TypeError):
        return None


def mark_done(result_dir: str | Path, key: str, outcome: ItemOutcome) -> Path:
    """Write the marker that makes ``result_dir`` count as done for ``key``."""
    return atomic_write_json(Path(result_dir) / ITEM_MARKER, {"key": key, "outcome": outcome.to_json()})


__all__ = ["ITEM_MARKER", "ItemOutcome", "RESULT_FILES", "RETRYABLE", "STATUSES", "done_key", "mark_done",
           "read_marker"]
