"""The manipulating hand is the one that comes close to the object over time, not the one labelled most often."""

from types import SimpleNamespace

import numpy as np

from reisom_core.hand.manipulating import choose_manipulating_side


def _hand(side, centre):
    return SimpleNamespace(side=side, valid=True, joints_cam=np.asarray(centre) + np.zeros((21, 3)))


def test_the_hand_near_the_object_wins_over_the_one_seen_more_often():
    T = 20
    obj = np.random.default_rng(0).normal(0, 0.02, (200, 3))
    T_cam_obj = np.tile(np.eye(4), (T, 1, 1))
    T_cam_obj[:, :3, 3] = [0.0, 0.0, 0.6]
    hands = []
    for t in range(T):
        per = [_hand("left", [0.3, 0.0, 0.6])]  # idle hand, seen in every frame
        if t >= 12:
            per.append(_hand("right", [0.0, 0.0, 0.62]))  # the grasping hand, seen late
        hands.append(per)
    choice = choose_manipulating_side(hands, T_cam_obj, np.ones(T, bool), obj)
    assert choice.side == "right" and choice.contact_frames["right"] == 8 and choice.contact_frames["left"] == 0
    assert "right hand came within" in choice.reason and choice.frames_seen["left"] == 20


def test_without_object_poses_the_reason_says_so():
    hands = [[_hand("left", [0, 0, 0.5])], [_hand("left", [0, 0, 0.5])], [_hand("right", [0, 0, 0.5])]]
    c = choose_manipulating_side(hands, None, None, None)
    assert c.side == "left" and "no object pose" in c.reason
    c = choose_manipulating_side([[], []], None, None, None)
    assert c.side == "right" and "no hand" in c.reason
