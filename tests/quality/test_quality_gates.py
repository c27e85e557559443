"""The quality gates on a synthetic sequence with exact ground truth: the clean sequence passes every gate, and
each corruption of it (the hand removed, the mask dilated over the hand, an oversized mesh, no contacts, a wrist
jump, a lost object track, an unsure hand choice) fails exactly the gate that names it. The egocentric case of
issue 12 (manipulating hand never detected, an idle other hand seen twice, grasp with 0 contacts, mask and mesh
swallowing the hand, a 199 mm wrist jump) fails with every reason named."""

from __future__ import annotations

import copy
from dataclasses import replace

import cv2
import numpy as np
import pytest

from reisom_core.quality import (FLAG_HAND_UNOBSERVED, FLAG_OBJECT_LOST, FLAG_WRIST_JUMP, QualityConfig,
                                 QualityInputs, assess_quality)
from reisom_core.types import HandTrajectory, ReconstructionResult

pytestmark = pytest.mark.slow


@pytest.fixture(scope="module")
def synth():
    import torch

    from reisom_core.hand import load_hand_model
    from reisom_core.synth import SynthConfig, generate_sequence

    torch.set_num_threads(1)
    cfg = SynthConfig(object="ycb:006_mustard_bottle", frames=24, width=160, height=120, seed=4, task="lift",
                      hand_model="open")
    return generate_sequence(cfg, hand_model=load_hand_model("right", kind="open"))


def _result(s, observed=None, joints=None) -> ReconstructionResult:
    """The ground truth as a reconstruction (what a perfect optimizer would return)."""
    g = s.gt
    return ReconstructionResult(
        stamps_s=g.stamps_s, hand=HandTrajectory(g.side, g.hand_pose, g.betas, g.transl,
                                                 joints=g.joints_world if joints is None else joints),
        T_world_obj=g.T_world_obj, T_world_cam=g.T_world_cam, T_world_scene=np.eye(4), grasp_frame=g.grasp_frame,
        stage=g.stage, observed=s.perception.hand.valid.copy() if observed is None else observed,
        hand_model="open")


def _detections(seq):
    h = seq.hand
    return [[(h.side, bool(h.valid[t]), None if h.keypoints_2d is None else h.keypoints_2d[t])]
            for t in range(seq.num_frames)]


def _inputs(s, seq=None, pairs=120.0, **kw) -> QualityInputs:
    seq = seq or s.perception
    return QualityInputs(losses={"interaction/pairs": pairs}, detections=_detections(seq),
                         depth_m=list(s.depth_m), **kw)


def _gates(report) -> set[str]:
    return {f["gate"] for f in report.failures}


def test_clean_sequence_passes_every_gate(synth):
    report = assess_quality(synth.perception, _result(synth), _inputs(synth))
    assert report.passed, report.failures
    m = report.measures
    assert m["hand_coverage"]["value"] >= 0.5 and m["object_coverage"]["value"] >= 0.9
    assert m["mask_hand_overlap"]["frames"] >= 3 and m["mask_hand_overlap"]["median"] < 0.5
    assert 0.7 < m["mesh"]["extent_ratio"] < 1.3 and m["mesh"]["free_space_violation"] < 0.15
    assert m["camera"]["static"]  # the dexycb profile's camera does not move
    assert m["hand_choice"]["side"] == "right" and "most frames" in m["hand_choice"]["reason"]
    block = report.as_dict()
    assert block["passed"] and block["num_frames"] == 24 and block["valid_frames"] == int(report.frame_valid.sum())


def test_hand_removed_fails_hand_coverage(synth):
    g = synth.gt
    inter = np.flatnonzero(g.stage == 1)
    observed = np.zeros(g.num_frames, bool)
    observed[inter[:2]] = True  # seen in 2 interaction frames only
    seq = replace(synth.perception, hand=replace(synth.perception.hand, valid=observed))
    report = assess_quality(seq, _result(synth, observed=observed), _inputs(synth, seq))
    assert _gates(report) == {"hand_coverage"}, report.failures
    reason = report.failures[0]["reason"]
    assert f"2 of the {inter.size} interaction frames" in reason
    assert (report.frame_flags & FLAG_HAND_UNOBSERVED).any()
    assert "--accept-poor" in report.message()


def test_mask_dilated_over_the_hand_fails_overlap(synth):
    k = np.ones((9, 9), np.uint8)
    hand = np.stack([cv2.dilate(m.astype(np.uint8), k) > 0 for m in synth.hand_mask])
    masks = synth.perception.masks | hand
    seq = replace(synth.perception, masks=masks)
    report = assess_quality(seq, _result(synth), _inputs(synth, seq))
    assert "mask_hand_overlap" in _gates(report), report.measures["mask_hand_overlap"]
    assert report.measures["mask_hand_overlap"]["median"] > 0.5


def test_oversized_mesh_fails_the_mesh_gates(synth):
    obj = synth.perception.obj
    seq = replace(synth.perception, obj=replace(obj, vertices_obj=2.0 * np.asarray(obj.vertices_obj)))
    report = assess_quality(seq, _result(synth), _inputs(synth, seq))
    assert {"mesh_extent", "mesh_free_space"} <= _gates(report), report.measures["mesh"]
    assert report.measures["mesh"]["extent_ratio"] > 1.5


def test_grasp_without_contacts_fails(synth):
    report = assess_quality(synth.perception, _result(synth), _inputs(synth, pairs=0.0))
    assert _gates(report) == {"contact_pairs"}
    assert f"grasp is reported at frame {synth.gt.grasp_frame}" in report.failures[0]["reason"]
    # no grasp reported: zero pairs are not a contradiction
    none = replace(_result(synth), grasp_frame=None, stage=np.zeros(synth.gt.num_frames, np.int64))
    assert "contact_pairs" not in _gates(assess_quality(synth.perception, none, _inputs(synth, pairs=0.0)))


def test_wrist_jump_fails_and_flags_the_frame(synth):
    joints = synth.gt.joints_world.copy()
    joints[16:] += np.array([0.199, 0.0, 0.0])  # 199 mm in one frame at 30 frames/s
    report = assess_quality(synth.perception, _result(synth, joints=joints), _inputs(synth))
    assert _gates(report) == {"wrist_jump"}
    assert "into frame 16" in report.failures[0]["reason"] and report.measures["wrist_jump"]["max_excess_m"] > 0.15
    assert report.frame_flags[16] & FLAG_WRIST_JUMP and not report.frame_flags[17] & FLAG_WRIST_JUMP


def test_lost_object_track_fails_object_coverage(synth):
    obj = synth.perception.obj
    valid = np.zeros(synth.gt.num_frames, bool)
    valid[:8] = True
    seq = replace(synth.perception, obj=replace(obj, valid=valid))
    report = assess_quality(seq, _result(synth), _inputs(synth, seq))
    assert "object_coverage" in _gates(report)
    assert (report.frame_flags[8 + 6:] & FLAG_OBJECT_LOST).all() and not (report.frame_flags[:8] & FLAG_OBJECT_LOST).any()


def test_hand_stage_choice_is_reported_and_gated(synth):
    choice = {"side": "right", "reason": "closest to the object in 20 frames", "confident": True}
    report = assess_quality(synth.perception, _result(synth), _inputs(synth, hand_choice=choice))
    assert report.passed and report.measures["hand_choice"]["reason"] == choice["reason"]
    unsure = dict(choice, confident=False, reason="both hands equally close")
    report = assess_quality(synth.perception, _result(synth), _inputs(synth, hand_choice=unsure))
    assert _gates(report) == {"hand_choice"} and "both hands equally close" in report.failures[0]["reason"]


def test_disabled_gates_measure_but_do_not_fail(synth):
    report = assess_quality(synth.perception, _result(synth), _inputs(synth, pairs=0.0),
                            QualityConfig(enabled=False))
    assert report.passed and report.measures["failures_if_enabled"][0]["gate"] == "contact_pairs"


def test_threshold_is_the_configured_one(synth):
    strict = QualityConfig(min_hand_coverage=1.01)
    assert "hand_coverage" in _gates(assess_quality(synth.perception, _result(synth), _inputs(synth), strict))


def test_egocentric_idle_hand_case_fails_naming_every_reason(synth):
    """Issue 12's salt-shaker clip rebuilt: the manipulating (right) hand never detected, the idle left hand in 2
    frames and taken by majority, a grasp with 0 contact pairs, the mask (and the mesh fused from it) holding the
    hand, a 199 mm wrist jump."""
    g, per = synth.gt, synth.perception
    T = g.num_frames
    left = np.zeros(T, bool)
    seen = np.flatnonzero(per.hand.valid & (np.arange(T) <= g.grasp_frame))
    left[seen[:2]] = True  # the idle hand, seen twice before the grasp
    hand = copy.copy(per.hand)
    hand = replace(hand, side="left", valid=left)
    k = np.ones((9, 9), np.uint8)
    masks = per.masks | np.stack([cv2.dilate(m.astype(np.uint8), k) > 0 for m in synth.hand_mask])
    obj = replace(per.obj, vertices_obj=1.8 * np.asarray(per.obj.vertices_obj))
    seq = replace(per, hand=hand, masks=masks, obj=obj)
    joints = g.joints_world.copy()
    joints[10:] += np.array([0.0, 0.199, 0.0])
    res = _result(synth, observed=left, joints=joints)
    res = replace(res, hand=replace(res.hand, side="left"))
    # the detector saw the right hand's keypoints nowhere; the left one twice (its keypoints on the hand mask)
    detections = [[("left", bool(left[t]), per.hand.keypoints_2d[t])] for t in range(T)]
    inputs = QualityInputs(losses={"interaction/pairs": 0.0}, detections=detections, depth_m=list(synth.depth_m))
    report = assess_quality(seq, res, inputs)
    assert not report.passed
    gates = _gates(report)
    assert {"hand_coverage", "contact_pairs", "wrist_jump"} <= gates, report.failures
    # two frames with a hand are too few to judge the overlap, but it is measured
    assert report.measures["mask_hand_overlap"]["frames"] == 2 and report.measures["mask_hand_overlap"]["median"] > 0.5
    assert gates & {"mesh_extent", "mesh_free_space"}, report.measures["mesh"]
    msg = report.message()
    assert "left hand was seen in 0 of" in msg and "0 hand-object contact pairs" in msg and "into frame 10" in msg
    assert "--accept-poor" in msg
    assert report.measures["hand_choice"]["detections_per_side"] == {"right": 0, "left": 2}
