"""Bag player -> recorder round trip across processes: the recorded .mcap opens with rosbags AND
mcap-ros2-support, and every message (contents and stamps) equals the input's."""

from __future__ import annotations

import numpy as np
import pytest

from ros_helpers import child, stop, wait_for

pytestmark = pytest.mark.ros

TOPICS = ["/camera/color/image_raw", "/reisom/hand/estimates", "/tf", "/reisom/object/model", "/chatter"]


def _write_input(path) -> dict[str, list]:
    from reisom_core import topics as T
    from reisom_core.io import BagWriter, convert, new_msg

    rng = np.random.default_rng(3)
    expected: dict[str, list] = {t: [] for t in TOPICS}
    with BagWriter(path) as bag:
        mesh = convert.ObjectMesh(object_id="cube", vertices_obj=rng.normal(size=(8, 3)) * 0.05,
                                  faces=np.array([[0, 1, 2], [2, 3, 0], [4, 5, 6]]), source="test")
        model = convert.object_model_to_msg(mesh, 1_000_000_000)
        bag.add(T.OBJECT_MODEL.name, T.OBJECT_MODEL.msgtype, model, 1_000_000_000)
        expected[T.OBJECT_MODEL.name].append((1_000_000_000, model))
        for i in range(6):
            ns = 1_000_000_000 + i * 50_000_000
            items = [
                (T.RGB, convert.rgb_to_msg(rng.integers(0, 255, (24, 32, 3), dtype=np.uint8), ns)),
                (T.HAND_ESTIMATES, convert.hand_estimates_to_msg([convert.HandFrame(
                    side="left", valid=bool(i % 2), confidence=0.5, hand_pose=rng.normal(size=48) * 0.1,
                    betas=np.zeros(10), transl_cam=rng.normal(size=3), source="rt")], ns)),
                (T.TF, convert.T_to_tf_message(np.eye(4), ns, T.FRAME_SCENE, T.FRAME_CAMERA)),
            ]
            for topic, msg in items:
                bag.add(topic.name, topic.msgtype, msg, ns)
                expected[topic.name].append((ns, msg))
            chatter = new_msg("std_msgs/msg/String", data=f"hello {i}")
            bag.add("/chatter", "std_msgs/msg/String", chatter, ns)
            expected["/chatter"].append((ns, chatter))
    return expected


def _same(a, b, where="msg") -> None:
    """Recursive equality of two decoded messages (rosbags or mcap-ros2 dynamic objects)."""
    if isinstance(a, (bytes, bytearray, memoryview, np.ndarray, list, tuple, array_type)):
        av = a if not isinstance(a, (bytes, bytearray, memoryview)) else np.frombuffer(bytes(a), np.uint8)
        bv = b if not isinstance(b, (bytes, bytearray, memoryview)) else np.frombuffer(bytes(b), np.uint8)
        if len(av) and not isinstance(av[0], (int, float, np.number, np.bool_)) and not isinstance(av, np.ndarray):
            assert len(av) == len(bv), where
            for i, (x, y) in enumerate(zip(av, bv)):
                _same(x, y, f"{where}[{i}]")
            return
        np.testing.assert_array_equal(np.asarray(av), np.asarray(bv), err_msg=where)
        return
    if hasattr(a, "__dataclass_fields__"):
        for name in a.__dataclass_fields__:
            if name.startswith("__"):
                continue
            _same(getattr(a, name), getattr(b, name), f"{where}.{name}")
        return
    assert a == b, f"{where}: {a!r} != {b!r}"


from array import array as array_type  # noqa: E402  (float32[] in mcap-ros2 objects)


def test_player_recorder_round_trip(tmp_path, ros_domain_id):
    from mcap_ros2.reader import read_ros2_messages
    from rosbags.highlevel import AnyReader
    from rosbags.typesys import Stores, get_typestore, get_types_from_msg

    from reisom_core.io import reisom_msg_dir

    src, out = tmp_path / "in.mcap", tmp_path / "recorded.mcap"
    expected = _write_input(src)
    topics = "[" + ", ".join(f"'{t}'" if t != "/chatter" else "'/chatter:std_msgs/msg/String'" for t in TOPICS) + "]"
    with child(["-m", "reisom_nodes.recorder", "--ros-args", "-p", f"output:={out}", "-p", f"topics:={topics}",
                "-p", "offline:=true", "-p", "stamp_source:=header"]) as recorder:
        with child(["-m", "reisom_nodes.player", "--ros-args", "-p", f"bag:={src}", "-p", "rate:=0.0",
                    "-p", "offline:=true", "-p", "end_of_sequence:=false", "-p",
                    "wait_for_subscribers:=[" + ", ".join(f"'{t}=1'" for t in TOPICS) + "]"]) as player:
            wait_for(lambda: player.poll() is not None, 60, "the player to finish")
            assert player.returncode == 0, player.stdout.read().decode(errors="replace")
        assert stop(recorder) in (0, 130), recorder.stdout.read().decode(errors="replace")
    assert out.is_file(), recorder.stdout.read().decode(errors="replace")

    # rosbags: the standard Jazzy store plus the reisom and tf2 definitions
    store = get_typestore(Stores.ROS2_JAZZY)
    types = {}
    for path in sorted(reisom_msg_dir().glob("*.msg")):
        types.update(get_types_from_msg(path.read_text(), f"reisom_msgs/msg/{path.stem}"))
    types.update(get_types_from_msg("geometry_msgs/TransformStamped[] transforms", "tf2_msgs/msg/TFMessage"))
    store.register(types)
    got: dict[str, list] = {t: [] for t in TOPICS}
    with AnyReader([out], default_typestore=store) as reader:
        for conn, stamp, raw in reader.messages():
            got[conn.topic].append((stamp, reader.deserialize(raw, conn.msgtype)))
    for topic in TOPICS:
        assert len(got[topic]) == len(expected[topic]), topic
        if topic != "/chatter":  # a String has no header: the recorder stamps it with its arrival time
            assert [s for s, _ in got[topic]] == [s for s, _ in expected[topic]], topic
        for i, ((_, a), (_, b)) in enumerate(zip(got[topic], expected[topic])):
            _same(a, b, f"{topic}[{i}]")

    # mcap-ros2-support: decodes with the schemas stored in the file
    seen: dict[str, list] = {t: [] for t in TOPICS}
    for m in read_ros2_messages(str(out)):
        seen[m.channel.topic].append(m)
    assert {t: len(v) for t, v in seen.items()} == {t: len(v) for t, v in expected.items()}
    for m, (ns, msg) in zip(seen["/camera/color/image_raw"], expected["/camera/color/image_raw"]):
        assert m.log_time_ns == ns and (m.ros_msg.width, m.ros_msg.height) == (32, 24)
        assert bytes(m.ros_msg.data) == bytes(np.asarray(msg.data))
    for m, (_, msg) in zip(seen["/reisom/hand/estimates"], expected["/reisom/hand/estimates"]):
        (h,), (e,) = m.ros_msg.hands, msg.hands
        assert h.side == e.side and h.valid == e.valid
        np.testing.assert_array_equal(np.asarray(h.hand_pose, np.float32), e.hand_pose)
    assert [m.ros_msg.data for m in seen["/chatter"]] == [f"hello {i}" for i in range(6)]
