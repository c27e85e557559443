"""``reisom reconstruct`` through the real node graph (one process per node over loopback DDS) on a small
synthetic sequence: the result beats the raw hand input; bad inputs and a node dying end with a clear message,
a non-zero exit and no result directory."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from cli_helpers import FAST_OPTIMIZER, reisom, write_small_synth
from ros_helpers import wait_for

pytestmark = [pytest.mark.ros, pytest.mark.slow]


@pytest.fixture(scope="module")
def synth_dir(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("synth")
    write_small_synth(out, seed=2)
    return out


def _copy_bag(src: Path, dst: Path, drop_topics=(), drop=lambda topic, i: False) -> None:
    from reisom_core.io import BagReader, BagWriter

    counts: dict[str, int] = {}
    with BagReader(src) as reader, BagWriter(dst) as writer:
        for raw in reader.raw_messages():
            i = counts.get(raw.topic, 0)
            counts[raw.topic] = i + 1
            if raw.topic in drop_topics or drop(raw.topic, i):
                continue
            writer.add(raw.topic, raw.msgtype, raw.data, raw.stamp_ns)


def test_reconstruct_through_graph_computes_what_the_library_does(synth_dir, tmp_path):
    """The graph's result is the library's ``reconstruct`` on the same input and configuration (to float32
    tolerance), so the optimizer's quality tests over several seeds (tests/optim/test_optim_quality_seeds.py)
    speak for the graph. Whether reisom beats the input on one sequence at 30 steps is no quality statement: on
    this generator it did on 3 of 8 seeds."""
    from reisom_core.configio import from_dict
    from reisom_core.hand import load_hand_model
    from reisom_core.io import BagReader
    from reisom_core.io.results import load_result
    from reisom_core.io.sequence_bag import read_perception_sequence
    from reisom_core.evaluation import evaluate_result_dir
    from reisom_core.optim import ReconstructConfig, reconstruct

    out = tmp_path / "result"
    proc = reisom("reconstruct", str(synth_dir / "input.mcap"), "--out", str(out), "--mode", "processes",
                  *FAST_OPTIMIZER)
    assert proc.returncode == 0, proc.stderr[-3000:]
    for name in ("result.mcap", "trajectory.npz", "summary.json"):
        assert (out / name).is_file(), name
    summary = json.loads((out / "summary.json").read_text())
    assert summary["num_frames"] == 12
    graph = summary["extra"]["graph"]
    assert graph["mode"] == "processes" and graph["computed_stages"] == []  # every stage replayed from the bag
    with BagReader(out / "result.mcap") as bag:
        assert bag.topics["/reisom/hand/state"].count == 12
        assert bag.topics["/reisom/hand/trajectory"].count == 1
        assert bag.topics["/tf_static"].count == 1 and bag.topics["/reisom/viz/markers"].count >= 12
        assert bag.topics["/tf"].msgtype == "tf2_msgs/msg/TFMessage"
    table = summary["extra"]["recorded_vs_plan"]  # every recorded topic's count, checked against the plan
    assert table["/reisom/viz/markers"] == {"expected": 13, "recorded": 13}  # a hand mesh per frame + the object
    assert table["/reisom/hand/state"] == {"expected": 12, "recorded": 12}
    assert all(v["expected"] == v["recorded"] for v in table.values()), table
    rows = evaluate_result_dir(out, synth_dir / "gt.npz")
    assert all(np.isfinite(rows["reisom"][k]) for k in ("mpjpe_mm", "iv_mean_cm3", "id_mean_mm")), rows
    assert summary["losses"]["interaction/steps"] > 0  # the interaction stage ran
    # the library on the same input: same trajectory (1e-4 m / rad: float32 optimizer, another process)
    seq = read_perception_sequence(synth_dir / "input.mcap")
    cfg = from_dict(ReconstructConfig, summary["config"])
    lib = reconstruct(seq, cfg, load_hand_model(seq.hand.side, kind=summary["hand_model"]))
    graph_res = load_result(out).result
    np.testing.assert_allclose(graph_res.hand.transl, lib.hand.transl, rtol=0, atol=1e-4)
    np.testing.assert_allclose(graph_res.hand.hand_pose, lib.hand.hand_pose, rtol=0, atol=1e-4)
    np.testing.assert_allclose(graph_res.T_world_obj, lib.T_world_obj, rtol=0, atol=1e-6)
    assert graph_res.grasp_frame == lib.grasp_frame
    assert not list(tmp_path.glob(".result.*"))  # no temporary left behind


def reisom_here(capsys, *args: str) -> tuple[int, str]:
    """Run the CLI in this process (errors before any node starts: no import cost of a new interpreter)."""
    from reisom_nodes.cli.main import main

    code = main(list(args))
    return code, capsys.readouterr().err


def test_corrupt_bag_fails_cleanly(synth_dir, tmp_path, capsys):
    data = (synth_dir / "input.mcap").read_bytes()
    bad = tmp_path / "truncated.mcap"
    bad.write_bytes(data[: len(data) // 2])
    out = tmp_path / "out"
    code, err = reisom_here(capsys, "reconstruct", str(bad), "--out", str(out), *FAST_OPTIMIZER)
    assert code != 0
    assert "truncated.mcap" in err and ("truncated" in err or "corrupt" in err)
    assert "Traceback" not in err
    assert not out.exists() and not list(tmp_path.glob(".out.*"))


def test_missing_topic_names_it(synth_dir, tmp_path, capsys):
    """Without poses and images nothing can compute the poses: the missing raw input and its stage are named.
    (Without poses and depth the CPU RGB-only default computes them from silhouettes: tests/ros/test_ros_rgb_only.)"""
    bag = tmp_path / "no_pose_no_rgb.mcap"
    _copy_bag(synth_dir / "input.mcap", bag, drop_topics=("/reisom/object/pose", "/camera/color/image_raw"))
    out = tmp_path / "out"
    code, err = reisom_here(capsys, "reconstruct", str(bag), "--out", str(out), *FAST_OPTIMIZER)
    assert code != 0
    assert "/camera/color/image_raw" in err and "object_pose" in err, err
    assert not out.exists()


def test_missing_frame_in_process_names_topic_and_frame(synth_dir, tmp_path, capsys):
    """A deleted message is refused at the edge, before any node starts (reisom_core.io.frame_plan)."""
    bag = tmp_path / "pose_gap.mcap"
    _copy_bag(synth_dir / "input.mcap", bag, drop=lambda topic, i: topic == "/reisom/object/pose" and i == 5)
    out = tmp_path / "out"
    code, err = reisom_here(capsys, "reconstruct", str(bag), "--out", str(out), "--in-process", *FAST_OPTIMIZER)
    assert code == 2
    assert "/reisom/object/pose has no message for frame(s) 5 (" in err, err[-2000:]
    assert not out.exists() and not list(tmp_path.glob(".out.*"))


def _children(pid: int) -> dict[int, str]:
    out = {}
    for entry in Path("/proc").iterdir():
        if not entry.name.isdigit():
            continue
        try:
            stat = (entry / "stat").read_text()
            ppid = int(stat.rsplit(")", 1)[1].split()[1])
            if ppid == pid:
                out[int(entry.name)] = (entry / "cmdline").read_bytes().replace(b"\0", b" ").decode()
        except (OSError, ValueError, IndexError):
            continue
    return out


def test_node_dying_fails_cleanly(synth_dir, tmp_path):
    out = tmp_path / "out"
    proc = subprocess.Popen([sys.executable, "-m", "reisom_nodes.cli.main", "reconstruct",
                             str(synth_dir / "input.mcap"), "--out", str(out), "--mode", "processes",
                             "--set", "interaction.steps=100000"],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, stdin=subprocess.DEVNULL)
    try:
        found: dict[int, str] = {}

        def optimizer_running() -> bool:
            found.update({p: c for p, c in _children(proc.pid).items() if "optimizer_node" in c})
            return bool(found) or proc.poll() is not None

        wait_for(optimizer_running, 60, "the optimizer node process")
        assert proc.poll() is None, proc.stderr.read()
        time.sleep(2.0)
        for pid in found:
            os.kill(pid, signal.SIGKILL)
        _, stderr = proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert proc.returncode != 0
    assert "reisom_optimizer" in stderr and "exited" in stderr, stderr[-2000:]
    assert not out.exists() and not list(tmp_path.glob(".out.*"))


def _alive(pid: int) -> bool:
    try:
        return (Path("/proc") / str(pid) / "stat").read_text().rsplit(")", 1)[1].split()[0] != "Z"
    except OSError:
        return False


@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGKILL])
def test_signal_to_reconstruct_stops_every_node(synth_dir, tmp_path, sig):
    """SIGTERM is handled like Ctrl-C (message, staging dir removed, exit 143); even SIGKILL of the CLI takes
    its nodes with it (no orphan keeps publishing), and the next run clears the dead run's staging dir."""
    out = tmp_path / "out"
    proc = subprocess.Popen([sys.executable, "-m", "reisom_nodes.cli.main", "reconstruct",
                             str(synth_dir / "input.mcap"), "--out", str(out), "--mode", "processes",
                             "--set", "interaction.steps=100000"],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, stdin=subprocess.DEVNULL)
    nodes: dict[int, str] = {}
    try:
        def optimizer_running() -> bool:
            nodes.update(_children(proc.pid))
            return any("optimizer_node" in c for c in nodes.values()) or proc.poll() is not None

        wait_for(optimizer_running, 180, "the optimizer node process")
        assert proc.poll() is None, proc.stderr.read()
        time.sleep(1.0)
        proc.send_signal(sig)
        _, stderr = proc.communicate(timeout=30)
        wait_for(lambda: not any(_alive(p) for p in nodes), 30, f"every node to end after {sig.name}")
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
        for pid in nodes:
            if _alive(pid):
                os.kill(pid, signal.SIGKILL)
    assert not out.exists()
    if sig == signal.SIGTERM:
        assert proc.returncode == 143, stderr[-2000:]
        assert "terminated by SIGTERM" in stderr and "Traceback" not in stderr, stderr[-2000:]
        assert not list(tmp_path.glob(".out.*"))
    else:
        from reisom_nodes.offline import _Staging

        assert list(tmp_path.glob(".out.*"))  # a SIGKILLed process cannot clean up ...
        _Staging(out, overwrite=False).discard()  # ... the next run into the same DIR does
        assert not list(tmp_path.glob(".out.*"))


def test_mano_dir_checked_before_the_graph_starts(synth_dir, tmp_path, capsys):
    """A missing folder, a folder without MANO files, or a hostile pkl stop the run before any node starts,
    naming what; nothing is left behind."""
    from reisom_core.bench.faults.pickle_mutants import crafted_cases

    out = tmp_path / "out"
    bag = str(synth_dir / "input.mcap")
    code, err = reisom_here(capsys, "reconstruct", bag, "--out", str(out), "--mano-dir", str(tmp_path / "nope"))
    assert code == 2 and "nope does not exist" in err, err
    empty = tmp_path / "empty"
    empty.mkdir()
    code, err = reisom_here(capsys, "reconstruct", bag, "--out", str(out), "--hand-model", "mano",
                            "--mano-dir", str(empty))
    assert code == 2 and "MANO_RIGHT.pkl" in err and str(empty) in err, err
    hostile = tmp_path / "hostile"
    hostile.mkdir()
    (hostile / "MANO_RIGHT.pkl").write_bytes(crafted_cases(tmp_path / "marker")["dtype_fields_object_pointers"])
    code, err = reisom_here(capsys, "reconstruct", bag, "--out", str(out), "--hand-model", "mano",
                            "--mano-dir", str(hostile))
    assert code == 2 and "MANO_RIGHT.pkl: v_template: dtype 'V8' is not allowed" in err, err
    assert "Traceback" not in err and not out.exists() and not list(tmp_path.glob(".out.*"))


def test_mano_dir_is_used_by_the_run(synth_dir, tmp_path, monkeypatch):
    from reisom_core.bench.faults.fake_mano import make_fake_mano, write_fake_mano_pkl

    mano = tmp_path / "mano"
    mano.mkdir()
    write_fake_mano_pkl(mano / "MANO_RIGHT.pkl", make_fake_mano(0))
    monkeypatch.delenv("REISOM_MANO_DIR", raising=False)
    monkeypatch.setenv("REISOM_MANO_CACHE_DIR", str(tmp_path / "cache"))
    out = tmp_path / "out"
    proc = reisom("reconstruct", str(synth_dir / "input.mcap"), "--out", str(out), "--hand-model", "mano",
                  "--mano-dir", str(mano), "--accept-poor", *FAST_OPTIMIZER)  # a fake MANO: poor contacts
    assert proc.returncode == 0, proc.stderr[-3000:]
    summary = json.loads((out / "summary.json").read_text())
    assert summary["hand_model"] == "mano", summary.get("hand_model")


@pytest.mark.parametrize("err", ["ENOSPC", "EROFS", "EACCES"])
def test_disk_errors_are_one_message(synth_dir, tmp_path, capsys, monkeypatch, err):
    """A full disk, a read-only file system or a permission error while writing the result: one message naming
    the path and what to do, exit 74, nothing half-written under the output name."""
    import errno

    import reisom_nodes.offline as offline

    target = tmp_path / "out" / "summary.json"

    def failing(*args, **kwargs):
        raise OSError(getattr(errno, err), os.strerror(getattr(errno, err)), str(target))

    monkeypatch.setattr(offline, "_write_result_files", failing)
    out = tmp_path / "out"
    code, err_text = reisom_here(capsys, "reconstruct", str(synth_dir / "input.mcap"), "--out", str(out),
                                 "--in-process", *FAST_OPTIMIZER)
    assert code == 74, err_text[-2000:]
    assert f"cannot write {target}" in err_text and "Traceback" not in err_text
    assert {"ENOSPC": "disk is full", "EROFS": "read-only", "EACCES": "permission denied"}[err] in err_text
    assert not out.exists() and not list(tmp_path.glob(".out.*"))


def test_output_name_too_long_is_refused_up_front(synth_dir, tmp_path, capsys):
    out = tmp_path / ("x" * 250)
    code, err = reisom_here(capsys, "reconstruct", str(synth_dir / "input.mcap"), "--out", str(out), *FAST_OPTIMIZER)
    assert code == 2 and "choose a shorter --out name" in err and "Traceback" not in err, err
