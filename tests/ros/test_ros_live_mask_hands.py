"""Hand exclusion in the live mask: the mask node does not wait for the hand stage; it leaves out the hands of the
hand stage's frame nearest to its own (within hands_max_age_s), and none when that frame is too far away."""

from __future__ import annotations

import numpy as np
import pytest

pytestmark = pytest.mark.ros

W, H = 96, 72
BOX = (16.0, 12.0, 80.0, 60.0)


def _hand(stamp_ns: int):
    from reisom_core import topics as T
    from reisom_core.io import cdr, convert

    # a hand whose 21 keypoints spread over the box's left part (a palm and fingers about 24 px across)
    kp = np.stack([np.linspace(24, 44, 21), np.linspace(20, 44, 21)], 1)
    hand = convert.HandFrame(side="right", valid=True, confidence=0.9, hand_model="open", hand_pose=np.zeros(48),
                             betas=np.zeros(10), transl_cam=np.array([0.0, 0.0, 0.5]),
                             joints_cam=np.zeros((21, 3)), keypoints_2d=kp, source="test")
    return cdr.serialize(convert.hand_estimates_to_msg([hand], stamp_ns, T.FRAME_CAMERA), T.HAND_ESTIMATES.msgtype)


def _parts(stamp_ns: int):
    from reisom_core import topics as T
    from reisom_core.io import convert
    from reisom_core.types import CameraIntrinsics

    rgb = np.full((H, W, 3), 40, np.uint8)
    rgb[12:60, 16:80] = (200, 60, 30)  # the object, filling the box
    depth = np.full((H, W), 0.8, np.float32)
    depth[12:60, 16:80] = 0.5
    return {T.RGB.name: convert.rgb_to_msg(rgb, stamp_ns),
            T.CAMERA_INFO.name: convert.intrinsics_to_msg(CameraIntrinsics(80.0, 80.0, W / 2, H / 2, W, H), stamp_ns),
            T.DEPTH.name: convert.depth_to_msg(depth, stamp_ns)}


def test_live_mask_leaves_out_the_nearest_hand_stage_frame_and_not_a_stale_one(rclpy_context):
    from reisom_core import topics as T
    from reisom_core.io import convert
    from reisom_core.perception.driver import hand_exclusion_mask
    from reisom_core.perception import HandEstimate

    from reisom_nodes.mask_node import MaskNode

    node = MaskNode(context=rclpy_context, parameters={"offline": False, "use_hands": True, "status_period_s": 0.0})
    masks: dict[int, np.ndarray] = {}
    node.pub.publish_msg = lambda msg: masks.__setitem__(convert.header_stamp_ns(msg),
                                                        convert.msg_to_mask(msg, T.OBJECT_MASK.name))
    try:
        t0 = 1_000_000_000
        node.prompt = (t0, node._to_prompt(convert.PromptData(box=np.array(BOX))))
        node._on_hands(_hand(t0 + 33_000_000))  # the hand stage's frame one camera period after the image
        node._on_frame(t0, _parts(t0))
        node._on_frame(t0 + 2_000_000_000, _parts(t0 + 2_000_000_000))  # 2 s later: that hand is stale
    finally:
        node.destroy_node()
    kp = np.stack([np.linspace(24, 44, 21), np.linspace(20, 44, 21)], 1)
    est = HandEstimate(index=0, side="right", hand_pose=np.zeros(48), betas=np.zeros(10), transl_cam=np.zeros(3),
                       joints_cam=np.zeros((21, 3)), keypoints_2d=kp, valid=True, confidence=1.0, source="test")
    hand_px = hand_exclusion_mask([est], (H, W)).astype(bool)
    first, later = masks[t0], masks[t0 + 2_000_000_000]
    assert hand_px.any() and first.any()
    assert not (first & hand_px).any()  # the nearby hand-stage frame's hand is left out
    assert (later & hand_px).sum() > 0.5 * hand_px.sum()  # a hand 2 s away is not used
    assert node.hands_used == 1
