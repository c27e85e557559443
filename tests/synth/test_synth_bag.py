"""Synthetic bags: byte-identical for a seed, readable by rosbags' AnyReader, mcap-ros2-support and the project's
own reader; raw-only bags carry only the raw topics; the reisom synth command writes both files."""

from __future__ import annotations


import numpy as np
import pytest

from reisom_core import topics as T
from reisom_core.synth import load_gt, write_synth_dir


@pytest.fixture(scope="module")
def bag_dirs(tmp_path_factory, small_seq, small_seq_again):
    a = tmp_path_factory.mktemp("bag_a")
    b = tmp_path_factory.mktemp("bag_b")
    write_synth_dir(a, small_seq)
    write_synth_dir(b, small_seq_again)
    return a, b


def test_same_seed_byte_identical_bag(bag_dirs):
    a, b = bag_dirs
    assert (a / "input.mcap").read_bytes() == (b / "input.mcap").read_bytes()


def test_rosbags_anyreader_reads_all(bag_dirs, small_seq):
    from rosbags.highlevel import AnyReader

    from reisom_core.io import typestore

    path = bag_dirs[0] / "input.mcap"
    counts: dict[str, int] = {}
    with AnyReader([path], default_typestore=typestore()) as reader:
        for conn, _, raw in reader.messages():
            msg = reader.deserialize(raw, conn.msgtype)
            counts[conn.topic] = counts.get(conn.topic, 0) + 1
            if conn.topic == T.RGB.name:
                assert (msg.width, msg.height, msg.encoding) == (96, 72, "rgb8")
    n = small_seq.gt.num_frames
    for topic in (T.RGB, T.DEPTH, T.CAMERA_INFO, T.OBJECT_POSE, T.HAND_ESTIMATES, T.TF, T.OBJECT_MASK):
        assert counts[topic.name] == n, topic.name
    assert counts[T.PROMPT.name] == 1 and counts[T.OBJECT_MODEL.name] == 1 and counts[T.SCENE_CLOUD.name] == 1


def test_mcap_ros2_reads_all(bag_dirs):
    from mcap_ros2.reader import read_ros2_messages

    topics = {}
    for m in read_ros2_messages(str(bag_dirs[0] / "input.mcap")):
        topics[m.channel.topic] = topics.get(m.channel.topic, 0) + 1
        if m.channel.topic == T.DEPTH.name:
            assert m.ros_msg.encoding == "32FC1"
    assert T.HAND_ESTIMATES.name in topics and T.RGB.name in topics


def test_project_reader_round_trip(bag_dirs, small_seq):
    from reisom_core.io.sequence_bag import read_perception_sequence, read_raw_frames

    seq = read_perception_sequence(bag_dirs[0] / "input.mcap")
    p = small_seq.perception
    np.testing.assert_array_equal(seq.hand.valid, p.hand.valid)
    np.testing.assert_allclose(seq.T_scene_cam, p.T_scene_cam, atol=1e-9)
    np.testing.assert_allclose(seq.obj.T_cam_obj[p.obj.valid], p.obj.T_cam_obj[p.obj.valid], atol=1e-6)
    np.testing.assert_allclose(seq.hand.transl_cam[p.hand.valid], p.hand.transl_cam[p.hand.valid], atol=1e-6)
    raw = read_raw_frames(bag_dirs[0] / "input.mcap")
    frames = list(raw)
    assert len(frames) == small_seq.gt.num_frames
    np.testing.assert_array_equal(np.stack([f.rgb for f in frames]), small_seq.rgb)
    np.testing.assert_array_equal(np.stack([f.depth_m for f in frames]), small_seq.depth_m)
    assert raw.prompt is not None and raw.prompt.frame_index == small_seq.prompt_frame
    np.testing.assert_allclose(raw.prompt.box_xyxy, small_seq.prompt_box_xyxy)


def test_cli_raw_only(tmp_path):
    from reisom_nodes.cli.main import main

    rc = main(["synth", "--out", str(tmp_path), "--object", "box", "--frames", "12", "--seed", "3",
               "--size", "64x48", "--raw-only", "--hand-model", "open"])
    assert rc == 0
    from mcap.reader import make_reader

    with open(tmp_path / "input.mcap", "rb") as f:
        summary = make_reader(f).get_summary()
    topics = {c.topic for c in summary.channels.values()}
    assert topics == {t.name for t in T.RAW_INPUT_TOPICS}
    gt = load_gt(tmp_path / "gt.npz")
    assert gt.num_frames == 12 and gt.intrinsics.width == 64 and gt.object_name == "box"


def test_cli_rejects_bad_object(tmp_path, capsys):
    from reisom_nodes.cli.main import main

    assert main(["synth", "--out", str(tmp_path), "--object", "ycb:no_such_thing", "--frames", "12"]) == 2
    assert "no YCB mesh named" in capsys.readouterr().err
