"""Loss terms on hand-computed cases."""

import math

import numpy as np
import torch

from reisom_core.geometry import so3

from reisom_core.optim.losses import contact_loss, regularization_loss, sdf_loss, smoothness_loss

D = torch.float64


def test_contact_loss_means_per_set_and_frame():
    verts = torch.zeros(2, 4, 3, dtype=D)
    verts[0, 1] = torch.tensor([1.0, 0, 0])
    verts[1, 2] = torch.tensor([0, 2.0, 0])
    # frame 0: back pairs at distances 1 (vertex 1 vs origin) and 3; front pair distance 0.5
    # frame 1: one front pair distance 2
    frame = torch.tensor([0, 0, 0, 1])
    vertex = torch.tensor([1, 0, 3, 2])
    point = torch.tensor([[0, 0, 0], [0, 0, 3.0], [0.5, 0, 0], [0, 0, 0]], dtype=D)
    front = torch.tensor([False, False, True, True])
    loss = contact_loss(verts, frame, vertex, point, front, eps=0.0)
    expected = ((1 + 3) / 2 + 0.5 + 2.0) / 2
    assert abs(loss.item() - expected) < 1e-12
    empty = contact_loss(verts, frame[:0], vertex[:0], point[:0], front[:0])
    assert empty.item() == 0.0


def test_sdf_loss_penalises_penetration_only():
    # unit sphere SDF: |p| - 1
    sdf = lambda p: p.norm(dim=-1) - 1.0  # noqa: E731
    verts = torch.tensor([[[0.5, 0, 0], [2.0, 0, 0], [0, 0.9, 0], [0, 0, 3.0]]], dtype=D)
    loss = sdf_loss(verts, sdf, vertex_normaliser=4.0)
    assert abs(loss.item() - (0.5 + 0.1)) < 1e-12
    verts.requires_grad_(True)
    sdf_loss(verts, sdf, 4.0).backward()
    assert verts.grad[0, 1].abs().sum() == 0 and verts.grad[0, 3].abs().sum() == 0  # outside: no push
    assert verts.grad[0, 0, 0] < 0  # descent moves the inside vertex outward (+x)


def test_smoothness_loss():
    pose = torch.zeros(3, 48, dtype=D)
    pose[1, 0] = 0.3  # global rotation 0.3 rad about x: chordal change 2 sin(0.15)
    pose[2, 0] = 0.3
    pose[2, 5] = 0.4
    joints = torch.zeros(3, 21, 3, dtype=D)
    joints[1, 16:21, 0] = 0.01  # all tips move 1 cm between frames 0 and 1
    joints[2, 16:21, 0] = 0.01
    joints[2, 16, 1] = 0.05  # thumb tip moves 5 cm between 1 and 2
    loss = smoothness_loss(pose, joints, eps=0.0)
    expected = ((2 * math.sin(0.15) + 0.01) + (0.4 + 0.05 / 5)) / 2
    assert abs(loss.item() - expected) < 1e-12
    assert smoothness_loss(pose[:1], joints[:1]).item() == 0.0
    # measured in a moving frame that carries the hand, a rigidly carried hand has no change
    T = torch.eye(4, dtype=D).repeat(3, 1, 1)
    Rx = torch.tensor(so3.axis_angle_to_matrix(np.array([0.3, 0.0, 0.0])), dtype=D)
    T[1:, :3, :3] = Rx.T
    carried = pose.clone()
    carried[:, 3:] = 0.2
    j2 = torch.zeros(3, 21, 3, dtype=D)
    j2[:, 16:] = torch.tensor([0.1, 0.2, 0.3], dtype=D)
    j2[1:, 16:] = j2[1:, 16:] @ Rx.T  # tips rotated with the hand
    T[1:, :3, 3] = 0.0
    assert smoothness_loss(carried[:2], j2[:2], 0.0, T[:2]).item() < 1e-7


def test_regularization_loss_masks_unobserved():
    pose = torch.zeros(3, 48, dtype=D)
    ref = torch.zeros(3, 48, dtype=D)
    ref[0, :2] = torch.tensor([0.3, 0.4], dtype=D)
    ref[1, 7] = 100.0  # unobserved frame: ignored
    mask = torch.tensor([True, False, True])
    assert abs(regularization_loss(pose, ref, mask, eps=0.0).item() - 0.25) < 1e-12
    tr = torch.zeros(3, 3, dtype=D)
    rtr = torch.zeros(3, 3, dtype=D)
    rtr[2, 2] = 0.1
    v = regularization_loss(pose, ref, mask, tr, rtr, transl_weight=10.0, eps=0.0).item()
    assert abs(v - (0.5 + 1.0) / 2) < 1e-12
    assert math.isfinite(regularization_loss(pose, pose, mask).item())
