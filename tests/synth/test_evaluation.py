"""``reisom evaluate`` logic: a reconstruction equal to the ground truth (in another world frame) scores zero pose
error; the HaPTIC-like input row shows the simulated errors; the CLI writes the documented JSON."""

from __future__ import annotations

import json

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from reisom_core.evaluation import evaluate_against_gt
from reisom_core.metrics import METRIC_KEYS
from reisom_core.types import HandTrajectory, ReconstructionResult


def _perfect_result(hand_model, gt, T_res_gt: np.ndarray) -> ReconstructionResult:
    """The ground truth, expressed in another world frame ``res`` (T_res_gt maps gt-world points to res)."""
    from reisom_core.hand import transform_hand_params
    import torch

    root = hand_model.root_joint(torch.as_tensor(gt.betas, dtype=torch.float32)).numpy().astype(np.float64)
    pose, transl = transform_hand_params(gt.hand_pose, gt.transl, root, T_res_gt)
    return ReconstructionResult(
        stamps_s=gt.stamps_s, hand=HandTrajectory(gt.side, pose, gt.betas, transl, "world"),
        T_world_obj=T_res_gt @ gt.T_world_obj, T_world_cam=T_res_gt @ gt.T_world_cam, T_world_scene=np.eye(4),
        grasp_frame=gt.grasp_frame, stage=gt.stage, observed=gt.visible, hand_model=gt.hand_model)


@pytest.fixture(scope="module")
def T_res_gt():
    T = np.eye(4)
    T[:3, :3] = Rotation.from_rotvec([0.1, -0.3, 0.8]).as_matrix()
    T[:3, 3] = [0.2, -0.1, 0.05]
    return T


@pytest.mark.parametrize("align", ["object", "camera"])
def test_perfect_reconstruction_scores_zero(hand_model, small_seq, T_res_gt, align):
    gt = small_seq.gt
    rows = evaluate_against_gt(gt, small_seq.perception.hand, _perfect_result(hand_model, gt, T_res_gt),
                               hand_model=hand_model, align=align)
    assert set(rows) == {"input", "dagger", "reisom", "reisom_common"}
    r = rows["reisom"]
    assert set(r) == set(METRIC_KEYS)
    assert r["mpjpe_mm"] < 0.05 and r["mrpe_mm"] < 0.05
    assert r["id_max_mm"] < 1.0 and r["iv_max_cm3"] < 0.05  # the GT grasp does not penetrate
    assert np.isfinite(r["jm"])
    # The input row carries the simulated errors; it has no object (IV/ID undefined, the paper's "-").
    assert rows["input"]["mpjpe_mm"] > 2.0 and rows["input"]["mrpe_mm"] > 1.0
    assert np.isnan(rows["input"]["iv_mean_cm3"]) and np.isnan(rows["dagger"]["mrpe_mm"])
    assert rows["dagger"]["mpjpe_mm"] == pytest.approx(rows["input"]["mpjpe_mm"])


def test_reisom_common_scores_the_input_frames_aligned_at_the_input_first_frame(hand_model, small_seq, T_res_gt):
    """A reconstruction equal to the ground truth except in the first visible frames, which the estimator missed:
    the paper's row (aligned at the first visible frame) carries that frame's error into every frame; the row on
    the input's frames (aligned at its first estimate) does not, and is the one comparable with the input row."""
    import dataclasses

    gt = small_seq.gt
    vis = np.asarray(gt.visible, bool)
    t0 = int(np.flatnonzero(vis)[0])
    hand = small_seq.perception.hand
    valid = np.asarray(hand.valid, bool).copy()
    valid[: t0 + 2] = False  # the estimator missed the first two visible frames
    assert (vis & valid).any()
    hand = dataclasses.replace(hand, valid=valid)
    res = _perfect_result(hand_model, gt, T_res_gt)
    tr = res.hand.transl.copy()
    tr[t0:t0 + 2] += T_res_gt[:3, :3] @ np.array([0.05, 0.0, 0.0])  # 5 cm off where nothing was estimated
    res = dataclasses.replace(res, hand=dataclasses.replace(res.hand, transl=tr))
    rows = evaluate_against_gt(gt, hand, res, hand_model=hand_model)
    n_vis = int(vis.sum())
    # aligned at t0, every visible frame but the two shifted ones is 50 mm off
    assert rows["reisom"]["mrpe_mm"] == pytest.approx(50.0 * (n_vis - 2) / n_vis, rel=1e-3)
    assert rows["reisom_common"]["mrpe_mm"] < 0.05
    assert rows["reisom_common"]["mpjpe_mm"] < 0.05 and rows["reisom"]["mpjpe_mm"] < 0.05  # root-aligned


def test_cli_evaluate_json(tmp_path, hand_model, small_seq, T_res_gt):
    from reisom_core.io.results import write_result_dir
    from reisom_core.synth import save_gt
    from reisom_nodes.cli.main import main

    gt = small_seq.gt
    res_dir = tmp_path / "result"
    write_result_dir(res_dir, _perfect_result(hand_model, gt, T_res_gt), small_seq.perception)
    gt_path = save_gt(tmp_path / "gt.npz", gt)
    out = tmp_path / "metrics.json"
    assert main(["evaluate", str(res_dir), "--gt", str(gt_path), "--json", str(out)]) == 0
    data = json.loads(out.read_text(), parse_constant=lambda c: pytest.fail(f"non-JSON constant {c}"))
    assert set(data["reisom"]) == set(METRIC_KEYS) and set(data["input"]) == set(METRIC_KEYS)
    assert data["reisom"]["mpjpe_mm"] < 0.05
    assert data["input"]["iv_mean_cm3"] is None  # strict JSON: NaN -> null
    assert main(["evaluate", str(tmp_path / "nope"), "--gt", str(gt_path)]) == 2


def test_a_fused_object_models_own_frame_turns_the_hand_under_the_object_alignment_not_the_camera_one(
        hand_model, small_seq, T_res_gt):
    """``reisom bench live``'s metrics: the live graph fuses its object model, whose object frame is its own (a
    rotation R from the ground truth mesh's). The object alignment (frame 0's object pose) then turns the whole
    reconstruction by R, and MPJPE (root-aligned only) with it; the camera-aligned figures the bench also reports
    do not depend on the model's frame. (Live vs offline MPJPE on the bench's mug differed by this: both ~140-170
    deg off the ground truth's frame at their first frame, docs/live.md.)"""
    import dataclasses

    from reisom_nodes.cli.bench.live import _metrics_on

    gt = small_seq.gt
    res = _perfect_result(hand_model, gt, T_res_gt)
    R_model = np.eye(4)
    R_model[:3, :3] = Rotation.from_rotvec([0.0, 0.0, 2.6]).as_matrix()  # the model's frame: 149 deg about z
    res = dataclasses.replace(res, T_world_obj=res.T_world_obj @ R_model)
    stamps = np.round(np.asarray(gt.stamps_s) * 1e9).astype(np.int64)
    by_object = _metrics_on(gt, res, stamps)
    by_camera = _metrics_on(gt, res, stamps, "camera")
    assert by_camera["mpjpe_mm"] < 0.05 and by_camera["mrpe_mm"] < 0.05
    assert by_object["mpjpe_mm"] > 20.0
