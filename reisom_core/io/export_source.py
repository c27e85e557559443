"""Everything an export or a picture needs from one reconstruction, gathered once: the result, hand joints and
(optionally) vertices from the hand model, the object mesh, the camera intrinsics and the scene cloud, in world.
Read by the exporters (reisom_core.export) and the pictures (reisom_core.viz) alike, so it lives in io below both.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from jaxtyping import Float, Int

from reisom_core.errors import InputError, ModelUnavailableError
from reisom_core.types import CameraIntrinsics, ReconstructionResult

log = logging.getLogger(__name__)


@dataclass
class ExportSource:
    """One reconstruction in the world frame (metres), ready to be exported or drawn."""

    result: ReconstructionResult
    joints_mano21_world: Float[np.ndarray, "T 21 3"]
    root_joint_rest: Float[np.ndarray, "3"] | None  # rest-pose wrist joint of the shape (MANO's rotation centre)
    vertices_world: Float[np.ndarray, "T V 3"] | None = None
    hand_faces: Int[np.ndarray, "F 3"] | None = None
    object_vertices_obj: Float[np.ndarray, "V 3"] | None = None
    object_faces: Int[np.ndarray, "F 3"] | None = None
    object_colors: Float[np.ndarray, "V 3"] | None = None
    intrinsics: CameraIntrinsics | None = None
    scene_points_world: Float[np.ndarray, "N 3"] | None = None
    scene_colors: Float[np.ndarray, "N 3"] | None = None
    name: str = "sequence"
    result_dir: Path | None = None
    frame_index: Int[np.ndarray, "T"] | None = None  # index of each frame in the input video (None: 0..T-1)
    frame_flags: Int[np.ndarray, "T"] | None = None  # reisom_core.quality per-frame flags (None: not assessed)
    quality: dict | None = None  # summary.json's quality block (None: not assessed)

    @property
    def num_frames(self) -> int:
        return self.result.num_frames

    @property
    def frame_valid(self) -> np.ndarray:
        """(T,) bool: the frame passed the per-frame quality checks (all True when they were not run)."""
        if self.frame_flags is None:
            return np.ones(self.num_frames, dtype=bool)
        return np.asarray(self.frame_flags) == 0

    @property
    def frame_indices(self) -> np.ndarray:
        return np.arange(self.num_frames, dtype=np.int64) if self.frame_index is None else \
            np.asarray(self.frame_index, dtype=np.int64)

    @property
    def side(self) -> str:
        return self.result.hand.side

    @property
    def has_object_mesh(self) -> bool:
        return self.object_vertices_obj is not None and self.object_faces is not None


def _hand_model_for(result: ReconstructionResult, hand_model=None):
    if hand_model is not None:
        return hand_model
    from reisom_core.hand import load_hand_model

    kind = result.hand_model if result.hand_model in ("mano", "open") else "auto"
    return load_hand_model(result.hand.side, kind=kind)


def pose_hand(result: ReconstructionResult, hand_model) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(vertices (T,V,3), joints MANO21 (T,21,3), rest root joint (3,)) of the result's world-frame hand."""
    import torch

    hand = result.hand
    with torch.no_grad():
        out = hand_model(torch.as_tensor(np.asarray(hand.hand_pose), dtype=torch.float64),
                         torch.as_tensor(np.asarray(hand.betas), dtype=torch.float64),
                         torch.as_tensor(np.asarray(hand.transl), dtype=torch.float64))
        root = hand_model.root_joint(torch.as_tensor(np.asarray(hand.betas), dtype=torch.float64))
    return (out.vertices.double().numpy(), out.joints.double().numpy(), root.double().numpy().reshape(3))


def build_export_source(result: ReconstructionResult, *, object_vertices_obj=None, object_faces=None,
                        object_colors=None, intrinsics: CameraIntrinsics | None = None, scene_points_world=None,
                        scene_colors=None, hand_model=None, with_vertices: bool = True, name: str = "sequence",
                        result_dir: Path | None = None) -> ExportSource:
    """Complete a result with the hand model's joints/vertices (joints stored in the result are kept)."""
    if result.hand.frame != "world":
        raise InputError(f"the result's hand is in frame {result.hand.frame!r}, exports need 'world'")
    joints = None if result.hand.joints is None else np.asarray(result.hand.joints, dtype=np.float64)
    vertices = faces = root = None
    try:
        model = _hand_model_for(result, hand_model)
    except ModelUnavailableError:
        if with_vertices or joints is None:
            raise
        model = None  # the joints are in the result; only root_joint_rest stays unknown (NaN in exports)
        log.warning("hand model %r unavailable: exporting without root_joint_rest", result.hand_model)
    if model is not None:
        vertices, joints_model, root = pose_hand(result, model)
        faces = model.faces.cpu().numpy().astype(np.int64)
        if joints is None:
            joints = joints_model
    if joints is None or joints.shape != (result.num_frames, 21, 3):
        raise InputError(f"hand joints must be ({result.num_frames}, 21, 3), got "
                         f"{None if joints is None else joints.shape}")
    return ExportSource(result=result, joints_mano21_world=joints, root_joint_rest=root,
                        vertices_world=vertices if with_vertices else None, hand_faces=faces if with_vertices else None,
                        object_vertices_obj=None if object_vertices_obj is None else np.asarray(object_vertices_obj,
                                                                                                 dtype=np.float64),
                        object_faces=None if object_faces is None else np.asarray(object_faces, dtype=np.int64),
                        object_colors=object_colors, intrinsics=intrinsics,
                        scene_points_world=scene_points_world, scene_colors=scene_colors, name=name,
                        result_dir=result_dir)


def load_export_source(result_dir: str | Path, with_vertices: bool = True, hand_model=None,
                       scene_points_world=None, scene_colors=None) -> ExportSource:
    """An ExportSource from a ``reisom reconstruct`` result directory (DIR/trajectory.npz + summary.json)."""
    from reisom_core.io.results import load_result

    result_dir = Path(result_dir)
    loaded = load_result(result_dir)
    faces = loaded.object_faces
    has_mesh = faces is not None and len(faces) > 0
    src = build_export_source(loaded.result, object_vertices_obj=loaded.object_vertices_obj if has_mesh else None,
                               object_faces=faces if has_mesh else None, intrinsics=loaded.intrinsics,
                               scene_points_world=scene_points_world, scene_colors=scene_colors,
                               hand_model=hand_model, with_vertices=with_vertices,
                               name=str(loaded.summary.get("sequence", result_dir.name)), result_dir=result_dir)
    if "frame_flags" in loaded.arrays:
        src.frame_flags = np.asarray(loaded.arrays["frame_flags"], dtype=np.int64)
    quality = loaded.summary.get("quality")
    src.quality = quality if isinstance(quality, dict) else None
    return src
