"""Where the latency after a window closes goes (reisom_core.live.latency.LatencyLedger): the parts of each
refined frame add up to its latency, waits are attributed to what blocked the run, and the time another run was
in progress counts once, as previous_run."""

import pytest

from reisom_core.live.latency import PARTS, LatencyLedger, RunPhases


def test_the_parts_of_a_frame_add_up_to_its_latency_and_name_what_it_waited_for():
    ledger = LatencyLedger()
    ledger.ran(RunPhases(start=1.0, end=2.0, worker_queue=0.1, prepare=0.2, optimize=0.5, publish=0.05), [0.9])
    # a window closes at 2.5 while nothing runs: it waits for the object pose 2.6..3.0, then for a hand 3.0..3.2
    ledger.blocked("object_pose", 2.6)
    ledger.blocked("object_pose", 2.8)  # asked again: the same wait
    ledger.blocked("hand", 3.0)
    ledger.unblocked(3.2)
    ledger.ran(RunPhases(start=3.3, end=3.9, prepare=0.1, optimize=0.4, publish=0.02), [2.5, 1.5])
    first, a, b = ledger.frames
    assert sum(first.values()) == pytest.approx(2.0 - 0.9)
    assert first["schedule"] == pytest.approx(0.1) and first["optimize"] == 0.5
    assert first["transfer"] == pytest.approx(1.0 - 0.1 - 0.2 - 0.5 - 0.05)
    assert sum(a.values()) == pytest.approx(3.9 - 2.5)
    assert a["object_pose"] == pytest.approx(0.4) and a["hand"] == pytest.approx(0.2)
    assert a["schedule"] == pytest.approx(0.8 - 0.6) and a["previous_run"] == 0.0
    # a frame whose window closed during the first run: that run's remaining time is previous_run
    assert sum(b.values()) == pytest.approx(3.9 - 1.5)
    assert b["previous_run"] == pytest.approx(0.5)
    summary = ledger.summary()
    assert summary["frames"] == 3 and set(summary["parts_s"]) == set(PARTS)
    assert summary["runs"]["count"] == 2


def test_a_wait_during_another_run_counts_once():
    ledger = LatencyLedger()
    ledger.blocked("object_model", 0.0)
    ledger.ran(RunPhases(start=0.5, end=1.5), [])  # a run (e.g. of other frames) while the wait is open
    ledger.unblocked(2.0)
    ledger.ran(RunPhases(start=2.0, end=2.5), [0.0])
    (f,) = ledger.frames
    assert f["previous_run"] == pytest.approx(1.0) and f["object_model"] == pytest.approx(1.0)
    assert sum(f.values()) == pytest.approx(2.5)


def test_an_unknown_wait_is_refused():
    with pytest.raises(ValueError, match="unknown wait"):
        LatencyLedger().blocked("cpu", 0.0)
