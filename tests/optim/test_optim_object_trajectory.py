"""Object trajectory: rotation mean, One-Euro smoothing on translation and rotation, filling lost poses."""

import math

import numpy as np

from reisom_core.geometry import so3
from reisom_core.optim.config import OneEuroConfig
from reisom_core.optim.object_trajectory import (
    fill_invalid_poses,
    one_euro_filter,
    smooth_object_trajectory,
    stationary_pose,
)


def _T(R, t):
    T = np.tile(np.eye(4), (len(t), 1, 1))
    T[:, :3, :3] = R
    T[:, :3, 3] = t
    return T


def test_stationary_mean_is_a_rotation_and_the_known_mean():
    R0 = so3.axis_angle_to_matrix(np.array([0.3, -1.2, 0.5]))
    # symmetric perturbations about R0: +-a about x and +-a about y -> the chordal mean is R0 exactly
    a = math.radians(10)
    ds = [np.array([a, 0, 0]), np.array([-a, 0, 0]), np.array([0, a, 0]), np.array([0, -a, 0])]
    Rs = np.stack([R0 @ so3.axis_angle_to_matrix(d) for d in ds])
    t = np.array([[0.1, 0.2, 0.3], [0.3, 0.2, 0.1], [0.2, 0.0, 0.2], [0.2, 0.4, 0.2]])
    mean = stationary_pose(_T(Rs, t))
    R = mean[:3, :3]
    assert np.allclose(R @ R.T, np.eye(3), atol=1e-12)
    assert abs(np.linalg.det(R) - 1.0) < 1e-12
    assert so3.geodesic_angle(R, R0) < 1e-9
    assert np.allclose(mean[:3, 3], [0.2, 0.2, 0.2])
    # a plain matrix average would not be a rotation
    M = Rs.mean(0)
    assert abs(np.linalg.det(M) - 1.0) > 1e-3


def test_one_euro_keeps_a_constant_pose_fixed():
    R0 = so3.axis_angle_to_matrix(np.array([0.1, 2.0, -0.4]))
    T = _T(np.broadcast_to(R0, (20, 3, 3)), np.tile([0.1, -0.2, 0.7], (20, 1)))
    out = one_euro_filter(T, OneEuroConfig())
    assert np.allclose(out, T, atol=1e-12)


def test_one_euro_reduces_jitter_translation_and_rotation():
    rng = np.random.default_rng(0)
    n = 120
    s = np.arange(n) / 15.0
    t_true = np.stack([0.1 * np.sin(s), 0.05 * s, 0.6 + 0 * s], 1)
    rv_true = np.stack([0.3 * np.sin(0.5 * s), 0.2 * s, 0 * s], 1)
    R_true = so3.axis_angle_to_matrix(rv_true)
    t_noisy = t_true + rng.normal(scale=0.004, size=t_true.shape)
    R_noisy = R_true @ so3.axis_angle_to_matrix(rng.normal(scale=math.radians(2), size=(n, 3)))
    out = one_euro_filter(_T(R_noisy, t_noisy), OneEuroConfig())
    # jitter = mean second difference magnitude
    jit = lambda x: np.linalg.norm(np.diff(x, 2, axis=0), axis=1).mean()  # noqa: E731
    assert jit(out[:, :3, 3]) < 0.5 * jit(t_noisy)
    ang_out = so3.geodesic_angle(out[:-1, :3, :3], out[1:, :3, :3])
    ang_in = so3.geodesic_angle(R_noisy[:-1], R_noisy[1:])
    assert ang_out.mean() < 0.6 * ang_in.mean()
    # still rotations
    RtR = np.einsum("nji,njk->nik", out[:, :3, :3], out[:, :3, :3])
    assert np.allclose(RtR, np.eye(3), atol=1e-9)
    # and it follows the signal (lag bounded)
    assert np.abs(out[:, :3, 3] - t_true).max() < 0.03


def test_smooth_trajectory_is_stationary_before_and_continuous_at_grasp():
    rng = np.random.default_rng(2)
    n = 30
    t = np.tile([0.0, 0.0, 0.5], (n, 1)) + rng.normal(scale=0.001, size=(n, 3))
    t[11:, 2] += 0.01 * np.arange(1, n - 10)
    T = _T(np.broadcast_to(np.eye(3), (n, 3, 3)), t)
    out = smooth_object_trajectory(T, 10, OneEuroConfig())
    assert np.allclose(out[:11], out[0])
    assert np.allclose(out[0, :3, 3], t[:11].mean(0))
    # continuous at the grasp within about one frame's motion (1 cm here): the zero-phase filter rounds the
    # start-up corner, the paper's causal filter lags behind it
    assert np.linalg.norm(out[11, :3, 3] - out[10, :3, 3]) < 0.02
    causal = smooth_object_trajectory(T, 10, OneEuroConfig(zero_phase=False))
    assert np.linalg.norm(causal[11, :3, 3] - causal[10, :3, 3]) < 0.011
    # after the start-up the zero-phase filter has no lag, the causal one trails the motion
    truth = 0.5 + 0.01 * np.arange(1, n - 10)
    lag_zero = np.abs(out[15:-1, 2, 3] - truth[4:-1]).mean()
    lag_causal = np.abs(causal[15:-1, 2, 3] - truth[4:-1]).mean()
    assert lag_zero < 0.003 < lag_causal
    none = smooth_object_trajectory(T, None, OneEuroConfig())
    assert np.allclose(none, none[0])


def test_one_euro_follows_a_fast_lift():
    """The speed term is what lets the filter follow a fast motion: the paper's beta = 0.01 read per mm/s (the
    default 10 s/m) keeps the zero-phase output within a few mm of a 0.5 m/s lift; read per m/s the speed term is
    nil and the filter, a fixed 1.5 Hz low-pass, cuts the lift's corners by more than a centimetre."""
    n = 24
    z = np.zeros(n)
    v = 0.5 / 30.0  # m per frame
    z[8:16] = v * np.arange(1, 9) ** 2 / 8.0  # accelerating ...
    z[16:] = z[15] + v * np.arange(1, n - 15)  # ... then steady
    T = _T(np.broadcast_to(np.eye(3), (n, 3, 3)), np.stack([0 * z, 0 * z, 0.5 + z], 1))
    fast = smooth_object_trajectory(T, 7, OneEuroConfig())
    flat = smooth_object_trajectory(T, 7, OneEuroConfig(beta=0.01))
    err = lambda out: np.abs(out[8:-2, 2, 3] - T[8:-2, 2, 3]).max()  # noqa: E731
    assert err(fast) < 0.006 < 0.01 < err(flat)


def test_fill_invalid_poses_interpolates():
    T = _T(so3.axis_angle_to_matrix(np.array([[0, 0, 0], [0, 0, 0], [0, 0, 1.0]])),
           np.array([[0, 0, 0], [5, 5, 5], [1.0, 0, 0]]))
    out = fill_invalid_poses(T, np.array([True, False, True]))
    assert np.allclose(out[1, :3, 3], [0.5, 0, 0])
    assert abs(so3.geodesic_angle(np.eye(3), out[1, :3, :3]) - 0.5) < 1e-9


def test_a_late_grasp_frame_does_not_make_the_filtered_track_catch_up():
    """The object moves from frame 10 but t* is found at 18: with ``start="tracked"`` the filter starts from the
    tracked pose at t* (the supplementary's o^_{t*} = o_{t*}), so the interaction frames follow the track at once;
    from the stationary mean (the default) they first catch up with the object 8 frames of motion away, a jerk
    the hand carried by the track inherits."""
    n = 40
    t = np.tile([0.0, 0.0, 0.5], (n, 1))
    t[10:, 2] += 0.012 * np.arange(n - 10)  # 36 cm/s
    T = _T(np.broadcast_to(np.eye(3), (n, 3, 3)), t)

    def jerk(x):
        return np.abs(x[3:] - 3 * x[2:-1] + 3 * x[1:-2] - x[:-3]).max()

    out = smooth_object_trajectory(T, 18, OneEuroConfig(start="tracked"))
    assert np.allclose(out[:19], out[0])  # frames 0..t* the stationary mean
    assert np.abs(out[19:-2, 2, 3] - t[19:-2, 2]).max() < 0.004
    assert jerk(out[19:, 2, 3]) < 0.002
    caught = smooth_object_trajectory(T, 18, OneEuroConfig())
    assert np.abs(caught[19:-2, 2, 3] - t[19:-2, 2]).max() > 0.01
    assert jerk(caught[19:, 2, 3]) > 2 * jerk(out[19:, 2, 3])
