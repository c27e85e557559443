"""``reisom import``: small recordings of every source kind are built here (an mp4, image folders, a ROS 2 bag and
a ROS 1 bag with realsense-style topics, a DexYCB-layout folder) and the imported bag is checked frame for frame:
stamps, intrinsics, depth in metres, registration of a separate depth camera against a known plane, the prompt,
the mesh, the hand side, and the exact error for every unreadable or inconsistent input."""

from __future__ import annotations

import json
from pathlib import Path

import cv2
import numpy as np
import pytest

from reisom_core import topics as T
from reisom_core.errors import InputError
from reisom_core.io import BagReader, convert, read_raw_frames
from reisom_core.io.importers import (ImportOptions, PromptSpec, detect_kind, import_source, prompt_from_flags,
                                      read_import_metadata)

from import_scenes import COLOR, DEPTH, T_COLOR_DEPTH, colour_frame, plane_depth

N = 5


def _frames(bag: Path):
    frames = list(read_raw_frames(bag))
    return frames


def _write_png(path: Path, rgb: np.ndarray) -> None:
    assert cv2.imwrite(str(path), cv2.cvtColor(rgb, cv2.COLOR_RGB2BGR))


# --------------------------------------------------------------------------------------------------- video
def _mp4(path: Path, fps: int = 10, n: int = N) -> list[np.ndarray]:
    import av

    frames = [colour_frame(t) for t in range(n)]
    with av.open(str(path), "w") as container:
        stream = container.add_stream("libx264" if "libx264" in av.codecs_available else "mpeg4", rate=fps)
        stream.width, stream.height, stream.pix_fmt = COLOR.width, COLOR.height, "yuv420p"
        stream.options = {"crf": "10"} if stream.codec_context.name == "libx264" else {}
        for f in frames:
            for packet in stream.encode(av.VideoFrame.from_ndarray(f, format="rgb24")):
                container.mux(packet)
        for packet in stream.encode():
            container.mux(packet)
    return frames


def test_video_import_stamps_from_container_and_estimated_intrinsics_warned(tmp_path):
    src = tmp_path / "clip.mp4"
    truth = _mp4(src, fps=10)
    assert detect_kind(src) == "video"
    report = import_source(src, tmp_path / "clip.mcap", ImportOptions(progress=False, fps=25.0))
    frames = _frames(tmp_path / "clip.mcap")
    assert report.frames == len(frames) == N
    np.testing.assert_allclose([f.stamp_s for f in frames], np.arange(N) / 10.0, atol=1e-6)  # container, not --fps
    for f, want in zip(frames, truth):
        assert f.depth_m is None
        assert np.abs(f.rgb.astype(int) - want).mean() < 6  # lossy codec
    meta = read_import_metadata(tmp_path / "clip.mcap")
    assert meta["kind"] == "video" and meta["intrinsics_origin"] == "estimated"
    assert any("NO CAMERA INTRINSICS" in w and "--intrinsics" in w for w in meta["warnings"])
    K = frames[0].intrinsics
    assert (K.width, K.height) == (COLOR.width, COLOR.height) and K.fx == pytest.approx(138.56, abs=0.01)


def test_video_with_given_intrinsics_and_prompt(tmp_path):
    src = tmp_path / "clip.mp4"
    _mp4(src)
    prompt = prompt_from_flags("10,20,50,60", "30,40;5,5,0", None, 2)
    import_source(src, tmp_path / "c.mcap", ImportOptions(progress=False, intrinsics="300,302,79.5,59.5",
                                                           prompt=prompt, side="left"))
    raw = read_raw_frames(tmp_path / "c.mcap")
    assert raw.prompt.frame_index == 2
    np.testing.assert_allclose(raw.prompt.box_xyxy, [10, 20, 50, 60])
    np.testing.assert_allclose(raw.prompt.points_uv, [[30, 40], [5, 5]])
    assert raw.prompt.point_labels.tolist() == [1, 0]
    K = next(iter(raw)).intrinsics
    assert (K.fx, K.fy, K.cx, K.cy) == (300.0, 302.0, 79.5, 59.5)
    meta = read_import_metadata(tmp_path / "c.mcap")
    assert meta["side"] == "left" and meta["intrinsics_origin"] == "flag" and meta["warnings"] == []


def test_unreadable_video_is_named(tmp_path):
    bad = tmp_path / "broken.mp4"
    bad.write_bytes(b"\x00\x00\x00\x18ftypmp42" + b"\x00" * 64)
    with pytest.raises(InputError, match="broken.mp4"):
        import_source(bad, tmp_path / "x.mcap", ImportOptions(progress=False))
    assert not (tmp_path / "x.mcap").exists()


# --------------------------------------------------------------------------------------------------- folders
def _folder(root: Path, depth_kind: str = "png_mm", n: int = N) -> list[np.ndarray]:
    root.mkdir(parents=True, exist_ok=True)
    depth = plane_depth(COLOR, np.eye(4))
    out = []
    for t in range(n):
        _write_png(root / f"color_{t:06d}.png", colour_frame(t))
        d = depth + 0.01 * t
        out.append(d)
        if depth_kind == "png_mm":
            cv2.imwrite(str(root / f"aligned_depth_to_color_{t:06d}.png"), np.round(d * 1000).astype(np.uint16))
        elif depth_kind == "npy_m":
            np.save(root / f"depth_{t:06d}.npy", d)
        elif depth_kind == "npy_mm":
            np.save(root / f"depth_{t:06d}.npy", d * 1000)
    (root / "README.txt").write_text("ignored")
    _write_png(root / f"mask_{0:06d}.png", np.zeros((COLOR.height, COLOR.width, 3), np.uint8))
    return out


def test_folder_mm_png_depth_paired_by_number_in_metres(tmp_path):
    src = tmp_path / "rec"
    depth = _folder(src)
    assert detect_kind(src) == "folder"
    mask = np.zeros((COLOR.height, COLOR.width), np.uint8)
    mask[30:60, 40:90] = 255
    cv2.imwrite(str(tmp_path / "m.png"), mask)
    options = ImportOptions(progress=False, fps=15.0, intrinsics="300,302,79.5,59.5",
                            prompt=prompt_from_flags(None, None, str(tmp_path / "m.png"), 1))
    report = import_source(src, tmp_path / "rec.mcap", options)
    assert report.depth == "aligned" and any("ignored" in n for n in report.notes)
    frames = _frames(tmp_path / "rec.mcap")
    assert len(frames) == N
    np.testing.assert_allclose([f.stamp_s for f in frames], np.arange(N) / 15.0, atol=1e-6)
    for t, f in enumerate(frames):
        np.testing.assert_array_equal(f.rgb, colour_frame(t))
        np.testing.assert_allclose(f.depth_m, np.round(depth[t] * 1000) / 1000, atol=1e-6)  # mm -> m exactly
    raw = read_raw_frames(tmp_path / "rec.mcap")
    assert raw.prompt.frame_index == 1
    np.testing.assert_array_equal(raw.prompt.mask, mask > 0)
    np.testing.assert_allclose(raw.prompt.box_xyxy, [40, 30, 90, 60])  # the mask's box for box-only trackers


def test_folder_float_npy_in_metres_and_subfolders(tmp_path):
    src = tmp_path / "rec"
    depth = _folder(src, "npy_m")
    report = import_source(src, tmp_path / "r.mcap", ImportOptions(progress=False, intrinsics="300,302,79.5,59.5"))
    frames = _frames(tmp_path / "r.mcap")
    np.testing.assert_allclose(frames[3].depth_m, depth[3], atol=1e-6)
    assert any("30 fps" in w for w in report.warnings)  # no stamps, no --fps: said loudly


def test_folder_depth_unit_mistake_is_named(tmp_path):
    src = tmp_path / "rec"
    _folder(src, "npy_mm")
    with pytest.raises(InputError, match=r"depth_000000\.npy.*millimetres.*--depth-scale 0\.001"):
        import_source(src, tmp_path / "r.mcap", ImportOptions(progress=False, intrinsics="300,302,79.5,59.5"))
    report = import_source(src, tmp_path / "r.mcap", ImportOptions(progress=False, intrinsics="300,302,79.5,59.5",
                                                                   depth_scale=0.001))
    assert report.frames == N


def test_folder_depth_size_mismatch_is_named(tmp_path):
    src = tmp_path / "rec"
    src.mkdir()
    for t in range(2):
        _write_png(src / f"rgb_{t}.png", colour_frame(t))
        cv2.imwrite(str(src / f"depth_{t}.png"), np.full((DEPTH.height, DEPTH.width), 800, np.uint16))
    with pytest.raises(InputError, match=r"depth images are 128x96 but colour is 160x120.*--extrinsics"):
        import_source(src, tmp_path / "r.mcap", ImportOptions(progress=False))


def test_folder_unreadable_frame_names_file_and_frame(tmp_path):
    src = tmp_path / "rec"
    _folder(src)
    (src / "color_000003.png").write_bytes(b"not a png")
    with pytest.raises(InputError, match=r"color_000003\.png \(frame 3\) cannot be read"):
        import_source(src, tmp_path / "r.mcap", ImportOptions(progress=False, intrinsics="300,302,79.5,59.5"))
    assert not (tmp_path / "r.mcap").exists()


def test_folder_missing_depth_frame_is_named(tmp_path):
    src = tmp_path / "rec"
    _folder(src)
    (src / "aligned_depth_to_color_000002.png").unlink()
    with pytest.raises(InputError, match=r"color_000002\.png has no depth image with frame number 2"):
        import_source(src, tmp_path / "r.mcap", ImportOptions(progress=False))


def test_calibration_files_opencv_and_ros_with_distortion_undistorted(tmp_path):
    src = tmp_path / "rec"
    _folder(src, "none", n=2)
    D = [0.1, -0.05, 0.001, 0.0, 0.0]
    (tmp_path / "cv.yaml").write_text(
        "%YAML:1.0\n---\nimage_width: 160\nimage_height: 120\ncamera_matrix: !!opencv-matrix\n  rows: 3\n  cols: 3\n"
        "  dt: d\n  data: [300., 0., 79.5, 0., 302., 59.5, 0., 0., 1.]\ndistortion_coefficients: !!opencv-matrix\n"
        f"  rows: 1\n  cols: 5\n  dt: d\n  data: {D}\n")
    (tmp_path / "info.json").write_text(json.dumps({"width": 320, "height": 240, "k": [600, 0, 159.5, 0, 604, 119.5,
                                                                                        0, 0, 1], "d": []}))
    report = import_source(src, tmp_path / "a.mcap", ImportOptions(progress=False, intrinsics=str(tmp_path / "cv.yaml")))
    assert "undistorted" in " ".join(report.notes)
    f = _frames(tmp_path / "a.mcap")[0]
    want = cv2.cvtColor(cv2.undistort(cv2.cvtColor(colour_frame(0), cv2.COLOR_RGB2BGR), COLOR.K, np.array(D)),
                        cv2.COLOR_BGR2RGB)
    assert np.abs(f.rgb.astype(int) - want).mean() < 2
    assert (f.intrinsics.fx, f.intrinsics.cx) == (300.0, 79.5)
    report = import_source(src, tmp_path / "b.mcap", ImportOptions(progress=False, intrinsics=str(tmp_path / "info.json")))
    K = report.intrinsics  # a ROS camera_info for 320x240 scaled to the 160x120 images (same aspect)
    assert (K.width, K.fx, K.fy) == (160, 300.0, 302.0) and K.cx == pytest.approx(79.5)
    with pytest.raises(InputError, match="no image size"):
        (tmp_path / "bad.yaml").write_text("K: [1, 0, 0, 0, 1, 0, 0, 0, 1]\n")
        import_source(src, tmp_path / "c.mcap", ImportOptions(progress=False, intrinsics=str(tmp_path / "bad.yaml")))


def test_prompt_outside_image_and_bad_flags(tmp_path):
    src = tmp_path / "rec"
    _folder(src, "none", n=2)
    with pytest.raises(InputError, match="not inside the 160x120 image"):
        import_source(src, tmp_path / "r.mcap", ImportOptions(progress=False, prompt=prompt_from_flags(
            "10,10,400,50", None, None, None)))
    with pytest.raises(InputError, match="outside the recording's frames 0..1"):
        import_source(src, tmp_path / "r.mcap", ImportOptions(progress=False, prompt=PromptSpec(
            frame=5, box=np.array([1, 1, 5, 5.0]))))
    with pytest.raises(InputError, match="x1 > x0"):
        prompt_from_flags("10,10,5,50", None, None, None)
    with pytest.raises(InputError, match="--prompt-frame needs"):
        prompt_from_flags(None, None, None, 3)


# --------------------------------------------------------------------------------------------------- bags
def _ros_image(store, rgb_or_depth: np.ndarray, stamp_ns: int, frame_id: str, ros1: bool):
    Image = store.types["sensor_msgs/msg/Image"]
    Header = store.types["std_msgs/msg/Header"]
    Time = store.types["builtin_interfaces/msg/Time"]
    a = np.ascontiguousarray(rgb_or_depth)
    enc = "rgb8" if a.ndim == 3 else "16UC1"
    hdr = Header(seq=0, stamp=Time(sec=stamp_ns // 10**9, nanosec=stamp_ns % 10**9), frame_id=frame_id) if ros1 \
        else Header(stamp=Time(sec=stamp_ns // 10**9, nanosec=stamp_ns % 10**9), frame_id=frame_id)
    return Image(header=hdr, height=a.shape[0], width=a.shape[1], encoding=enc, is_bigendian=0,
                 step=a.shape[1] * a.itemsize * (3 if a.ndim == 3 else 1), data=a.view(np.uint8).reshape(-1))


def _ros_info(store, K, stamp_ns: int, frame_id: str, ros1: bool):
    Info = store.types["sensor_msgs/msg/CameraInfo"]
    Header = store.types["std_msgs/msg/Header"]
    Time = store.types["builtin_interfaces/msg/Time"]
    RoI = store.types["sensor_msgs/msg/RegionOfInterest"]
    hdr = Header(seq=0, stamp=Time(sec=stamp_ns // 10**9, nanosec=stamp_ns % 10**9), frame_id=frame_id) if ros1 \
        else Header(stamp=Time(sec=stamp_ns // 10**9, nanosec=stamp_ns % 10**9), frame_id=frame_id)
    P = np.zeros(12)
    P[[0, 2, 5, 6, 10]] = [K.fx, K.cx, K.fy, K.cy, 1]
    fields = dict(header=hdr, height=K.height, width=K.width, distortion_model="plumb_bob",
                  binning_x=0, binning_y=0, roi=RoI(x_offset=0, y_offset=0, height=0, width=0, do_rectify=False))
    arrays = dict(d=np.zeros(5), k=K.K.reshape(-1), r=np.eye(3).reshape(-1), p=P)
    if ros1:
        arrays = {k.upper(): v for k, v in arrays.items()}
    return Info(**fields, **arrays)


STAMP0 = 1_700_000_000_000_000_000
PERIOD = 33_333_333


def _write_ros2_realsense(path: Path, extra_color: bool = False) -> None:
    """realsense2_camera (ROS 2) topics: colour, raw depth of the separate depth camera, both camera_infos and
    the depth_to_color Extrinsics (the camera's own message type, written with its definition)."""
    from rosbags.rosbag2 import StoragePlugin, Writer
    from rosbags.typesys import Stores, get_types_from_msg, get_typestore

    store = get_typestore(Stores.ROS2_JAZZY)
    ext_def = "float64[9] rotation\nfloat64[3] translation\n"
    store.register(get_types_from_msg(ext_def, "realsense2_camera_msgs/msg/Extrinsics"))
    depth = plane_depth(DEPTH, T_COLOR_DEPTH)
    ns = "/camera/camera"
    with Writer(path, version=9, storage_plugin=StoragePlugin.MCAP) as w:
        c_rgb = w.add_connection(f"{ns}/color/image_raw", "sensor_msgs/msg/Image", typestore=store)
        c_ci = w.add_connection(f"{ns}/color/camera_info", "sensor_msgs/msg/CameraInfo", typestore=store)
        c_d = w.add_connection(f"{ns}/depth/image_rect_raw", "sensor_msgs/msg/Image", typestore=store)
        c_di = w.add_connection(f"{ns}/depth/camera_info", "sensor_msgs/msg/CameraInfo", typestore=store)
        c_x = w.add_connection(f"{ns}/extrinsics/depth_to_color", "realsense2_camera_msgs/msg/Extrinsics",
                               typestore=store)
        c_ir = w.add_connection(f"{ns}/infra1/image_rect_raw", "sensor_msgs/msg/Image", typestore=store)
        c_rgb2 = w.add_connection("/wrist/color/image_raw", "sensor_msgs/msg/Image", typestore=store) \
            if extra_color else None
        Ext = store.types["realsense2_camera_msgs/msg/Extrinsics"]
        ext = Ext(rotation=T_COLOR_DEPTH[:3, :3].T.reshape(-1).copy(), translation=T_COLOR_DEPTH[:3, 3].copy())
        w.write(c_x, STAMP0, store.serialize_cdr(ext, "realsense2_camera_msgs/msg/Extrinsics"))
        for t in range(N):
            s = STAMP0 + t * PERIOD
            sd = s + 2_000_000  # depth frames 2 ms after colour (matched by nearest stamp)
            w.write(c_ci, s, store.serialize_cdr(_ros_info(store, COLOR, s, "cam_color", False),
                                                 "sensor_msgs/msg/CameraInfo"))
            w.write(c_rgb, s, store.serialize_cdr(_ros_image(store, colour_frame(t), s, "cam_color", False),
                                                  "sensor_msgs/msg/Image"))
            w.write(c_di, sd, store.serialize_cdr(_ros_info(store, DEPTH, sd, "cam_depth", False),
                                                  "sensor_msgs/msg/CameraInfo"))
            w.write(c_d, sd, store.serialize_cdr(_ros_image(store, np.round((depth + 0.01 * t) * 1000).astype(
                np.uint16), sd, "cam_depth", False), "sensor_msgs/msg/Image"))
            w.write(c_ir, s, store.serialize_cdr(_ros_image(store, np.zeros((4, 4), np.uint16), s, "ir", False),
                                                 "sensor_msgs/msg/Image"))
            if c_rgb2 is not None:
                w.write(c_rgb2, s, store.serialize_cdr(_ros_image(store, colour_frame(t), s, "w", False),
                                                       "sensor_msgs/msg/Image"))


def test_ros2_realsense_bag_depth_registered_against_known_plane(tmp_path):
    src = tmp_path / "rs_ros2"
    _write_ros2_realsense(src)
    assert detect_kind(src) == "rosbag2"
    report = import_source(src, tmp_path / "rs.mcap", ImportOptions(progress=False, debug_dir=tmp_path / "dbg"))
    assert report.depth == "registered" and report.intrinsics_origin.startswith("source")
    check = cv2.imread(str(tmp_path / "dbg" / "registration_check.png"))
    assert check is not None and check.shape == (COLOR.height, 2 * COLOR.width, 3)
    assert report.details["topics"]["depth"] == "/camera/camera/depth/image_rect_raw"
    frames = _frames(tmp_path / "rs.mcap")
    assert len(frames) == N
    np.testing.assert_array_equal(read_raw_frames(tmp_path / "rs.mcap").stamps_ns,
                                  [STAMP0 + t * PERIOD for t in range(N)])  # colour header stamps, exact
    truth = plane_depth(COLOR, np.eye(4))
    for t, f in enumerate(frames):
        np.testing.assert_array_equal(f.rgb, colour_frame(t))
        K = f.intrinsics
        assert (K.fx, K.fy, K.cx, K.cy, K.width) == (COLOR.fx, COLOR.fy, COLOR.cx, COLOR.cy, COLOR.width)
        valid = f.depth_m > 0
        assert valid.mean() > 0.6  # the depth camera's narrower view covers most of the colour image
        err = np.abs(f.depth_m[valid] - (truth[valid] + 0.01 * t))
        assert np.median(err) < 1e-3 and np.percentile(err, 95) < 4e-3  # reprojection at pixel precision


def test_ros2_bag_ambiguous_topics_listed_and_topic_map(tmp_path):
    src = tmp_path / "two"
    _write_ros2_realsense(src, extra_color=True)
    with pytest.raises(InputError, match=r"several color topics: .*/wrist/color/image_raw.*--topic-map color="):
        import_source(src, tmp_path / "a.mcap", ImportOptions(progress=False))
    report = import_source(src, tmp_path / "a.mcap", ImportOptions(
        progress=False, topic_map={"color": "/camera/camera/color/image_raw"}))
    assert report.frames == N
    with pytest.raises(InputError, match="--topic-map depth=/nope: the bag has no such topic"):
        import_source(src, tmp_path / "b.mcap", ImportOptions(progress=False, topic_map={"depth": "/nope"}))


def test_ros1_realsense_bag_aligned_depth(tmp_path):
    from rosbags.rosbag1 import Writer
    from rosbags.typesys import Stores, get_typestore

    store = get_typestore(Stores.ROS1_NOETIC)
    depth = plane_depth(COLOR, np.eye(4))
    src = tmp_path / "rs.bag"
    with Writer(src) as w:
        conns = {name: w.add_connection(f"/camera/{name}", typ, typestore=store) for name, typ in (
            ("color/image_raw", "sensor_msgs/msg/Image"), ("color/camera_info", "sensor_msgs/msg/CameraInfo"),
            ("aligned_depth_to_color/image_raw", "sensor_msgs/msg/Image"),
            ("aligned_depth_to_color/camera_info", "sensor_msgs/msg/CameraInfo"))}
        for t in range(N):
            s = STAMP0 + t * PERIOD
            for name, msg in (("color/camera_info", _ros_info(store, COLOR, s, "c", True)),
                              ("color/image_raw", _ros_image(store, colour_frame(t), s, "c", True)),
                              ("aligned_depth_to_color/camera_info", _ros_info(store, COLOR, s, "c", True)),
                              ("aligned_depth_to_color/image_raw", _ros_image(
                                  store, np.round(depth * 1000).astype(np.uint16), s, "c", True))):
                w.write(conns[name], s, store.serialize_ros1(msg, conns[name].msgtype))
    assert detect_kind(src) == "rosbag1"
    report = import_source(src, tmp_path / "r1.mcap", ImportOptions(progress=False, side="right"))
    assert report.depth == "aligned" and report.kind == "rosbag1"
    frames = _frames(tmp_path / "r1.mcap")
    assert len(frames) == N and frames[2].stamp_s == pytest.approx((STAMP0 + 2 * PERIOD) / 1e9)
    np.testing.assert_allclose(frames[4].depth_m, np.round(depth * 1000) / 1000, atol=1e-6)
    assert read_import_metadata(tmp_path / "r1.mcap")["side"] == "right"


def test_reisom_bag_folder_is_ready_and_the_mcap_inside_is_used(tmp_path):
    from reisom_core.io.importers import bag_ready, mcap_of

    src = tmp_path / "rec"
    _folder(src, n=2)
    folder = tmp_path / "input"
    folder.mkdir()
    import_source(src, folder / "input.mcap", ImportOptions(progress=False, intrinsics="300,302,79.5,59.5"))
    (folder / "metadata.yaml").write_text("rosbag2_bagfile_information:\n  version: 9\n")
    assert detect_kind(folder) == "bag" and bag_ready(folder) and mcap_of(folder) == folder / "input.mcap"


# --------------------------------------------------------------------------------------------------- mesh
def test_mesh_stored_in_the_bag_units_checked(tmp_path):
    import trimesh

    from reisom_nodes.cli.source_args import load_mesh

    src = tmp_path / "rec"
    _folder(src, n=2)
    trimesh.creation.box(extents=(60.0, 90.0, 140.0)).export(tmp_path / "box_mm.ply")  # millimetres
    mesh, warnings = load_mesh(str(tmp_path / "box_mm.ply"))
    assert any("millimetres" in w for w in warnings)
    import_source(src, tmp_path / "m.mcap", ImportOptions(progress=False, intrinsics="300,302,79.5,59.5",
                                                          mesh=mesh, mesh_path=str(tmp_path / "box_mm.ply")))
    with BagReader(tmp_path / "m.mcap") as reader:
        model = convert.msg_to_object_model(next(reader.messages(T.OBJECT_MODEL.name))[2])
    np.testing.assert_allclose(np.ptp(model.vertices_obj, axis=0), [0.06, 0.09, 0.14], atol=1e-9)


# --------------------------------------------------------------------------------------------------- DexYCB
def _dexycb(root: Path, n: int = 4) -> Path:
    seq = root / "20200101_000000"
    cam = seq / "111"
    cam.mkdir(parents=True)
    (seq / "meta.yml").write_text("serials: ['111', '222']\nnum_frames: 4\nycb_ids: [5, 1]\nycb_grasp_ind: 1\n"
                                  "mano_sides: ['left']\n")
    (root / "calibration").mkdir()
    (root / "calibration" / "intrinsics_color_640x480.yml").write_text(
        "intrinsics:\n  '111': {fx: 300.0, fy: 302.0, ppx: 79.5, ppy: 59.5, width: 160, height: 120}\n")
    depth = plane_depth(COLOR, np.eye(4))
    for t in range(n):
        _write_png(cam / f"color_{t:06d}.jpg", colour_frame(t))
        cv2.imwrite(str(cam / f"aligned_depth_to_color_{t:06d}.png"), np.round(depth * 1000).astype(np.uint16))
        seg = np.zeros((COLOR.height, COLOR.width), np.uint8)
        seg[50:80, 20 + t:60 + t] = 1
        np.savez(cam / f"labels_{t:06d}.npz", seg=seg, pose_y=np.zeros((2, 3, 4), np.float32),
                 joint_3d=-np.ones((1, 21, 3), np.float32))
    return seq


def test_dexycb_layout_view_with_calibration_side_and_prompt(tmp_path):
    seq = _dexycb(tmp_path)
    assert detect_kind(seq) == "dexycb"
    report = import_source(seq, tmp_path / "d.mcap", ImportOptions(progress=False))
    assert report.kind == "dexycb" and report.side == "left" and report.depth == "aligned"
    assert report.intrinsics_origin.startswith("source") and report.intrinsics.fx == 300.0
    frames = _frames(tmp_path / "d.mcap")
    np.testing.assert_allclose([f.stamp_s for f in frames], np.arange(4) / 30.0, atol=1e-6)
    raw = read_raw_frames(tmp_path / "d.mcap")
    np.testing.assert_allclose(raw.prompt.box_xyxy, [16, 46, 64, 84])  # seg box of ycb id 1, 4 px margin
    with pytest.raises(InputError, match="--camera 333 is not a view.*views: 111"):
        import_source(seq, tmp_path / "e.mcap", ImportOptions(progress=False, camera="333"))


def test_reisom_bag_reimported_with_a_new_prompt(tmp_path):
    src = tmp_path / "rec"
    depth = _folder(src, n=3)
    import_source(src, tmp_path / "a.mcap", ImportOptions(progress=False, intrinsics="300,302,79.5,59.5"))
    report = import_source(tmp_path / "a.mcap", tmp_path / "b.mcap", ImportOptions(
        progress=False, prompt=prompt_from_flags("5,5,50,50", None, None, 2)), kind="rosbag2")
    assert report.depth == "aligned" and report.intrinsics.fx == 300.0
    raw = read_raw_frames(tmp_path / "b.mcap")
    assert raw.prompt.frame_index == 2 and raw.stamps_ns == read_raw_frames(tmp_path / "a.mcap").stamps_ns
    np.testing.assert_allclose(list(raw)[1].depth_m, np.round(depth[1] * 1000) / 1000, atol=1e-6)


@pytest.mark.slow
def test_real_dexycb_view_ground_truth_for_evaluate(tmp_path):
    from reisom_core.shared_data import real_data_dir
    from reisom_core.synth.sequence import load_gt

    from reisom_nodes.cli.main import main

    seq = real_data_dir() / "dexycb_coffeecan_20200709_141754" / "20200709_141754"
    if not seq.is_dir():
        pytest.skip(f"the shared DexYCB sequence is not here ({seq}; set REISOM_SHARED_DATA)")
    bag = tmp_path / "dex.mcap"
    assert main(["import", str(seq), "--camera", "841412060263", "--max-frames", "48", "--out", str(bag)]) == 0
    gt = load_gt(tmp_path / "dex.gt.npz")
    frames = read_raw_frames(bag)
    assert gt.num_frames == len(frames) == 48 and gt.side == "right" and gt.object_name == "002_master_chef_can"
    assert gt.intrinsics.fx == pytest.approx(615.3574, abs=1e-3)
    info = json.loads(gt.config_json)
    assert info["scan_registration"]["rmse_m"] < 0.004  # the YCB scan sits on the GT-posed depth
    assert np.isfinite(gt.joints_world[gt.visible]).all() and 20 < gt.visible.sum() < 48
    assert 0 < gt.grasp_frame < 47 and gt.stage[gt.grasp_frame + 1:].all() and not gt.stage[:gt.grasp_frame + 1].any()
    # the GT object posed in frame 0 lies on the view's own depth (same camera frame as the bag)
    f0 = next(iter(frames))
    P = gt.T_world_obj[0]
    v = gt.obj_vertices @ P[:3, :3].T + P[:3, 3]
    K = f0.intrinsics
    u = np.round(K.fx * v[:, 0] / v[:, 2] + K.cx).astype(int)
    w = np.round(K.fy * v[:, 1] / v[:, 2] + K.cy).astype(int)
    inside = (u >= 0) & (u < K.width) & (w >= 0) & (w < K.height)
    d = f0.depth_m[w[inside], u[inside]]
    front = (d > 0) & (v[inside, 2] < np.median(v[inside, 2]))  # the camera-facing half of the can
    assert np.median(np.abs(d[front] - v[inside, 2][front])) < 0.01
