"""Determinism: the same input and configuration give a byte-identical trajectory.npz, run after run (separate
processes, object poses recomputed by the ICP tracker, more threads offered than the machine has cores)."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

pytestmark = [pytest.mark.ros, pytest.mark.slow]

FAST = ["--set", "interaction.steps=30", "--set", "grasping.steps=30", "--set", "sdf_resolution=32"]


@pytest.fixture(scope="module")
def synth_bag(tmp_path_factory) -> Path:
    synth = pytest.importorskip("reisom_core.synth")
    out = tmp_path_factory.mktemp("synth_det")
    seq = synth.generate_sequence(synth.SynthConfig(object="box", frames=12, width=96, height=72, task="lift",
                                                    seed=3, hand_model="open"))
    synth.write_synth_dir(out, seq)
    return out / "input.mcap"


def _reconstruct(bag: Path, out: Path) -> dict:
    # OMP_NUM_THREADS=4 on 2 cores: a result that depends on the order threads finish in shows up here
    env = dict(os.environ, OMP_NUM_THREADS="4", ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST")
    proc = subprocess.run([sys.executable, "-m", "reisom_nodes.cli.main", "reconstruct", str(bag), "--out", str(out),
                           "--in-process", "--recompute", "object_pose", *FAST], capture_output=True, text=True,
                          timeout=400, stdin=subprocess.DEVNULL, env=env)
    assert proc.returncode == 0, proc.stderr[-3000:]
    return json.loads((out / "summary.json").read_text())


def test_reconstruct_twice_gives_identical_trajectory_bytes(synth_bag, tmp_path, ros_domain_id):
    first = _reconstruct(synth_bag, tmp_path / "a")
    second = _reconstruct(synth_bag, tmp_path / "b")
    assert "object_pose" in first["extra"]["graph"]["computed_stages"]  # the ICP tracker ran, not the bag's poses
    a, b = (tmp_path / "a" / "trajectory.npz").read_bytes(), (tmp_path / "b" / "trajectory.npz").read_bytes()
    assert a == b, "trajectory.npz differs between two runs on the same input and configuration"
    assert first["losses"] == second["losses"]
