"""``reisom info`` does not report a tampered summary as is: statistics against the chunk index, schema names
against the known types."""

from __future__ import annotations

import numpy as np

from reisom_core.io import BagWriter, convert
from reisom_core.io.summary_check import summary_problems
from reisom_core.types import CameraIntrinsics


def _write(path, tamper=None):
    from mcap.writer import Writer

    from reisom_core.io import cdr

    K = CameraIntrinsics(20.0, 20.0, 4.0, 3.0, 8, 6)
    with open(path, "wb") as fh:
        w = Writer(fh)
        w.start("ros2", "test")
        sid = w.register_schema("sensor_msgs/msg/CameraInfo" if tamper != "schema" else "sensor_msgs/msg/PointCloud0",
                                "ros2msg", b"")
        cid = w.register_channel("/camera/color/camera_info", "cdr", sid)
        for i in range(5):
            w.add_message(cid, log_time=i * 10, publish_time=i * 10, sequence=i,
                          data=cdr.serialize(convert.intrinsics_to_msg(K, i * 10), "sensor_msgs/msg/CameraInfo"))
        stats = w._Writer__statistics
        if tamper == "zero":
            stats.channel_message_counts[cid] = 0
            stats.message_count = 0
        elif tamper == "huge":
            stats.message_count = 2 ** 63
        w.finish()
    return path


def test_consistent_bags_have_no_problems(tmp_path):
    assert summary_problems(_write(tmp_path / "ok.mcap")) == []
    path = tmp_path / "writer.mcap"
    with BagWriter(path) as bag:
        bag.add("/reisom/object/pose", "geometry_msgs/msg/PoseStamped",
                convert.T_to_pose_stamped(np.eye(4), 5, "camera_color_optical_frame"), 5)
    assert summary_problems(path) == []


def test_tampered_summaries_are_named(tmp_path):
    zero = summary_problems(_write(tmp_path / "zero.mcap", "zero"))
    assert any("/camera/color/camera_info: the summary says 0 messages, the chunk index has 5" in p for p in zero)
    huge = summary_problems(_write(tmp_path / "huge.mcap", "huge"))
    assert any("message_count 9223372036854775808 is not the sum" in p for p in huge), huge
    schema = summary_problems(_write(tmp_path / "schema.mcap", "schema"))
    assert any("schema 'sensor_msgs/msg/PointCloud0'" in p for p in schema), schema
