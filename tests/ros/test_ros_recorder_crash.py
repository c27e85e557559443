"""A recording survives its recorder being stopped the hard ways: SIGTERM (systemd, docker) finishes the file like
Ctrl-C; after a SIGKILL the file holds every message up to the last flushed chunk and ``reisom info --repair``
makes it a finished bag."""

from __future__ import annotations

import os
import signal

import numpy as np
import pytest

from ros_helpers import child, wait_for

pytestmark = pytest.mark.ros

N = 12
TOPICS = ["/reisom/object/pose", "/camera/color/camera_info"]


def _write_input(path) -> None:
    from reisom_core import topics as T
    from reisom_core.io import BagWriter, convert
    from reisom_core.types import CameraIntrinsics

    with BagWriter(path) as bag:
        for i in range(N):
            ns = 1_000_000_000 + i * 33_333_333
            bag.add(T.OBJECT_POSE.name, None, convert.T_to_pose_stamped(np.eye(4), ns, T.FRAME_CAMERA), ns)
            bag.add(T.CAMERA_INFO.name, None, convert.intrinsics_to_msg(
                CameraIntrinsics(100.0, 100.0, 16.0, 12.0, 32, 24), ns), ns)


def _play(src) -> None:
    with child(["-m", "reisom_nodes.player", "--ros-args", "-p", f"bag:={src}", "-p", "rate:=0.0",
                "-p", "offline:=true", "-p", "end_of_sequence:=false", "-p",
                "wait_for_subscribers:=[" + ", ".join(f"'{t}=1'" for t in TOPICS) + "]"]) as player:
        wait_for(lambda: player.poll() is not None, 60, "the player to finish")
        assert player.returncode == 0, player.stdout.read().decode(errors="replace")


def _scanned(path) -> int:
    from reisom_core.errors import InputError
    from reisom_core.io.bag_recovery import scan_bag

    try:
        return scan_bag(path).message_count if path.exists() else -1
    except InputError:
        return -1


def test_sigterm_finishes_the_recording(tmp_path, ros_domain_id):
    from reisom_core.io import BagReader

    src, out = tmp_path / "in.mcap", tmp_path / "rec.mcap"
    _write_input(src)
    with child(["-m", "reisom_nodes.cli.main", "record", "-o", str(out), "--reliable", "--header-stamps",
                "--flush-period", "0.2", *TOPICS]) as recorder:
        _play(src)
        wait_for(lambda: _scanned(out) == 2 * N, 30, "the recorder to stream every message to disk")
        os.kill(recorder.pid, signal.SIGTERM)
        recorder.wait(timeout=20)
        log = recorder.stdout.read().decode(errors="replace")
    assert recorder.returncode == 0, log
    assert "SIGTERM" in log and str(out) in log
    with BagReader(out) as bag:  # finished: the strict reader (summary, checksums) opens it
        assert {t: bag.topics[t].count for t in TOPICS} == {t: N for t in TOPICS}
        assert bag.start_ns == 1_000_000_000


def test_sigkill_keeps_every_flushed_message(tmp_path, ros_domain_id):
    from reisom_core.io import BagReader
    from reisom_nodes.cli.main import main

    src, out = tmp_path / "in.mcap", tmp_path / "rec.mcap"
    _write_input(src)
    topics = "[" + ", ".join(f"'{t}'" for t in TOPICS) + "]"
    with child(["-m", "reisom_nodes.recorder", "--ros-args", "-p", f"output:={out}", "-p", f"topics:={topics}",
                "-p", "offline:=true", "-p", "stamp_source:=header", "-p", "flush_period_s:=0.2"]) as recorder:
        _play(src)
        wait_for(lambda: _scanned(out) == 2 * N, 30, "the recorder to stream every message to disk")
        os.kill(recorder.pid, signal.SIGKILL)
        recorder.wait(timeout=20)
    assert recorder.returncode == -signal.SIGKILL
    assert _scanned(out) == 2 * N  # nothing written after the kill is needed
    assert main(["info", "--repair", str(out)]) == 0
    with BagReader(out) as bag:
        assert {t: bag.topics[t].count for t in TOPICS} == {t: N for t in TOPICS}
        stamps = [s for _, s, _ in bag.messages(TOPICS[0])]
    assert stamps == [1_000_000_000 + i * 33_333_333 for i in range(N)]
