"""The live object pose stage's frames before the object model: counted as skipped when they come (no model to
track against), they are tracked when the model comes and then count as processed, so the stage's status says
what it published."""

from __future__ import annotations

import time

import numpy as np
import pytest

from ros_helpers import wait_for

pytestmark = pytest.mark.ros

W, H = 64, 48


def _messages(i: int):
    from reisom_core import topics as T
    from reisom_core.io import cdr, convert
    from reisom_core.types import CameraIntrinsics

    ns = 1_000_000_000 + i * 33_333_333
    depth = np.full((H, W), 0.8, np.float32)
    depth[12:36, 16:48] = 0.5  # a box face in front of a wall
    mask = np.zeros((H, W), np.uint8)
    mask[12:36, 16:48] = 1
    msgs = {T.RGB: convert.rgb_to_msg(np.full((H, W, 3), 90, np.uint8), ns),
            T.DEPTH: convert.depth_to_msg(depth, ns),
            T.CAMERA_INFO: convert.intrinsics_to_msg(CameraIntrinsics(60.0, 60.0, W / 2, H / 2, W, H), ns),
            T.OBJECT_MASK: convert.mask_to_msg(mask.astype(bool), ns)}
    return ns, [(t, cdr.serialize(m, t.msgtype)) for t, m in msgs.items()]


def test_frames_before_the_model_count_as_processed_once_tracked(rclpy_context):
    import trimesh

    from reisom_core import topics as T
    from reisom_core.io import convert

    from reisom_nodes.object_pose_node import ObjectPoseNode

    node = ObjectPoseNode(context=rclpy_context, parameters={"offline": False, "status_period_s": 0.0})
    published: list[int] = []
    node.pub.publish_msg = lambda msg: published.append(convert.header_stamp_ns(msg))
    try:
        stamps = []
        for i in range(3):
            ns, raws = _messages(i)
            stamps.append(ns)
            for topic, raw in raws:
                node.sync._on_raw(topic, raw)
            wait_for(lambda: node.sync.stats.skipped == i + 1, 10, f"frame {i} to be kept for the model")
            time.sleep(0.05)
        assert node.sync.stats.processed == 0 and not published
        box = trimesh.creation.box((0.1, 0.08, 0.06))
        node._on_model(convert.object_model_to_msg(convert.ObjectMesh(np.asarray(box.vertices),
                                                                       np.asarray(box.faces)), stamps[-1]))
        report = node.sync.take_report()
    finally:
        node.destroy_node()
    assert published == stamps  # every kept frame tracked (fewer than live_backlog_tracked)
    assert node.sync.stats.processed == 3 and node.sync.stats.skipped == 0
    assert report["frames_processed"] == 3 and report["processed_stamps_ns"] == stamps
    assert report["skipped_stamps_ns"] == [] and report["first_processed_ns"] == stamps[0]
