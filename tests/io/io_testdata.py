"""Small sequences built in code for the io tests (8 frames of 64x48 images)."""

from __future__ import annotations

import numpy as np
from scipy.spatial.transform import Rotation

from reisom_core.types import (STAGE_GRASPING, STAGE_INTERACTION, CameraIntrinsics, HandObservations,
                               HandTrajectory, ObjectObservations, PerceptionSequence, ReconstructionResult)

W, H, N = 64, 48, 8


def rigid(rng: np.random.Generator, scale: float = 0.3) -> np.ndarray:
    T = np.eye(4)
    T[:3, :3] = Rotation.from_rotvec(rng.normal(size=3)).as_matrix()
    T[:3, 3] = rng.normal(size=3) * scale
    return T


def intrinsics() -> CameraIntrinsics:
    return CameraIntrinsics(fx=55.0, fy=56.0, cx=31.5, cy=23.5, width=W, height=H)


def box_mesh(size: float = 0.05) -> tuple[np.ndarray, np.ndarray]:
    v = np.array([[x, y, z] for x in (-size, size) for y in (-size, size) for z in (-size, size)], dtype=np.float64)
    f = np.array([[0, 1, 3], [0, 3, 2], [4, 6, 7], [4, 7, 5], [0, 4, 5], [0, 5, 1], [2, 3, 7], [2, 7, 6],
                  [0, 2, 6], [0, 6, 4], [1, 5, 7], [1, 7, 3]], dtype=np.int64)
    return v, f


def sequence(seed: int = 0, masks: bool = True, lost: tuple[int, ...] = (3,), no_hand: tuple[int, ...] = (0, 5),
             joints: bool = True) -> PerceptionSequence:
    rng = np.random.default_rng(seed)
    verts, faces = box_mesh()
    T_cam_obj = np.stack([rigid(rng) for _ in range(N)])
    valid_obj = np.ones(N, bool)
    valid_obj[list(lost)] = False
    valid_hand = np.ones(N, bool)
    valid_hand[list(no_hand)] = False
    hand = HandObservations(
        side="right", hand_pose=rng.normal(size=(N, 48)).astype(np.float32).astype(np.float64),
        betas=rng.normal(size=10).astype(np.float32).astype(np.float64),
        transl_cam=rng.normal(size=(N, 3)).astype(np.float32).astype(np.float64), valid=valid_hand,
        confidence=np.where(valid_hand, rng.uniform(0.5, 1.0, N).astype(np.float32), 0.0).astype(np.float64),
        joints_cam=rng.normal(size=(N, 21, 3)).astype(np.float32).astype(np.float64) if joints else None,
        keypoints_2d=(rng.uniform(0, 60, size=(N, 21, 2))).astype(np.float32).astype(np.float64) if joints else None,
        source="synth:haptic_like")
    obj = ObjectObservations(vertices_obj=verts, faces=faces, T_cam_obj=T_cam_obj, valid=valid_obj,
                             object_id="box", vertex_colors=rng.uniform(0, 1, (8, 3)).astype(np.float32),
                             source="synth:mesh")
    mask_arr = rng.uniform(size=(N, H, W)) > 0.7 if masks else None
    return PerceptionSequence(stamps_s=1.0 + np.arange(N) / 30.0, intrinsics=intrinsics(),
                              T_scene_cam=np.stack([rigid(rng) for _ in range(N)]), hand=hand, obj=obj,
                              scene_points=rng.normal(size=(100, 3)).astype(np.float32),
                              scene_colors=rng.uniform(0, 1, (100, 3)).astype(np.float32), masks=mask_arr,
                              name="io_test")


def raw_images(seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed + 100)
    rgb = rng.integers(0, 256, size=(N, H, W, 3), dtype=np.uint8)
    depth = rng.uniform(0.3, 2.0, size=(N, H, W)).astype(np.float32)
    depth[:, 0, 0] = 0.0  # invalid pixel
    return rgb, depth


def result(seq: PerceptionSequence, joints: bool = True) -> ReconstructionResult:
    rng = np.random.default_rng(7)
    n = seq.num_frames
    stage = np.where(np.arange(n) > 3, STAGE_INTERACTION, STAGE_GRASPING)
    hand = HandTrajectory(side="right", hand_pose=rng.normal(size=(n, 48)).astype(np.float32),
                          betas=rng.normal(size=10).astype(np.float32), transl=rng.normal(size=(n, 3)).astype(np.float32),
                          frame="world", joints=rng.normal(size=(n, 21, 3)).astype(np.float32) if joints else None)
    T_world_scene = rigid(rng)
    return ReconstructionResult(stamps_s=seq.stamps_s.copy(), hand=hand,
                                T_world_obj=np.stack([rigid(rng) for _ in range(n)]),
                                T_world_cam=np.einsum("ij,tjk->tik", T_world_scene, seq.T_scene_cam),
                                T_world_scene=T_world_scene, grasp_frame=3, stage=stage, observed=seq.hand.valid.copy(),
                                hand_model="open", losses={"interaction/con": 0.25}, timings_s={"total": 1.5},
                                warnings=["test warning"])
