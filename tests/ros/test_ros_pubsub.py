"""A reisom_msgs message crosses processes over loopback DDS: raw CDR from reisom_core.io in one process, the
rclpy-generated class in the other, with every field intact."""

from __future__ import annotations

import threading

import numpy as np
import pytest

from ros_helpers import child, wait_for

pytestmark = pytest.mark.ros

PUBLISHER = r"""
import sys, time
import numpy as np
from reisom_nodes.node_base import ReisomNode, run_node
from reisom_core import topics as T
from reisom_core.io import convert

class Pub(ReisomNode):
    def __init__(self, *, context=None, parameters=None):
        super().__init__("test_hand_publisher", context=context, parameters=parameters)
        self.pub = self.raw_publisher(T.HAND_ESTIMATES)
        self.create_timer(0.05, self.tick)
        self.i = 0
    def tick(self):
        hand = convert.HandFrame(side="right", valid=True, confidence=0.75, hand_model="mano",
                                 hand_pose=np.arange(48) * 0.01, betas=np.arange(10) * 0.1,
                                 transl_cam=np.array([0.1, -0.2, 0.5]), joints_cam=np.arange(63).reshape(21, 3) * 1e-3,
                                 keypoints_2d=np.arange(42).reshape(21, 2) * 1.0, source="test")
        self.pub.publish_msg(convert.hand_estimates_to_msg([hand], 1_000_000_000 + self.i, T.FRAME_CAMERA))
        self.i += 1

sys.exit(run_node(Pub, []))
"""


def test_hand_estimates_cross_process(rclpy_context):
    from rclpy.executors import SingleThreadedExecutor
    from reisom_msgs.msg import HandEstimateArray

    from reisom_nodes.node_base import qos_for

    node = rclpy_context and __import__("rclpy").create_node("test_hand_subscriber", context=rclpy_context)
    received = []
    node.create_subscription(HandEstimateArray, "/reisom/hand/estimates", received.append, qos_for("reliable"))
    executor = SingleThreadedExecutor(context=rclpy_context)
    executor.add_node(node)
    spin = threading.Thread(target=executor.spin, daemon=True)
    spin.start()
    try:
        with child(["-c", PUBLISHER]) as proc:
            wait_for(lambda: len(received) >= 3 or proc.poll() is not None, 45, "3 HandEstimateArray messages")
            assert proc.poll() is None, proc.stdout.read().decode(errors="replace")
    finally:
        executor.shutdown()
        spin.join(5)
        node.destroy_node()
    msg = received[0]
    assert msg.header.frame_id == "camera_color_optical_frame"
    assert msg.header.stamp.sec == 1 and msg.header.stamp.nanosec < 1000
    (hand,) = msg.hands
    assert hand.side == "right" and hand.valid and hand.hand_model == "mano" and hand.source == "test"
    assert hand.confidence == pytest.approx(0.75)
    np.testing.assert_allclose(hand.hand_pose, np.arange(48) * 0.01, rtol=1e-6)
    np.testing.assert_allclose(hand.betas, np.arange(10) * 0.1, rtol=1e-6)
    np.testing.assert_allclose([hand.transl.x, hand.transl.y, hand.transl.z], [0.1, -0.2, 0.5])
    np.testing.assert_allclose(hand.joints, np.arange(63) * 1e-3, rtol=1e-6)
    np.testing.assert_allclose(hand.keypoints_2d, np.arange(42) * 1.0)
    stamps = [m.header.stamp.nanosec for m in received]
    assert stamps == sorted(stamps) and len(set(stamps)) == len(stamps)
