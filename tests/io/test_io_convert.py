"""Round trips of every message conversion (rosbags objects through CDR bytes and back)."""

from __future__ import annotations

import numpy as np
import pytest
from io_testdata import box_mesh, intrinsics, raw_images, result, rigid, sequence

from reisom_core.errors import InputError
from reisom_core.io import cdr, convert, new_msg


def through_cdr(msg):
    """Serialize and deserialize, as a bag or DDS does."""
    return cdr.deserialize(cdr.serialize(msg), msg.__msgtype__)


def test_stamps_round_trip():
    for ns in (0, 1, 999_999_999, 1_700_000_000_123_456_789):
        assert convert.stamp_to_ns(through_cdr(convert.ns_to_stamp(ns))) == ns
    assert convert.seconds_to_ns(1.0 + 1 / 30) == 1_033_333_333
    with pytest.raises(InputError):
        convert.ns_to_stamp(-1)
    with pytest.raises(InputError):
        convert.seconds_to_ns(float("nan"))


@pytest.mark.parametrize("encoding", ["rgb8", "bgr8", "rgba8", "mono8", "16UC1", "32FC1"])
def test_image_round_trip(encoding):
    rng = np.random.default_rng(1)
    shapes = {"rgb8": (48, 64, 3), "bgr8": (48, 64, 3), "rgba8": (48, 64, 4), "mono8": (48, 64)}
    if encoding in shapes:
        arr = rng.integers(0, 256, size=shapes[encoding], dtype=np.uint8)
    elif encoding == "16UC1":
        arr = rng.integers(0, 65535, size=(48, 64), dtype=np.uint16)
    else:
        arr = rng.normal(size=(48, 64)).astype(np.float32)
    msg = through_cdr(convert.image_to_msg(arr, 5, "cam", encoding))
    assert msg.encoding == encoding and msg.header.frame_id == "cam"
    back, enc = convert.msg_to_array(msg, "/t")
    assert enc == encoding and back.dtype == arr.dtype
    np.testing.assert_array_equal(back, arr)
    if encoding == "bgr8":
        np.testing.assert_array_equal(convert.msg_to_rgb(msg), arr[..., ::-1])
    if encoding == "rgba8":
        np.testing.assert_array_equal(convert.msg_to_rgb(msg), arr[..., :3])


def test_depth_encodings_in_metres():
    rng = np.random.default_rng(2)
    depth = rng.uniform(0.2, 3.0, size=(48, 64)).astype(np.float32)
    depth[0, :5] = 0.0
    depth[1, 0] = np.nan
    d32 = convert.msg_to_depth(through_cdr(convert.depth_to_msg(depth, 1)))
    np.testing.assert_array_equal(d32, depth)
    d16 = convert.msg_to_depth(through_cdr(convert.depth_to_msg(depth, 1, encoding="16UC1")))
    assert d16.dtype == np.float32
    finite = np.isfinite(depth)
    assert np.max(np.abs(d16[finite] - depth[finite])) <= 0.0005 + 1e-6  # mm quantization
    assert d16[1, 0] == 0.0 and np.all(d16[0, :5] == 0.0)


def test_mask_and_rgb_helpers():
    rng = np.random.default_rng(3)
    mask = rng.uniform(size=(48, 64)) > 0.5
    np.testing.assert_array_equal(convert.msg_to_mask(through_cdr(convert.mask_to_msg(mask, 0))), mask)
    rgb = rng.integers(0, 256, (48, 64, 3), dtype=np.uint8)
    np.testing.assert_array_equal(convert.msg_to_rgb(through_cdr(convert.rgb_to_msg(rgb, 0))), rgb)


def test_image_padded_step_and_big_endian():
    arr = np.arange(48 * 64, dtype=np.uint16).reshape(48, 64)
    step = 64 * 2 + 6
    rows = np.zeros((48, step), dtype=np.uint8)
    rows[:, :128] = arr.astype(">u2").view(np.uint8).reshape(48, 128)
    msg = new_msg("sensor_msgs/msg/Image", height=48, width=64, encoding="16UC1", is_bigendian=1, step=step,
                  data=rows.reshape(-1))
    np.testing.assert_array_equal(convert.msg_to_array(msg)[0], arr)


def test_image_errors_name_topic_and_encoding():
    msg = convert.rgb_to_msg(np.zeros((48, 64, 3), np.uint8), 0)
    msg.encoding = "yuv422"
    with pytest.raises(InputError, match=r"yuv422.*/camera/color/image_raw"):
        convert.msg_to_rgb(msg, "/camera/color/image_raw")
    msg = convert.rgb_to_msg(np.zeros((48, 64, 3), np.uint8), 0)
    msg.data = msg.data[:-10]
    with pytest.raises(InputError, match=r"rgb8 image on /cam: data has"):
        convert.msg_to_rgb(msg, "/cam")
    msg = convert.rgb_to_msg(np.zeros((48, 64, 3), np.uint8), 0)
    msg.step = 10
    with pytest.raises(InputError, match="step 10"):
        convert.msg_to_rgb(msg, "/cam")
    with pytest.raises(InputError, match="expected 32FC1"):
        convert.msg_to_depth(convert.rgb_to_msg(np.zeros((4, 4, 3), np.uint8), 0), "/d")


def test_camera_info_round_trip_and_size_check():
    intr = intrinsics()
    msg = through_cdr(convert.intrinsics_to_msg(intr, 7))
    assert convert.msg_to_intrinsics(msg, "/info", image_size=(64, 48)) == intr
    with pytest.raises(InputError, match=r"image size 32x24 on /info does not match the CameraInfo size 64x48"):
        convert.msg_to_intrinsics(msg, "/info", image_size=(32, 24))
    msg.d = np.array([0.1, 0, 0, 0, 0])
    with pytest.raises(InputError, match="distortion"):
        convert.msg_to_intrinsics(msg, "/info")
    assert convert.msg_to_intrinsics(msg, "/info", allow_distortion=True) == intr
    msg.k = np.zeros(9)
    with pytest.raises(InputError, match="not calibrated"):
        convert.msg_to_intrinsics(msg, "/info", allow_distortion=True)


def test_pose_stamped_round_trip_and_lost():
    rng = np.random.default_rng(4)
    for _ in range(20):
        T = rigid(rng)
        msg = through_cdr(convert.T_to_pose_stamped(T, 11, "cam"))
        assert msg.header.frame_id == "cam" and convert.stamp_to_ns(msg.header.stamp) == 11
        np.testing.assert_allclose(convert.pose_stamped_to_T(msg), T, atol=1e-12)
    lost = through_cdr(convert.T_to_pose_stamped(None, 3, "cam"))
    assert np.isnan(lost.pose.orientation.w)
    assert convert.is_lost(convert.pose_stamped_to_T(lost))
    assert convert.is_lost(convert.pose_stamped_to_T(convert.T_to_pose_stamped(np.full((4, 4), np.nan), 0, "c")))
    bad = convert.T_to_pose_stamped(np.eye(4), 0, "c")
    bad.pose.orientation.w = 2.0
    with pytest.raises(InputError, match="not unit length"):
        convert.pose_stamped_to_T(bad, "/reisom/object/pose")


def test_tf_round_trip():
    rng = np.random.default_rng(5)
    Ts = [rigid(rng) for _ in range(3)]
    msg = convert.tf_message([convert.T_to_transform_stamped(T, 100 + i, "scene", f"c{i}") for i, T in enumerate(Ts)])
    back = convert.tf_message_to_transforms(through_cdr(msg))
    assert [(b.parent, b.child, b.stamp_ns) for b in back] == [("scene", f"c{i}", 100 + i) for i in range(3)]
    for b, T in zip(back, Ts):
        np.testing.assert_allclose(b.T_parent_child, T, atol=1e-12)
    with pytest.raises(InputError):
        convert.T_to_transform_stamped(np.full((4, 4), np.nan), 0, "a", "b")


def test_point_cloud_round_trip_foxglove_fields():
    rng = np.random.default_rng(6)
    pts = rng.normal(size=(500, 3)).astype(np.float32)
    cols = rng.uniform(size=(500, 3)).astype(np.float32)
    msg = through_cdr(convert.points_to_cloud(pts, cols, 9, "scene"))
    assert [(f.name, f.offset, f.datatype, f.count) for f in msg.fields] == [
        ("x", 0, 7, 1), ("y", 4, 7, 1), ("z", 8, 7, 1), ("rgb", 12, 7, 1)]
    assert msg.point_step == 16 and msg.width == 500 and msg.height == 1
    p, c = convert.cloud_to_points(msg)
    np.testing.assert_array_equal(p, pts)
    assert np.max(np.abs(c - cols)) <= 0.5 / 255 + 1e-6
    # packed rgb: pure red is 0x00FF0000 reinterpreted as float32
    red = convert.pack_rgb(np.array([[1.0, 0.0, 0.0]]))
    assert red.view(np.uint32)[0] == 0xFF0000
    p2, c2 = convert.cloud_to_points(through_cdr(convert.points_to_cloud(pts)))
    assert c2 is None and np.array_equal(p2, pts)
    pts[0, 0] = np.nan
    assert len(convert.cloud_to_points(convert.points_to_cloud(pts, cols))[0]) == 499


def test_hand_estimates_round_trip():
    seq = sequence()
    frames = []
    for t in range(seq.num_frames):
        hand = convert.hand_frame_from_observations(seq.hand, t, "open")
        msg = through_cdr(convert.hand_estimates_to_msg([hand], 1000 + t))
        assert msg.hands[0].hand_model == "open"
        frames.append(convert.msg_to_hand_estimates(msg))
    obs = convert.hand_observations_from_frames(frames, "right")
    np.testing.assert_array_equal(obs.valid, seq.hand.valid)
    np.testing.assert_allclose(obs.hand_pose, seq.hand.hand_pose, atol=0)
    np.testing.assert_allclose(obs.transl_cam, seq.hand.transl_cam, atol=0)
    np.testing.assert_allclose(obs.joints_cam, seq.hand.joints_cam, atol=0)
    np.testing.assert_allclose(obs.keypoints_2d, seq.hand.keypoints_2d, atol=0)
    np.testing.assert_allclose(obs.betas, seq.hand.betas, rtol=1e-6)
    np.testing.assert_allclose(obs.confidence, seq.hand.confidence, rtol=1e-6)
    assert obs.source == seq.hand.source


def test_hand_selection_by_side_and_confidence():
    def hf(side, valid, conf, val):
        return convert.HandFrame(side, valid, conf, np.full(48, val), np.zeros(10), np.full(3, val))
    frames = [[hf("left", True, 0.9, 1.0), hf("right", True, 0.4, 2.0), hf("right", True, 0.8, 3.0)],
              [hf("left", True, 0.9, 4.0)], []]
    obs = convert.hand_observations_from_frames(frames, "right")
    assert obs.valid.tolist() == [True, False, False] and obs.hand_pose[0, 0] == 3.0
    assert obs.joints_cam is None
    left = convert.hand_observations_from_frames(frames, "left")
    assert left.valid.tolist() == [True, True, False] and left.hand_pose[1, 0] == 4.0
    with pytest.raises(InputError):
        convert.hand_frame_to_msg(hf("middle", True, 1.0, 0.0), 0)


def test_object_model_round_trip():
    verts, faces = box_mesh()
    colors = np.random.default_rng(0).uniform(size=verts.shape).astype(np.float32)
    mesh = convert.ObjectMesh(verts, faces, colors, "box", "synth:box", 1.1, "file:///x.obj")
    msg = through_cdr(convert.object_model_to_msg(mesh, 5))
    back = convert.msg_to_object_model(msg, "/reisom/object/model")
    np.testing.assert_array_equal(back.vertices_obj, verts)
    np.testing.assert_array_equal(back.faces, faces)
    np.testing.assert_array_equal(back.vertex_colors, colors)
    assert (back.object_id, back.source, back.scale, back.mesh_uri) == ("box", "synth:box", 1.1, "file:///x.obj")
    msg.mesh.triangles[0].vertex_indices = np.array([0, 1, 99], dtype=np.uint32)
    with pytest.raises(InputError, match="face indices"):
        convert.msg_to_object_model(msg)


def test_prompt_round_trip():
    p = convert.PromptData("mug", np.array([1, 2, 30, 40], np.float32), np.array([[5, 6], [7, 8]], np.float32),
                           np.array([1, 0], np.int8), 77)
    back = convert.msg_to_prompt(through_cdr(convert.prompt_to_msg(p)))
    assert back.object_id == "mug" and back.stamp_ns == 77
    np.testing.assert_array_equal(back.box, p.box)
    np.testing.assert_array_equal(back.points, p.points)
    np.testing.assert_array_equal(back.labels, p.labels)
    only_points = convert.msg_to_prompt(convert.prompt_to_msg(convert.PromptData(points=p.points, labels=p.labels)))
    assert only_points.box is None
    with pytest.raises(InputError):
        convert.prompt_to_msg(convert.PromptData())


def test_trajectory_round_trip():
    seq = sequence()
    res = result(seq)
    msg = through_cdr(convert.result_to_trajectory_msg(res, "box"))
    assert msg.object_id == "box" and msg.header.frame_id == "world" and msg.grasp_frame == 3
    back = convert.trajectory_msg_to_result(msg, res.T_world_cam, res.T_world_scene)
    np.testing.assert_allclose(back.stamps_s, res.stamps_s, rtol=0, atol=1e-9)
    np.testing.assert_array_equal(back.hand.hand_pose, res.hand.hand_pose)
    np.testing.assert_array_equal(back.hand.transl, res.hand.transl)
    np.testing.assert_array_equal(back.hand.joints, res.hand.joints)
    np.testing.assert_array_equal(back.hand.betas, res.hand.betas)
    np.testing.assert_allclose(back.T_world_obj, res.T_world_obj, atol=1e-12)
    np.testing.assert_array_equal(back.stage, res.stage)
    np.testing.assert_array_equal(back.observed, res.observed)
    assert back.grasp_frame == 3 and back.hand_model == "open" and back.warnings == []
    no_cam = convert.trajectory_msg_to_result(msg)
    assert np.isnan(no_cam.T_world_cam).all() and len(no_cam.warnings) == 2
    res.grasp_frame = None
    res.hand.joints = None
    msg = through_cdr(convert.result_to_trajectory_msg(res))
    back = convert.trajectory_msg_to_result(msg)
    assert back.grasp_frame is None and back.hand.joints is None


def test_hand_state_and_grasp_event():
    seq = sequence()
    res = result(seq)
    for t in range(res.num_frames):
        st = convert.msg_to_hand_state(through_cdr(convert.hand_state_to_msg(res, t)))
        assert st.stamp_ns == convert.seconds_to_ns(res.stamps_s[t]) and st.stage == res.stage[t]
        assert st.observed == res.observed[t]
        np.testing.assert_array_equal(st.hand_pose, res.hand.hand_pose[t])
        np.testing.assert_array_equal(st.joints, res.hand.joints[t])
        np.testing.assert_allclose(st.transl, res.hand.transl[t], atol=0)
    ev = convert.msg_to_grasp_event(through_cdr(convert.grasp_event_to_msg(res, "box", 0.01, 0.05)))
    assert (ev.event, ev.frame_index, ev.object_id) == ("grasp", 3, "box")
    assert ev.stamp_ns == convert.seconds_to_ns(res.stamps_s[3]) and ev.translation_threshold_m == 0.01
    res.grasp_frame = None
    ev = convert.msg_to_grasp_event(convert.grasp_event_to_msg(res))
    assert (ev.event, ev.frame_index) == ("none", -1)


def test_mesh_markers():
    verts, faces = box_mesh()
    colors = np.random.default_rng(0).uniform(size=verts.shape)
    arr = through_cdr(convert.hand_object_markers(5, "world", verts * 2, faces, verts, faces, colors))
    assert [m.ns for m in arr.markers] == ["hand", "object"]
    assert all(m.type == 11 and m.header.frame_id == "world" for m in arr.markers)
    np.testing.assert_allclose(convert.marker_to_triangles(arr.markers[0]), (verts * 2)[faces])
    assert len(arr.markers[1].colors) == 3 * len(faces)
    assert arr.markers[0].pose.orientation.w == 1.0 and arr.markers[0].scale.x == 1.0


def test_raw_bytes_field_types_read_duck_typed():
    """Fields as rclpy holds them (array.array, lists) read the same as rosbags' numpy arrays."""
    import array
    from types import SimpleNamespace

    rgb, _ = raw_images()
    msg = convert.rgb_to_msg(rgb[0], 0)
    duck = SimpleNamespace(height=msg.height, width=msg.width, step=msg.step, encoding="rgb8", is_bigendian=0,
                           data=array.array("B", msg.data.tobytes()), header=msg.header)
    np.testing.assert_array_equal(convert.msg_to_rgb(duck), rgb[0])
    info = convert.intrinsics_to_msg(intrinsics(), 0)
    duck_info = SimpleNamespace(k=list(info.k), d=array.array("d", []), width=64, height=48, distortion_model="")
    assert convert.msg_to_intrinsics(duck_info) == intrinsics()


def test_hand_state_frame_round_trip():
    """hand_state_frame_to_msg and msg_to_hand_state are inverses (through CDR), joints present or absent, any
    frame_id."""
    rng = np.random.default_rng(3)
    for joints, frame_id in ((rng.normal(size=(21, 3)).astype(np.float32), "world"), (None, "scene")):
        state = convert.HandStateFrame(1_700_000_123_456_789, "left", "open",
                                       rng.normal(size=48).astype(np.float32), rng.normal(size=10).astype(np.float32),
                                       np.array([0.1, -0.25, 0.5]), joints, 2, False, frame_id)
        back = convert.msg_to_hand_state(through_cdr(convert.hand_state_frame_to_msg(state)))
        assert (back.stamp_ns, back.side, back.hand_model, back.stage, back.observed, back.frame_id) == \
            (state.stamp_ns, "left", "open", 2, False, frame_id)
        np.testing.assert_array_equal(back.hand_pose, state.hand_pose)
        np.testing.assert_array_equal(back.betas, state.betas)
        np.testing.assert_allclose(back.transl, state.transl, rtol=0, atol=1e-15)
        if joints is None:
            assert back.joints is None
        else:
            np.testing.assert_array_equal(back.joints, joints)
