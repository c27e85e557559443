"""``reisom batch`` end to end on Ray: six small synthetic recordings (one corrupt) with two workers give five
results and one named error, a merged five-episode dataset, a rerun that skips the five, and results identical to
the same recordings reconstructed one at a time."""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from cli_helpers import FAST_OPTIMIZER, reisom

pytestmark = [pytest.mark.ros, pytest.mark.slow]
pytest.importorskip("ray")

COMPARED = ("stamps_s", "hand_pose", "transl", "joints_world", "T_world_obj", "T_world_cam", "observed", "stage")


@pytest.fixture(scope="module")
def recordings(tmp_path_factory) -> Path:
    synth = pytest.importorskip("reisom_core.synth")
    root = tmp_path_factory.mktemp("recordings")
    for i, (obj, task) in enumerate((("box", "lift"), ("cylinder", "move"), ("box", "rotate"))):
        seq = synth.generate_sequence(synth.SynthConfig(object=obj, frames=12, width=80, height=60, task=task,
                                                        seed=20 + i, hand_model="open"))
        synth.write_synth_dir(root / f"s{i}", seq)
    shutil.copytree(root / "s1", root / "s1_copy")  # same bytes at another path: another item, same result
    (root / "broken.mcap").write_bytes(b"\x89MCAP0\r\n" + bytes(range(256)) * 4)  # magic, then garbage
    lines = [{"input": "s0/input.mcap", "id": "s0"}, {"input": "s1/input.mcap", "id": "s1"},
             {"input": "s2/input.mcap", "id": "s2", "task": "turn the box"},
             {"input": "s1_copy/input.mcap", "id": "s1_copy"},
             {"input": "s0/input.mcap", "id": "s0_fewer_steps", "set": ["grasping.steps=10"]},
             {"input": "broken.mcap", "id": "broken"}]
    (root / "batch.jsonl").write_text("".join(json.dumps(line) + "\n" for line in lines))
    return root


@pytest.fixture(scope="module")
def first_batch(recordings, tmp_path_factory):
    out = tmp_path_factory.mktemp("batch") / "out"
    proc = reisom("batch", str(recordings / "batch.jsonl"), "--out", str(out), "--workers", "2", "--no-progress",
                  *FAST_OPTIMIZER, timeout=900)
    return proc, out


def _arrays(result_dir: Path) -> dict[str, np.ndarray]:
    with np.load(result_dir / "trajectory.npz") as data:
        return {k: data[k] for k in COMPARED}


def test_five_results_and_one_named_error(first_batch):
    proc, out = first_batch
    assert proc.returncode == 4, proc.stdout[-3000:] + proc.stderr[-3000:]  # finished, one item without result
    report = json.loads((out / "batch.json").read_text())
    assert report["counts"] == {"done": 5, "input_error": 1}, report["items"]
    assert report["engine"]["engine"] == "ray" and report["engine"]["workers"] == 2
    rows = {r["item_id"]: r for r in report["items"]}
    assert list(rows) == ["s0", "s1", "s2", "s1_copy", "s0_fewer_steps", "broken"]  # input order
    broken = rows["broken"]
    assert broken["exit_code"] == 2 and "broken.mcap" in broken["message"] and broken["attempts"] == 1
    for item_id in ("s0", "s1", "s2", "s1_copy", "s0_fewer_steps"):
        row = rows[item_id]
        assert row["frames"] == 12 and Path(row["result_dir"], "trajectory.npz").is_file()
        assert np.isfinite(row["metrics"]["reisom"]["mpjpe_mm"])  # gt.npz beside each recording was found
    assert not (out / "items" / "broken").exists()
    assert not list((out / "items").glob(".*"))  # no staging folder left behind
    assert "broken" in proc.stdout and "5 done" in proc.stdout


def test_merged_dataset_and_index(first_batch):
    from reisom_core.export import load_lerobot_dataset

    _, out = first_batch
    ds = load_lerobot_dataset(out / "dataset")
    assert ds.info["total_episodes"] == 5 and ds.num_frames == 60
    assert ds.tasks == ["manipulate the object with the hand", "turn the box"]
    assert np.array_equal(ds.data["task_index"].ravel()[24:36], np.ones(12))
    with np.load(out / "index.npz") as index:
        assert list(index["item_id"]) == ["s0", "s1", "s2", "s1_copy", "s0_fewer_steps"]
        assert list(index["frame_offset"]) == [0, 12, 24, 36, 48, 60]
        np.testing.assert_array_equal(index["transl"][12:24], _arrays(out / "items" / "s1")["transl"])


def test_concurrent_items_equal_sequential_runs(first_batch, recordings, tmp_path):
    """Items that ran side by side in the batch give what the same recording gives reconstructed alone."""
    _, out = first_batch
    np.testing.assert_array_equal(_arrays(out / "items" / "s1")["stamps_s"],
                                  _arrays(out / "items" / "s1_copy")["stamps_s"])
    alone = tmp_path / "alone"
    proc = reisom("reconstruct", str(recordings / "s1" / "input.mcap"), "--out", str(alone), *FAST_OPTIMIZER)
    assert proc.returncode == 0, proc.stderr[-3000:]
    for item_id in ("s1", "s1_copy"):
        batch = _arrays(out / "items" / item_id)
        for key, value in _arrays(alone).items():
            np.testing.assert_allclose(batch[key], value, rtol=0, atol=1e-6, err_msg=f"{item_id} {key}")
    # other recordings in the same batch did not leak into this one
    assert not np.allclose(_arrays(out / "items" / "s0")["transl"], _arrays(alone)["transl"], atol=1e-3)


def test_rerun_skips_finished_items(first_batch, recordings):
    _, out = first_batch
    before = {p: p.stat().st_mtime_ns for p in (out / "items").glob("*/trajectory.npz")}
    proc = reisom("batch", str(recordings / "batch.jsonl"), "--out", str(out), "--workers", "2", "--no-progress",
                  *FAST_OPTIMIZER, timeout=900)
    assert proc.returncode == 4, proc.stdout[-3000:] + proc.stderr[-3000:]
    report = json.loads((out / "batch.json").read_text())
    assert report["counts"] == {"skipped": 5, "input_error": 1}
    assert {p: p.stat().st_mtime_ns for p in (out / "items").glob("*/trajectory.npz")} == before
    # another configuration is another result: nothing is skipped then (checked without running it)
    from reisom_core.batch import load_items
    from reisom_nodes.batch import BatchOptions, plan

    items = load_items([recordings / "batch.jsonl"])
    same = BatchOptions(reconstruct_args=["--backend", "cpu", "--hand-model", "auto", "--timeout", "3600.0",
                                          *FAST_OPTIMIZER])
    todo, skipped = plan(items, out, same)
    assert [p.item.item_id for p in todo] == ["broken"] and len(skipped) == 5
    todo, skipped = plan(items, out, BatchOptions(reconstruct_args=same.reconstruct_args + ["--set", "x=1"]))
    assert len(todo) == 6 and not skipped


def _processes_mentioning(text: str) -> list[int]:
    pids = []
    for proc in Path("/proc").iterdir():
        if proc.name.isdigit():
            try:
                if text in (proc / "cmdline").read_bytes().replace(b"\0", b" ").decode(errors="replace"):
                    pids.append(int(proc.name))
            except OSError:
                continue
    return pids


@pytest.mark.parametrize("sig", ["SIGINT", "SIGTERM"])
def test_stopping_a_batch_cancels_running_items_and_a_rerun_continues(recordings, tmp_path, sig):
    import signal
    import time

    out = tmp_path / "out"
    env = {**os.environ, "ROS_AUTOMATIC_DISCOVERY_RANGE": "LOCALHOST"}
    proc = subprocess.Popen([sys.executable, "-m", "reisom_nodes.cli.main", "batch",
                             str(recordings / "s0" / "input.mcap"), str(recordings / "s2" / "input.mcap"),
                             "--out", str(out), "--workers", "1", "--no-progress", *FAST_OPTIMIZER],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, stdin=subprocess.DEVNULL, env=env)
    deadline = time.monotonic() + 300
    while time.monotonic() < deadline and not list((out / "items").glob(".*.tmp")):  # an item's graph is running
        assert proc.poll() is None, proc.communicate()
        time.sleep(0.2)
    proc.send_signal(getattr(signal, sig))
    _, err = proc.communicate(timeout=240)  # cancel grace 30 s + Ray shutdown, on a loaded machine
    assert proc.returncode in (130, 143), err[-3000:]
    report = json.loads((out / "batch.json").read_text())
    assert set(report["counts"]) <= {"interrupted", "done"} and report["counts"].get("interrupted", 0) >= 1
    deadline = time.monotonic() + 30
    while _processes_mentioning(str(out)) and time.monotonic() < deadline:
        time.sleep(0.5)
    assert not _processes_mentioning(str(out)), "a process of the stopped batch is still running"
    deadline = time.monotonic() + 30
    while list((out / "items").glob(".*.tmp")) and time.monotonic() < deadline:
        time.sleep(0.5)
    assert not list((out / "items").glob(".*.tmp"))  # the cancelled item's staging folder is gone
    from reisom_core.batch import load_items
    from reisom_nodes.batch import BatchOptions, plan

    todo, _ = plan(load_items([recordings / "s0" / "input.mcap", recordings / "s2" / "input.mcap"]), out,
                   BatchOptions(reconstruct_args=["--backend", "cpu", "--hand-model", "auto", "--timeout",
                                                  "3600.0", *FAST_OPTIMIZER]))
    assert len(todo) == report["counts"]["interrupted"]  # what did not finish is what a rerun does
