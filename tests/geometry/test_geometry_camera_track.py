"""The camera track before the optimizer: a static noisy track snapped, a moving one smoothed within tolerance of
its true path, a jump kept sharp, a slow real drift not mistaken for a static camera."""

from __future__ import annotations

import math

import numpy as np
import pytest

from reisom_core.geometry import so3
from reisom_core.geometry.camera_track import CameraTrackConfig, process_camera_track

FPS = 30.0


def _poses(t: np.ndarray, rotvec: np.ndarray) -> np.ndarray:
    T = np.repeat(np.eye(4)[None], len(t), 0)
    T[:, :3, :3] = so3.axis_angle_to_matrix(rotvec)
    T[:, :3, 3] = t
    return T


def _noisy(rng: np.random.Generator, T_true: np.ndarray, sigma_m: float, sigma_rad: float) -> np.ndarray:
    T = T_true.copy()
    T[:, :3, 3] += rng.normal(0.0, sigma_m, (len(T), 3))
    T[:, :3, :3] = T[:, :3, :3] @ so3.axis_angle_to_matrix(rng.normal(0.0, sigma_rad, (len(T), 3)))
    return T


def _errors(T: np.ndarray, T_true: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    return (np.linalg.norm(T[:, :3, 3] - T_true[:, :3, 3], axis=1),
            np.asarray(so3.geodesic_angle(T[:, :3, :3], T_true[:, :3, :3])))


def _stamps(n: int) -> np.ndarray:
    return np.arange(n) / FPS


def test_a_static_noisy_track_is_snapped_to_one_pose_near_the_truth():
    rng = np.random.default_rng(3)
    n = 60
    T_true = _poses(np.repeat([[0.1, -0.05, 0.02]], n, 0), np.repeat([[0.1, 0.2, -0.05]], n, 0))
    T_in = _noisy(rng, T_true, 0.0005, math.radians(0.05))
    T_out, d = process_camera_track(T_in, _stamps(n))
    assert d.static and d.action == "snapped", d.reason
    assert np.allclose(T_out, T_out[0])  # one pose in every frame
    e_in, r_in = _errors(T_in, T_true)
    e_out, r_out = _errors(T_out, T_true)
    assert e_out.max() < 0.3 * e_in.mean() and r_out.max() < 0.3 * r_in.mean()
    assert d.path_out_m == 0.0 and d.path_m > 0.02  # the jitter's path is gone
    assert 0.0003 < d.noise_m < 0.0008  # the noise is measured, about 0.5 mm
    rec = d.as_dict()
    assert rec["static"] is True and rec["action"] == "snapped" and "thresholds" in rec


def test_a_moving_track_is_smoothed_within_tolerance_of_its_true_path():
    rng = np.random.default_rng(4)
    n = 120
    s = _stamps(n)
    # head-like sway: 6 cm at 0.4 Hz plus a slow walk forward, turning 8 deg back and forth
    t = np.stack([0.06 * np.sin(2 * np.pi * 0.4 * s), 0.02 * np.cos(2 * np.pi * 0.3 * s), 0.1 * s], axis=1)
    rv = np.stack([np.zeros(n), math.radians(8) * np.sin(2 * np.pi * 0.35 * s), 0.05 * s], axis=1)
    T_true = _poses(t, rv)
    T_in = _noisy(rng, T_true, 0.001, math.radians(0.1))
    T_out, d = process_camera_track(T_in, s)
    assert not d.static and d.action == "smoothed" and d.jumps == [], d.reason
    e_in, r_in = _errors(T_in, T_true)
    e_out, r_out = _errors(T_out, T_true)
    assert np.sqrt(np.mean(e_out**2)) < 0.7 * np.sqrt(np.mean(e_in**2))
    assert np.sqrt(np.mean(r_out**2)) < 0.7 * np.sqrt(np.mean(r_in**2))
    assert e_out.max() < 0.004 and r_out.max() < math.radians(0.4)
    # jitter (third differences) is what it removes
    j_in = np.linalg.norm(np.diff(T_in[:, :3, 3], 3, axis=0), axis=1).mean()
    j_out = np.linalg.norm(np.diff(T_out[:, :3, 3], 3, axis=0), axis=1).mean()
    assert j_out < 0.3 * j_in
    # a noise-free moving track comes out where it was (no bias on real motion)
    T_clean, d_clean = process_camera_track(T_true, s)
    e_c, r_c = _errors(T_clean, T_true)
    assert not d_clean.static and e_c.max() < 0.0005 and r_c.max() < math.radians(0.05)


def test_a_step_motion_is_not_smeared():
    rng = np.random.default_rng(5)
    n, k = 80, 40
    t = np.zeros((n, 3))
    t[k:] = [0.05, 0.0, 0.01]  # the camera is bumped 5 cm between frames k-1 and k
    rv = np.zeros((n, 3))
    rv[k:] = [0.0, math.radians(3.0), 0.0]
    T_true = _poses(t, rv)
    T_in = _noisy(rng, T_true, 0.0003, math.radians(0.03))
    T_out, d = process_camera_track(T_in, _stamps(n))
    assert not d.static and d.jumps == [k], d.reason
    e_out, r_out = _errors(T_out, T_true)
    assert e_out[k - 2:k + 2].max() < 0.0015  # the frames on both sides of the jump stay on their side
    assert r_out[k - 2:k + 2].max() < math.radians(0.15)
    # a plain smoothing across it would have put those frames centimetres off
    T_blur, _ = process_camera_track(T_in, _stamps(n), CameraTrackConfig(jump_min_m=1.0, jump_min_rad=1.0))
    assert _errors(T_blur, T_true)[0][k - 1:k + 1].max() > 0.005


def test_a_slow_real_drift_is_not_taken_for_a_static_camera():
    rng = np.random.default_rng(6)
    n = 60
    s = _stamps(n)
    t = np.stack([0.012 * s / s[-1], np.zeros(n), np.zeros(n)], axis=1)  # 12 mm over 2 s, within the 2 cm bound
    T_true = _poses(t, np.zeros((n, 3)))
    T_in = _noisy(rng, T_true, 0.0003, math.radians(0.02))
    T_out, d = process_camera_track(T_in, s)
    assert not d.static and d.action == "smoothed", d.reason
    assert _errors(T_out, T_true)[0].max() < 0.001


@pytest.mark.parametrize("cfg", [CameraTrackConfig(enabled=False), CameraTrackConfig(min_frames=100)])
def test_disabled_or_short_tracks_are_kept_as_they_came(cfg):
    rng = np.random.default_rng(7)
    T_in = _noisy(rng, _poses(np.zeros((20, 3)), np.zeros((20, 3))), 0.0005, 0.0)
    T_out, d = process_camera_track(T_in, _stamps(20), cfg)
    assert d.action == "kept" and d.static  # still measured
    assert np.array_equal(T_out, T_in)
