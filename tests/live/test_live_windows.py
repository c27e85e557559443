"""When live windows close (reisom_core.live.windows.WindowSchedule): on the hand stage's first frame at or past a
window's end; a window that closes during a run is pending until a run starts on it; a frame's latency after its
window closed counts from the close of the first window that ends at or after it."""

from __future__ import annotations

import pytest

from reisom_core.live import WindowSchedule

PERIOD = 33_333_333  # 30 fps, ns


def test_windows_close_on_the_first_hand_frame_past_their_end_and_frames_map_to_their_window():
    w = WindowSchedule(window_s=0.5)
    # the hand stage processed every 4th frame (7.5 fps); frame i arrives at 10 + i/30 + 0.1 s (its lag)
    closed = {}
    for i in range(0, 60, 4):
        end = w.on_hand_frame(i * PERIOD, 10.0 + i / 30 + 0.1)
        if end is not None:
            closed[i] = end
    # opened at frame 0: ends 0.5 s later; frame 16 (0.533 s) is the first at or past it; the next ends at
    # 16 + 15 frames = 31 -> frame 32; then 47 -> frame 48
    assert sorted(closed) == [16, 32, 48] and closed[16] == 16 * PERIOD
    assert w.closed_end_ns == 48 * PERIOD and w.next_end_ns == 48 * PERIOD + 500_000_000
    # a frame's window: the first closed window ending at or after it
    assert w.close_of(0, -1.0) == pytest.approx(10.0 + 16 / 30 + 0.1)
    assert w.close_of(16 * PERIOD, -1.0) == pytest.approx(10.0 + 16 / 30 + 0.1)  # the closing frame is in it
    assert w.close_of(17 * PERIOD, -1.0) == pytest.approx(10.0 + 32 / 30 + 0.1)
    assert w.close_of(50 * PERIOD, -1.0) == -1.0  # its window has not closed (the default: the run's start)


def test_a_window_that_closed_during_a_run_is_pending_until_a_run_starts_on_it():
    w = WindowSchedule(window_s=0.2)
    assert not w.pending
    w.on_hand_frame(0, 1.0)
    assert w.on_hand_frame(7 * PERIOD, 1.3) == 7 * PERIOD and w.pending
    w.started(7 * PERIOD)
    assert not w.pending
    assert w.on_hand_frame(10 * PERIOD, 1.4) is None  # not yet 0.2 s past frame 7
    assert w.on_hand_frame(14 * PERIOD, 1.6) == 14 * PERIOD  # closes while the run on frame 7's window runs
    assert w.pending
    w.started(14 * PERIOD)  # the next run takes it (and every frame no run published)
    assert not w.pending and w.run_end_ns == 14 * PERIOD


def test_a_window_run_takes_the_unpublished_frames_only_as_far_as_the_object_pose_reached_and_waits_for_a_hand():
    from reisom_core.live.windows import window_span

    ms = 1_000_000
    poses = [2400 * ms, 2900 * ms]
    # nothing published: the newest window_max_s (1 s) of frames up to the window's end (3 s) ...
    assert window_span(3000 * ms, -1, 0.5, 1.0, poses, 0.2) == (2000 * ms, 3000 * ms)
    # ... after a run published up to 2.2 s: from there on; the window is window_s (0.5 s) long at least
    assert window_span(3000 * ms, 2200 * ms, 0.5, 1.0, poses, 0.2) == (2200 * ms + 1, 3000 * ms)
    assert window_span(3000 * ms, 2600 * ms, 0.5, 1.0, poses, 0.2) == (2500 * ms, 3000 * ms)
    # the object pose stage lags: the window ends at its newest pose + hold_s (later frames: the next window)
    assert window_span(3000 * ms, -1, 0.5, 1.0, [2500 * ms], 0.2) == (2000 * ms, 2700 * ms)
    # no pose yet, none within reach of the new frames, or only after them: it waits (the run would fail: the
    # object lost in all its frames)
    assert window_span(3000 * ms, -1, 0.5, 1.0, [], 0.2) is None
    assert window_span(3000 * ms, -1, 0.5, 1.0, [1500 * ms], 0.2) is None
    assert window_span(3000 * ms, -1, 0.5, 1.0, [1500 * ms, 3500 * ms], 0.2) is None
    assert window_span(3000 * ms, -1, 0.5, 1.0, [1850 * ms, 3500 * ms], 0.2) == (2000 * ms, 3000 * ms)
    # the hand stage saw a hand in the new frames: it runs; only before them (or none): it waits
    assert window_span(3000 * ms, -1, 0.5, 1.0, poses, 0.2, [2100 * ms]) == (2000 * ms, 3000 * ms)
    assert window_span(3000 * ms, -1, 0.5, 1.0, poses, 0.2, [1900 * ms]) is None
    assert window_span(3000 * ms, -1, 0.5, 1.0, poses, 0.2, []) is None
    assert window_span(3000 * ms, -1, 0.5, 1.0, [2500 * ms], 0.2, [2800 * ms]) is None  # past the pose's reach


def test_a_window_run_that_cannot_start_says_what_it_waits_for():
    from reisom_core.live.windows import window_span_or_wait

    ms = 1_000_000
    poses = [2400 * ms, 2900 * ms]
    assert window_span_or_wait(3000 * ms, -1, 0.5, 1.0, poses, 0.2) == (2000 * ms, 3000 * ms)
    assert window_span_or_wait(3000 * ms, -1, 0.5, 1.0, [], 0.2) == "object_pose"
    assert window_span_or_wait(3000 * ms, -1, 0.5, 1.0, [1500 * ms], 0.2) == "object_pose"
    assert window_span_or_wait(3000 * ms, -1, 0.5, 1.0, poses, 0.2, [1900 * ms]) == "hand"
