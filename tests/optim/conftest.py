"""A small deterministic hand-object sequence with exact ground truth for the optimizer tests.

A flat-ish right hand rests its palm on a book-sized box lying on a table (scene frame: z up, table z = 0);
the hand comes down from above (first frames unobserved), grasps at t*, then hand and box lift and turn
together. A static camera looks at the table from the front and above. ``noisy_perception`` shifts the hand
along the camera ray by several cm (varying per frame) and perturbs its pose, as a monocular hand estimator does.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pytest
import torch
import trimesh

from reisom_core.geometry import se3, so3
from reisom_core.optim.fast_hand import FastHand
from reisom_core.types import CameraIntrinsics, HandObservations, ObjectObservations, PerceptionSequence


@dataclass
class GtSequence:
    sequence: PerceptionSequence  # the simulated perception (noisy)
    hand_pose_scene: np.ndarray  # (T, 48) ground truth, scene frame
    transl_scene: np.ndarray  # (T, 3)
    joints_scene: np.ndarray  # (T, 21, 3)
    T_scene_obj: np.ndarray  # (T, 4, 4)
    grasp_frame: int
    input_joints_scene: np.ndarray  # (T, 21, 3) of the noisy estimate, for comparison


def look_at(eye, target, up=(0, 0, 1)):
    """T_scene_cam of an optical-frame camera at ``eye`` looking at ``target`` (z forward, y down)."""
    eye, target, up = (np.asarray(a, dtype=np.float64) for a in (eye, target, up))
    z = target - eye
    z /= np.linalg.norm(z)
    x = np.cross(z, up)
    x /= np.linalg.norm(x)
    y = np.cross(z, x)
    T = np.eye(4)
    T[:3, :3] = np.stack([x, y, z], 1)
    T[:3, 3] = eye
    return T


def _forward(model, pose, betas, transl):
    dt = model.v_template.dtype
    with torch.no_grad():
        out = model(torch.as_tensor(pose, dtype=dt), torch.as_tensor(betas, dtype=dt), torch.as_tensor(transl, dtype=dt))
    return out.vertices.double().numpy(), out.joints.double().numpy()


def _palm_down_grasp(model, top_z: float, steps: int = 300):
    """A hand pose whose contact candidates lie on the plane z = top_z with no vertex below it (scene frame).

    From the flat hand turned palm down above the plane, a few hundred Adam steps pull the candidates onto the
    plane, push vertices below it up, and keep the finger pose small.
    """
    dt = model.v_template.dtype
    cand = model.contact_vertex_ids
    with torch.no_grad():
        out = model(torch.zeros(1, 48, dtype=dt))
        n = model.vertex_normals(out.vertices)[0, cand].mean(0)
    R = so3.rotation_between_vectors(n / n.norm(), torch.tensor([0.0, 0.0, -1.0], dtype=dt))
    pose = torch.zeros(1, 48, dtype=dt)
    pose[0, :3] = so3.matrix_to_axis_angle(R)
    with torch.no_grad():
        v = model(pose).vertices[0]
    transl = torch.tensor([[-float(v[cand, 0].mean()), -float(v[cand, 1].mean()), top_z + 0.01 - float(v[:, 2].min())]],
                          dtype=dt)
    pose.requires_grad_(True)
    transl.requires_grad_(True)
    opt = torch.optim.Adam([pose, transl], lr=0.01)
    fast = FastHand(model, torch.zeros(10, dtype=dt))
    for _ in range(steps):
        opt.zero_grad()
        v = fast(pose, transl).vertices[0]
        loss = ((v[cand, 2] - top_z).abs().mean() + 20 * torch.relu(top_z - v[:, 2]).mean()
                + 0.02 * (pose[0, 3:] ** 2).sum())
        loss.backward()
        opt.step()
    with torch.no_grad():
        v = model(pose, None, transl).vertices[0]
        transl[0, 2] += max(0.0, top_z + 0.0005 - float(v[:, 2].min()))  # strictly outside (0.5 mm)
    return pose.detach().double().numpy()[0], transl.detach().double().numpy()[0]


def make_sequence(model, num_frames=24, grasp_frame=9, depth_shift_m=0.04, pose_noise_rad=0.03, seed=0,
                  unobserved_leading=2) -> GtSequence:
    from reisom_core.hand.frames import transform_hand_params

    rng = np.random.default_rng(seed)
    T = num_frames
    betas = np.zeros(10)
    root = model.root_joint(torch.zeros(10, dtype=model.v_template.dtype)).double().numpy()
    # the box ("book", top face at z = ext_z) and a grasp that rests the palm and finger pads on its top face
    ext = np.array([0.22, 0.16, 0.05])
    box = trimesh.creation.box(extents=ext)
    obj_v, obj_f = np.asarray(box.vertices), np.asarray(box.faces)
    pose0, transl_grasp = _palm_down_grasp(model, top_z=float(ext[2]))
    T_scene_obj = np.tile(np.eye(4), (T, 1, 1))
    T_scene_obj[:, 2, 3] = ext[2] / 2
    k = np.arange(T) - grasp_frame
    lift = np.clip(k, 0, None)
    T_scene_obj[:, 2, 3] += 0.008 * lift
    T_scene_obj[:, :3, :3] = so3.axis_angle_to_matrix(np.stack([0 * k, 0 * k, np.radians(1.5) * lift], 1).astype(float))
    # hand in the scene frame: approach from 8 cm above with min-jerk, then attached to the box
    pose_sc = np.repeat(pose0[None], T, 0)
    transl_sc = np.repeat(transl_grasp[None], T, 0)
    s = np.clip(np.arange(T) / max(grasp_frame, 1), 0, 1)
    mj = 10 * s**3 - 15 * s**4 + 6 * s**5
    transl_sc[:, 2] += 0.08 * (1 - mj)
    pose_sc[:, 3:] *= 0.6 + 0.4 * mj[:, None]  # fingers close while approaching
    after = np.arange(grasp_frame + 1, T)
    T_rel = T_scene_obj[after] @ se3.invert_T(T_scene_obj[grasp_frame])
    pa, ta = transform_hand_params(pose_sc[after], transl_sc[after], root, T_rel)
    pose_sc[after], transl_sc[after] = pa, ta
    _, joints_sc = _forward(model, pose_sc, betas, transl_sc)

    # camera (static) and intrinsics
    K = CameraIntrinsics(fx=450.0, fy=450.0, cx=159.5, cy=119.5, width=320, height=240)
    T_scene_cam = np.repeat(look_at([0.02, -0.42, 0.38], [0.0, 0.0, 0.05])[None], T, 0)
    T_cam_scene = se3.invert_T(T_scene_cam)
    pose_cam, transl_cam = transform_hand_params(pose_sc, transl_sc, root, T_cam_scene)
    pose_cam, transl_cam = np.asarray(pose_cam), np.asarray(transl_cam)
    # noisy estimator: shift along the camera ray through the wrist by a varying depth error, pose noise
    _, joints_cam = _forward(model, pose_cam, betas, transl_cam)
    ray = joints_cam[:, 0] / np.linalg.norm(joints_cam[:, 0], axis=1, keepdims=True)
    # depth error: drifting over the sequence (as a window-chained estimator's depth does) with a small wobble
    depth_err = depth_shift_m * (0.25 + 1.75 * np.arange(T) / T + 0.1 * np.sin(np.arange(T) * 0.7))
    noisy_transl = transl_cam + depth_err[:, None] * ray
    noisy_pose = pose_cam + rng.normal(scale=pose_noise_rad, size=pose_cam.shape) * np.r_[np.full(3, 0.3),
                                                                                             np.ones(45)]
    valid = np.ones(T, bool)
    valid[:unobserved_leading] = False
    noisy_pose[~valid] = 0.0
    noisy_transl[~valid] = 0.0
    T_cam_obj = T_cam_scene @ T_scene_obj
    noise_T = np.tile(np.eye(4), (T, 1, 1))
    noise_T[:, :3, 3] = rng.normal(scale=0.0007, size=(T, 3))
    noise_T[:, :3, :3] = so3.axis_angle_to_matrix(rng.normal(scale=np.radians(0.3), size=(T, 3)))
    T_cam_obj_noisy = T_cam_obj @ noise_T
    table = np.stack(np.meshgrid(np.linspace(-0.4, 0.4, 40), np.linspace(-0.3, 0.4, 40)), -1).reshape(-1, 2)
    cloud = np.c_[table, np.zeros(len(table))]
    seq = PerceptionSequence(
        stamps_s=np.arange(T) / 15.0,
        intrinsics=K,
        T_scene_cam=T_scene_cam,
        hand=HandObservations("right", noisy_pose, betas, noisy_transl, valid, source="test-noise"),
        obj=ObjectObservations(obj_v, obj_f, T_cam_obj_noisy, np.ones(T, bool), object_id="book"),
        scene_points=cloud,
        name="optim-test",
    )
    ip, it = transform_hand_params(noisy_pose, noisy_transl, root, T_scene_cam)
    _, input_joints = _forward(model, np.asarray(ip), betas, np.asarray(it))
    return GtSequence(seq, pose_sc, transl_sc, joints_sc, T_scene_obj, grasp_frame, input_joints)


@pytest.fixture(scope="session")
def hand_model():
    from reisom_core.hand import load_hand_model

    return load_hand_model("right", kind="open")


@pytest.fixture(scope="session")
def gt_sequence(hand_model):
    return make_sequence(hand_model)
