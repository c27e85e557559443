"""Joint orders: MANO21 <-> MediaPipe index arrays, names and parent arrays agree."""

from __future__ import annotations

import numpy as np

from reisom_core.hand import joints as J


def test_permutations_invert():
    assert sorted(J.MANO21_TO_MEDIAPIPE.tolist()) == list(range(21))
    x = np.random.default_rng(0).normal(size=(7, 21, 3))
    np.testing.assert_array_equal(x[:, J.MANO21_TO_MEDIAPIPE][:, J.MEDIAPIPE_TO_MANO21], x)


def test_names_map_to_each_other():
    mano_to_mp_name = {"wrist": "wrist", "thumb1": "thumb_cmc", "thumb2": "thumb_mcp", "thumb3": "thumb_ip"}
    for f in ("index", "middle", "ring", "pinky"):
        mano_to_mp_name |= {f"{f}1": f"{f}_mcp", f"{f}2": f"{f}_pip", f"{f}3": f"{f}_dip"}
    for f in J.FINGER_NAMES:
        mano_to_mp_name[f"{f}_tip"] = f"{f}_tip"
    for mp_index, mano_index in enumerate(J.MANO21_TO_MEDIAPIPE):
        assert mano_to_mp_name[J.MANO21_JOINT_NAMES[mano_index]] == J.MEDIAPIPE_JOINT_NAMES[mp_index]


def test_parents_agree_across_orders():
    inv = J.MEDIAPIPE_TO_MANO21
    for mp in range(1, 21):
        mano = J.MANO21_TO_MEDIAPIPE[mp]
        assert J.MEDIAPIPE_PARENTS[mp] == inv[J.MANO21_PARENTS[mano]]
    np.testing.assert_array_equal(J.MANO21_PARENTS[:16], J.MANO16_PARENTS)
    assert [J.MANO21_JOINT_NAMES[i] for i in J.MANO21_FINGERTIPS] == [f"{f}_tip" for f in J.FINGER_NAMES]
    for f, chain in J.MANO21_FINGER_CHAINS.items():
        assert all(J.MANO21_PARENTS[chain[i + 1]] == chain[i] for i in range(3)), f
