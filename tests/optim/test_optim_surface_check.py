"""The surface check of the contact offset (optim.surface_check) and the interaction stage's limit on the
optimization's own global translation: the hand is moved only as far as the object's surface supports."""

import numpy as np
import pytest
import torch

from reisom_core.optim.config import AcceptanceConfig, EvidenceGateConfig
from reisom_core.optim.acceptance import accept_stage
from reisom_core.optim.evidence import EvidenceDecision
from reisom_core.optim.fast_hand import FastHand
from reisom_core.optim.reconstruct import _surface_limited
from reisom_core.optim.surface_check import check_offset, surface_distance

B = 5
FRACTIONS = EvidenceGateConfig().surface_fractions
TOL = EvidenceGateConfig().surface_tol_m


@pytest.fixture
def fast(hand_model):
    return FastHand(hand_model, torch.zeros(10, dtype=hand_model.v_template.dtype))


def _ball(radius: float):
    return lambda p: p.norm(dim=-1) - radius


def _touching(fast, radius=0.05):
    """Translations (B, 3) that put the rest hand's nearest vertex on the ball's surface, coming from +z."""
    t = np.array([0.0, 0.0, 0.5])
    for _ in range(20):  # the nearest vertex changes as the hand comes down
        t = t - [0.0, 0.0, surface_distance(fast, np.zeros((1, 48)), t[None], np.eye(4)[None], _ball(radius))[0]]
    return np.tile(t, (B, 1))


def test_a_hand_that_already_touches_is_not_moved_by_a_confident_offset(fast):
    tr = _touching(fast)
    T = np.tile(np.eye(4), (B, 1, 1))
    # a consistent but wrong matching asks for 4 cm along the ray, away from the surface
    chk = check_offset(fast, np.zeros((B, 48)), tr, np.array([0.0, 0.0, 0.04]), T, _ball(0.05), np.ones(B, bool),
                       FRACTIONS, TOL)
    assert chk.fraction == 0.0
    assert chk.distance_input_m < 1e-3 and chk.distance_full_m > 0.03


def test_a_floating_hand_is_moved_as_far_as_it_takes_to_touch(fast):
    tr = _touching(fast) + [0.0, 0.0, 0.06]  # 6 cm above the surface
    T = np.tile(np.eye(4), (B, 1, 1))
    chk = check_offset(fast, np.zeros((B, 48)), tr, np.array([0.0, 0.0, -0.06]), T, _ball(0.05), np.ones(B, bool),
                       FRACTIONS, TOL)
    assert chk.fraction == pytest.approx(1.0)
    # an offset twice too long: stopped where the hand touches (within the tolerance), not pushed inside
    chk2 = check_offset(fast, np.zeros((B, 48)), tr, np.array([0.0, 0.0, -0.12]), T, _ball(0.05), np.ones(B, bool),
                        FRACTIONS, TOL)
    assert 0.4 <= chk2.fraction <= 0.5
    assert chk2.distance_chosen_m <= TOL


def test_no_frame_to_check_leaves_the_gate_weight(fast):
    tr = _touching(fast)
    T = np.tile(np.eye(4), (B, 1, 1))
    chk = check_offset(fast, np.zeros((B, 48)), tr, np.array([0.0, 0.0, 0.04]), T, _ball(0.05), np.zeros(B, bool),
                       FRACTIONS, TOL)
    assert chk.fraction == 1.0


def _gate(weight):
    return EvidenceDecision("contacts", weight, 0.04, weight * 0.04, 0.005, 0.003, 0.001, 30, 25, 400, "clear")


def test_surface_limited_decision_is_recorded(fast):
    tr = _touching(fast)
    T = np.tile(np.eye(4), (B, 1, 1))
    chk = check_offset(fast, np.zeros((B, 48)), tr, np.array([0.0, 0.0, 0.04]), T, _ball(0.05), np.ones(B, bool),
                       FRACTIONS, TOL)
    g = _surface_limited(_gate(0.95), chk)
    assert g.weight == 0.0 and g.decision == "input" and g.surface_limited
    rec = g.as_dict()
    assert rec["gate_weight"] == pytest.approx(0.95) and rec["surface"]["fraction"] == 0.0
    assert "surface check" in rec["reason"]
    # a check that supports more than the gate does not raise the gate's weight
    g2 = _surface_limited(_gate(0.3), chk.__class__(1.0, 0.05, 0.0, 0.0, B))
    assert g2.weight == pytest.approx(0.3) and not g2.surface_limited and g2.decision == "contacts"
    assert "surface" in g2.as_dict()


def test_jerk_tolerance_in_physical_units(fast):
    pose = np.zeros((8, 48))
    T = np.tile(np.eye(4), (8, 1, 1))
    base = np.tile([0.0, 0.0, 0.5], (8, 1))
    base[:, 0] = 0.01 * np.arange(8)  # a steady motion: no jerk
    tiny = base.copy()
    tiny[3, 0] += 2e-6  # a jerk rise of a few micrometres per frame^3
    _, _, dec = accept_stage("grasping", fast, pose, base, pose, tiny, T, None, False, AcceptanceConfig())
    assert dec.decision == "optimized"
    _, _, dec0 = accept_stage("grasping", fast, pose, base, pose, tiny, T, None, False,
                              AcceptanceConfig(jerk_abs_tol=0.0))
    assert dec0.decision != "optimized" and "jerk" in dec0.worse
    big = base.copy()
    big[3, 0] += 1e-4
    _, _, dec1 = accept_stage("grasping", fast, pose, base, pose, big, T, None, False, AcceptanceConfig())
    assert "jerk" in dec1.worse


def test_ray_distance_ignores_the_depth_error_but_not_a_hand_moved_away(fast):
    from reisom_core.optim.surface_check import ray_surface_distance

    tr = _touching(fast)
    T = np.tile(np.eye(4), (B, 1, 1))
    cam = np.tile([0.0, 0.0, 1.5], (B, 1))  # a camera above: the ray is along z
    deep = tr + [0.0, 0.0, 0.15]  # 15 cm too far along the ray: still touching at some depth
    d = ray_surface_distance(fast, np.zeros((B, 48)), deep, T, _ball(0.05), cam, 0.4, 0.005)
    assert (d < 0.006).all()
    side = tr + [0.4, 0.0, 0.0]  # 40 cm to the side: away at every depth
    d2 = ray_surface_distance(fast, np.zeros((B, 48)), side, T, _ball(0.05), cam, 0.4, 0.005)
    assert (d2 > 0.05).all()


def test_release_is_the_trailing_run_away_from_the_object():
    from reisom_core.optim.release import detect_release

    d = np.array([0.0, 0.002, 0.001, 0.0, 0.015, 0.05, 0.09, 0.12, 0.15])
    obs = np.ones(d.size, bool)
    r = detect_release(d, obs, 0.03, 3)
    assert r.first == 4 and r.frames == 5  # back to where it began to leave (> 1 cm)
    obs2 = obs.copy()
    obs2[[6, 7]] = False  # two of the far frames unobserved: only 2 observed far frames remain
    assert detect_release(d, obs2, 0.03, 3).first is None
    assert detect_release(np.full(6, 0.2), np.ones(6, bool), 0.03, 3).first is None  # never touched
    assert detect_release(np.array([0.0, 0.0, 0.2, 0.0]), np.ones(4, bool), 0.03, 1).first is None  # not trailing


def test_released_frames_get_the_estimators_hand_moved_by_the_held_correction():
    from reisom_core.optim.release import blend_released

    n, first, blend = 12, 8, 3
    rng = np.random.default_rng(0)
    pose_in = rng.normal(scale=0.1, size=(n, 48))
    t_in = rng.normal(scale=0.05, size=(n, 3))
    corr = np.array([0.01, -0.02, 0.03])
    t_stage = t_in + corr  # the stage moved every held frame by one correction
    t_stage[first:] += 0.2  # and held the released frames to the object
    pose_stage = pose_in + 0.05
    pose, transl = blend_released(pose_stage, t_stage, pose_in, t_in, np.ones(n, bool), first, blend)
    np.testing.assert_allclose(transl[first:], t_in[first:] + corr, atol=1e-12)
    np.testing.assert_allclose(pose[first:], pose_in[first:], atol=1e-12)
    untouched = first - blend - 1
    np.testing.assert_allclose(transl[:untouched + 1], t_stage[:untouched + 1], atol=1e-12)
    assert t_stage is not transl  # new arrays, the inputs unchanged


def test_released_frames_blend_rotations_not_axis_angle_vectors():
    from reisom_core.geometry import so3
    from reisom_core.optim.release import blend_released

    n, first, blend = 10, 6, 3
    u = np.array([0.0, 0.6, 0.8])
    pose_in = np.zeros((n, 48))
    pose_in[:, :3] = u * 2.6
    pose_stage = pose_in.copy()
    pose_stage[:, :3] = u * (2.6 - 2 * np.pi)  # the same rotation, another representative
    t = np.zeros((n, 3))
    pose, _ = blend_released(pose_stage, t, pose_in, t, np.ones(n, bool), first, blend)
    R = np.asarray(so3.axis_angle_to_matrix(pose[:, :3]))
    np.testing.assert_allclose(R, np.broadcast_to(np.asarray(so3.axis_angle_to_matrix(pose_in[0, :3])), R.shape),
                               atol=1e-9)  # every frame, the blended ones too
