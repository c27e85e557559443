"""Skinning invariants of the hand model (open hand): rest pose, global rotation, bone locality, batching, grads."""

from __future__ import annotations

import numpy as np
import pytest
import torch
import trimesh

from reisom_core.hand import load_hand_model, mirror_hand_params
from reisom_core.geometry.so3 import axis_angle_to_matrix
from reisom_core.hand.joints import MANO16_PARENTS


@pytest.fixture(scope="module")
def hand():
    return load_hand_model("right", kind="open", dtype=torch.float64)


@pytest.fixture(scope="module")
def left():
    return load_hand_model("left", kind="open", dtype=torch.float64)


def _random_pose(B: int, scale: float = 0.4, seed: int = 0) -> torch.Tensor:
    g = torch.Generator().manual_seed(seed)
    return scale * torch.randn(B, 48, generator=g, dtype=torch.float64)


def test_zero_pose_is_template_plus_shape(hand):
    betas = torch.randn(10, generator=torch.Generator().manual_seed(1), dtype=torch.float64)
    out = hand(torch.zeros(1, 48, dtype=torch.float64), betas)
    expect = hand.v_template + torch.einsum("vcs,s->vc", hand.shapedirs, betas)
    torch.testing.assert_close(out.vertices[0], expect, rtol=0, atol=1e-12)
    torch.testing.assert_close(out.joints[0, :16], hand.J_regressor @ expect, rtol=0, atol=1e-12)
    torch.testing.assert_close(out.joints[0, 0], hand.root_joint(betas), rtol=0, atol=1e-12)


def test_global_rotation_turns_about_root_joint(hand):
    pose = torch.zeros(2, 48, dtype=torch.float64)
    pose[:, :3] = torch.tensor([[0.3, -1.2, 2.0], [3.0, 0.1, 0.0]], dtype=torch.float64)
    transl = torch.tensor([[0.1, -0.2, 0.5], [0.0, 0.0, 0.0]], dtype=torch.float64)
    out = hand(pose, None, transl)
    J0 = hand.root_joint()
    R = axis_angle_to_matrix(pose[:, :3])
    expect = torch.einsum("bij,vj->bvi", R, hand.v_template - J0) + J0 + transl[:, None]
    torch.testing.assert_close(out.vertices, expect, rtol=0, atol=1e-12)


def _subtree(j: int) -> list[int]:
    out = [j]
    for c in range(16):
        if MANO16_PARENTS[c] in out:
            out.append(c)
    return out


@pytest.mark.parametrize("joint", [1, 2, 6, 8, 11, 13, 15])
def test_bone_rotation_moves_only_its_finger(hand, joint):
    pose = torch.zeros(1, 48, dtype=torch.float64)
    pose[0, 3 * joint: 3 * joint + 3] = torch.tensor([0.2, 0.3, 0.9], dtype=torch.float64)
    rest = hand(torch.zeros(1, 48, dtype=torch.float64)).vertices[0]
    out = hand(pose)
    moved = (out.vertices[0] - rest).norm(dim=-1) > 1e-9
    driven = hand.weights[:, _subtree(joint)].sum(-1) > 0
    assert torch.equal(moved, driven)
    assert 0 < int(moved.sum()) < 0.25 * hand.num_vertices
    # every moved finger vertex lies on that finger: nearer to its bone segments than to any other finger's
    J = hand.J_regressor @ hand.v_template
    tips = hand.v_template[hand.fingertip_vertex_ids]
    chains = {"index": [1, 2, 3], "middle": [4, 5, 6], "pinky": [7, 8, 9], "ring": [10, 11, 12], "thumb": [13, 14, 15]}
    tip_of = {"thumb": 0, "index": 1, "middle": 2, "ring": 3, "pinky": 4}
    names = list(chains)
    on_finger = moved & (hand.weights[:, 0] < 0.5)  # moved vertices that are not palm/web skin
    v = hand.v_template[on_finger]

    def seg_dist(p, a, b):
        t = ((p - a) @ (b - a) / ((b - a) @ (b - a))).clamp(0, 1)
        return (p - (a + t[:, None] * (b - a))).norm(dim=-1)

    dist = []
    for name in names:
        pts = [J[j] for j in chains[name]] + [tips[tip_of[name]]]
        dist.append(torch.stack([seg_dist(v, pts[i], pts[i + 1]) for i in range(3)], -1).min(-1).values)
    nearest = torch.stack(dist, -1).argmin(-1)
    own = [n for n in names if joint in chains[n]][0]
    assert torch.all(nearest == names.index(own))
    # the moved palm/web skin only follows the bone partly (a web shared with the neighbour finger)
    web = moved & ~on_finger
    assert torch.all(hand.weights[web][:, _subtree(joint)].sum(-1) <= 0.5)
    # joints outside the subtree stay
    keep = [j for j in range(16) if j not in _subtree(joint)]
    torch.testing.assert_close(out.joints[0, keep], J[keep], rtol=0, atol=1e-12)


def test_batch_equals_per_frame(hand):
    pose = _random_pose(5)
    betas = torch.randn(5, 10, generator=torch.Generator().manual_seed(2), dtype=torch.float64)
    transl = torch.randn(5, 3, generator=torch.Generator().manual_seed(3), dtype=torch.float64)
    out = hand(pose, betas, transl)
    for t in range(5):
        one = hand(pose[t:t + 1], betas[t], transl[t:t + 1])
        torch.testing.assert_close(one.vertices[0], out.vertices[t], rtol=0, atol=1e-12)
        torch.testing.assert_close(one.joints[0], out.joints[t], rtol=0, atol=1e-12)


@pytest.mark.parametrize("scale", [0.0, 0.5])
def test_gradients_finite(hand, scale):
    pose = _random_pose(3, scale=scale).requires_grad_(True)
    betas = torch.zeros(10, dtype=torch.float64, requires_grad=True)
    transl = torch.zeros(3, 3, dtype=torch.float64, requires_grad=True)
    out = hand(pose, betas, transl)
    n = hand.vertex_normals(out.vertices)
    loss = out.vertices.square().sum() + out.joints.sum() + (n[..., 1] * out.vertices[..., 0]).sum()
    loss.backward()
    for t in (pose, betas, transl):
        assert torch.isfinite(t.grad).all() and t.grad.abs().sum() > 0


def test_float32_default_and_shapes():
    m = load_hand_model("right", kind="open")
    out = m(torch.zeros(7, 48))
    assert out.vertices.dtype == torch.float32
    assert out.vertices.shape == (7, m.num_vertices, 3) and out.joints.shape == (7, 21, 3)
    assert m.faces.dtype == torch.long and m.faces.shape[1] == 3
    with pytest.raises(Exception, match="hand_pose must be"):
        m(torch.zeros(7, 45))


def test_fingertip_joints_are_fingertip_vertices_and_layout(hand):
    out = hand(_random_pose(2))
    torch.testing.assert_close(out.joints[:, 16:], out.vertices[:, hand.fingertip_vertex_ids], rtol=0, atol=0)
    rest = hand(torch.zeros(1, 48, dtype=torch.float64)).joints[0]
    # right hand canonical layout: wrist at the origin, fingers toward -x, thumb toward +z, palm toward -y
    assert rest[0].norm() < 0.005
    tips = rest[16:]  # thumb, index, middle, ring, pinky
    assert torch.all(tips[1:, 0] < -0.12)
    assert tips[0, 2] > tips[1, 2] > tips[2, 2] > tips[3, 2] > tips[4, 2]
    assert int(tips[:, 0].argmin()) == 2  # the middle finger reaches furthest
    palm_len = (rest[4] - rest[0]).norm()
    middle_len = (rest[4] - rest[5]).norm() + (rest[5] - rest[6]).norm() + (rest[6] - tips[2]).norm()
    assert 0.085 < palm_len < 0.095 and 0.075 < middle_len < 0.09
    # each fingertip vertex is its finger's most distal vertex along the last bone
    for tip, (a, b) in zip(hand.fingertip_vertex_ids, [(15, 16), (3, 17), (6, 18), (12, 19), (9, 20)]):
        d = (rest[b] - rest[a]) / (rest[b] - rest[a]).norm()
        near = (hand.v_template - hand.v_template[tip]).norm(dim=-1) < 0.012
        assert (hand.v_template[near] @ d).max() <= hand.v_template[tip] @ d + 1e-3
    # flexion about +z curls the fingers toward the palm (-y), as in MANO's right hand
    pose = torch.zeros(1, 48, dtype=torch.float64)
    pose[0, 3 * 1 + 2] = 1.0
    assert hand(pose).joints[0, 17, 1] < rest[17, 1] - 0.02


def test_normals_point_outward(hand):
    out = hand(_random_pose(3, scale=0.3))
    n = hand.vertex_normals(out.vertices)
    assert torch.allclose(n.norm(dim=-1), torch.ones(1, dtype=torch.float64))
    rest_n = hand.vertex_normals(hand.v_template[None])[0]
    c = hand.v_template - hand.v_template.mean(0)
    assert (rest_n * c).sum(-1).mean() > 0
    for b in range(3):
        mesh = trimesh.Trimesh(out.vertices[b].numpy(), hand.faces.numpy(), process=False)
        cos = (torch.as_tensor(np.array(mesh.vertex_normals)) * n[b]).sum(-1)  # trimesh weighs by angle
        assert cos.mean() > 0.99 and torch.quantile(cos, 0.01) > 0.9
        # outward: a short step along the normal leaves the (rest) mesh
    rest_mesh = trimesh.Trimesh(hand.v_template.numpy(), hand.faces.numpy(), process=False)
    probe = (hand.v_template + 0.002 * rest_n)[::10].numpy()
    inward = (hand.v_template - 0.002 * rest_n)[::10].numpy()
    assert rest_mesh.contains(probe).mean() < 0.05 and rest_mesh.contains(inward).mean() > 0.9


def test_posed_open_hand_is_watertight(hand):
    pose = _random_pose(4, scale=0.5, seed=7)
    verts, faces = hand.closed_mesh(hand(pose).vertices)
    assert verts.shape[1] == hand.num_vertices and torch.equal(faces, hand.faces)  # already closed
    for b in range(4):
        mesh = trimesh.Trimesh(verts[b].numpy(), faces.numpy(), process=False)
        assert mesh.is_watertight and mesh.is_winding_consistent and mesh.is_volume


def test_left_is_mirror_of_right(hand, left):
    pose = _random_pose(3, seed=4)
    transl = torch.randn(3, 3, generator=torch.Generator().manual_seed(5), dtype=torch.float64)
    betas = torch.randn(10, generator=torch.Generator().manual_seed(6), dtype=torch.float64)
    r = hand(pose, betas, transl)
    pl, tl = mirror_hand_params(pose, transl)
    lo = left(pl, betas, tl)
    flip = torch.tensor([-1.0, 1.0, 1.0], dtype=torch.float64)
    torch.testing.assert_close(lo.vertices, r.vertices * flip, rtol=0, atol=1e-12)
    torch.testing.assert_close(lo.joints, r.joints * flip, rtol=0, atol=1e-12)
    # outward normals stay outward on the mirrored mesh (winding flipped)
    torch.testing.assert_close(left.vertex_normals(lo.vertices), hand.vertex_normals(r.vertices) * flip,
                               rtol=0, atol=1e-9)
    assert left.side == "left" and hand.side == "right"
    assert left.root_joint()[0] == -hand.root_joint()[0]


def test_joint_regressor_convex_and_follows_shape(hand):
    R = hand.J_regressor
    assert torch.all(R >= 0) and torch.allclose(R.sum(-1), torch.ones(16, dtype=torch.float64))
    assert int((R > 0).sum(-1).max()) <= 80
    J = R @ hand.v_template
    betas = torch.zeros(10, dtype=torch.float64)
    betas[0] = 1.0  # global size +5 % about the wrist
    Js = hand(torch.zeros(1, 48, dtype=torch.float64), betas).joints[0, :16]
    torch.testing.assert_close(Js - J[0], 1.05 * (J - J[0]), rtol=0, atol=2e-4)
    betas = torch.zeros(10, dtype=torch.float64)
    betas[6] = 1.0  # middle finger length +6 %
    Jm = hand(torch.zeros(1, 48, dtype=torch.float64), betas).joints[0]
    rest = hand(torch.zeros(1, 48, dtype=torch.float64)).joints[0]
    assert (Jm[18] - Jm[4]).norm() / (rest[18] - rest[4]).norm() == pytest.approx(1.06, abs=0.01)
    others = [j for j in range(21) if j not in (5, 6, 18)]
    torch.testing.assert_close(Jm[others], rest[others], rtol=0, atol=3e-4)


def test_rest_joints_and_output_map(hand):
    betas = torch.randn(10, generator=torch.Generator().manual_seed(9), dtype=torch.float64)
    rest = hand.rest_joints(betas)
    torch.testing.assert_close(rest, hand(torch.zeros(1, 48, dtype=torch.float64), betas).joints[0], rtol=0, atol=0)
    torch.testing.assert_close(rest[0], hand.root_joint(betas), rtol=0, atol=1e-12)
    out = hand(_random_pose(4)).map(lambda x: x[1:3])
    assert out.vertices.shape[0] == out.joints.shape[0] == out.rotations.shape[0] == 2
