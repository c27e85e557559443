"""Streaming bags and their recovery: a streaming ``BagWriter`` that never finishes (its process killed) leaves a
file that ``scan_bag`` reads up to the last complete chunk, ``reisom info`` reports (exit 2) and ``--repair``
turns into a finished bag every reader opens; a finished streamed bag reads like an atomic one."""

from __future__ import annotations

import json

import numpy as np
import pytest

from test_io_bags import write_sample

from reisom_core import topics as T
from reisom_core.errors import InputError
from reisom_core.io import BagReader, BagWriter, convert
from reisom_core.io.bag_recovery import repair_bag, scan_bag
from reisom_nodes.cli.main import main

STAMP0 = 1_000_000_000


def _pose(i: int):
    ns = STAMP0 + i * 33_333_333
    return ns, convert.T_to_pose_stamped(np.eye(4), ns, T.FRAME_CAMERA)


def _killed_recording(path, flushed: int, pending: int):
    """A streamed bag cut off as a SIGKILL leaves it: ``flushed`` poses in complete chunks, ``pending`` in the
    chunk in progress (never written) - the bytes on disk are copied before the writer is closed."""
    bag = BagWriter(path.with_suffix(".live.mcap"), atomic=False)
    bag.__enter__()
    for i in range(flushed):
        bag.add(T.OBJECT_POSE.name, None, _pose(i)[1], _pose(i)[0])
        if i % 3 == 2:
            bag.flush()
    bag.flush()
    for i in range(flushed, flushed + pending):
        bag.add(T.OBJECT_POSE.name, None, _pose(i)[1], _pose(i)[0])
    path.write_bytes(path.with_suffix(".live.mcap").read_bytes())
    bag.__exit__(None, None, None)
    return path


def test_streamed_bag_finished_reads_like_atomic(tmp_path):
    out = tmp_path / "streamed.mcap"
    with BagWriter(out, atomic=False) as bag:
        for i in range(10):
            bag.add(T.OBJECT_POSE.name, None, _pose(i)[1], _pose(i)[0])
            bag.flush()
    with BagReader(out) as reader:
        assert reader.topics[T.OBJECT_POSE.name].count == 10 and reader.start_ns == STAMP0
    with pytest.raises(InputError, match="exists"):  # a recording never overwrites one
        with BagWriter(out, atomic=False):
            pass
    with BagReader(out) as reader:
        assert reader.message_count == 10


def test_killed_recording_keeps_every_flushed_chunk(tmp_path):
    cut = _killed_recording(tmp_path / "killed.mcap", flushed=7, pending=4)
    with pytest.raises(InputError, match="unfinished"):
        BagReader(cut)  # the strict reader refuses it: it is not a complete bag
    scan = scan_bag(cut)
    assert not scan.finished and scan.message_count == 7 and scan.chunks == 3
    assert scan.topics()[T.OBJECT_POSE.name].last_ns == _pose(6)[0]

    repaired = tmp_path / "repaired.mcap"
    repair_bag(cut, repaired)
    with BagReader(repaired) as reader:
        stamps = [s for _, s, _ in reader.messages()]
    assert stamps == [_pose(i)[0] for i in range(7)]


def _streamed(path, n: int) -> int:
    """``n`` poses streamed into ``path`` with a flush every 4; returns the file size before it is finished."""
    with BagWriter(path, atomic=False) as bag:
        for i in range(n):
            bag.add(T.OBJECT_POSE.name, None, _pose(i)[1], _pose(i)[0])
            if i % 4 == 3:
                bag.flush()
        return path.stat().st_size


@pytest.mark.parametrize("drop", [1, 9, 40])
def test_truncated_inside_a_chunk_loses_only_that_chunk(tmp_path, drop):
    full = tmp_path / "full.mcap"
    _streamed(full, 12)
    assert scan_bag(full).finished and scan_bag(full).lost_bytes == 0
    two_chunks = _streamed(tmp_path / "two.mcap", 8)  # the same bytes up to the end of the second chunk
    assert _streamed(tmp_path / "three.mcap", 12) - two_chunks > 40  # the cut falls inside the third chunk
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(full.read_bytes()[:two_chunks + drop])
    got = scan_bag(cut)
    assert got.message_count == 8 and got.chunks == 2 and not got.finished and got.lost_bytes == drop


def test_info_reports_and_repairs_an_unfinished_bag(tmp_path, capsys):
    cut = _killed_recording(tmp_path / "rec.mcap", flushed=5, pending=2)
    assert main(["info", str(cut)]) == 2
    captured = capsys.readouterr()
    assert "Messages:          5" in captured.out
    assert "unfinished bag" in captured.err and "rec.mcap" in captured.err and "--repair" in captured.err
    assert main(["info", "--json", str(cut)]) == 2
    info = json.loads(capsys.readouterr().out)
    assert info["finished"] is False and info["message_count"] == 5 and info["readable_bytes"] == cut.stat().st_size
    assert main(["info", "--repair", str(cut)]) == 0
    assert "Messages:          5" in capsys.readouterr().out
    with BagReader(cut) as reader:
        assert reader.topics[T.OBJECT_POSE.name].count == 5


def test_damaged_finished_bag_is_not_called_unfinished(tmp_path, capsys):
    path = tmp_path / "s.mcap"
    write_sample(path)
    data = bytearray(path.read_bytes())
    data[len(data) // 2] ^= 0x55
    path.write_bytes(bytes(data))
    assert main(["info", str(path)]) == 2
    err = capsys.readouterr().err
    assert "unfinished" not in err and "s.mcap" in err
