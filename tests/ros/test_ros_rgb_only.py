"""The CPU RGB-only default through the graph: a synthetic static-camera sequence with its depth removed and the
object's mesh given (``reisom synth --rgb-only``) reconstructs on the CPU (GrabCut masks, the static-camera
check, silhouette poses, the resting support plane), its object poses near the truth; the same with a moving
camera stops with a message naming the foundation scene backend."""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest

pytestmark = [pytest.mark.ros, pytest.mark.slow]

FAST = ["--set", "interaction.steps=30", "--set", "grasping.steps=30", "--set", "sdf_resolution=32"]


def reisom(*args: str, timeout: float = 600) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "reisom_nodes.cli.main", *args], capture_output=True, text=True,
                          timeout=timeout, stdin=subprocess.DEVNULL)


def _rgb_only(tmp_path, camera: str, frames: int):
    synth = pytest.importorskip("reisom_core.synth")
    seq = synth.generate_sequence(synth.SynthConfig(object="box", frames=frames, width=320, height=240, task="lift",
                                                    seed=2, hand_model="open", camera=camera))
    bag, _ = synth.write_synth_dir(tmp_path / f"synth_{camera}", seq, given="rgb")
    return bag, seq


def test_rgb_only_static_camera_reconstructs_on_the_cpu(tmp_path):
    from reisom_core import topics as T
    from reisom_core.geometry.se3 import invert_T
    from reisom_core.io import BagReader, convert

    bag, seq = _rgb_only(tmp_path, "static", 12)
    with BagReader(bag) as reader:
        assert T.DEPTH.name not in reader.topics and T.OBJECT_MODEL.name in reader.topics
    out = tmp_path / "res"
    proc = reisom("reconstruct", str(bag), "--out", str(out), "--accept-poor", *FAST)
    assert proc.returncode == 0, proc.stderr[-4000:]
    summary = json.loads((out / "summary.json").read_text())
    graph = summary["extra"]["graph"]
    assert graph["computed_stages"] == ["scene", "mask", "object_pose"]
    assert any("rests on at frame 0" in w for w in summary["warnings"]), summary["warnings"]
    with BagReader(out / "result.mcap") as reader:
        poses = [convert.pose_stamped_to_T(m) for _, _, m in reader.messages(T.OBJECT_POSE.name)]
    g = seq.gt
    T_cam_obj = np.einsum("tij,tjk->tik", invert_T(g.T_world_cam), g.T_world_obj)
    ok = [t for t, P in enumerate(poses) if np.isfinite(P).all()]
    assert len(ok) >= 0.6 * len(poses), len(ok)
    err = np.array([np.linalg.norm(poses[t][:3, 3] - T_cam_obj[t, :3, 3]) if t in ok else np.inf
                    for t in range(len(poses))])
    # before the hand reaches it the box's whole silhouette is seen: its depth from its size, within 2 cm
    # (the grasp hides much of a box this small: there the error grows, which this test does not claim)
    resting = err[:3]
    assert np.isfinite(resting).all() and resting.max() < 0.02, err


def test_rgb_only_moving_camera_is_refused_naming_the_foundation_scene_backend(tmp_path):
    bag, _ = _rgb_only(tmp_path, "moving", 16)
    proc = reisom("reconstruct", str(bag), "--out", str(tmp_path / "res"), *FAST)
    assert proc.returncode != 0
    assert "moving camera" in proc.stderr and "scene=spatracker_v2" in proc.stderr, proc.stderr[-3000:]
    assert not (tmp_path / "res").exists()
