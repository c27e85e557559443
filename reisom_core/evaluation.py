"""``reisom evaluate``: score a reconstruction against a synthetic sequence's ground truth (gt.npz) with the paper's
metrics (reisom_core.metrics), in the paper's three rows: the raw hand input (HaPTIC row), the input with its wrist moved onto the ground-truth wrist in every
frame (HaPTIC-dagger row) and the reconstruction (reisom row).

Frames and alignment (documented choices):
- Everything is scored in the ground-truth world frame. The input hand estimates are camera-frame MANO parameters;
  they are placed in the world with the ground-truth camera poses (so the input row measures the estimator's own
  depth and pose errors, not a camera-tracking error).
- The reconstruction lives in its own world frame; it is moved into the ground-truth world by one rigid transform
  for the whole sequence: ``align="object"`` (default) makes its object pose in frame 0 coincide with the ground
  truth's (right when the reconstructed object mesh is expressed in the ground-truth object frame, as the simulated
  image-to-3D mesh is), ``align="camera"`` makes its camera pose in frame 0 coincide instead (for object models
  with their own frame, e.g. a TSDF fusion).
- MPJPE/MRPE on the frames where the ground-truth hand is visible, IV/ID/JM on the ground-truth interaction frames;
  IV and ID are measured against the ground-truth object (as the paper does for HaPTIC-dagger). The input and
  dagger rows use only the frames where the estimator gave an estimate (``valid``): its rows are undefined
  elsewhere (JM over windows of 4 consecutive such frames). The input row
  has no object (IV/ID NaN, the paper's "-"), the dagger row's MRPE is NaN (aligned to zero by construction).
- The ``reisom`` row is the paper's: every visible frame, MRPE aligned at the first visible frame, which may be a
  frame the estimator missed and the motion prior filled in. The input row starts at its own first estimate. The
  two rows are then not on the same frames and, for MRPE, not aligned at the same frame, so their ratio does not
  say whether the optimizer improved its input. ``reisom_common`` scores the reconstruction on the input's frames
  (visible and estimated; interaction frames that are estimated for IV/ID/JM), MRPE aligned at the input's first
  frame: the row to compare with ``input`` (and ``dagger``). Both are reported; neither replaces the other.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import torch

from reisom_core.errors import InputError
from reisom_core.hand import load_hand_model, transform_hand_params
from reisom_core.metrics import METRIC_KEYS, compute_metrics
from reisom_core.synth.hand_estimates import hand_forward
from reisom_core.synth.sequence import GroundTruth, load_gt
from reisom_core.io.results import load_result
from reisom_core.types import HandObservations, ReconstructionResult

ROWS = ("input", "dagger", "reisom", "reisom_common")
ROW_LABELS = {"input": "HaPTIC-like input", "dagger": "HaPTIC-like input, GT wrist (dagger)", "reisom": "reisom",
              "reisom_common": "reisom, on the input's frames"}


def _closed(hand_model, vertices: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    with torch.no_grad():
        v, f = hand_model.closed_mesh(torch.as_tensor(vertices, dtype=torch.float32))
    return v.numpy().astype(np.float64), f.numpy()


def input_hand_world(hand_model, gt: GroundTruth, input_hand: HandObservations
                     ) -> tuple[np.ndarray, np.ndarray]:
    """(vertices (T,V,3), joints (T,21,3)) of the camera-frame input hand placed with the GT camera poses."""
    betas = np.asarray(input_hand.betas, np.float64)
    root = hand_model.root_joint(torch.as_tensor(betas, dtype=torch.float32)).numpy().astype(np.float64)
    pose_w, transl_w = transform_hand_params(np.asarray(input_hand.hand_pose, np.float64),
                                             np.asarray(input_hand.transl_cam, np.float64), root, gt.T_world_cam)
    return hand_forward(hand_model, pose_w, betas, transl_w)


def alignment(gt: GroundTruth, result: ReconstructionResult, align: str = "object") -> np.ndarray:
    """T_gtworld_resultworld: one rigid transform matching frame 0's object (or camera) pose."""
    if align == "object":
        return gt.T_world_obj[0] @ np.linalg.inv(result.T_world_obj[0])
    if align == "camera":
        return gt.T_world_cam[0] @ np.linalg.inv(result.T_world_cam[0])
    raise InputError(f"alignment must be 'object' or 'camera', got {align!r}")


def evaluate_against_gt(gt: GroundTruth, input_hand: HandObservations | None = None,
                        result: ReconstructionResult | None = None, hand_model=None, align: str = "object",
                        frame_stride: int = 1) -> dict[str, dict[str, float]]:
    """Rows ``input``, ``dagger`` and (with ``result``) ``reisom`` and ``reisom_common`` (the reconstruction on the
    input's frames, see the module docstring), each a dict with exactly METRIC_KEYS."""
    T = gt.num_frames
    if input_hand is None:
        input_hand = HandObservations(side=gt.side, hand_pose=gt.input_hand_pose_cam, betas=gt.input_betas,
                                      transl_cam=gt.input_transl_cam, valid=gt.input_valid, source="gt.npz")
    if np.shape(input_hand.hand_pose) != (T, 48):
        raise InputError(f"input hand has {np.shape(input_hand.hand_pose)[0]} frames, ground truth {T}")
    hand_model = hand_model or load_hand_model(gt.side, kind=gt.hand_model)
    fps = 1.0 / float(np.median(np.diff(gt.stamps_s))) if T > 1 else 30.0
    visible = np.asarray(gt.visible, bool)
    inter = np.asarray(gt.stage, np.int64) == 1
    obj = (gt.obj_vertices, gt.obj_faces, gt.T_world_obj)

    rows: dict[str, dict[str, float]] = {}
    v_in, j_in = input_hand_world(hand_model, gt, input_hand)
    valid = np.asarray(input_hand.valid, bool)  # frames the estimator gave an estimate for
    rows["input"] = compute_metrics(j_in, gt.joints_world, visible & valid, inter & valid, fps,
                                    None, None, None, None, None)
    offset = gt.joints_world[:, :1] - j_in[:, :1]
    cv, cf = _closed(hand_model, v_in + offset)
    rows["dagger"] = compute_metrics(j_in + offset, gt.joints_world, visible & valid, inter & valid, fps, cv, cf,
                                     *obj, frame_stride=frame_stride)
    rows["dagger"]["mrpe_mm"] = float("nan")
    if result is not None:
        if result.num_frames != T:
            raise InputError(f"result has {result.num_frames} frames, ground truth {T}")
        res_model = hand_model if result.hand_model == hand_model.name else load_hand_model(
            result.hand.side, kind=result.hand_model)
        v_r, j_r = hand_forward(res_model, result.hand.hand_pose, result.hand.betas, result.hand.transl)
        A = alignment(gt, result, align)
        v_r = v_r @ A[:3, :3].T + A[:3, 3]
        j_r = j_r @ A[:3, :3].T + A[:3, 3]
        cv, cf = _closed(res_model, v_r)
        rows["reisom"] = compute_metrics(j_r, gt.joints_world, visible, inter, fps, cv, cf, *obj,
                                         frame_stride=frame_stride)
        rows["reisom_common"] = compute_metrics(j_r, gt.joints_world, visible & valid, inter & valid, fps, cv, cf,
                                                *obj, frame_stride=frame_stride)
    return {k: {m: float(v[m]) for m in METRIC_KEYS} for k, v in rows.items()}


def evaluate_result_dir(result_dir: str | Path, gt_path: str | Path, align: str = "object"
                        ) -> dict[str, dict[str, float]]:
    """``reisom evaluate``: RESULT_DIR (trajectory.npz + summary.json) against gt.npz. The input row uses the
    hand estimates the reconstruction received (the result's ``input_*`` arrays)."""
    gt = load_gt(gt_path)
    files = load_result(result_dir)
    return evaluate_against_gt(gt, files.input_hand, files.result, align=align)


def json_safe(rows: dict) -> dict:
    """The rows with NaN replaced by None (JSON null), for strict JSON output."""
    if isinstance(rows, dict):
        return {k: json_safe(v) for k, v in rows.items()}
    if isinstance(rows, (list, tuple)):
        return [json_safe(v) for v in rows]
    if isinstance(rows, float) and math.isnan(rows):
        return None
    return rows


def format_table(rows: dict[str, dict[str, float]], title: str | None = None) -> str:
    """A markdown table of the rows (NaN printed as '-')."""
    head = "| method | MPJPE mm | MRPE mm | IV-mean cm3 | IV-max cm3 | ID-mean mm | ID-max mm | JM |"
    lines = ([f"**{title}**", ""] if title else []) + [head, "|" + "---|" * 8]
    for key, vals in rows.items():
        cells = " | ".join(_fmt(vals.get(m, float("nan"))) for m in METRIC_KEYS)
        lines.append(f"| {ROW_LABELS.get(key, key)} | {cells} |")
    return "\n".join(lines)


def _fmt(v: float) -> str:
    return "-" if v is None or (isinstance(v, float) and math.isnan(v)) else f"{v:.2f}"
