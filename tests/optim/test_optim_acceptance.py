"""Per-stage acceptance: an optimized stage is kept only where its checkable terms (penetration, contact gap, jerk)
are not worse than the input's; otherwise it falls back toward the input as far as needed."""

import numpy as np
import pytest
import torch

from reisom_core.optim.acceptance import accept_stage, stage_terms
from reisom_core.optim.config import AcceptanceConfig
from reisom_core.optim.fast_hand import FastHand

B = 6


@pytest.fixture
def fast(hand_model):
    return FastHand(hand_model, torch.zeros(10, dtype=hand_model.v_template.dtype))


def _ball(radius: float):
    return lambda p: p.norm(dim=-1) - radius  # a ball at the object origin


def _nearest_vertex_distance(fast, transl):
    with torch.no_grad():
        v = fast(torch.zeros(1, 48, dtype=fast.dtype), torch.as_tensor(transl[None], dtype=fast.dtype)).vertices
    return float(v[0].norm(dim=-1).min())


def test_terms_measure_penetration_gap_and_jerk(fast):
    pose = np.zeros((B, 48))
    far = np.tile([0.0, 0.0, 0.5], (B, 1))
    T = np.tile(np.eye(4), (B, 1, 1))
    t = stage_terms(fast, pose, far, T, _ball(0.05), contact=True)
    assert t.penetration_m == 0.0
    assert t.contact_gap_m == pytest.approx(_nearest_vertex_distance(fast, far[0]) - 0.05, abs=1e-6)
    assert t.jerk == pytest.approx(0.0, abs=1e-9)  # standing still
    inside = np.zeros((B, 3))  # the hand around the ball's centre: deep inside
    t_in = stage_terms(fast, pose, inside, T, _ball(0.05), contact=True)
    assert t_in.penetration_m > 0.01 and t_in.contact_gap_m == 0.0
    jitter = far.copy()
    jitter[::2, 0] += 0.01
    assert stage_terms(fast, pose, jitter, T, None, contact=False).jerk > 0.01
    assert np.isnan(stage_terms(fast, pose, jitter, T, None, contact=False).penetration_m)


def test_result_that_closes_the_gap_without_penetrating_is_accepted(fast):
    pose = np.zeros((B, 48))
    T = np.tile(np.eye(4), (B, 1, 1))
    far = np.tile([0.0, 0.0, 0.5], (B, 1))
    d = _nearest_vertex_distance(fast, far[0])
    # moved straight toward the ball until its nearest vertex is 1 mm off the surface
    near = far.copy()
    near[:, 2] -= d - 0.05 - 0.001
    p, t, dec = accept_stage("interaction", fast, pose, far, pose, near, T, _ball(0.05), True, AcceptanceConfig())
    assert dec.decision == "optimized" and dec.alpha == 1.0 and not dec.worse
    np.testing.assert_allclose(t, near)
    rec = dec.as_dict()
    assert rec["optimized"]["contact_gap_mm"] < rec["input"]["contact_gap_mm"]


def test_result_pushed_into_the_object_falls_back_toward_the_input(fast):
    pose = np.zeros((B, 48))
    T = np.tile(np.eye(4), (B, 1, 1))
    start = np.tile([0.0, 0.0, 0.5], (B, 1))
    d = _nearest_vertex_distance(fast, start[0])
    touching = start.copy()
    touching[:, 2] -= d - 0.05  # nearest vertex on the surface
    deep = touching.copy()
    deep[:, 2] -= 0.04  # 4 cm further: well inside
    p, t, dec = accept_stage("interaction", fast, pose, touching, pose, deep, T, _ball(0.05), True,
                             AcceptanceConfig())
    assert "penetration" in dec.worse and dec.decision in ("blended", "input") and dec.alpha < 1.0
    # what comes out passes against the input, and lies on the line to it
    assert dec.chosen.penetration_m <= dec.input.penetration_m + AcceptanceConfig().penetration_tol_m
    np.testing.assert_allclose(t, touching + dec.alpha * (deep - touching))
    assert "interaction stage" in dec.reason and "penetration" in dec.reason
    off = accept_stage("interaction", fast, pose, touching, pose, deep, T, _ball(0.05), True,
                       AcceptanceConfig(enabled=False))
    assert off[2].decision == "optimized" and off[2].worse == dec.worse
    np.testing.assert_allclose(off[1], deep)


def test_jerkier_result_falls_back(fast):
    pose = np.zeros((B, 48))
    T = np.tile(np.eye(4), (B, 1, 1))
    smooth = np.tile([0.0, 0.0, 0.5], (B, 1)) + np.linspace(0, 0.05, B)[:, None] * np.array([1.0, 0, 0])
    jerky = smooth.copy()
    jerky[::2, 1] += 0.01
    p, t, dec = accept_stage("grasping", fast, pose, smooth, pose, jerky, T, None, False, AcceptanceConfig())
    assert dec.worse == ("jerk",) and dec.decision == "input" and dec.alpha == 0.0
    np.testing.assert_allclose(t, smooth)


def test_jerkier_result_falls_back_to_the_input_moved_by_the_global_offset(fast):
    """With a base (the input moved by the contact offset, one translation of all frames) the fallback keeps that
    shift, which adds no jerk, instead of returning to the unmoved input."""
    pose = np.zeros((B, 48))
    T = np.tile(np.eye(4), (B, 1, 1))
    far = np.tile([0.0, 0.0, 0.5], (B, 1))
    d = _nearest_vertex_distance(fast, far[0])
    shifted = far.copy()
    shifted[:, 2] -= d - 0.05 - 0.001  # the offset brings the nearest vertex to 1 mm off the ball
    jerky = shifted.copy()
    jerky[::2, 1] += 0.01  # the optimization closed the gap but jitters
    p, t, dec = accept_stage("interaction", fast, pose, far, pose, jerky, T, _ball(0.05), True, AcceptanceConfig(),
                             base_transl=shifted)
    assert "jerk" in dec.worse and dec.decision == "shifted" and dec.alpha == 0.0
    np.testing.assert_allclose(t, shifted)
    assert dec.chosen.jerk <= dec.input.jerk + 1e-12 and dec.chosen.contact_gap_m < dec.input.contact_gap_m
    # without the base: back to the unmoved input
    _, t0, dec0 = accept_stage("interaction", fast, pose, far, pose, jerky, T, _ball(0.05), True, AcceptanceConfig())
    assert dec0.decision == "input"
    np.testing.assert_allclose(t0, far)


def test_fallback_blends_rotations_not_axis_angle_vectors(fast):
    """The optimized pose may hold the input's rotations in another axis-angle representative (a trajectory unwrapped
    from another frame: u (theta - 2 pi)); a fallback step between the two must keep those rotations, where a blend
    of the vectors would turn the hand by a fraction of 2 pi."""
    rng = np.random.default_rng(3)
    axis = np.array([0.3, -0.8, 0.5]) / np.linalg.norm([0.3, -0.8, 0.5])
    pose_in = np.zeros((B, 48))
    pose_in[:, 3:] = rng.normal(scale=0.2, size=(B, 45))
    pose_in[:, :3] = axis * 2.5  # a global orientation of 2.5 rad
    pose_op = pose_in.copy()
    pose_op[:, :3] = axis * (2.5 - 2 * np.pi)  # the same rotation, the other representative
    T = np.tile(np.eye(4), (B, 1, 1))
    start = np.tile([0.0, 0.0, 0.5], (B, 1))
    deep = start.copy()
    deep[:, 2] = 0.0  # the optimized hand around the ball's centre: penetration worse, so the fallback runs
    p, t, dec = accept_stage("interaction", fast, pose_in, start, pose_op, deep, T, _ball(0.05), True,
                             AcceptanceConfig())
    assert dec.decision in ("blended", "input") and "penetration" in dec.worse
    with torch.no_grad():
        j_out = fast(torch.as_tensor(p, dtype=fast.dtype), torch.zeros(B, 3, dtype=fast.dtype)).joints
        j_in = fast(torch.as_tensor(pose_in, dtype=fast.dtype), torch.zeros(B, 3, dtype=fast.dtype)).joints
    np.testing.assert_allclose(j_out.numpy(), j_in.numpy(), atol=1e-6)  # the same hand, whatever the alpha
