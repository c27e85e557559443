"""Re-expressing hand parameters in another frame moves the mesh exactly like the rigid motion T_b_a."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from scipy.spatial.transform import Rotation

from reisom_core.errors import InputError
from reisom_core.hand import load_hand_model, transform_hand_params
from reisom_core.geometry.so3 import matrix_to_axis_angle


def _random_T(n: int, seed: int) -> np.ndarray:
    rng = np.random.default_rng(seed)
    T = np.tile(np.eye(4), (n, 1, 1))
    T[:, :3, :3] = Rotation.random(n, random_state=seed).as_matrix()
    T[:, :3, 3] = rng.normal(scale=0.5, size=(n, 3))
    return T


@pytest.fixture(scope="module")
def hand():
    return load_hand_model("right", kind="open", dtype=torch.float64)


@pytest.mark.parametrize("per_frame", [False, True])
def test_numpy_transform_is_rigid_motion(hand, per_frame):
    rng = np.random.default_rng(0)
    T = 4
    pose = rng.normal(scale=0.5, size=(T, 48))
    pose[0, :3] = [np.pi - 1e-3, 0.0, 0.0]  # near the pi singularity too
    transl = rng.normal(scale=0.2, size=(T, 3))
    betas = rng.normal(size=10)
    T_b_a = _random_T(T, 1) if per_frame else _random_T(1, 1)[0]
    J0 = hand.root_joint(torch.tensor(betas)).numpy()
    pose_b, transl_b = transform_hand_params(pose, transl, J0, T_b_a)
    assert isinstance(pose_b, np.ndarray) and pose_b.shape == (T, 48)
    np.testing.assert_array_equal(pose_b[:, 3:], pose[:, 3:])
    va = hand(torch.tensor(pose), torch.tensor(betas), torch.tensor(transl)).vertices.numpy()
    vb = hand(torch.tensor(pose_b), torch.tensor(betas), torch.tensor(transl_b)).vertices.numpy()
    Tm = np.broadcast_to(T_b_a, (T, 4, 4))
    expect = np.einsum("tij,tvj->tvi", Tm[:, :3, :3], va) + Tm[:, None, :3, 3]
    np.testing.assert_allclose(vb, expect, atol=1e-10)


def test_torch_transform_matches_numpy_and_has_gradients(hand):
    rng = np.random.default_rng(2)
    pose = rng.normal(scale=0.7, size=(5, 48))
    transl = rng.normal(scale=0.2, size=(5, 3))
    T_b_a = _random_T(5, 3)
    J0 = hand.root_joint().numpy()
    pn, tn = transform_hand_params(pose, transl, J0, T_b_a)
    pt = torch.tensor(pose, requires_grad=True)
    pb, tb = transform_hand_params(pt, torch.tensor(transl), torch.tensor(J0), torch.tensor(T_b_a))
    # compare rotations (axis-angle is unique in [0, pi))
    np.testing.assert_allclose(Rotation.from_rotvec(pb[:, :3].detach().numpy()).as_matrix(),
                               Rotation.from_rotvec(pn[:, :3]).as_matrix(), atol=1e-10)
    np.testing.assert_allclose(tb.numpy(), tn, atol=1e-12)
    (pb.sum() + tb.sum()).backward()
    assert torch.isfinite(pt.grad).all()


def test_matrix_to_axis_angle_round_trip():
    rv = np.concatenate([Rotation.random(50, random_state=4).as_rotvec(),
                         [[0, 0, 0], [1e-9, 0, 0], [np.pi - 1e-6, 0, 0], [0, 0, np.pi - 1e-7]]])
    got = matrix_to_axis_angle(torch.tensor(Rotation.from_rotvec(rv).as_matrix()))
    np.testing.assert_allclose(Rotation.from_rotvec(got.numpy()).as_matrix(), Rotation.from_rotvec(rv).as_matrix(),
                               atol=1e-9)


def test_bad_shapes_raise():
    with pytest.raises(InputError, match="T_b_a"):
        transform_hand_params(np.zeros((3, 48)), np.zeros((3, 3)), np.zeros(3), np.eye(4)[None].repeat(2, 0))
    with pytest.raises(InputError, match="hand_pose"):
        transform_hand_params(np.zeros((3, 45)), np.zeros((3, 3)), np.zeros(3), np.eye(4))


def test_transform_with_pose_correctives_and_left_hand(fake_mano_dir, tmp_path):
    """Pose correctives depend only on the finger rotations, so the rigid-motion identity holds for MANO too."""
    for side in ("right", "left"):
        m = load_hand_model(side, kind="mano", mano_dir=fake_mano_dir, cache_dir=tmp_path, dtype=torch.float64)
        assert m.has_pose_correctives
        rng = np.random.default_rng(5)
        pose = rng.normal(scale=0.5, size=(3, 48))
        transl = rng.normal(scale=0.2, size=(3, 3))
        T_b_a = _random_T(3, 6)
        J0 = m.root_joint().numpy()
        pose_b, transl_b = transform_hand_params(pose, transl, J0, T_b_a)
        va = m(torch.tensor(pose), None, torch.tensor(transl)).vertices.numpy()
        vb = m(torch.tensor(pose_b), None, torch.tensor(transl_b)).vertices.numpy()
        np.testing.assert_allclose(vb, np.einsum("tij,tvj->tvi", T_b_a[:, :3, :3], va) + T_b_a[:, None, :3, 3],
                                   atol=1e-10)
