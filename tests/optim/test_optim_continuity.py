"""Continuity of axis-angle trajectories and the geodesic blend of MANO poses (optim.continuity)."""

import numpy as np
import pytest

from reisom_core.geometry import so3
from reisom_core.optim.continuity import slerp_hand_pose, unwrap_hand_pose


def _R(pose):
    return np.asarray(so3.axis_angle_to_matrix(np.asarray(pose).reshape(*np.shape(pose)[:-1], 16, 3)))


def test_endpoints_and_the_half_way_rotation():
    rng = np.random.default_rng(0)
    a, b = rng.normal(scale=0.5, size=(2, 48))
    np.testing.assert_allclose(_R(slerp_hand_pose(a, b, 0.0)), _R(a), atol=1e-9)
    np.testing.assert_allclose(_R(slerp_hand_pose(a, b, 1.0)), _R(b), atol=1e-9)
    za, zb = np.zeros(48), np.zeros(48)
    zb[2::3] = 1.0  # every joint 1 rad about z
    np.testing.assert_allclose(slerp_hand_pose(za, zb, 0.5)[2::3], 0.5, atol=1e-9)
    np.testing.assert_allclose(slerp_hand_pose(za, zb, 0.5)[0::3], 0.0, atol=1e-9)


@pytest.mark.parametrize("t", [0.25, 0.5, 0.75])
def test_two_representatives_of_one_rotation_blend_to_that_rotation(t):
    u = np.array([0.6, 0.0, 0.8])
    a = np.tile(u * 2.8, 16)
    b = np.tile(u * (2.8 - 2 * np.pi), 16)  # the same rotations
    np.testing.assert_allclose(_R(slerp_hand_pose(a, b, t)), _R(a), atol=1e-9)
    lin = a + t * (b - a)  # what a blend of the vectors gives: a turn of t * 2 pi away
    assert np.abs(_R(lin) - _R(a)).max() > 0.5


def test_broadcast_over_frames_and_unwrapped_afterwards():
    rng = np.random.default_rng(1)
    a = rng.normal(scale=0.4, size=(7, 48))
    b = rng.normal(scale=0.4, size=(7, 48))
    t = np.linspace(0.0, 1.0, 7)
    out = unwrap_hand_pose(slerp_hand_pose(a, b, t))
    assert out.shape == (7, 48)
    np.testing.assert_allclose(_R(out[0]), _R(a[0]), atol=1e-9)
    np.testing.assert_allclose(_R(out[-1]), _R(b[-1]), atol=1e-9)
    one = slerp_hand_pose(a[3], b, 0.5)  # one pose against a trajectory
    np.testing.assert_allclose(_R(one[2]), _R(slerp_hand_pose(a[3], b[2], 0.5)), atol=1e-12)
