"""The grasping stage's stationary-start check: an approach that penetrates nothing is already the minimum of
lambda5 L_sdf + lambda6 L_sm + lambda7 L_reg (L_reg's unsquared norms grow linearly from the start), so no Adam
step is spent on it and the result is what Adam would return; an approach pushed into the object is not, and is
optimized out of it."""

from __future__ import annotations

import numpy as np
import torch

from reisom_core.geometry import se3
from reisom_core.geometry.sdf import SdfGrid
from reisom_core.optim import ReconstructConfig
from reisom_core.optim.fast_hand import FastHand
from reisom_core.optim.grasping import optimize_grasping


def _approach(gt):
    G = np.arange(gt.grasp_frame + 1)
    rng = np.random.default_rng(2)
    pose = gt.hand_pose_scene[G] + rng.normal(0.0, 0.01, (G.size, 48))
    transl = gt.transl_scene[G] + rng.normal(0.0, 0.001, (G.size, 3))
    s = gt.sequence
    grid = SdfGrid.from_mesh(np.asarray(s.obj.vertices_obj, np.float64), np.asarray(s.obj.faces, np.int64),
                             resolution=48, padding_m=0.03)
    return pose, transl, se3.invert_T(gt.T_scene_obj[0]), grid.sample


def test_a_non_penetrating_approach_is_left_as_it_is_without_steps(hand_model, gt_sequence):
    pose, transl, T_obj_scene, sdf = _approach(gt_sequence)
    fast = FastHand(hand_model, torch.zeros(10, dtype=hand_model.v_template.dtype))
    cfg = ReconstructConfig().grasping
    cfg.steps = 150
    res = optimize_grasping(fast, pose, transl, T_obj_scene, sdf, cfg)
    assert res.report.stationary_start and res.report.steps == 0
    assert res.initial_losses["sdf"] < 1e-3  # at most the grasp frame touching the box
    assert np.array_equal(res.hand_pose, pose.astype(np.float32).astype(np.float64))
    # Adam from the same start finds nothing lower: the check only saves its steps
    cfg.skip_stationary_start = False
    run = optimize_grasping(fast, pose, transl, T_obj_scene, sdf, cfg)
    assert run.report.steps > 0 and not run.report.stationary_start
    assert run.losses["total"] >= res.losses["total"] * (1 - 1e-3)
    assert np.abs(run.transl - res.transl).max() < 1e-3


def test_an_approach_pushed_into_the_object_is_optimized_out_of_it(hand_model, gt_sequence):
    pose, transl, T_obj_scene, sdf = _approach(gt_sequence)
    transl = transl.copy()
    transl[-4:, 2] -= 0.015  # the last approach frames 1.5 cm down into the box
    fast = FastHand(hand_model, torch.zeros(10, dtype=hand_model.v_template.dtype))
    cfg = ReconstructConfig().grasping
    cfg.steps = 150
    res = optimize_grasping(fast, pose, transl, T_obj_scene, sdf, cfg)
    assert not res.report.stationary_start and res.report.steps > 0
    assert res.initial_losses["sdf"] > 0.0
    assert res.losses["sdf"] < 0.5 * res.initial_losses["sdf"]
