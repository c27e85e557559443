"""Per-frame error curves of a reconstruction against a synthetic ground truth (gt.npz), input vs reisom: the root
(wrist) position error behind MRPE and the penetration depth into the object, frame by frame, for the plots.

Frames and alignment are ``reisom_core.evaluation``'s (the table's rows): the input hand is placed in the
ground-truth world with the ground-truth cameras; the reconstruction is moved into it by one rigid transform
(``align``). The root error is MRPE's per-frame term (translation aligned at the first visible frame; NaN where the
ground-truth hand is not visible, and for the input also where the estimator gave no estimate, as the table scores
it; ``metrics.per_frame_root_error_mm``); penetration is the deepest hand vertex inside the ground-truth object
(mm, ``metrics.penetration_depth_mm``).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from reisom_core.geometry import se3
from reisom_core.hand import load_hand_model
from reisom_core.io.results import load_result
from reisom_core.metrics import penetration_depth_mm, per_frame_root_error_mm
from reisom_core.evaluation import alignment, input_hand_world
from reisom_core.synth.hand_estimates import hand_forward
from reisom_core.synth.sequence import load_gt
from reisom_core.viz.plots import plot_per_frame_errors


def _penetration_mm(vertices_world: np.ndarray, gt) -> np.ndarray:
    v_obj = np.asarray(se3.transform_points(se3.invert_T(np.asarray(gt.T_world_obj)), vertices_world))
    return np.asarray(penetration_depth_mm(v_obj, (gt.obj_vertices, gt.obj_faces)), dtype=np.float64)


def per_frame_errors_vs_gt(result_dir: str | Path, gt_path: str | Path, align: str = "object"
                           ) -> tuple[dict[str, dict[str, np.ndarray]], np.ndarray, int]:
    """(rows, stamps_s, t*): rows "input" and "reisom" with "root_error_mm" and "penetration_mm" (T,) each, and
    "input, GT wrist" (the table's dagger row) with "penetration_mm" only."""
    gt = load_gt(gt_path)
    files = load_result(result_dir)
    res = files.result
    visible = np.asarray(gt.visible, bool)
    in_model = load_hand_model(gt.side, kind=gt.hand_model)
    v_in, j_in = input_hand_world(in_model, gt, files.input_hand)
    res_model = in_model if res.hand_model == in_model.name else load_hand_model(res.hand.side, kind=res.hand_model)
    v_r, j_r = hand_forward(res_model, res.hand.hand_pose, res.hand.betas, res.hand.transl)
    A = alignment(gt, res, align)
    v_r = v_r @ A[:3, :3].T + A[:3, 3]
    j_r = j_r @ A[:3, :3].T + A[:3, 3]
    offset = gt.joints_world[:, :1] - j_in[:, :1]  # the table's dagger row: input with the GT wrist
    input_scored = visible & np.asarray(files.input_hand.valid, bool)  # the table's input rows: estimated frames
    rows = {"input": {"root_error_mm": per_frame_root_error_mm(j_in[:, 0], gt.joints_world[:, 0], input_scored),
                      "penetration_mm": _penetration_mm(v_in, gt)},
            "input, GT wrist": {"penetration_mm": _penetration_mm(v_in + offset, gt)},
            "reisom": {"root_error_mm": per_frame_root_error_mm(j_r[:, 0], gt.joints_world[:, 0], visible),
                       "penetration_mm": _penetration_mm(v_r, gt)}}
    return rows, np.asarray(gt.stamps_s), int(gt.grasp_frame)


def plot_errors_vs_gt(result_dir: str | Path, gt_path: str | Path, out_png: str | Path, align: str = "object"
                      ) -> Path:
    """The per-frame error figure (root error and penetration over time, input vs reisom) as a PNG."""
    rows, stamps, grasp = per_frame_errors_vs_gt(result_dir, gt_path, align)
    return plot_per_frame_errors(rows, out_png, stamps_s=stamps, grasp_frame=grasp,
                                 title=f"{Path(result_dir).name}: per-frame errors vs ground truth",
                                 units={"root_error_mm": "mm", "penetration_mm": "mm"})
