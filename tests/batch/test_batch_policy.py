"""The batch driver's policy with the plain-loop engine and a scripted item function: what is retried, what is
final, what a rerun skips, and which items ask Ray for a GPU."""

from __future__ import annotations

import json

import pytest

from reisom_core.batch import load_items
from reisom_core.errors import InputError

batch = pytest.importorskip("reisom_nodes.batch")


@pytest.fixture
def items(tmp_path):
    for name in ("a", "b", "c"):
        (tmp_path / f"{name}.mcap").write_bytes(name.encode() * 10)
    return load_items([tmp_path / "a.mcap", tmp_path / "b.mcap", tmp_path / "c.mcap"])


def _scripted(script: dict[str, list[str]], calls: list[tuple[str, int]]):
    """run_item stand-in: item name -> statuses of its successive attempts; 'done' writes a real done folder."""
    from reisom_core.batch import ItemOutcome, mark_done

    def run_item(item, out_dir, key, reconstruct_args, timeout_s, attempt=1):
        name = item["input"].rsplit("/", 1)[-1][0]
        calls.append((name, attempt))
        status = script[name][attempt - 1]
        outcome = ItemOutcome(item["id"], item["input"], status, attempts=attempt, key=key,
                              message="" if status == "done" else f"{status} on attempt {attempt}")
        if status == "done":
            folder = batch.Path(out_dir) / batch.ITEMS_DIR / item["id"]
            folder.mkdir(parents=True)
            (folder / "trajectory.npz").write_bytes(b"x")
            (folder / "summary.json").write_text("{}")
            outcome.result_dir = str(folder)
            mark_done(folder, key, outcome)
        return outcome.to_json()

    return run_item


def test_lost_items_are_retried_input_errors_are_not(items, tmp_path, monkeypatch):
    calls: list[tuple[str, int]] = []
    monkeypatch.setattr(batch, "run_item", _scripted({"a": ["lost", "done"], "b": ["input_error"],
                                                      "c": ["failed", "failed", "failed"]}, calls))
    options = batch.BatchOptions(engine="loop", retry=2, merge=False, progress=False)
    report = batch.run_batch(items, tmp_path / "out", options)
    assert sorted(calls) == [("a", 1), ("a", 2), ("b", 1), ("c", 1), ("c", 2), ("c", 3)]
    rows = {o.item_id[0]: o for o in report.items.values()}
    assert rows["a"].status == "done" and rows["a"].attempts == 2
    assert rows["b"].status == "input_error" and rows["b"].attempts == 1
    assert rows["c"].status == "failed" and rows["c"].attempts == 3 and "attempt 3" in rows["c"].message
    on_disk = json.loads((tmp_path / "out" / "batch.json").read_text())
    assert on_disk["counts"] == {"done": 1, "input_error": 1, "failed": 1}

    calls.clear()  # a rerun redoes only what has no result
    monkeypatch.setattr(batch, "run_item", _scripted({"b": ["input_error"], "c": ["done"]}, calls))
    report = batch.run_batch(items, tmp_path / "out", batch.BatchOptions(engine="loop", retry=0, merge=False,
                                                                         progress=False))
    assert sorted(calls) == [("b", 1), ("c", 1)]
    assert report.counts() == {"skipped": 1, "input_error": 1, "done": 1}


def test_one_batch_at_a_time_per_directory(items, tmp_path):
    out = tmp_path / "out"
    out.mkdir()
    holder = batch._lock(out)
    try:
        with pytest.raises(InputError, match="another reisom batch is writing"):
            batch.run_batch(items, out, batch.BatchOptions(engine="loop", progress=False))
    finally:
        holder.close()


@pytest.mark.parametrize("args, gpu", [([], False), (["--backend", "cpu"], False), (["--backend", "foundation"], True),
                                       (["--backend", "hand=haptic"], True), (["--backend", "mask=csrt"], False)])
def test_items_ask_for_a_gpu_only_when_a_stage_uses_a_foundation_model(args, gpu):
    assert batch.needs_gpu(args) is gpu


def test_abandoned_staging_of_ended_runs_is_removed_and_live_ones_kept(tmp_path):
    """A stopped batch sweeps its items' staging folders: an ended owner's goes, a live process's stays."""
    import subprocess
    import sys

    from reisom_nodes.offline import remove_abandoned_staging

    ended = subprocess.run([sys.executable, "-c", "import os; print(os.getpid())"], capture_output=True, text=True)
    dead_pid = int(ended.stdout)
    live = subprocess.Popen([sys.executable, "-c", "import time; time.sleep(60)"])
    try:
        dead_dir = tmp_path / f".s0_input-d2bf.v1.{dead_pid}-0i0qx.tmp"
        live_dir = tmp_path / f".s1_input-77aa.{live.pid}-9zz1k.tmp"
        for d in (dead_dir, live_dir):
            (d / "result").mkdir(parents=True)
        keep = tmp_path / "s2"  # a finished item
        keep.mkdir()
        assert remove_abandoned_staging(tmp_path) == [dead_dir]
        assert not dead_dir.exists() and live_dir.is_dir() and keep.is_dir()
    finally:
        live.kill()
        live.wait()
    assert remove_abandoned_staging(tmp_path, wait_s=5.0) == [live_dir]
