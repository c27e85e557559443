"""The live synchronizer: a slow stage processes the newest complete frame and skips the older ones (no backlog),
always ends on the stream's last frame, counts what it skipped, and keeps recent images for the prompt."""

from __future__ import annotations

import threading
import time

import numpy as np
import pytest

from ros_helpers import wait_for

pytestmark = pytest.mark.ros


class _StubNode:
    """What LatestFrameSync needs of a node: subscriptions (fed by hand here), a name, a logger."""

    fatal_error = None

    def raw_subscription(self, *args, **kwargs):
        return None

    def get_name(self) -> str:
        return "stub"

    def get_logger(self):
        import logging

        return logging.getLogger("stub")


def _frame_messages(i: int):
    from reisom_core import topics as T
    from reisom_core.io import cdr, convert
    from reisom_core.types import CameraIntrinsics

    ns = 1_000_000_000 + i * 33_333_333
    rgb = cdr.serialize(convert.rgb_to_msg(np.full((12, 16, 3), i, np.uint8), ns), T.RGB.msgtype)
    info = cdr.serialize(convert.intrinsics_to_msg(CameraIntrinsics(20.0, 20.0, 8.0, 6.0, 16, 12), ns),
                         T.CAMERA_INFO.msgtype)
    return ns, rgb, info


def _stream_at_30fps(sync, n: int) -> list[int]:
    """Feed ``n`` frames (RGB + camera_info) into ``sync`` at 30 frames/s; their stamps (ns)."""
    from reisom_core import topics as T

    stamps = []
    for i in range(n):
        ns, rgb, info = _frame_messages(i)
        stamps.append(ns)
        sync._on_raw(T.RGB, rgb)
        sync._on_raw(T.CAMERA_INFO, info)
        time.sleep(1 / 30)
    return stamps


def test_newest_frame_is_processed_and_older_ones_skipped():
    from reisom_core import topics as T

    from reisom_nodes.perception_base import LatestFrameSync

    done: list[int] = []
    lock = threading.Lock()

    def on_frame(stamp, parts):
        time.sleep(0.08)  # a stage slower than the 30 fps stream
        with lock:
            done.append(stamp)

    sync = LatestFrameSync(_StubNode(), [T.RGB, T.CAMERA_INFO], on_frame, history=(T.RGB.name,))
    try:
        stamps = _stream_at_30fps(sync, 20)
        wait_for(lambda: bool(done) and done[-1] == stamps[-1], 10, "the last frame to be processed")
        wait_for(lambda: sync.stats.processed == len(done), 5, "its count")
        report = sync.take_report()
    finally:
        sync.stop()
    assert done == sorted(done) and done[-1] == stamps[-1]
    assert 2 <= len(done) < 20 and report["frames_processed"] + report["frames_skipped"] == 20
    assert sorted(report["processed_stamps_ns"] + report["skipped_stamps_ns"]) == stamps
    recent = sync.recent(T.RGB.name, stamps[5])
    assert recent is not None and int(np.asarray(recent.data)[0]) == 5
    assert sync.take_report()["processed_stamps_ns"] == []  # reported once


def test_a_frame_the_stage_cannot_use_counts_as_skipped():
    from reisom_core import topics as T

    from reisom_nodes.perception_base import LatestFrameSync

    sync = LatestFrameSync(_StubNode(), [T.RGB, T.CAMERA_INFO], lambda stamp, parts: False)
    try:
        ns, rgb, info = _frame_messages(0)
        sync._on_raw(T.RGB, rgb)
        sync._on_raw(T.CAMERA_INFO, info)
        wait_for(lambda: sync.stats.skipped == 1, 5, "the frame to be tried")
        sync._on_raw(T.RGB, rgb)  # the same stamp again: already handled, ignored
        time.sleep(0.1)
    finally:
        sync.stop()
    assert sync.stats.processed == 0 and sync.stats.skipped == 1


def test_a_two_half_stage_gets_the_next_frame_announced_while_it_works_on_one():
    """With ``prefetch`` (the hand stage: detection in its worker a frame ahead of the fit), the newest frame that
    came meanwhile is announced before the stage works on the one before; both see the frames in stamp order,
    each once, at most one ahead, and the stream's last frame is still processed (no backlog, nothing lost)."""
    from reisom_core import topics as T

    from reisom_nodes.perception_base import LatestFrameSync

    events: list[tuple[str, int]] = []
    lock = threading.Lock()

    def prefetch(stamp, parts):
        with lock:
            events.append(("prefetch", stamp))

    def on_frame(stamp, parts):
        with lock:
            events.append(("frame", stamp))
        time.sleep(0.08)  # a stage slower than the 30 fps stream

    sync = LatestFrameSync(_StubNode(), [T.RGB, T.CAMERA_INFO], on_frame, prefetch=prefetch)
    try:
        stamps = _stream_at_30fps(sync, 20)
        wait_for(lambda: ("frame", stamps[-1]) in events, 10, "the last frame to be processed")
        wait_for(lambda: sync.stats.processed == sum(e == "frame" for e, _ in events), 5, "its count")
        report = sync.take_report()
    finally:
        sync.stop()
    announced = [s for e, s in events if e == "prefetch"]
    done = [s for e, s in events if e == "frame"]
    assert announced == sorted(set(announced)) and done == announced  # in order, each once, all processed
    assert 2 <= len(done) < 20 and report["frames_processed"] + report["frames_skipped"] == 20
    for k, (event, stamp) in enumerate(events):
        if event == "frame":  # announced before it is worked on, and at most one other frame announced ahead
            ahead = [s for e, s in events[:k] if e == "prefetch" and s > stamp]
            assert ("prefetch", stamp) in events[:k] and len(ahead) <= 1
    overlapped = [s for k, (e, s) in enumerate(events) if e == "prefetch" and k and events[k - 1][0] == "frame"]
    assert len(overlapped) >= len(done) // 2, f"few frames announced while the one before was worked on: {events}"


def test_a_complete_frame_wakes_every_thread_that_waits_for_one():
    """With prefetch two threads wait on the sync's condition (the worker and the announcer); a frame that
    becomes complete must wake both (notify_all): woken alone, the announcer went back to sleep and the idle
    worker took the frame only at its 0.2 s poll, so a stage faster than the camera lost frames."""
    from reisom_core import topics as T

    from reisom_nodes.perception_base import LatestFrameSync

    calls: list[str] = []
    sync = LatestFrameSync(_StubNode(), [T.RGB, T.CAMERA_INFO], lambda stamp, parts: None,
                           prefetch=lambda stamp, parts: None)
    real = sync._cond

    class Counting:
        def __enter__(self):
            return real.__enter__()

        def __exit__(self, *exc):
            return real.__exit__(*exc)

        def notify(self, n=1):
            calls.append("notify")
            real.notify(n)

        def notify_all(self):
            calls.append("notify_all")
            real.notify_all()

    try:
        sync._cond = Counting()
        ns, rgb, info = _frame_messages(0)
        sync._on_raw(T.RGB, rgb)
        sync._on_raw(T.CAMERA_INFO, info)  # the frame is complete now
    finally:
        sync._cond = real
        sync.stop()
    assert calls and set(calls) == {"notify_all"}, calls
