"""Perception sequences and raw frames through bags, and their error cases."""

from __future__ import annotations

import numpy as np
import pytest
from io_testdata import N, intrinsics, raw_images, sequence

from reisom_core import topics as T
from reisom_core.errors import InputError
from reisom_core.io import BagReader, BagWriter, convert
from reisom_core.io.sequence_bag import (read_perception_sequence, read_raw_frames, write_perception_sequence,
                                         write_raw_frames)


def assert_sequences_equal(back, seq):
    np.testing.assert_allclose(back.stamps_s, seq.stamps_s, rtol=0, atol=1e-9)
    assert back.intrinsics == seq.intrinsics
    np.testing.assert_allclose(back.T_scene_cam, seq.T_scene_cam, atol=1e-12)
    np.testing.assert_array_equal(back.obj.valid, seq.obj.valid)
    ok = seq.obj.valid
    np.testing.assert_allclose(back.obj.T_cam_obj[ok], seq.obj.T_cam_obj[ok], atol=1e-12)
    np.testing.assert_array_equal(back.obj.vertices_obj, seq.obj.vertices_obj)
    np.testing.assert_array_equal(back.obj.faces, seq.obj.faces)
    np.testing.assert_array_equal(back.obj.vertex_colors, seq.obj.vertex_colors)
    assert back.obj.object_id == seq.obj.object_id and back.obj.source == seq.obj.source
    h, g = back.hand, seq.hand
    assert h.side == g.side and h.source == g.source
    np.testing.assert_array_equal(h.valid, g.valid)
    for name in ("hand_pose", "transl_cam", "joints_cam", "keypoints_2d"):
        a, b = getattr(h, name), getattr(g, name)
        assert (a is None) == (b is None), name
        if a is not None:
            np.testing.assert_array_equal(a, b)
    np.testing.assert_allclose(h.betas, g.betas, rtol=1e-6)
    np.testing.assert_array_equal(back.scene_points, seq.scene_points)
    assert np.max(np.abs(back.scene_colors - seq.scene_colors)) <= 0.5 / 255 + 1e-6
    if seq.masks is None:
        assert back.masks is None
    else:
        np.testing.assert_array_equal(back.masks, seq.masks)


def test_perception_sequence_round_trip(tmp_path):
    seq = sequence()
    path = tmp_path / "perception.mcap"
    with BagWriter(path) as bag:
        write_perception_sequence(bag, seq)
    back = read_perception_sequence(path)
    assert back.name == "perception"
    assert_sequences_equal(back, seq)
    with BagReader(path) as bag:
        assert bag.topics[T.OBJECT_POSE.name].count == N and bag.topics[T.OBJECT_MODEL.name].count == 1
        assert bag.topics[T.SCENE_CLOUD.name].count == 1 and bag.topics[T.TF.name].count == N
        assert "transient_local" in bag.topics[T.OBJECT_MODEL.name].qos
        lost = [convert.is_lost(convert.pose_stamped_to_T(m)) for _, _, m in bag.messages(T.OBJECT_POSE.name)]
        assert lost == (~seq.obj.valid).tolist()


def test_perception_sequence_without_masks_or_joints(tmp_path):
    seq = sequence(masks=False, joints=False)
    path = tmp_path / "p.mcap"
    with BagWriter(path) as bag:
        write_perception_sequence(bag, seq)
    assert_sequences_equal(read_perception_sequence(path), seq)


def test_full_input_bag_with_raw_frames(tmp_path):
    seq = sequence()
    rgb, depth = raw_images()
    prompt = convert.PromptData("box", np.array([10, 12, 40, 30], np.float32))
    path = tmp_path / "input.mcap"
    with BagWriter(path) as bag:
        write_perception_sequence(bag, seq, rgb=rgb, depth=depth, prompt=prompt)
    assert_sequences_equal(read_perception_sequence(path), seq)
    raw = read_raw_frames(path)
    assert len(raw) == N and raw.has_depth
    assert raw.prompt.frame_index == 0 and raw.prompt.object_id == "box"
    np.testing.assert_array_equal(raw.prompt.box_xyxy, [10, 12, 40, 30])
    frames = list(raw)
    assert [f.index for f in frames] == list(range(N))
    np.testing.assert_allclose([f.stamp_s for f in frames], seq.stamps_s, atol=1e-9)
    np.testing.assert_array_equal(np.stack([f.rgb for f in frames]), rgb)
    np.testing.assert_array_equal(np.stack([f.depth_m for f in frames]), depth)
    assert frames[0].intrinsics == intrinsics()


def test_raw_frames_16uc1_prompt_frame_and_rgb_only(tmp_path):
    from reisom_core.types import ObjectPrompt

    rgb, depth = raw_images()
    stamps = np.arange(N) * 0.1
    prompt = ObjectPrompt(frame_index=2, points_uv=np.array([[20.0, 20.0]]), point_labels=np.array([1]))
    path = tmp_path / "raw.mcap"
    with BagWriter(path) as bag:
        write_raw_frames(bag, stamps, rgb, depth, intrinsics(), prompt, depth_encoding="16UC1")
    raw = read_raw_frames(path)
    assert raw.prompt.frame_index == 2 and raw.prompt.box_xyxy is None
    np.testing.assert_array_equal(raw.prompt.points_uv, [[20.0, 20.0]])
    frames = list(raw)
    assert np.max(np.abs(np.stack([f.depth_m for f in frames]) - depth)) <= 0.0005 + 1e-6
    rgb_only = tmp_path / "rgb_only.mcap"
    with BagWriter(rgb_only) as bag:
        write_raw_frames(bag, stamps, rgb, None, intrinsics())
    frames = list(read_raw_frames(rgb_only))
    assert len(frames) == N and frames[0].depth_m is None and read_raw_frames(rgb_only).prompt is None


def test_write_rejects_unsorted_stamps_and_bad_shapes(tmp_path):
    seq = sequence()
    seq.stamps_s[4] = seq.stamps_s[2]
    with pytest.raises(InputError, match="frame 4"):
        with BagWriter(tmp_path / "a.mcap") as bag:
            write_perception_sequence(bag, seq)
    assert not (tmp_path / "a.mcap").exists()
    seq = sequence()
    seq.masks = seq.masks[:, :10]
    with pytest.raises(InputError, match="masks has shape"):
        with BagWriter(tmp_path / "b.mcap") as bag:
            write_perception_sequence(bag, seq)
    rgb, depth = raw_images()
    with pytest.raises(InputError, match=r"image size 32x48 on /camera/color/image_raw at frame 0"):
        with BagWriter(tmp_path / "c.mcap") as bag:
            write_raw_frames(bag, np.arange(N) * 0.1, rgb[:, :, :32], None, intrinsics())


def _write_topics(path, seq, skip=(), mutate=None):
    """Write seq's perception topics, leaving out ``skip`` and passing each (topic, msg, stamp) through mutate."""
    tmp = path.with_suffix(".full.mcap")
    with BagWriter(tmp) as bag:
        write_perception_sequence(bag, seq)
    with BagReader(tmp) as src, BagWriter(path) as dst:
        for raw in src.raw_messages():
            if raw.topic in skip:
                continue
            msg = src.decode(raw)
            if mutate is not None:
                msg = mutate(raw.topic, msg)
                if msg is None:
                    continue
            dst.add(raw.topic, raw.msgtype, msg, raw.stamp_ns)


def test_missing_topics_name_the_stage(tmp_path):
    path = tmp_path / "m.mcap"
    _write_topics(path, sequence(), skip=(T.HAND_ESTIMATES.name, T.OBJECT_POSE.name))
    with pytest.raises(InputError) as err:
        read_perception_sequence(path)
    text = str(err.value)
    assert "/reisom/hand/estimates (from the hand stage" in text and "object pose stage" in text
    assert "topics present:" in text and T.TF.name in text


def test_missing_frame_on_a_topic(tmp_path):
    path = tmp_path / "gap.mcap"
    seq = sequence()
    drop = convert.seconds_to_ns(seq.stamps_s[5])
    _write_topics(path, seq, mutate=lambda topic, msg: None if topic == T.OBJECT_POSE.name and
                  convert.header_stamp_ns(msg) == drop else msg)
    with pytest.raises(InputError, match=r"/reisom/object/pose .* no message for frame\(s\) \[5\]"):
        read_perception_sequence(path)


def test_duplicate_and_unsorted_header_stamps(tmp_path):
    seq = sequence()
    dup = convert.seconds_to_ns(seq.stamps_s[2])

    def duplicate(topic, msg):
        if topic == T.OBJECT_POSE.name and convert.header_stamp_ns(msg) == convert.seconds_to_ns(seq.stamps_s[3]):
            msg.header.stamp = convert.ns_to_stamp(dup)
        return msg
    _write_topics(tmp_path / "dup.mcap", seq, mutate=duplicate)
    with pytest.raises(InputError, match="duplicate stamp .* on /reisom/object/pose"):
        read_perception_sequence(tmp_path / "dup.mcap")

    def unsort(topic, msg):
        if topic == T.HAND_ESTIMATES.name and convert.header_stamp_ns(msg) == convert.seconds_to_ns(seq.stamps_s[3]):
            msg.header.stamp = convert.ns_to_stamp(convert.seconds_to_ns(seq.stamps_s[0]) - 1000)
        return msg
    _write_topics(tmp_path / "unsorted.mcap", seq, mutate=unsort)
    with pytest.raises(InputError, match="unsorted stamps on /reisom/hand/estimates"):
        read_perception_sequence(tmp_path / "unsorted.mcap")


def test_mask_size_mismatch_and_nan_camera_pose(tmp_path):
    seq = sequence()

    def small_mask(topic, msg):
        return convert.mask_to_msg(np.ones((24, 32), bool), convert.header_stamp_ns(msg)) \
            if topic == T.OBJECT_MASK.name else msg
    _write_topics(tmp_path / "mask.mcap", seq, mutate=small_mask)
    with pytest.raises(InputError, match=r"image size 32x24 on /reisom/object/mask at frame 0"):
        read_perception_sequence(tmp_path / "mask.mcap")

    def nan_tf(topic, msg):
        if topic == T.TF.name:
            msg.transforms[0].transform.rotation.w = float("nan")
        return msg
    _write_topics(tmp_path / "tf.mcap", seq, mutate=nan_tf)
    with pytest.raises(InputError, match="camera pose on /tf is not finite at frame 0"):
        read_perception_sequence(tmp_path / "tf.mcap")


def test_result_bag_round_trip_and_foxglove_markers(tmp_path):
    from io_testdata import box_mesh, result

    from reisom_core.io.result_bag import read_result_bag, write_result_topics

    seq = sequence()
    res = result(seq)
    verts, faces = box_mesh()
    hand_v = np.random.default_rng(0).normal(size=(N, 12, 3))
    path = tmp_path / "result.mcap"
    with BagWriter(path) as bag:
        write_perception_sequence(bag, seq)  # /tf scene -> camera, as the graph's scene node publishes it
        write_result_topics(bag, res, object_id="box", hand_vertices_world=hand_v, hand_faces=faces,
                            object_vertices_obj=verts, object_faces=faces)
    back = read_result_bag(path)
    np.testing.assert_allclose(back.T_world_scene, res.T_world_scene, atol=1e-12)
    np.testing.assert_allclose(back.T_world_cam, res.T_world_cam, atol=1e-12)
    np.testing.assert_allclose(back.T_world_obj, res.T_world_obj, atol=1e-12)
    np.testing.assert_array_equal(back.hand.hand_pose, res.hand.hand_pose)
    assert back.grasp_frame == res.grasp_frame and back.warnings == []
    with BagReader(path) as bag:
        assert bag.topics[T.HAND_STATE.name].count == N and bag.topics[T.GRASP_EVENT.name].count == 1
        assert bag.topics[T.MARKERS.name].count == N + 1
        markers = [m for _, _, m in bag.messages(T.MARKERS.name)]
        obj = next(mk for m in markers for mk in m.markers if mk.ns == "object")
        assert obj.frame_locked and obj.header.frame_id == T.FRAME_OBJECT
        hand = [mk for m in markers for mk in m.markers if mk.ns == "hand"]
        np.testing.assert_allclose(convert.marker_to_triangles(hand[2]), hand_v[2][faces])
        world_obj = [tf for _, _, m in bag.messages(T.TF.name) for tf in convert.tf_message_to_transforms(m)
                     if tf.child == T.FRAME_OBJECT]
        assert len(world_obj) == N and world_obj[0].parent == T.FRAME_WORLD
    # without /tf for the camera: NaN poses and a warning, not a crash
    path2 = tmp_path / "result_only.mcap"
    with BagWriter(path2) as bag:
        write_result_topics(bag, res)
    back = read_result_bag(path2)
    assert np.isnan(back.T_world_cam).all() and "T_world_cam is NaN" in back.warnings[0]


def test_dropped_hand_message_and_nan_hand(tmp_path):
    seq = sequence()
    drop = convert.seconds_to_ns(seq.stamps_s[6])
    _write_topics(tmp_path / "nohand.mcap", seq, mutate=lambda topic, msg: None if topic == T.HAND_ESTIMATES.name
                  and convert.header_stamp_ns(msg) == drop else msg)
    with pytest.raises(InputError, match=rf"/reisom/hand/estimates .* no message at stamp\(s\) \[{drop}\]"):
        read_perception_sequence(tmp_path / "nohand.mcap")

    def nan_hand(topic, msg):
        if topic == T.HAND_ESTIMATES.name and convert.header_stamp_ns(msg) == convert.seconds_to_ns(seq.stamps_s[2]):
            msg.hands[0].hand_pose = np.full(48, np.nan, dtype=np.float32)
        return msg
    _write_topics(tmp_path / "nan.mcap", seq, mutate=nan_hand)
    back = read_perception_sequence(tmp_path / "nan.mcap")
    expected = seq.hand.valid.copy()
    expected[2] = False
    np.testing.assert_array_equal(back.hand.valid, expected)
    assert np.all(np.isfinite(back.hand.hand_pose))


def test_raw_depth_size_mismatch(tmp_path):
    rgb, depth = raw_images()
    path = tmp_path / "bad_depth.mcap"
    with BagWriter(path) as bag:
        for t in range(3):
            s = t * 1000
            bag.add(T.CAMERA_INFO.name, None, convert.intrinsics_to_msg(intrinsics(), s), s)
            bag.add(T.DEPTH.name, None, convert.depth_to_msg(depth[t][:, :32], s), s)
            bag.add(T.RGB.name, None, convert.rgb_to_msg(rgb[t], s), s)
    with pytest.raises(InputError, match=r"depth on /camera/depth/image_raw is 32x48 .* at frame 0"):
        list(read_raw_frames(path))


def test_every_reisom_type_reads_with_rosbags_and_mcap_ros2(tmp_path):
    """Both third-party readers decode every topic we write (reisom types from the bag's schemas alone)."""
    from io_testdata import box_mesh, result
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory
    from rosbags.highlevel import AnyReader

    from reisom_core.io.result_bag import write_result_topics

    seq = sequence()
    rgb, depth = raw_images()
    verts, faces = box_mesh()
    path = tmp_path / "all.mcap"
    with BagWriter(path) as bag:
        write_perception_sequence(bag, seq, rgb=rgb, depth=depth, prompt=convert.PromptData("box", np.array(
            [1, 2, 3, 4], np.float32)))
        write_result_topics(bag, result(seq), object_id="box", hand_vertices_world=np.zeros((N, 8, 3)),
                            hand_faces=faces, object_vertices_obj=verts, object_faces=faces)
    with BagReader(path) as bag:
        expected = {name: info.count for name, info in bag.topics.items()}
        types = {name: info.msgtype for name, info in bag.topics.items()}
    assert {t for t in types.values() if t.startswith("reisom_msgs/")} == {
        "reisom_msgs/msg/HandEstimateArray", "reisom_msgs/msg/ObjectModel", "reisom_msgs/msg/ObjectPrompt",
        "reisom_msgs/msg/HandState", "reisom_msgs/msg/GraspEvent", "reisom_msgs/msg/ManoTrajectory"}

    counts: dict[str, int] = {}
    with open(path, "rb") as f:
        decoded = {}
        for _, channel, _, msg in make_reader(f, decoder_factories=[DecoderFactory()]).iter_decoded_messages():
            counts[channel.topic] = counts.get(channel.topic, 0) + 1
            decoded.setdefault(channel.topic, msg)
    assert counts == expected
    assert decoded[T.HAND_ESTIMATES.name].hands[0].source == seq.hand.source
    assert len(decoded[T.HAND_TRAJECTORY.name].object_poses) == N
    assert convert.msg_to_object_model(decoded[T.OBJECT_MODEL.name]).faces.tolist() == faces.tolist()

    counts = {}
    with AnyReader([path]) as reader:  # rosbags' default store + types parsed from the schemas
        for conn, _, raw in reader.messages():
            msg = reader.deserialize(raw, conn.msgtype)
            counts[conn.topic] = counts.get(conn.topic, 0) + 1
            if conn.topic == T.HAND_STATE.name:
                assert msg.side == "right"
    assert counts == expected
