"""A small, fully known reconstruction for the export and viz tests: a hand (open model) reaching for and lifting
a 6 cm cube, seen by a camera, written as a real result directory (io.results.write_result_dir) plus an input bag
with RGB-D frames (io.sequence_bag.write_raw_frames)."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch

from reisom_core.geometry import se3, so3
from reisom_core.types import (STAGE_GRASPING, STAGE_INTERACTION, CameraIntrinsics, HandObservations,
                               HandTrajectory, ObjectObservations, PerceptionSequence, ReconstructionResult)
from reisom_core.geometry.camera import look_at

NUM_FRAMES = 10
FPS = 10.0
GRASP = 4
INTRINSICS = CameraIntrinsics(fx=150.0, fy=150.0, cx=79.5, cy=59.5, width=160, height=120)
CUBE_HALF = 0.03


@dataclass
class Demo:
    result_dir: Path
    bag: Path
    result: ReconstructionResult
    sequence: PerceptionSequence
    rgb: np.ndarray  # (T, H, W, 3)
    cube_vertices: np.ndarray
    cube_faces: np.ndarray


def cube() -> tuple[np.ndarray, np.ndarray]:
    import trimesh

    box = trimesh.creation.box(extents=[2 * CUBE_HALF] * 3)
    return np.asarray(box.vertices, dtype=np.float64), np.asarray(box.faces, dtype=np.int64)


def hand_params(T: int) -> tuple[np.ndarray, np.ndarray]:
    """Hand pose (T, 48) and transl (T, 3): fingers along +y of the world, palm facing -x (toward the cube at
    the origin), moving toward the cube, then lifting with it; the fingers flex progressively."""
    # Open hand template: fingers along -x, palm normal -y, thumb +z. Rotate so fingers -> +z (up) ... keep it
    # simple: a fixed global rotation R0 and a translation path.
    R0 = np.asarray(so3.axis_angle_to_matrix(np.array([0.0, 0.0, np.pi / 2])))  # template -x -> world -y
    aa0 = np.asarray(so3.matrix_to_axis_angle(R0))
    pose = np.zeros((T, 48))
    pose[:, :3] = aa0
    flex = np.linspace(0.0, 0.6, T)
    for j in (1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11, 12):  # index/middle/pinky/ring joints: flex about template z
        pose[:, 3 * j + 2] = flex
    lift = np.where(np.arange(T) > GRASP, (np.arange(T) - GRASP) * 0.01, 0.0)
    approach = np.clip(GRASP - np.arange(T), 0, None) * 0.01
    transl = np.stack([0.06 + approach, 0.14 + 0 * lift, 0.05 + lift], axis=1)
    return pose, transl


def make_demo(tmp: Path, hand_model=None) -> Demo:
    from reisom_core.hand import load_hand_model
    from reisom_core.io import BagWriter
    from reisom_core.io.results import write_result_dir
    from reisom_core.io.sequence_bag import write_raw_frames

    T = NUM_FRAMES
    model = hand_model or load_hand_model("right", kind="open")
    pose, transl = hand_params(T)
    betas = np.zeros(10)
    with torch.no_grad():
        out = model(torch.as_tensor(pose, dtype=torch.float64), torch.as_tensor(betas, dtype=torch.float64),
                    torch.as_tensor(transl, dtype=torch.float64))
    joints = out.joints.double().numpy()
    stamps = 100.0 + np.arange(T) / FPS
    lift = np.where(np.arange(T) > GRASP, (np.arange(T) - GRASP) * 0.01, 0.0)
    T_world_obj = np.tile(np.eye(4), (T, 1, 1))
    T_world_obj[:, 2, 3] = CUBE_HALF + lift
    T_world_cam = np.stack([look_at(np.array([0.45, -0.35, 0.30]) + np.array([0, 0.005 * t, 0]),
                                    np.array([0.0, 0.05, 0.05])) for t in range(T)])
    stage = np.where(np.arange(T) <= GRASP, STAGE_GRASPING, STAGE_INTERACTION)
    observed = np.ones(T, bool)
    observed[2] = False
    result = ReconstructionResult(
        stamps_s=stamps, hand=HandTrajectory("right", pose, betas, transl, "world", joints), T_world_obj=T_world_obj,
        T_world_cam=T_world_cam, T_world_scene=np.eye(4), grasp_frame=GRASP, stage=stage, observed=observed,
        hand_model=model.name)
    cube_v, cube_f = cube()
    T_cam_world = np.asarray(se3.invert_T(T_world_cam))
    seq = PerceptionSequence(
        stamps_s=stamps, intrinsics=INTRINSICS, T_scene_cam=T_world_cam,
        hand=HandObservations("right", pose, betas, transl, observed, source="test"),
        obj=ObjectObservations(cube_v, cube_f, T_cam_world @ T_world_obj, np.ones(T, bool)), name="export_demo")
    result_dir = tmp / "result"
    write_result_dir(result_dir, result, seq, {"test": True})
    # Input frames: a smooth colour gradient (no rendering of the hand, so an overlay must change pixels).
    H, W = INTRINSICS.height, INTRINSICS.width
    yy, xx = np.mgrid[0:H, 0:W]
    rgb = np.stack([np.stack([(xx * 255 // W), (yy * 255 // H), np.full_like(xx, 40 + 10 * t)], -1)
                    for t in range(T)]).astype(np.uint8)
    depth = np.full((T, H, W), 0.8, np.float32)
    bag = tmp / "input.mcap"
    with BagWriter(bag) as writer:
        write_raw_frames(writer, stamps, rgb, depth, INTRINSICS)
    return Demo(result_dir, bag, result, seq, rgb, cube_v, cube_f)
