"""``reisom bench live``'s hand-state figures: a frame's first state counts while the stream ran when it arrived
between the second frame's camera_info and the last frame's (the first frame is primed for seconds before), later
ones count after it; the rates and latencies follow from the same arrival times."""

from __future__ import annotations

import threading
from types import SimpleNamespace

import pytest

PERIOD = 33_333_333


def test_states_are_counted_by_when_they_first_arrived_and_in_which_frame():
    from reisom_nodes.cli.bench.live import _state_figures

    frames = [i * PERIOD for i in range(31)]  # 1 s at 30 fps
    info = {s: 10.0 + i / 30 for i, s in enumerate(frames)}  # the stream runs from 10.033 to 11.0 here
    info[frames[0]] = 7.0  # primed 3 s before
    first, frame = {}, {}
    for i, s in enumerate(frames):
        if i < 3:
            first[s], frame[s] = info[s] + 0.5, "camera"  # frame 0: 3.5 s after its (primed) arrival
        elif i < 25:
            first[s], frame[s] = info[s] + 0.2, "scene" if i < 15 else "world"
        else:
            first[s], frame[s] = 20.0, "world"  # the final run's
    probe = SimpleNamespace(lock=threading.Lock(), state_at=first, state_frame=frame, info_at=info)
    f = _state_figures(probe, frames, 1.0)
    assert f["stream_s"] == pytest.approx(29 / 30, abs=0.01)
    # frame 0's state (7.5 s) came before the stream; frames 1..24 within it (frame 24's at 11.0 s)
    assert f["hand_states"] == 31 and f["hand_states_during_stream"] == 24 and f["hand_states_after_stream"] == 6
    assert f["hand_states_during_stream_by_frame"] == {"camera": 2, "scene": 12, "world": 10}
    assert f["hand_state_hz_during_stream"] == pytest.approx(24 / (29 / 30), rel=1e-2)
    during = f["latency_during_stream_s"]
    assert during["count"] == 24 and during["max"] == pytest.approx(0.5, abs=1e-3)
    assert f["latency_s"]["count"] == 30 and f["latency_s"]["max"] == pytest.approx(20.0 - info[frames[25]], abs=1e-3)


def test_a_nodes_cpu_counts_its_descendants():
    """The bench's CPU per node (``_cpu_s``) counts the process and its children (the optimizer's run worker)."""
    import os
    import signal
    import subprocess
    import sys
    import time

    from reisom_nodes.cli.bench.live import _cpu_s

    busy = "import time\nt = time.process_time()\nwhile time.process_time() - t < 0.6: pass\ntime.sleep(30)"
    script = f"import subprocess, sys, time\nsubprocess.Popen([sys.executable, '-c', {busy!r}])\ntime.sleep(30)"
    parent = subprocess.Popen([sys.executable, "-c", script], start_new_session=True)
    try:
        deadline = time.monotonic() + 30
        while _cpu_s(parent.pid) < 0.6 and time.monotonic() < deadline:
            time.sleep(0.1)
        assert _cpu_s(parent.pid) >= 0.6  # the parent itself only sleeps: the rest is its child's
    finally:
        os.killpg(parent.pid, signal.SIGKILL)
        parent.wait()
    assert _cpu_s(parent.pid) == 0.0  # gone
