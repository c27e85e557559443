"""The type store: reisom_msgs registered from the .msg files, schemas, RIHS01 hashes, and rclpy's CDR bytes."""

from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np
import pytest

from reisom_core.io import cdr, convert, msg_definition, type_hash, typestore
from reisom_core.io.typestore import reisom_msg_dir, reisom_typenames

REISOM_TYPES = ["GraspEvent", "HandEstimate", "HandEstimateArray", "HandState", "ManoTrajectory", "ObjectModel",
                "ObjectPrompt"]


def test_every_reisom_msg_file_is_registered():
    source = Path(__file__).resolve().parents[2] / "ros_ws" / "src" / "reisom_msgs" / "msg"
    files = sorted({p.stem for p in reisom_msg_dir().glob("*.msg")} | {p.stem for p in source.glob("*.msg")})
    assert set(REISOM_TYPES) <= set(files)
    assert reisom_typenames() == [f"reisom_msgs/msg/{n}" for n in files]
    assert "tf2_msgs/msg/TFMessage" in typestore().fielddefs


def test_schema_text_has_dependencies():
    text = msg_definition("reisom_msgs/msg/HandEstimateArray")
    assert text.startswith("std_msgs/Header header\nreisom_msgs/HandEstimate[] hands\n")
    for dep in ("MSG: reisom_msgs/HandEstimate", "MSG: std_msgs/Header", "MSG: builtin_interfaces/Time",
                "MSG: geometry_msgs/Vector3"):
        assert dep in text
    assert "float32[48] hand_pose" in text


def test_schema_parses_back_to_the_same_type_hash():
    """mcap readers rebuild types from our schemas: the rebuilt type must hash like the original."""
    import re

    from rosbags.typesys import Stores, get_types_from_msg, get_typestore

    store = get_typestore(Stores.ROS2_JAZZY)
    for name in reisom_typenames():
        blocks = re.split(r"^=+\s*\nMSG: (\S+)\s*\n", msg_definition(name), flags=re.MULTILINE)
        types = get_types_from_msg(blocks[0], name)
        for sub, body in zip(blocks[1::2], blocks[2::2]):
            full = sub.replace("/", "/msg/", 1)
            if full not in store.fielddefs:
                types.update(get_types_from_msg(body, full))
        store.register(types)
        assert store.hash_rihs01(name) == type_hash(name)


def _installed_hashes(package: str) -> dict[str, str]:
    out = {}
    for path in (Path(sys.prefix) / "share" / package / "msg").glob("*.json"):
        for entry in json.loads(path.read_text())["type_hashes"]:
            out[entry["type_name"]] = entry["hash_string"]
    return out


def _uses_char(name: str, seen: set | None = None) -> bool:
    """True when a type has a ``char`` field (directly or nested): rosbags 0.11.9 hashes char like uint8, rosidl
    does not (std_msgs/Char, service_msgs/ServiceEventInfo, rmw_dds_common/Gid differ for that reason)."""
    seen = set() if seen is None else seen
    if name in seen:
        return False
    seen.add(name)
    for _, desc in typestore().fielddefs[name][1]:
        kind, args = desc
        if kind in (3, 4):
            kind, args = args[0]
        if (kind == 1 and args[0] == "char") or (kind == 2 and _uses_char(args, seen)):
            return True
    return False


@pytest.mark.parametrize("package", ["std_msgs", "sensor_msgs", "geometry_msgs", "visualization_msgs"])
def test_rosbags_rihs01_matches_rosidl_for_standard_types(package):
    """rosidl's own hashes ship with the Jazzy wheels: rosbags' computation must agree with them (except for
    types with char fields, a rosbags quirk that reisom_msgs avoids)."""
    hashes = _installed_hashes(package)
    if not hashes:
        pytest.skip(f"{package} type description files not installed in {sys.prefix}")
    checked = 0
    for name, value in hashes.items():
        if name in typestore().fielddefs and not _uses_char(name):
            assert type_hash(name) == value, name
            checked += 1
    assert checked >= 5


def test_reisom_msgs_have_no_char_fields():
    assert not [n for n in reisom_typenames() if _uses_char(n)]


def test_reisom_type_hashes_match_the_built_package():
    hashes = _installed_hashes("reisom_msgs")
    if not hashes:
        pytest.skip("reisom_msgs is not built/installed into the venv yet (no share/reisom_msgs/msg/*.json)")
    built = [name for name in reisom_typenames() if name in hashes]
    assert set(REISOM_TYPES) <= {name.rsplit("/", 1)[1] for name in built}
    for name in built:
        assert type_hash(name) == hashes[name], name


def test_rclpy_standard_messages_cross_decode():
    """rclpy's serializer and ours agree (decode each other's bytes) for a standard message."""
    serialization = pytest.importorskip("rclpy.serialization", reason="rclpy not installed")
    from sensor_msgs.msg import CameraInfo as RclCameraInfo

    from reisom_core.types import CameraIntrinsics

    intr = CameraIntrinsics(500.0, 501.0, 320.0, 240.0, 640, 480)
    ours = cdr.serialize(convert.intrinsics_to_msg(intr, 123, "cam"))
    rcl = serialization.deserialize_message(ours, RclCameraInfo)
    assert convert.msg_to_intrinsics(rcl) == intr  # duck-typed read of an rclpy message
    back = cdr.deserialize(serialization.serialize_message(rcl), "sensor_msgs/msg/CameraInfo")
    assert convert.msg_to_intrinsics(back) == intr and back.header.frame_id == "cam"


@pytest.mark.ros
def test_rclpy_reisom_messages_cross_decode():
    """rclpy's typesupport for reisom_msgs and rosbags agree on bytes and type hashes."""
    try:
        from reisom_msgs.msg import HandEstimateArray
    except ImportError:
        pytest.skip("reisom_msgs Python typesupport is not built/installed (build ros_ws/src/reisom_msgs)")
    from rclpy.serialization import deserialize_message, serialize_message

    hand = convert.HandFrame("left", True, 0.7, np.arange(48, dtype=np.float32), np.ones(10, np.float32),
                             np.array([0.1, 0.2, 0.5]), np.zeros((21, 3), np.float32), None, "test", "open")
    ours = cdr.serialize(convert.hand_estimates_to_msg([hand], 42, "cam"))
    rcl = deserialize_message(ours, HandEstimateArray)
    back = convert.msg_to_hand_estimates(rcl)[0]
    assert back.side == "left" and back.hand_model == "open" and back.keypoints_2d is None
    np.testing.assert_array_equal(back.hand_pose, hand.hand_pose)
    again = convert.msg_to_hand_estimates(cdr.deserialize(serialize_message(rcl), "reisom_msgs/msg/HandEstimateArray"))
    np.testing.assert_array_equal(again[0].joints_cam, hand.joints_cam)


def test_installed_reisom_msgs_match_the_source_tree():
    installed = Path(sys.prefix) / "share" / "reisom_msgs" / "msg"
    source = Path(__file__).resolve().parents[2] / "ros_ws" / "src" / "reisom_msgs" / "msg"
    if not installed.is_dir():
        pytest.skip("reisom_msgs is not installed into the venv yet")
    for path in installed.glob("*.msg"):
        source_path = source / path.name
        if source_path.exists():  # files new in the source tree are used from there until the next build
            assert source_path.read_text() == path.read_text(), f"{path.name}: rebuild reisom_msgs"


def test_tf2_msgs_hash_matches_the_built_package():
    hashes = _installed_hashes("tf2_msgs")
    if "tf2_msgs/msg/TFMessage" not in hashes:
        pytest.skip("tf2_msgs is not built/installed into the venv")
    assert type_hash("tf2_msgs/msg/TFMessage") == hashes["tf2_msgs/msg/TFMessage"]
