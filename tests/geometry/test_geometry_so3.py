"""SO(3)/SE(3) helpers: round trips, stability near 0 and pi, gradients, mean, slerp, 6D, numpy/torch parity."""

import numpy as np
import torch

from reisom_core.geometry import se3, so3


def _random_aa(n, rng, max_angle=np.pi):
    axis = rng.normal(size=(n, 3))
    axis /= np.linalg.norm(axis, axis=1, keepdims=True)
    return axis * rng.uniform(0, max_angle, size=(n, 1))


def test_axis_angle_round_trip_numpy_and_torch():
    rng = np.random.default_rng(0)
    aa = _random_aa(500, rng, np.pi - 1e-3)
    R = so3.axis_angle_to_matrix(aa)
    assert isinstance(R, np.ndarray) and R.shape == (500, 3, 3)
    np.testing.assert_allclose(R @ R.transpose(0, 2, 1), np.broadcast_to(np.eye(3), R.shape), atol=1e-12)
    np.testing.assert_allclose(np.linalg.det(R), 1.0, atol=1e-12)
    np.testing.assert_allclose(so3.matrix_to_axis_angle(R), aa, atol=1e-9)
    Rt = so3.axis_angle_to_matrix(torch.from_numpy(aa))
    assert isinstance(Rt, torch.Tensor)
    np.testing.assert_allclose(Rt.numpy(), R, atol=1e-14)


def test_known_rotation_and_float32_dtype_kept():
    R = so3.axis_angle_to_matrix(np.array([0, 0, np.pi / 2], dtype=np.float32))
    assert R.dtype == np.float32
    np.testing.assert_allclose(R @ np.array([1, 0, 0]), [0, 1, 0], atol=1e-6)


def test_near_zero_and_near_pi():
    for ang in [0.0, 1e-12, 1e-8, 1e-5, np.pi - 1e-6, np.pi - 1e-9, np.pi]:
        aa = np.array([0.3, -0.5, 0.81]) / np.linalg.norm([0.3, -0.5, 0.81]) * ang
        R = so3.axis_angle_to_matrix(aa)
        back = so3.matrix_to_axis_angle(R)
        # At pi, aa and -aa are the same rotation.
        err = min(np.abs(back - aa).max(), np.abs(back + aa).max()) if ang > 3 else np.abs(back - aa).max()
        assert err < 1e-7, (ang, back, aa)
        np.testing.assert_allclose(so3.axis_angle_to_matrix(back), R, atol=1e-9)


def test_gradients_finite_near_zero_and_pi():
    for ang in [0.0, 1e-9, 1e-4, 1.0, np.pi - 1e-4]:
        aa = torch.tensor([0.6, 0.0, 0.8], dtype=torch.float64) * ang
        aa.requires_grad_(True)
        R = so3.axis_angle_to_matrix(aa)
        (R * torch.arange(9, dtype=torch.float64).reshape(3, 3)).sum().backward()
        assert torch.isfinite(aa.grad).all(), ang
        R2 = so3.axis_angle_to_matrix(aa.detach()).requires_grad_(True)
        so3.matrix_to_axis_angle(R2).sum().backward()
        assert torch.isfinite(R2.grad).all(), ang
    aa = torch.tensor([0.3, -0.2, 0.5], dtype=torch.float64, requires_grad=True)
    assert torch.autograd.gradcheck(so3.axis_angle_to_matrix, (aa,))
    assert torch.autograd.gradcheck(lambda x: so3.matrix_to_axis_angle(so3.axis_angle_to_matrix(x)), (aa,))


def test_quaternion_round_trip_and_convention():
    rng = np.random.default_rng(1)
    q = rng.normal(size=(300, 4))
    q /= np.linalg.norm(q, axis=1, keepdims=True)
    q[q[:, 0] < 0] *= -1
    R = so3.quaternion_to_matrix(q)
    np.testing.assert_allclose(so3.matrix_to_quaternion(R), q, atol=1e-10)
    # wxyz: 90 deg about z is (cos 45, 0, 0, sin 45)
    qz = so3.matrix_to_quaternion(so3.axis_angle_to_matrix(np.array([0, 0, np.pi / 2])))
    np.testing.assert_allclose(qz, [np.sqrt(0.5), 0, 0, np.sqrt(0.5)], atol=1e-12)
    np.testing.assert_allclose(so3.quaternion_to_axis_angle(qz), [0, 0, np.pi / 2], atol=1e-12)
    np.testing.assert_allclose(so3.axis_angle_to_quaternion(np.array([0, 0, np.pi / 2])), qz, atol=1e-12)
    # product composes like matrices
    q1, q2 = q[0], q[1]
    np.testing.assert_allclose(so3.quaternion_to_matrix(so3.quaternion_multiply(q1, q2)), R[0] @ R[1], atol=1e-12)


def test_geodesic_angle():
    rng = np.random.default_rng(2)
    R1 = so3.axis_angle_to_matrix(_random_aa(100, rng))
    for ang in [0.0, 1e-7, 0.3, 2.0, np.pi - 1e-7, np.pi]:
        d = _random_aa(100, rng)
        d = d / np.linalg.norm(d, axis=1, keepdims=True) * ang
        R2 = R1 @ so3.axis_angle_to_matrix(d)
        np.testing.assert_allclose(so3.geodesic_angle(R1, R2), ang, atol=2e-8)


def test_rotation_mean_is_proper_and_correct():
    rng = np.random.default_rng(3)
    R0 = so3.axis_angle_to_matrix(np.array([0.4, -1.0, 2.0]))
    # symmetric perturbations around R0 average back to R0
    d = _random_aa(50, rng, 0.2)
    Rs = np.concatenate([R0 @ so3.axis_angle_to_matrix(d), R0 @ so3.axis_angle_to_matrix(-d)])
    M = so3.rotation_mean(Rs)
    np.testing.assert_allclose(M, R0, atol=1e-3)
    assert so3.geodesic_angle(M, R0) < 2e-3
    np.testing.assert_allclose(np.linalg.det(M), 1.0, atol=1e-12)
    np.testing.assert_allclose(M @ M.T, np.eye(3), atol=1e-12)
    # weights: all weight on one rotation gives it back
    w = np.zeros(len(Rs))
    w[7] = 1.0
    np.testing.assert_allclose(so3.rotation_mean(Rs, w), Rs[7], atol=1e-12)
    # a plain matrix average is not a rotation; the mean is
    Rb = np.stack([so3.axis_angle_to_matrix(np.array([0, 0, a])) for a in (0.0, 1.5)])
    M2 = so3.rotation_mean(Rb)
    np.testing.assert_allclose(M2, so3.axis_angle_to_matrix(np.array([0, 0, 0.75])), atol=1e-12)


def test_slerp():
    R0 = so3.axis_angle_to_matrix(np.array([0.1, 0.2, 0.3]))
    w = np.array([0.0, 0.0, 2.5])
    R1 = R0 @ so3.axis_angle_to_matrix(w)
    ts = np.linspace(0, 1, 5)
    Rt = so3.slerp(R0[None], R1[None], ts)
    for t, R in zip(ts, Rt):
        np.testing.assert_allclose(R, R0 @ so3.axis_angle_to_matrix(w * t), atol=1e-12)
    q0, q1 = so3.matrix_to_quaternion(R0), so3.matrix_to_quaternion(R1)
    qm = so3.quaternion_slerp(q0, q1, 0.3)
    np.testing.assert_allclose(so3.quaternion_to_matrix(qm), R0 @ so3.axis_angle_to_matrix(w * 0.3), atol=1e-12)


def test_rotation_6d():
    rng = np.random.default_rng(4)
    R = so3.axis_angle_to_matrix(_random_aa(50, rng))
    d6 = so3.matrix_to_rotation_6d(R)
    assert d6.shape == (50, 6)
    np.testing.assert_allclose(so3.rotation_6d_to_matrix(d6), R, atol=1e-12)
    # any non-degenerate 6-vector maps to a proper rotation
    Rr = so3.rotation_6d_to_matrix(rng.normal(size=(20, 6)))
    np.testing.assert_allclose(np.linalg.det(Rr), 1.0, atol=1e-12)


def test_rotation_between_vectors():
    rng = np.random.default_rng(5)
    a, b = rng.normal(size=(30, 3)), rng.normal(size=(30, 3))
    R = so3.rotation_between_vectors(a, b)
    np.testing.assert_allclose(np.einsum("nij,nj->ni", R, a / np.linalg.norm(a, axis=1, keepdims=True)),
                               b / np.linalg.norm(b, axis=1, keepdims=True), atol=1e-12)
    Rn = so3.rotation_between_vectors(np.array([0, 0, 1.0]), np.array([0, 0, -1.0]))
    np.testing.assert_allclose(Rn @ [0, 0, 1.0], [0, 0, -1.0], atol=1e-12)
    np.testing.assert_allclose(np.linalg.det(Rn), 1.0, atol=1e-12)


def test_se3_ops_and_broadcasting():
    rng = np.random.default_rng(6)
    R = so3.axis_angle_to_matrix(_random_aa(7, rng))
    t = rng.normal(size=(7, 3))
    T = se3.make_T(R, t)
    assert T.shape == (7, 4, 4)
    np.testing.assert_allclose(se3.invert_T(T) @ T, np.broadcast_to(np.eye(4), T.shape), atol=1e-12)
    p = rng.normal(size=(7, 11, 3))
    ph = np.concatenate([p, np.ones((7, 11, 1))], -1)
    np.testing.assert_allclose(se3.transform_points(T, p), np.einsum("tij,tnj->tni", T, ph)[..., :3], atol=1e-12)
    # (T,4,4) x (N,3) broadcasts; (4,4) x (N,3) works
    assert se3.transform_points(T, p[0]).shape == (7, 11, 3)
    np.testing.assert_allclose(se3.transform_points(T[2], p[0]), se3.transform_points(T, p[0])[2], atol=1e-12)
    xyz, q = se3.T_to_xyz_wxyz(T)
    np.testing.assert_allclose(se3.xyz_wxyz_to_T(xyz, q), T, atol=1e-12)
    np.testing.assert_allclose(se3.pose7_to_T(se3.T_to_pose7(T)), T, atol=1e-12)
    xi = rng.normal(size=(7, 6))
    np.testing.assert_allclose(se3.se3_log(se3.se3_exp(xi)), xi, atol=1e-9)
    np.testing.assert_allclose(se3.invert_T(T[0]) @ T[0], np.eye(4), atol=1e-12)
    np.testing.assert_allclose(se3.transform_points(se3.invert_T(T[0]), se3.transform_points(T[0], p[0])), p[0],
                               atol=1e-12)

def test_se3_torch_differentiable():
    aa = torch.tensor([0.1, 0.2, 0.3], dtype=torch.float64, requires_grad=True)
    t = torch.tensor([0.0, 1.0, 2.0], dtype=torch.float64, requires_grad=True)
    p = torch.randn(5, 3, dtype=torch.float64)
    out = se3.transform_points(se3.make_T(so3.axis_angle_to_matrix(aa), t), p)
    out.sum().backward()
    np.testing.assert_allclose(t.grad.numpy(), [5.0, 5.0, 5.0])
    assert torch.isfinite(aa.grad).all()


def test_project_to_so3_of_reflection_and_noisy_matrix():
    R = so3.project_to_so3(np.diag([1.0, 1.0, -1.0]))
    np.testing.assert_allclose(np.linalg.det(R), 1.0, atol=1e-12)
    R0 = so3.axis_angle_to_matrix(np.array([0.5, 0.1, -0.3]))
    np.testing.assert_allclose(so3.project_to_so3(R0 * 1.3), R0, atol=1e-12)


def test_mixed_numpy_and_torch_inputs_stay_torch():
    T = se3.make_T(so3.axis_angle_to_matrix(np.array([0.1, 0.2, 0.3])), np.array([1.0, 2.0, 3.0]))
    p = torch.randn(5, 3, dtype=torch.float32, requires_grad=True)
    out = se3.transform_points(T, p)
    assert isinstance(out, torch.Tensor) and out.dtype == torch.float32
    out.sum().backward()
    np.testing.assert_allclose(out.detach().numpy(), se3.transform_points(T, p.detach().numpy()), atol=1e-5)
    assert isinstance(so3.axis_angle_to_matrix([0.0, 0.0, 1.0]), np.ndarray)


def test_a_process_first_rigid_transform_does_not_import_sympy():
    """se3.make_T broadcasts with numpy's rule: torch.broadcast_shapes' first call imports torch.fx's symbolic
    shapes and sympy (about 480 modules, 0.8 s of CPU), which the live optimizer's first window paid."""
    import subprocess
    import sys

    code = ("import sys, numpy as np\nfrom reisom_core.geometry import se3\n"
            "T = se3.invert_T(np.eye(4)[None].repeat(3, 0))\nassert T.shape == (3, 4, 4)\n"
            "print('sympy' in sys.modules)\n")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == "False"


def test_make_T_broadcasts_and_refuses_shapes_that_do_not():
    import pytest

    T = se3.make_T(torch.eye(3).expand(5, 3, 3), torch.zeros(3))
    assert T.shape == (5, 4, 4) and torch.equal(T[:, 3], torch.tensor([0.0, 0, 0, 1]).expand(5, 4))
    with pytest.raises(RuntimeError, match="do not broadcast"):
        se3.make_T(torch.eye(3).expand(2, 3, 3), torch.zeros(3, 3))
