"""Whether an mcap's summary tells the truth: its Statistics record (message counts per channel, start/end,
chunk count) against the chunk index and the message index records written after each chunk, and its schemas
against the known message types. ``reisom info`` prints what disagrees, so a tampered or damaged summary is
not reported as is."""

from __future__ import annotations

import io
from pathlib import Path

from reisom_core.errors import InputError


def summary_problems(path: str | Path) -> list[str]:
    """Human-readable disagreements between the summary and the index (empty: consistent)."""
    from mcap.exceptions import EndOfFile, McapError
    from mcap.reader import make_reader
    from mcap.records import MessageIndex
    from mcap.stream_reader import StreamReader

    from reisom_core.io.typestore import has_type

    path = Path(path)
    if path.is_dir():
        found = sorted(path.glob("*.mcap"))
        if not found:
            raise InputError(f"{path}: no .mcap file in this folder")
        path = found[0]
    problems: list[str] = []
    with open(path, "rb") as fh:
        try:
            summary = make_reader(fh).get_summary()
        except (McapError, ValueError, OSError, EOFError) as exc:
            return [f"the summary section cannot be read ({type(exc).__name__}: {exc})"]
        if summary is None:
            return ["the file has no summary section (an interrupted recording?)"]
        stats = summary.statistics
        chunks = list(summary.chunk_indexes)
        counts: dict[int, int] = {}
        for ci in chunks:
            if ci.message_index_length <= 0:
                continue
            fh.seek(ci.chunk_start_offset + ci.chunk_length)
            data = fh.read(ci.message_index_length)
            stream = StreamReader(io.BytesIO(data), skip_magic=True, emit_chunks=True).records
            try:
                for record in stream:
                    if isinstance(record, MessageIndex):
                        counts[record.channel_id] = counts.get(record.channel_id, 0) + len(record.records)
            except EndOfFile:
                pass  # the index section ends where the next chunk begins
            except (McapError, ValueError, EOFError) as exc:
                problems.append(f"the message index after the chunk at byte {ci.chunk_start_offset} cannot be "
                                f"read ({type(exc).__name__})")
    names = {cid: ch.topic for cid, ch in summary.channels.items()}
    for sid, schema in summary.schemas.items():
        if not has_type(schema.name):
            users = [ch.topic for ch in summary.channels.values() if ch.schema_id == sid]
            problems.append(f"schema {schema.name!r} (of {', '.join(users) or 'no channel'}) is not a known "
                            "message type")
    if stats is None:
        problems.append("the summary has no statistics record")
        return problems
    for cid, n in sorted(stats.channel_message_counts.items()):
        indexed = counts.get(cid, 0)
        if chunks and n != indexed:
            problems.append(f"{names.get(cid, f'channel {cid}')}: the summary says {n} messages, the chunk index "
                            f"has {indexed}")
    for cid in sorted(set(counts) - set(stats.channel_message_counts)):
        problems.append(f"{names.get(cid, f'channel {cid}')}: {counts[cid]} messages in the chunk index, none in "
                        "the summary")
    total = sum(stats.channel_message_counts.values())
    if stats.message_count != total:
        problems.append(f"the summary's message_count {stats.message_count} is not the sum of its channels' "
                        f"counts ({total})")
    if stats.chunk_count != len(chunks):
        problems.append(f"the summary says {stats.chunk_count} chunks, the chunk index has {len(chunks)}")
    if chunks:
        start = min(ci.message_start_time for ci in chunks)
        end = max(ci.message_end_time for ci in chunks)
        if stats.message_start_time != start or stats.message_end_time != end:
            problems.append(f"the summary's time range {stats.message_start_time}..{stats.message_end_time} ns "
                            f"is not the chunks' {start}..{end} ns")
    return problems


__all__ = ["summary_problems"]
