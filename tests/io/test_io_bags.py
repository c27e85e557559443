"""BagWriter/BagReader: round trips through our reader, rosbags' AnyReader and mcap_ros2; determinism;
atomic output; corrupt, truncated and incomplete bags."""

from __future__ import annotations

import hashlib
from pathlib import Path

import numpy as np
import pytest
from io_testdata import intrinsics, raw_images, rigid

from reisom_core import topics as T
from reisom_core.errors import InputError, ReisomError
from reisom_core.io import BagReader, BagWriter, cdr, convert, typestore


def write_sample(path: Path, compression: str = "zstd", seed: int = 0) -> dict:
    """Eight frames of rgb, depth, camera info, tf and markers; returns what was written."""
    rng = np.random.default_rng(seed)
    rgb, depth = raw_images(seed)
    Ts = [rigid(rng) for _ in range(8)]
    stamps = [1_000_000_000 + i * 33_333_333 for i in range(8)]
    with BagWriter(path, compression=compression, chunk_size=20_000) as bag:
        for i, s in enumerate(stamps):
            bag.add(T.CAMERA_INFO.name, T.CAMERA_INFO.msgtype, convert.intrinsics_to_msg(intrinsics(), s), s)
            bag.add(T.DEPTH.name, None, convert.depth_to_msg(depth[i], s), s)
            bag.add(T.RGB.name, T.RGB.msgtype, cdr.serialize(convert.rgb_to_msg(rgb[i], s)), s)  # raw bytes path
            bag.add(T.TF.name, None, convert.T_to_tf_message(Ts[i], s, "scene", T.FRAME_CAMERA), s)
        bag.add(T.MARKERS.name, None, convert.hand_object_markers(stamps[-1], "world", rng.normal(size=(6, 3)),
                                                                  np.array([[0, 1, 2], [3, 4, 5]])), stamps[-1])
    return {"rgb": rgb, "depth": depth, "Ts": Ts, "stamps": stamps}


@pytest.fixture(scope="module")
def sample(tmp_path_factory):
    path = tmp_path_factory.mktemp("bags") / "sample.mcap"
    return path, write_sample(path)


def test_round_trip_own_reader(sample):
    path, data = sample
    with BagReader(path) as bag:
        assert set(bag.topics) == {T.CAMERA_INFO.name, T.DEPTH.name, T.RGB.name, T.TF.name, T.MARKERS.name}
        assert bag.topics[T.RGB.name].msgtype == "sensor_msgs/msg/Image" and bag.topics[T.RGB.name].count == 8
        assert bag.message_count == 33 and bag.compression == ["zstd"]
        assert bag.start_ns == data["stamps"][0] and bag.end_ns == data["stamps"][-1]
        assert bag.duration_ns == data["stamps"][-1] - data["stamps"][0]
        assert bag.topics[T.RGB.name].frequency_hz == pytest.approx(30.0, rel=1e-6)
        assert "transient_local" not in bag.topics[T.RGB.name].qos and "best_effort" in bag.topics[T.RGB.name].qos
        rgbs = [convert.msg_to_rgb(m) for _, _, m in bag.messages(T.RGB.name)]
        np.testing.assert_array_equal(np.stack(rgbs), data["rgb"])
        depths = [convert.msg_to_depth(m) for _, _, m in bag.messages([T.DEPTH.name])]
        np.testing.assert_array_equal(np.stack(depths), data["depth"])
        stamps = [s for _, s, _ in bag.messages(T.TF.name)]
        assert stamps == data["stamps"]
        for (_, _, m), T_ in zip(bag.messages(T.TF.name), data["Ts"]):
            np.testing.assert_allclose(convert.tf_message_to_transforms(m)[0].T_parent_child, T_, atol=1e-12)
        all_stamps = [s for _, s, _ in bag.messages()]
        assert all_stamps == sorted(all_stamps) and len(all_stamps) == 33
        assert list(bag.messages("/not/there")) == []


def test_rosbags_anyreader_reads_it(sample):
    from rosbags.highlevel import AnyReader

    path, data = sample
    with AnyReader([path], default_typestore=typestore()) as reader:
        counts = {c.topic: c.msgcount for c in reader.connections}
        assert counts[T.RGB.name] == 8 and counts[T.MARKERS.name] == 1
        conns = [c for c in reader.connections if c.topic == T.RGB.name]
        rgbs = [convert.msg_to_rgb(reader.deserialize(raw, c.msgtype)) for c, _, raw in reader.messages(conns)]
        np.testing.assert_array_equal(np.stack(rgbs), data["rgb"])
    # without our type store: rosbags builds types from the bag's ros2msg schemas
    with AnyReader([path]) as reader:
        conns = [c for c in reader.connections if c.topic == T.TF.name]
        msgs = [reader.deserialize(raw, c.msgtype) for c, _, raw in reader.messages(conns)]
        assert len(msgs) == 8 and msgs[0].transforms[0].child_frame_id == T.FRAME_CAMERA


def test_mcap_ros2_reader_reads_it(sample):
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory

    path, data = sample
    by_topic: dict[str, list] = {}
    with open(path, "rb") as f:
        for _, channel, _, ros_msg in make_reader(f, decoder_factories=[DecoderFactory()]).iter_decoded_messages():
            by_topic.setdefault(channel.topic, []).append(ros_msg)
    assert {k: len(v) for k, v in by_topic.items()} == {T.CAMERA_INFO.name: 8, T.DEPTH.name: 8, T.RGB.name: 8,
                                                        T.TF.name: 8, T.MARKERS.name: 1}
    # duck-typed readers work on mcap_ros2's dynamic classes too
    np.testing.assert_array_equal(np.stack([convert.msg_to_rgb(m) for m in by_topic[T.RGB.name]]), data["rgb"])
    assert convert.msg_to_intrinsics(by_topic[T.CAMERA_INFO.name][0]) == intrinsics()
    marker = by_topic[T.MARKERS.name][0].markers[0]
    assert marker.type == 11 and len(marker.points) == 6


@pytest.mark.parametrize("compression", ["zstd", "lz4", "none"])
def test_identical_input_gives_identical_bytes(tmp_path, compression):
    a, b = tmp_path / "a.mcap", tmp_path / "b.mcap"
    write_sample(a, compression)
    write_sample(b, compression)
    assert hashlib.sha256(a.read_bytes()).digest() == hashlib.sha256(b.read_bytes()).digest()
    with BagReader(a) as bag:
        assert bag.compression == [compression]
    c = tmp_path / "c.mcap"
    write_sample(c, compression, seed=1)
    assert a.read_bytes() != c.read_bytes()


def test_exception_inside_writer_leaves_no_file(tmp_path):
    path = tmp_path / "out.mcap"
    with pytest.raises(RuntimeError):
        with BagWriter(path) as bag:
            bag.add(T.RGB.name, None, convert.rgb_to_msg(np.zeros((4, 4, 3), np.uint8), 0), 0)
            raise RuntimeError("interrupted")
    assert list(tmp_path.iterdir()) == []
    # an old file at the target stays untouched by a failed rewrite
    write_sample(path)
    before = path.read_bytes()
    with pytest.raises(InputError):
        with BagWriter(path) as bag:
            bag.add(T.RGB.name, None, convert.rgb_to_msg(np.zeros((4, 4, 3), np.uint8), 0), 0)
            bag.add(T.RGB.name, None, convert.depth_to_msg(np.zeros((4, 4), np.float32), 1), 1)  # fine: same type
            bag.add(T.RGB.name, "sensor_msgs/msg/CameraInfo", convert.intrinsics_to_msg(intrinsics(), 2), 2)
    assert path.read_bytes() == before and [p.name for p in tmp_path.iterdir()] == ["out.mcap"]


def test_writer_rejects_bad_input(tmp_path):
    with BagWriter(tmp_path / "x.mcap") as bag:
        with pytest.raises(InputError, match="unknown message type"):
            bag.add("/x", "nope_msgs/msg/Nope", b"\x00\x01\x00\x00", 0)
        with pytest.raises(InputError, match="not CDR"):
            bag.add("/x", "std_msgs/msg/Header", b"\xff\xff", 0)
        with pytest.raises(InputError, match="negative stamp"):
            bag.add("/x", None, convert.header(0, "a"), -5)
    with pytest.raises(ReisomError, match="not open"):
        bag.add("/x", None, convert.header(0, "a"), 0)
    with pytest.raises(ReisomError, match="compression"):
        BagWriter(tmp_path / "y.mcap", compression="bz2")


def test_missing_and_not_mcap(tmp_path):
    with pytest.raises(InputError, match="bag not found"):
        BagReader(tmp_path / "missing.mcap")
    junk = tmp_path / "junk.mcap"
    junk.write_bytes(b"hello, this is not a bag" * 10)
    with pytest.raises(InputError, match=r"not an mcap bag.*junk.mcap"):
        BagReader(junk)
    empty = tmp_path / "empty.mcap"
    empty.write_bytes(b"")
    with pytest.raises(InputError, match="empty.mcap"):
        BagReader(empty)


def _read_everything(path: Path) -> int:
    with BagReader(path) as bag:
        return sum(1 for _ in bag.messages())


def test_truncated_bags_are_input_errors(sample, tmp_path):
    path, _ = sample
    data = path.read_bytes()
    cut = tmp_path / "cut.mcap"
    for offset in [8, 9, 30, 100, 1000, len(data) // 3, len(data) // 2, len(data) - 200, len(data) - 30,
                   len(data) - 9, len(data) - 1]:
        cut.write_bytes(data[:offset])
        with pytest.raises(InputError, match="cut.mcap"):
            _read_everything(cut)


def test_flipped_bytes_are_input_errors(sample, tmp_path):
    path, _ = sample
    data = bytearray(path.read_bytes())
    bad = tmp_path / "flipped.mcap"
    rng = np.random.default_rng(0)
    offsets = sorted(set([0, 3, 8, 20, 60, len(data) - 5, len(data) - 20, len(data) - 40]
                         + rng.integers(0, len(data), 40).tolist()))
    for offset in offsets:
        flipped = bytearray(data)
        flipped[offset] ^= 0xFF
        bad.write_bytes(bytes(flipped))
        with pytest.raises(InputError, match="flipped.mcap"):
            _read_everything(bad)


def test_corrupt_message_without_verification_is_input_error(sample, tmp_path):
    """With the file checksums off, a damaged chunk is still caught by its own CRC while reading."""
    path, _ = sample
    data = bytearray(path.read_bytes())
    data[len(data) // 2] ^= 0x55
    bad = tmp_path / "chunk.mcap"
    bad.write_bytes(bytes(data))
    with pytest.raises(InputError, match="chunk.mcap"):
        with BagReader(bad, verify=False) as bag:
            for _ in bag.messages():
                pass


def test_require_topics_names_missing_and_present(sample):
    path, _ = sample
    with BagReader(path) as bag:
        bag.require_topics([T.RGB.name, T.TF.name])
        with pytest.raises(InputError) as err:
            bag.require_topics([T.RGB.name, T.HAND_ESTIMATES.name, T.OBJECT_POSE.name])
        text = str(err.value)
        assert T.HAND_ESTIMATES.name in text and T.OBJECT_POSE.name in text and "sample.mcap" in text
        assert f"{T.RGB.name} (sensor_msgs/msg/Image)" in text.split("topics present:")[1]


def test_unknown_type_decoded_from_schema_or_error(tmp_path):
    """A bag written by another tool with a type reisom does not know: decoded from its schema."""
    from mcap.writer import Writer

    path = tmp_path / "foreign.mcap"
    msgdef = "int32 a\nstring b\n"
    with open(path, "wb") as f:
        w = Writer(f)
        w.start(profile="ros2")
        sid = w.register_schema("foreign_msgs/msg/Thing", "ros2msg", msgdef.encode())
        cid = w.register_channel("/thing", "cdr", sid)
        raw = b"\x00\x01\x00\x00" + np.int32(7).tobytes() + np.uint32(3).tobytes() + b"hi\x00"
        w.add_message(cid, 5, raw, 5)
        sid2 = w.register_schema("foreign_msgs/msg/NoSchema", "", b"")
        cid2 = w.register_channel("/noschema", "cdr", sid2)
        w.add_message(cid2, 6, raw, 6)
        w.finish()
    with BagReader(path) as bag:
        assert bag.topics["/thing"].msgtype == "foreign_msgs/msg/Thing"
        (_, stamp, msg), = list(bag.messages("/thing"))
        assert stamp == 5 and msg.a == 7 and msg.b == "hi"
        with pytest.raises(InputError, match=r"unknown message type 'foreign_msgs/msg/NoSchema' on /noschema"):
            list(bag.messages("/noschema"))


def test_rosbag2_directory_is_accepted(tmp_path):
    d = tmp_path / "bagdir"
    d.mkdir()
    write_sample(d / "bagdir_0.mcap")
    with BagReader(d) as bag:
        assert bag.topics[T.RGB.name].count == 8


def test_identical_bytes_across_processes(tmp_path):
    """Another interpreter with a different hash seed (set/dict ordering) writes the same file as this one."""
    import os
    import subprocess
    import sys

    code = ("import sys; from pathlib import Path; sys.path.insert(0, sys.argv[1]); "
            "from test_io_bags import write_sample; write_sample(Path(sys.argv[2]))")
    seed = "12345" if os.environ.get("PYTHONHASHSEED") != "12345" else "54321"
    subprocess.run([sys.executable, "-c", code, str(Path(__file__).parent), str(tmp_path / "other.mcap")],
                   check=True, env={**os.environ, "PYTHONHASHSEED": seed}, timeout=120)
    write_sample(tmp_path / "here.mcap")
    assert (tmp_path / "other.mcap").read_bytes() == (tmp_path / "here.mcap").read_bytes()


def test_reads_bags_written_by_rosbags(tmp_path):
    """The other direction: a rosbag2 directory (metadata.yaml + .mcap) written by rosbags' Writer."""
    from rosbags.rosbag2 import StoragePlugin, Writer

    rgb, _ = raw_images()
    with Writer(tmp_path / "rb2", version=9, storage_plugin=StoragePlugin.MCAP) as w:
        conn = w.add_connection(T.RGB.name, T.RGB.msgtype, typestore=typestore())
        for i in range(4):
            w.write(conn, 1000 + i, cdr.serialize(convert.rgb_to_msg(rgb[i], 1000 + i)))
    with BagReader(tmp_path / "rb2") as bag:
        assert bag.topics[T.RGB.name].count == 4 and bag.start_ns == 1000 and bag.end_ns == 1003
        images = [convert.msg_to_rgb(m) for _, _, m in bag.messages(T.RGB.name)]
    np.testing.assert_array_equal(np.stack(images), rgb[:4])


def test_reads_bags_without_message_indexes_or_summary(tmp_path):
    from mcap.writer import IndexType, Writer

    from reisom_core.io.typestore import msg_definition

    raw = cdr.serialize(convert.header(5, "a"))
    for name, kwargs in (("noindex", {"index_types": IndexType.NONE, "use_statistics": False}),
                         ("nosummary", {"repeat_channels": False, "repeat_schemas": False, "use_statistics": False,
                                        "index_types": IndexType.NONE, "use_summary_offsets": False})):
        path = tmp_path / f"{name}.mcap"
        with open(path, "wb") as f:
            w = Writer(f, **kwargs)
            w.start(profile="ros2")
            sid = w.register_schema("std_msgs/msg/Header", "ros2msg", msg_definition("std_msgs/msg/Header").encode())
            cid = w.register_channel("/h", "cdr", sid)
            for i in range(3):
                w.add_message(cid, 10 + i, raw, 10 + i)
            w.finish()
        with BagReader(path) as bag:
            assert bag.topics["/h"].count == 3 and bag.start_ns == 10 and bag.end_ns == 12, name
            assert [m.frame_id for _, _, m in bag.messages("/h")] == ["a"] * 3
