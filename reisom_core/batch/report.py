"""The batch report: ``DIR/batch.json`` (rewritten atomically after every finished item, so it is current even
when the batch is stopped) and the table printed at the end."""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from reisom_core.batch.ledger import STATUSES, ItemOutcome
from reisom_core.io.atomic import atomic_write_json

BATCH_FILE = "batch.json"
SCHEMA_VERSION = 1


@dataclass
class BatchReport:
    """Every item's outcome plus what the batch was run with."""

    out_dir: Path
    settings: dict[str, Any]
    items: dict[str, ItemOutcome] = field(default_factory=dict)  # item id -> outcome, in input order
    started_unix_s: float = field(default_factory=time.time)
    seconds: float = 0.0
    engine: dict[str, Any] = field(default_factory=dict)
    outputs: dict[str, Any] = field(default_factory=dict)

    def counts(self) -> dict[str, int]:
        out: dict[str, int] = {}
        for o in self.items.values():
            out[o.status] = out.get(o.status, 0) + 1
        return out

    @property
    def ok(self) -> list[ItemOutcome]:
        """Items with a usable result folder (reconstructed now or earlier)."""
        return [o for o in self.items.values() if o.status in ("done", "skipped")]

    def to_json(self) -> dict[str, Any]:
        return {"schema_version": SCHEMA_VERSION, "out_dir": str(self.out_dir), "settings": self.settings,
                "engine": self.engine, "started_unix_s": self.started_unix_s, "seconds": round(self.seconds, 3),
                "counts": self.counts(), "statuses": STATUSES, "outputs": self.outputs,
                "items": [o.to_json() for o in self.items.values()]}

    def write(self) -> Path:
        return atomic_write_json(self.out_dir / BATCH_FILE, self.to_json())


def _metric(o: ItemOutcome, key: str) -> str:
    v = (o.metrics or {}).get("reisom", {}).get(key) if o.metrics else None
    return "-" if v is None else f"{float(v):.1f}"


def format_table(report: BatchReport) -> str:
    """One line per item: status, frames, seconds, MPJPE/MRPE when ground truth was found, the message."""
    rows = [("item", "status", "frames", "s", "MPJPE", "MRPE", "message")]
    for o in report.items.values():
        rows.append((o.item_id, o.status, "-" if o.frames is None else str(o.frames), f"{o.seconds:.1f}",
                     _metric(o, "mpjpe_mm"), _metric(o, "mrpe_mm"), (o.message or "").splitlines()[0][:100]
                     if o.message else ""))
    widths = [max(len(r[i]) for r in rows) for i in range(len(rows[0]) - 1)]
    lines = ["  ".join(c.ljust(w) for c, w in zip(r[:-1], widths)) + "  " + r[-1] for r in rows]
    counts = ", ".join(f"{n} {s}" for s, n in sorted(report.counts().items()))
    lines.append(f"{len(report.items)} items: {counts}; {report.seconds:.1f} s")
    return "\n".join(lines)


__all__ = ["BATCH_FILE", "BatchReport", "format_table"]
