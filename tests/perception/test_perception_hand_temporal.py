"""Offline temporal smoothing of a fitted hand track (perception/hand_temporal.py, MediaPipeHandEstimator.smooth_tracks)."""

import numpy as np
import pytest

from reisom_core.hand import load_hand_model
from reisom_core.perception.config import MediaPipeHandConfig
from reisom_core.perception.hand_fit import PointSkeleton
from reisom_core.perception.hand_temporal import apply_weights, local_linear_weights, segments, smooth_parameters
from reisom_core.perception.hands_mediapipe import MediaPipeHandEstimator
from reisom_core.types import CameraIntrinsics, Frame, HandEstimate


def test_local_linear_weights_keep_a_linear_signal_and_split_at_gaps():
    t = np.r_[np.arange(10) / 30.0, 1.0 + np.arange(5) / 30.0]
    idx, L = local_linear_weights(np.arange(60) / 30.0, 0.067)
    assert idx.shape == L.shape == (60, 13)  # banded: each frame's neighbours within 3 sigma only
    idx, L = local_linear_weights(t[:10], 0.067)
    np.testing.assert_allclose(L.sum(1), 1.0, atol=1e-12)
    y = 0.3 + 2.0 * t[:10]
    np.testing.assert_allclose(apply_weights(idx, L, y), y, atol=1e-10)  # a steady motion is neither flattened
    #   nor lagged, the ends included
    assert [len(s) for s in segments(t, 0.2)] == [10, 5]
    # a frame whose robust weight is 0 takes its value from its neighbours only
    w = np.ones(10)
    w[4] = 0.0
    idx, L = local_linear_weights(t[:10], 0.067, w)
    assert np.all(L[4][idx[4] == 4] == 0.0) and abs(L[4].sum() - 1.0) < 1e-12


def _track(model, T=24, seed=0):
    """A hand moving smoothly over T frames at 30 fps: (stamps, pose (T, 48), transl (T, 3), joints (T, 21, 3))."""
    rng = np.random.default_rng(seed)
    t = np.arange(T) / 30.0
    base = np.r_[[0.3, -1.2, 0.4], rng.normal(0, 0.2, 45)]
    vel = np.r_[[0.6, 0.3, -0.4], rng.normal(0, 0.6, 45)]
    pose = base[None] + np.sin(2.0 * t)[:, None] * vel[None] * 0.5
    transl = np.array([0.05, -0.02, 0.6])[None] + t[:, None] * np.array([0.1, 0.05, -0.08])[None]
    sk = PointSkeleton(model, np.zeros(0, np.int64))
    joints = sk(np.concatenate([pose, transl], 1), np.zeros(0, np.int64))[:, :21]
    return t, pose, transl, joints, sk


def test_smoothing_lowers_per_frame_noise_and_drops_a_wrong_frame():
    """Per-frame fit noise (0.08 rad per joint angle, 5 mm translation) and one wrong frame (turned ~1 rad,
    moved 8 cm): the smoothed track is nearer the truth on the noisy frames, and the wrong frame is replaced by its
    neighbours' path (its weight 0) instead of pulling them."""
    model = load_hand_model("right", kind="open")
    t, pose, transl, joints, sk = _track(model)
    rng = np.random.default_rng(1)
    noisy_pose = pose + rng.normal(0, 0.08, pose.shape)
    noisy_tr = transl + rng.normal(0, 0.005, transl.shape)
    bad = 11
    noisy_pose[bad, :3] += [0.0, 1.0, 0.0]
    noisy_tr[bad] += [0.08, 0.0, 0.0]
    X = np.concatenate([noisy_pose, noisy_tr], 1)
    noisy_j = sk(X, np.zeros(0, np.int64))[:, :21]
    sp, st, w = smooth_parameters(t, noisy_pose, noisy_tr, noisy_j, sigma_s=0.067, max_gap_s=0.2)
    smooth_j = sk(np.concatenate([sp, st], 1), np.zeros(0, np.int64))[:, :21]
    err = lambda a: np.linalg.norm(a - joints, axis=-1).mean(1) * 1000  # noqa: E731  mm per frame
    e0, e1 = err(noisy_j), err(smooth_j)
    good = np.arange(len(t)) != bad
    assert e1[good].mean() < 0.7 * e0[good].mean(), (e0[good].mean(), e1[good].mean())
    assert e0[bad] > 60 and e1[bad] < 15, (e0[bad], e1[bad])
    assert w[bad] < 0.25 and w[good].min() > 0.3, (w[bad], w[good].min())
    # without the robust weights the wrong frame drags its neighbours
    _, st0, _ = smooth_parameters(t, noisy_pose, noisy_tr, noisy_j, 0.067, 0.2, robust_iterations=0)
    assert np.abs(st0[bad + 1, 0] - transl[bad + 1, 0]) > 2 * np.abs(st[bad + 1, 0] - transl[bad + 1, 0])


def test_smooth_parameters_refuses_bad_input():
    t = np.arange(5) / 30.0
    with pytest.raises(ValueError, match="sigma_s"):
        smooth_parameters(t, np.zeros((5, 48)), np.zeros((5, 3)), np.zeros((5, 21, 3)), 0.0, 0.2)
    with pytest.raises(ValueError, match="transl"):
        smooth_parameters(t, np.zeros((5, 48)), np.zeros((4, 3)), np.zeros((5, 21, 3)), 0.067, 0.2)
    with pytest.raises(ValueError, match="increase"):
        smooth_parameters(t[::-1], np.zeros((5, 48)), np.zeros((5, 3)), np.zeros((5, 21, 3)), 0.067, 0.2)


def test_smooth_tracks_replaces_each_sides_estimates_with_the_model_joints_of_the_smoothed_parameters():
    """The estimator's offline pass: every fitted estimate of the track is replaced; its joints are the hand
    model's at the smoothed parameters (with the estimate's own betas); switched off, a no-op."""
    model = load_hand_model("right", kind="open")
    t, pose, transl, joints, sk = _track(model, T=12, seed=3)
    rng = np.random.default_rng(4)
    noisy_pose = pose + rng.normal(0, 0.08, pose.shape)
    intr = CameraIntrinsics(600.0, 600.0, 320.0, 240.0, 640, 480)
    img = np.zeros((480, 640, 3), np.uint8)
    frames = [Frame(i, float(s), img, None, intr) for i, s in enumerate(t)]
    betas = np.zeros(10)
    betas[0] = 0.5
    sk.set_betas(betas)
    nj = sk(np.concatenate([noisy_pose, transl], 1), np.zeros(0, np.int64))[:, :21]

    def hands():
        out = [[HandEstimate(i, "right", True, 0.9, noisy_pose[i], betas, transl[i], nj[i], np.zeros((21, 2)),
                             hand_model="open", source="test")] for i in range(len(t))]
        out[5] = []  # a missed frame
        return out

    off = MediaPipeHandEstimator(MediaPipeHandConfig(hand_model="open"))  # off by default
    h = hands()
    assert off.smooth_tracks(frames, h) == 0 and np.array_equal(h[0][0].hand_pose, noisy_pose[0])
    est = MediaPipeHandEstimator(MediaPipeHandConfig(hand_model="open", temporal_smoothing=True))
    h = hands()
    assert est.smooth_tracks(frames, h) == len(t) - 1
    assert h[5] == []
    for i in (0, 6, 11):
        e = h[i][0]
        np.testing.assert_allclose(e.joints_cam, sk(np.r_[e.hand_pose, e.transl_cam][None], np.zeros(0, np.int64))[0, :21],
                                   atol=1e-9)
        np.testing.assert_array_equal(e.betas, betas)
    assert np.abs(est._fitter("right").betas).max() == 0.0  # the fitter's own shape is left as it was
    with pytest.raises(ValueError, match="frames"):
        est.smooth_tracks(frames[:-1], hands())


def test_a_noisy_stretch_of_the_track_is_smoothed_not_rejected_wholesale():
    """A track whose first 10 frames are fitted far worse (a fast approach) than the 20 after (a steady hold): the
    robust weights must not reject that whole stretch against the hold's noise level (the approach would then be
    extrapolated from its few kept frames); it is smoothed about as the plain regression smooths it. (A track-wide
    robust scale rejected 6 of the 10 frames here and doubled their error.)"""
    model = load_hand_model("right", kind="open")
    t, pose, transl, joints, sk = _track(model, T=30, seed=6)
    rng = np.random.default_rng(7)
    noise = np.where(np.arange(30) < 10, 1.0, 0.05)[:, None]
    noisy_pose = pose + rng.normal(0, 0.12, pose.shape) * noise
    noisy_tr = transl + rng.normal(0, 0.012, transl.shape) * noise
    nj = sk(np.concatenate([noisy_pose, noisy_tr], 1), np.zeros(0, np.int64))[:, :21]
    err, w = {}, {}
    for it in (0, 2):
        sp, st, w[it] = smooth_parameters(t, noisy_pose, noisy_tr, nj, 0.067, 0.2, robust_iterations=it)
        sj = sk(np.concatenate([sp, st], 1), np.zeros(0, np.int64))[:, :21]
        err[it] = np.linalg.norm(sj - joints, axis=-1).mean(1)[:10] * 1000
    raw = np.linalg.norm(nj - joints, axis=-1).mean(1)[:10] * 1000
    assert (w[2][:10] == 0).sum() <= 2, w[2][:10]
    assert err[2].mean() < 1.15 * err[0].mean() and err[2].mean() < 0.6 * raw.mean(), (raw.mean(), err[0].mean(),
                                                                                         err[2].mean())


def test_translation_modes_keep_the_frames_own_root_or_its_pixel():
    """``translation`` "none" keeps each frame's translation; "depth" moves the root joint along its own viewing ray
    only (its pixel is the frame's); "all" smooths it; an unknown mode is refused by name."""
    model = load_hand_model("right", kind="open")
    t, pose, transl, joints, sk = _track(model, T=20, seed=9)
    rng = np.random.default_rng(10)
    tr = transl + rng.normal(0, 0.01, transl.shape)
    nj = sk(np.concatenate([pose, tr], 1), np.zeros(0, np.int64))[:, :21]
    _, t_none, _ = smooth_parameters(t, pose, tr, nj, 0.067, 0.2, translation="none")
    np.testing.assert_array_equal(t_none, tr)
    _, t_depth, _ = smooth_parameters(t, pose, tr, nj, 0.067, 0.2, translation="depth")
    root = sk(np.concatenate([pose, t_depth], 1), np.zeros(0, np.int64))[:, 0]
    ray = nj[:, 0] / np.linalg.norm(nj[:, 0], axis=1, keepdims=True)
    np.testing.assert_allclose(root / np.linalg.norm(root, axis=1, keepdims=True), ray, atol=1e-9)
    assert np.abs(root[:, 2] - nj[:, 0, 2]).max() > 1e-3  # the depth did move
    _, t_all, _ = smooth_parameters(t, pose, tr, nj, 0.067, 0.2, translation="all")
    assert np.linalg.norm(t_all - transl, axis=1).mean() < 0.7 * np.linalg.norm(tr - transl, axis=1).mean()
    with pytest.raises(ValueError, match="sideways"):
        smooth_parameters(t, pose, tr, nj, 0.067, 0.2, translation="sideways")
