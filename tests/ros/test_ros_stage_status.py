"""The typed live status (reisom_msgs/StageStatus on /reisom/status): what a stage publishes arrives with its
figures, ``reisom topics hz`` renders it in one line, and an environment whose reisom_msgs predates the type turns
the topic off with a message instead of failing the node."""

from __future__ import annotations

import math

import numpy as np
import pytest

from ros_helpers import wait_for

pytestmark = pytest.mark.ros


def _has_stage_status() -> bool:
    try:
        from reisom_msgs.msg import StageStatus  # noqa: F401
    except ImportError:
        return False
    return True


def test_a_stage_status_arrives_typed_and_reads_in_one_line(rclpy_context):
    if not _has_stage_status():
        pytest.skip("reisom_msgs in this environment was built before StageStatus: rebuild it (make install)")
    from rclpy.executors import SingleThreadedExecutor

    from reisom_core import topics as T
    from reisom_core.io.cdr import deserialize

    from reisom_nodes.node_base import ReisomNode
    from reisom_nodes.stage_status import StatusPublisher, status_line

    sender = ReisomNode("reisom_hand", context=rclpy_context, parameters={"offline": False})
    receiver = ReisomNode("status_probe", context=rclpy_context, parameters={"offline": False})
    got = []
    receiver.raw_subscription(T.STATUS, lambda raw: got.append(deserialize(bytes(raw), T.STATUS.msgtype)))
    status = StatusPublisher(sender)
    executor = SingleThreadedExecutor(context=rclpy_context)
    executor.add_node(sender)
    executor.add_node(receiver)
    try:
        assert status.available
        wait_for(lambda: (executor.spin_once(timeout_sec=0.05), sender.count_subscribers(T.STATUS.name))[1] > 0,
                 10.0, "the status subscriber")

        def send():
            status.publish("optimizer", 1_500_000_000, frames_processed=30, frames_skipped=2, processed_hz=12.5,
                           processed_stamps_ns=[1_000_000_000, 1_500_000_000], skipped_stamps_ns=[1_250_000_000],
                           coverage={"frame_fraction": 0.8, "duration_fraction": 0.95},
                           stage_coverage={"hand": {"duration_fraction": 0.9}, "scene": {"duration_fraction": 1.0}},
                           hand_states=28, latency_s={"median": 0.2, "p95": 0.6, "max": 0.9})
            executor.spin_once(timeout_sec=0.05)
            return bool(got)

        wait_for(send, 10.0, "a StageStatus")
    finally:
        executor.shutdown()
        sender.destroy_node()
        receiver.destroy_node()
    msg = got[0]
    assert (msg.node, msg.stage, msg.frames_processed, msg.frames_skipped, msg.hand_states) == \
        ("reisom_hand", "optimizer", 30, 2, 28)
    assert msg.processed_stamps_ns.tolist() == [1_000_000_000, 1_500_000_000]
    assert msg.skipped_stamps_ns.tolist() == [1_250_000_000]
    assert list(msg.stage_names) == ["hand", "scene"]
    np.testing.assert_allclose(msg.stage_duration_fraction, [0.9, 1.0], rtol=1e-6)
    assert msg.latency_p95_s == pytest.approx(0.6) and math.isnan(msg.busy_fraction)
    node, line = status_line(msg)
    assert node == "reisom_hand"
    assert "reconstruction covers 95 % of the duration (hand 90 %, scene 100 %)" in line
    assert "latency frame -> hand state median 0.20 s, p95 0.60 s" in line


def test_without_the_type_the_status_is_off_with_a_message(rclpy_context):
    from reisom_core.errors import InputError

    from reisom_nodes.node_base import ReisomNode
    from reisom_nodes.stage_status import StatusPublisher

    node = ReisomNode("reisom_scene", context=rclpy_context, parameters={"offline": False})
    said = []

    class _Logger:
        def warning(self, text):
            said.append(text)

    def no_type(*args, **kwargs):
        raise InputError("message type reisom_msgs/msg/StageStatus is not installed for rclpy")

    try:
        node.raw_publisher = no_type
        node.get_logger = lambda: _Logger()
        status = StatusPublisher(node)
        status.publish("scene", 1, frames_processed=3)  # a no-op, not a failure
    finally:
        del node.raw_publisher, node.get_logger
        node.destroy_node()
    assert not status.available
    assert len(said) == 1 and "/reisom/status is off" in said[0] and "make install" in said[0]
    assert "/reisom/report" in said[0]
