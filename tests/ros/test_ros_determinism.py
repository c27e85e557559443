"""Determinism: the same input and configuration give a byte-identical trajectory.npz, run after run (separate
processes, object poses recomputed by the ICP tracker, more threads offered than the machine has cores)."""

from __future__ import annotations

import json
import os
from pathlib import Path

import pytest

from cli_helpers import FAST_OPTIMIZER, reisom, write_small_synth

pytestmark = [pytest.mark.ros, pytest.mark.slow]


@pytest.fixture(scope="module")
def synth_bag(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("synth_det")
    write_small_synth(out, seed=3)
    return out / "input.mcap"


def _reconstruct(bag: Path, out: Path) -> dict:
    # OMP_NUM_THREADS=4 on 2 cores: a result that depends on the order threads finish in shows up here
    proc = reisom("reconstruct", str(bag), "--out", str(out), "--in-process", "--recompute", "object_pose",
                  *FAST_OPTIMIZER, timeout=400, env=dict(os.environ, OMP_NUM_THREADS="4"))
    assert proc.returncode == 0, proc.stderr[-3000:]
    return json.loads((out / "summary.json").read_text())


def test_reconstruct_twice_gives_identical_trajectory_bytes(synth_bag, tmp_path, ros_domain_id):
    first = _reconstruct(synth_bag, tmp_path / "a")
    second = _reconstruct(synth_bag, tmp_path / "b")
    assert "object_pose" in first["extra"]["graph"]["computed_stages"]  # the ICP tracker ran, not the bag's poses
    a, b = (tmp_path / "a" / "trajectory.npz").read_bytes(), (tmp_path / "b" / "trajectory.npz").read_bytes()
    assert a == b, "trajectory.npz differs between two runs on the same input and configuration"
    assert first["losses"] == second["losses"]
