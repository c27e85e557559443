"""Per-frame error curves against a ground truth: their means reproduce the benchmark table's MRPE, a known
offset of the reconstruction shows up frame by frame, and the figure is written."""

import numpy as np

from reisom_core.evaluation import evaluate_result_dir
from reisom_core.synth.sequence import GroundTruth, save_gt
from reisom_core.viz import per_frame_errors_vs_gt, plot_per_frame_errors


def _gt_from_demo(demo, offset):
    res, seq = demo.result, demo.sequence
    T = res.num_frames
    joints = res.hand.joints + offset[:, None]
    return GroundTruth(
        intrinsics=seq.intrinsics, stamps_s=res.stamps_s, T_world_cam=res.T_world_cam, object_name="cube",
        obj_vertices=demo.cube_vertices, obj_faces=demo.cube_faces, obj_vertex_colors=np.full((8, 3), 0.5),
        T_world_obj=res.T_world_obj, hand_model=res.hand_model, side="right", betas=res.hand.betas,
        hand_pose=res.hand.hand_pose, transl=res.hand.transl + offset, joints_world=joints,
        visible=np.ones(T, bool), hand_occluded=np.zeros(T), grasp_frame=res.grasp_frame, stage=res.stage,
        task="lift", seed=0, profile="test", config_json="{}", input_hand_pose_cam=seq.hand.hand_pose,
        input_transl_cam=seq.hand.transl_cam, input_betas=seq.hand.betas, input_valid=seq.hand.valid)


def test_error_curves_match_table_and_known_offset(viz_demo, tmp_path):
    T = viz_demo.result.num_frames
    offset = np.zeros((T, 3))
    offset[:, 0] = 0.002 * np.arange(T)  # the ground-truth wrist drifts 2 mm a frame away from the result
    gt_path = save_gt(tmp_path / "gt.npz", _gt_from_demo(viz_demo, offset))
    rows, stamps, grasp = per_frame_errors_vs_gt(viz_demo.result_dir, gt_path)
    np.testing.assert_allclose(rows["reisom"]["root_error_mm"], 2.0 * np.arange(T), atol=1e-3)
    table = evaluate_result_dir(viz_demo.result_dir, gt_path)
    for row in ("input", "reisom"):
        np.testing.assert_allclose(np.nanmean(rows[row]["root_error_mm"]), table[row]["mrpe_mm"], rtol=1e-6)
    assert rows["reisom"]["penetration_mm"].shape == (T,) and np.all(rows["reisom"]["penetration_mm"] >= 0)
    assert grasp == viz_demo.result.grasp_frame and len(stamps) == T
    png = plot_per_frame_errors(rows, tmp_path / "errors.png", stamps_s=stamps, grasp_frame=grasp)
    assert png.stat().st_size > 10_000
