"""``reisom reconstruct`` refuses a result its input cannot support: a synthetic bag whose hand estimator saw the
hand in one frame only exits 3 naming the hand-coverage gate and ``--accept-poor``, writes the result directory
with the failed gate in summary.json; ``--accept-poor`` exits 0 with the result flagged. The clean bag's quality
block is in summary.json and on the console (test_ros_reconstruct covers its exit 0); thresholds as config values:
tests/quality."""

from __future__ import annotations

import json
import re
from pathlib import Path

import numpy as np
import pytest

from cli_helpers import FAST_OPTIMIZER, reisom

pytestmark = [pytest.mark.ros, pytest.mark.slow]


@pytest.fixture(scope="module")
def unseen_hand_dir(tmp_path_factory) -> Path:
    """12 frames; the hand estimates valid in one frame only (the manipulating hand lost, as in issue 12)."""
    synth = pytest.importorskip("reisom_core.synth")
    out = tmp_path_factory.mktemp("unseen_hand")
    seq = synth.generate_sequence(synth.SynthConfig(object="box", frames=12, width=96, height=72, task="lift",
                                                    seed=2, hand_model="open"))
    valid = np.zeros(seq.gt.num_frames, bool)
    valid[int(np.flatnonzero(seq.perception.hand.valid)[0])] = True
    seq.perception.hand.valid = valid
    synth.write_synth_dir(out, seq)
    return out


def test_unseen_hand_exits_3_and_accept_poor_flags_it(unseen_hand_dir, tmp_path):
    bag = str(unseen_hand_dir / "input.mcap")
    out = tmp_path / "poor"
    proc = reisom("reconstruct", bag, "--out", str(out), "--in-process", *FAST_OPTIMIZER)
    assert proc.returncode == 3, proc.stderr[-3000:]
    assert "hand_coverage" in proc.stderr and "--accept-poor" in proc.stderr, proc.stderr[-2000:]
    assert re.search(r"seen in [01] of the \d+ interaction frames", proc.stderr) and "Traceback" not in proc.stderr
    assert "FAIL hand coverage" in proc.stdout
    summary = json.loads((out / "summary.json").read_text())
    q = summary["quality"]
    assert q["passed"] is False and q["accepted_poor"] is False
    assert "hand_coverage" in [f["gate"] for f in q["failures"]]
    with np.load(out / "trajectory.npz") as npz:
        assert npz["frame_valid"].shape == (12,) and not npz["frame_valid"].all()

    accepted = tmp_path / "accepted"
    proc = reisom("reconstruct", bag, "--out", str(accepted), "--in-process", "--accept-poor", *FAST_OPTIMIZER)
    assert proc.returncode == 0, proc.stderr[-3000:]
    q = json.loads((accepted / "summary.json").read_text())["quality"]
    assert q["passed"] is False and q["accepted_poor"] is True
    assert "POOR, accepted" in proc.stdout

