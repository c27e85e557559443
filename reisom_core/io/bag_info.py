"""A ``ros2 bag info``-style summary of an .mcap bag: size, duration, start/end, counts, per-topic type, count,
rate and QoS, and chunk compression."""

from __future__ import annotations

import datetime as _dt
from pathlib import Path
from typing import Any

from reisom_core.io.bag_reader import BagReader


def _size(n: int) -> str:
    value = float(n)
    for unit in ("B", "KiB", "MiB", "GiB"):
        if value < 1024 or unit == "GiB":
            return f"{value:.1f} {unit}" if unit != "B" else f"{n} B"
        value /= 1024
    return f"{n} B"


def _stamp(ns: int | None) -> str:
    if ns is None:
        return "-"
    when = _dt.datetime.fromtimestamp(ns // 1_000_000_000, tz=_dt.timezone.utc)
    return f"{when:%b %d %Y %H:%M:%S}.{ns % 1_000_000_000:09d} UTC ({ns // 1_000_000_000}.{ns % 1_000_000_000:09d})"


def _durability(qos: str) -> str:
    for kind in ("transient_local", "volatile"):
        if f"durability: {kind}" in qos:
            return kind
    return ""


def bag_info(path: str | Path, verify: bool = True) -> dict[str, Any]:
    """The bag's summary as a JSON-ready dict (``verify`` checks the file checksums first)."""
    with BagReader(path, verify=verify) as bag:
        return {
            "path": str(bag.path), "size_bytes": bag.size_bytes, "storage": "mcap",
            "library": bag.header.library, "profile": bag.header.profile, "compression": bag.compression,
            "message_count": bag.message_count, "start_ns": bag.start_ns, "end_ns": bag.end_ns,
            "duration_s": bag.duration_ns / 1e9,
            "topics": [{"name": t.name, "type": t.msgtype, "count": t.count, "frequency_hz": t.frequency_hz,
                        "first_ns": t.first_ns, "last_ns": t.last_ns, "durability": _durability(t.qos)}
                       for t in bag.topics.values()],
        }


def format_bag_info(info: dict[str, Any]) -> str:
    """Human-readable text of ``bag_info``, laid out like ``ros2 bag info``."""
    lines = [
        f"Files:             {info['path']}",
        f"Bag size:          {_size(info['size_bytes'])}",
        f"Storage id:        {info['storage']} (profile {info['profile'] or '-'}, written by {info['library'] or '-'})",
        f"Compression:       {', '.join(info['compression']) or '-'} (per chunk)",
        f"Duration:          {info['duration_s']:.9f}s",
        f"Start:             {_stamp(info['start_ns'])}",
        f"End:               {_stamp(info['end_ns'])}",
        f"Messages:          {info['message_count']}",
        f"Topic information: {'' if info['topics'] else '(none)'}",
    ]
    width_name = max((len(t["name"]) for t in info["topics"]), default=0)
    width_type = max((len(t["type"]) for t in info["topics"]), default=0)
    for t in info["topics"]:
        rate = f"{t['frequency_hz']:.2f} Hz" if t["frequency_hz"] else "-"
        extra = f" | {t['durability']}" if t["durability"] == "transient_local" else ""
        lines.append(f"  Topic: {t['name']:<{width_name}} | Type: {t['type']:<{width_type}} | Count: {t['count']:>6} "
                     f"| Rate: {rate:>10} | Serialization Format: cdr{extra}")
    return "\n".join(lines)
