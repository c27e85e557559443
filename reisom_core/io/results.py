"""Result directory files: ``trajectory.npz`` (the reconstruction as arrays) and ``summary.json``.

trajectory.npz keys (schema_version 1; world = object-centred, z up; cam = camera optical frame; m, rad, s):

==========================  ==============  =======================================================================
key                         shape / dtype   meaning
==========================  ==============  =======================================================================
schema_version              () int          1
stamps_s                    (T,) float64    image stamps, seconds
side                        () str          "right" or "left"
hand_model                  () str          "mano" or "open" (the parameter space of hand_pose / betas)
hand_pose                   (T, 48) f32     MANO axis-angle, global orientation in the world frame + 15 joints
betas                       (10,) f32       MANO shape
transl                      (T, 3) f32      MANO translation in the world frame
joints_world                (T, 21, 3) f32  joints in the world frame, MANO21 order (NaN when unavailable)
observed                    (T,) bool       the hand estimator saw the hand in this frame
stage                       (T,) int8       0 grasping (approach, up to t*), 1 interaction
grasp_frame                 () int          t* (index into stamps_s); -1 when the object never moves
T_world_obj                 (T, 4, 4) f64   object poses (object frame -> world)
T_world_cam                 (T, 4, 4) f64   camera poses (camera optical frame -> world)
T_world_scene               (4, 4) f64      scene-reconstruction frame -> world
T_scene_cam                 (T, 4, 4) f64   input camera poses from the scene stage
K                           (3, 3) f64      camera matrix (pixels)
image_size                  (2,) int64      (width, height) pixels
object_id                   () str          object id
object_vertices_obj         (V, 3) f64      object mesh in its own frame
object_faces                (F, 3) int64    object mesh triangles
input_hand_pose_cam         (T, 48) f32     the hand estimator's input (camera frame; rows undefined where invalid)
input_betas                 (10,) f32
input_transl_cam            (T, 3) f32
input_joints_cam            (T, 21, 3) f32  NaN when the estimator gave none
input_valid                 (T,) bool       == observed
input_source                () str          hand estimator name
frame_valid                 (T,) bool       the frame passed the per-frame quality checks (optional key; absent in
                                            results written before the quality gates)
frame_flags                 (T,) int64      why a frame is not valid, bits: 1 hand unobserved (completed far from
                                            any observation), 2 object pose lost (likewise), 4 wrist jump
                                            (reisom_core.quality)
==========================  ==============  =======================================================================

summary.json: ``schema_version``, ``sequence``, ``num_frames``, ``side``, ``hand_model``, ``grasp_frame`` (null =
none), ``grasp_stamp_s``, ``losses``, ``timings_s``, ``warnings``, ``evidence_gate`` (the optimizer's per-sequence
decision on how far the contact evidence may move the hand, see reisom_core.optim.evidence; under ``stages`` each
stage's acceptance against its input, reisom_core.optim.acceptance), ``config``,
``quality`` (the quality gates' block, reisom_core.quality.QualityReport.as_dict; absent when not assessed) and
``extra`` (caller's dict).
Both files are written atomically.
"""

from __future__ import annotations

import json
import zipfile
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from reisom_core.errors import InputError
from reisom_core.io.atomic import atomic_write_json, atomic_write_npz
from reisom_core.types import (CameraIntrinsics, HandObservations, HandTrajectory, PerceptionSequence,
                               ReconstructionResult)

SCHEMA_VERSION = 1
TRAJECTORY_FILE = "trajectory.npz"
SUMMARY_FILE = "summary.json"

_OPTIONAL_SHAPES = {"frame_valid": ("T",), "frame_flags": ("T",)}  # checked when present
_SHAPES = {  # key -> shape with T = frames, V / F free (None)
    "stamps_s": ("T",), "hand_pose": ("T", 48), "betas": (10,), "transl": ("T", 3), "joints_world": ("T", 21, 3),
    "observed": ("T",), "stage": ("T",), "grasp_frame": (), "T_world_obj": ("T", 4, 4), "T_world_cam": ("T", 4, 4),
    "T_world_scene": (4, 4), "T_scene_cam": ("T", 4, 4), "K": (3, 3), "image_size": (2,),
    "object_vertices_obj": (None, 3), "object_faces": (None, 3), "input_hand_pose_cam": ("T", 48),
    "input_betas": (10,), "input_transl_cam": ("T", 3), "input_joints_cam": ("T", 21, 3), "input_valid": ("T",),
    "side": (), "hand_model": (), "object_id": (), "input_source": (), "schema_version": (),
}


def _joints_world(result: ReconstructionResult, warnings: list[str]) -> np.ndarray:
    if result.hand.joints is not None:
        return np.asarray(result.hand.joints, dtype=np.float32)
    try:  # the hand model turns the parameters into joints; the result normally carries them already
        import torch

        from reisom_core.hand import load_hand_model

        model = load_hand_model(side=result.hand.side, kind=result.hand_model)
        with torch.no_grad():
            out = model(torch.as_tensor(result.hand.hand_pose, dtype=torch.float32),
                        torch.as_tensor(result.hand.betas, dtype=torch.float32),
                        torch.as_tensor(result.hand.transl, dtype=torch.float32))
        return out.joints.numpy().astype(np.float32)
    except Exception as exc:  # noqa: BLE001 - reported in the summary, joints left NaN
        warnings.append(f"joints_world unavailable (result has no joints; hand model failed: {exc})")
        return np.full((result.num_frames, 21, 3), np.nan, dtype=np.float32)


def write_result_dir(out_dir: str | Path, result: ReconstructionResult, sequence: PerceptionSequence,
                     config: dict | None = None, extra: dict | None = None, quality: Any = None
                     ) -> tuple[Path, Path]:
    """Write ``out_dir/trajectory.npz`` and ``out_dir/summary.json``; returns their paths. ``quality``: a
    reisom_core.quality.QualityReport (its block goes to summary.json, its per-frame flags to trajectory.npz)."""
    out_dir = Path(out_dir)
    n = result.num_frames
    if sequence.num_frames != n:
        raise InputError(f"result has {n} frames but the sequence {sequence.name!r} has {sequence.num_frames}")
    warnings = list(result.warnings)
    hand_in = sequence.hand
    input_joints = np.full((n, 21, 3), np.nan, dtype=np.float32) if hand_in.joints_cam is None else \
        np.asarray(hand_in.joints_cam, dtype=np.float32)
    arrays = {
        "schema_version": np.int64(SCHEMA_VERSION), "stamps_s": np.asarray(result.stamps_s, dtype=np.float64),
        "side": np.array(result.hand.side), "hand_model": np.array(result.hand_model),
        "hand_pose": np.asarray(result.hand.hand_pose, dtype=np.float32),
        "betas": np.asarray(result.hand.betas, dtype=np.float32).reshape(10),
        "transl": np.asarray(result.hand.transl, dtype=np.float32), "joints_world": _joints_world(result, warnings),
        "observed": np.asarray(result.observed, dtype=bool), "stage": np.asarray(result.stage, dtype=np.int8),
        "grasp_frame": np.int64(-1 if result.grasp_frame is None else result.grasp_frame),
        "T_world_obj": np.asarray(result.T_world_obj, dtype=np.float64),
        "T_world_cam": np.asarray(result.T_world_cam, dtype=np.float64),
        "T_world_scene": np.asarray(result.T_world_scene, dtype=np.float64),
        "T_scene_cam": np.asarray(sequence.T_scene_cam, dtype=np.float64),
        "K": sequence.intrinsics.K, "image_size": np.array([sequence.intrinsics.width, sequence.intrinsics.height]),
        "object_id": np.array(sequence.obj.object_id),
        "object_vertices_obj": np.asarray(sequence.obj.vertices_obj, dtype=np.float64),
        "object_faces": np.asarray(sequence.obj.faces, dtype=np.int64),
        "input_hand_pose_cam": np.asarray(hand_in.hand_pose, dtype=np.float32),
        "input_betas": np.asarray(hand_in.betas, dtype=np.float32).reshape(10),
        "input_transl_cam": np.asarray(hand_in.transl_cam, dtype=np.float32), "input_joints_cam": input_joints,
        "input_valid": np.asarray(hand_in.valid, dtype=bool), "input_source": np.array(hand_in.source),
    }
    if quality is not None:
        arrays["frame_flags"] = np.asarray(quality.frame_flags, dtype=np.int64)
        arrays["frame_valid"] = arrays["frame_flags"] == 0
    _check_shapes(arrays, out_dir / TRAJECTORY_FILE)
    grasp = result.grasp_frame
    summary = {
        "schema_version": SCHEMA_VERSION, "sequence": sequence.name, "num_frames": n, "side": result.hand.side,
        "hand_model": result.hand_model, "grasp_frame": grasp,
        "grasp_stamp_s": None if grasp is None else float(result.stamps_s[grasp]),
        "losses": dict(result.losses), "timings_s": dict(result.timings_s), "warnings": warnings,
        "evidence_gate": dict(result.evidence_gate), "config": config or {}, "extra": extra or {},
    }
    if quality is not None:
        summary["quality"] = quality.as_dict()
    trajectory = atomic_write_npz(out_dir / TRAJECTORY_FILE, **arrays)
    summary_path = atomic_write_json(out_dir / SUMMARY_FILE, summary)
    return trajectory, summary_path


def _check_shapes(arrays: dict[str, np.ndarray], where: Path) -> None:
    n = int(np.shape(arrays["stamps_s"])[0]) if np.ndim(arrays.get("stamps_s", 0)) == 1 else -1
    for key, spec in list(_SHAPES.items()) + list(_OPTIONAL_SHAPES.items()):
        if key not in arrays:
            if key in _OPTIONAL_SHAPES:
                continue
            raise InputError(f"{where}: missing key {key!r}")
        shape = np.shape(arrays[key])
        want = tuple(n if d == "T" else d for d in spec)
        if len(shape) != len(want) or any(w is not None and s != w for s, w in zip(shape, want)):
            raise InputError(f"{where}: {key} has shape {shape}, expected {tuple('*' if w is None else w for w in want)}")


@dataclass
class ResultFiles:
    """A loaded result directory."""

    path: Path
    result: ReconstructionResult
    intrinsics: CameraIntrinsics
    T_scene_cam: np.ndarray
    object_id: str
    object_vertices_obj: np.ndarray
    object_faces: np.ndarray
    input_hand: HandObservations  # the hand estimator's input, camera frame
    summary: dict[str, Any]
    arrays: dict[str, np.ndarray] = field(repr=False, default_factory=dict)


def load_result(result_dir: str | Path) -> ResultFiles:
    """Load RESULT_DIR/{trajectory.npz, summary.json}; InputError naming the file for anything missing/corrupt."""
    result_dir = Path(result_dir)
    if not result_dir.is_dir():
        raise InputError(f"result directory not found: {result_dir}")
    npz_path, json_path = result_dir / TRAJECTORY_FILE, result_dir / SUMMARY_FILE
    for p in (npz_path, json_path):
        if not p.is_file():
            raise InputError(f"result file missing: {p} (is {result_dir} the --out directory of reisom reconstruct?)")
    try:
        with np.load(npz_path, allow_pickle=False) as data:
            arrays = {k: data[k] for k in data.files}
    except (zipfile.BadZipFile, ValueError, OSError, EOFError, KeyError) as exc:
        raise InputError(f"corrupt result file {npz_path}: {exc}") from exc
    try:
        summary = json.loads(json_path.read_text(encoding="utf-8"))
    except (json.JSONDecodeError, UnicodeDecodeError) as exc:
        raise InputError(f"corrupt result file {json_path}: {exc}") from exc
    if not isinstance(summary, dict):
        raise InputError(f"corrupt result file {json_path}: not a JSON object")
    version = int(arrays.get("schema_version", -1))
    if version != SCHEMA_VERSION:
        raise InputError(f"{npz_path}: schema_version {version}, this reisom reads {SCHEMA_VERSION}")
    _check_shapes(arrays, npz_path)
    joints = arrays["joints_world"]
    grasp = int(arrays["grasp_frame"])
    hand = HandTrajectory(side=str(arrays["side"]), hand_pose=arrays["hand_pose"], betas=arrays["betas"],
                          transl=arrays["transl"], frame="world",
                          joints=None if np.all(np.isnan(joints)) else joints)
    result = ReconstructionResult(
        stamps_s=arrays["stamps_s"], hand=hand, T_world_obj=arrays["T_world_obj"], T_world_cam=arrays["T_world_cam"],
        T_world_scene=arrays["T_world_scene"], grasp_frame=None if grasp < 0 else grasp,
        stage=arrays["stage"].astype(np.int64), observed=arrays["observed"], hand_model=str(arrays["hand_model"]),
        losses=dict(summary.get("losses", {})), timings_s=dict(summary.get("timings_s", {})),
        warnings=list(summary.get("warnings", [])), evidence_gate=dict(summary.get("evidence_gate", {})),
        camera_track=dict(summary.get("quality", {}).get("measures", {}).get("camera", {})))
    width, height = (int(v) for v in arrays["image_size"])
    input_joints = arrays["input_joints_cam"]
    input_hand = HandObservations(side=hand.side, hand_pose=arrays["input_hand_pose_cam"],
                                  betas=arrays["input_betas"], transl_cam=arrays["input_transl_cam"],
                                  valid=arrays["input_valid"],
                                  joints_cam=None if np.all(np.isnan(input_joints)) else input_joints,
                                  source=str(arrays["input_source"]))
    return ResultFiles(path=result_dir, result=result, intrinsics=CameraIntrinsics.from_K(arrays["K"], width, height),
                       T_scene_cam=arrays["T_scene_cam"], object_id=str(arrays["object_id"]),
                       object_vertices_obj=arrays["object_vertices_obj"], object_faces=arrays["object_faces"],
                       input_hand=input_hand, summary=summary, arrays=arrays)
