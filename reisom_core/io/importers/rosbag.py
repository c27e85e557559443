"""ROS bags as an import source, read with rosbags (both generations): ROS 1 ``.bag`` (realsense-viewer, ``rosbag
record`` of realsense2_camera) and ROS 2 bags (a rosbag2 folder with metadata.yaml + .db3/.mcap, or a bare .mcap
or .db3) from realsense2_camera or any camera driver.

Topics are found by type and name: the colour stream (Image/CompressedImage whose name says color/rgb), depth
(aligned_depth_to_color preferred, else raw depth), their CameraInfo (the info topic sharing the image topic's
namespace) and the depth->colour extrinsics (realsense2_camera's ``extrinsics/depth_to_color``, /tf_static between
the image frame ids, or realsense-viewer's stream ``tf`` topics). Several candidates for one role is an error that
lists them; ``--topic-map role=TOPIC,...`` (roles: color, depth, color_info, depth_info) picks. Depth frames are
matched to colour frames by header stamp (nearest within half a frame period).
"""

from __future__ import annotations

import struct
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Iterator

import numpy as np

from reisom_core import topics as T
from reisom_core.errors import InputError
from reisom_core.io.importers.calibration import calibration_from_camera_info
from reisom_core.io.importers.source import ImportOptions, Source, SourceFrame

IMAGE_TYPES = ("sensor_msgs/msg/Image", "sensor_msgs/msg/CompressedImage")
INFO_TYPE = "sensor_msgs/msg/CameraInfo"
ROLES = ("color", "depth", "color_info", "depth_info")
REISOM_DEPTH = T.DEPTH.name


def _norm(msgtype: str) -> str:
    parts = msgtype.split("/")
    return f"{parts[0]}/msg/{parts[-1]}" if len(parts) in (2, 3) else msgtype


def header_stamp_ns(raw: bytes | memoryview) -> int:
    """The header stamp of a raw message whose first field is a std_msgs/Header: ROS 1 (seq, sec, nsec) and ROS 2
    CDR (4-byte encapsulation, sec, nanosec) both hold it at bytes 4..12, little-endian."""
    sec, nsec = struct.unpack_from("<iI", bytes(raw[4:12]))
    return int(sec) * 1_000_000_000 + int(nsec)


def _choose(role: str, candidates: list[str], prefer: tuple[str, ...] = ()) -> str | None:
    if len(candidates) <= 1:
        return candidates[0] if candidates else None
    for word in prefer:
        best = [t for t in candidates if word in t.lower()]
        if len(best) == 1:
            return best[0]
    raise InputError(f"bag: several {role} topics: {', '.join(candidates)}; pick one with --topic-map "
                     f"{role}=TOPIC")


def _sibling_info(image_topic: str, infos: list[str]) -> str | None:
    """The CameraInfo topic of an image topic: the one sharing the longest namespace prefix."""
    parts = image_topic.split("/")
    best, best_len = None, 0
    for info in infos:
        ip = info.split("/")
        n = 0
        while n < min(len(parts), len(ip)) and parts[n] == ip[n]:
            n += 1
        if n > best_len:
            best, best_len = info, n
    return best if best_len >= 2 else None


@dataclass
class _Topics:
    color: str
    depth: str | None
    color_info: str | None
    depth_info: str | None


def _is_depth(name: str) -> bool:
    return "depth" in name.lower()


def find_topics(types: dict[str, str], topic_map: dict[str, str]) -> _Topics:
    """The topic of each role among ``types`` (topic -> msgtype), honouring ``topic_map``."""
    for role, topic in topic_map.items():
        if role not in ROLES:
            raise InputError(f"--topic-map: unknown role {role!r}; roles: {', '.join(ROLES)}")
        if topic not in types:
            raise InputError(f"--topic-map {role}={topic}: the bag has no such topic; topics: "
                             f"{', '.join(sorted(types))}")
    images = [t for t, m in types.items() if m in IMAGE_TYPES]
    infos = [t for t, m in types.items() if m == INFO_TYPE]
    # ignore image_transport side topics of a raw stream (…/image_raw/compressed beside …/image_raw)
    raw_images = {t for t in images if types[t] == "sensor_msgs/msg/Image"}
    images = [t for t in images if not any(t.startswith(r + "/") for r in raw_images)]
    color = topic_map.get("color") or _choose(
        "color", [t for t in images if not _is_depth(t) and any(w in t.lower() for w in ("color", "colour", "rgb"))]
        or [t for t in images if not _is_depth(t) and not any(w in t.lower() for w in ("infra", "ir", "mask"))],
        ("image_raw", "image_rect_color", "image/data"))
    if color is None:
        raise InputError(f"bag: no colour image topic (sensor_msgs/Image or CompressedImage); image topics: "
                         f"{', '.join(images) or 'none'}; name one with --topic-map color=TOPIC")
    depth = topic_map.get("depth")
    if depth is None:
        depths = [t for t in images if _is_depth(t) and "colormap" not in t.lower()]
        aligned = [t for t in depths if "align" in t.lower()]
        depth = _choose("depth", aligned or depths, ("image_raw", "image_rect_raw", "image/data"))
    color_info = topic_map.get("color_info") or _sibling_info(color, [i for i in infos if not _is_depth(i)] or infos)
    depth_info = topic_map.get("depth_info") or (_sibling_info(depth, [i for i in infos if _is_depth(i)])
                                                 if depth else None)
    return _Topics(color, depth, color_info, depth_info)


def decode_image(msg: Any, msgtype: str, where: str, depth: bool = False) -> np.ndarray:
    """The pixel array of an Image (its own dtype; colour as RGB) or a CompressedImage (JPEG/PNG, incl.
    compressedDepth's PNG)."""
    import cv2

    from reisom_core.io import convert

    if msgtype == "sensor_msgs/msg/CompressedImage":
        data = bytes(np.asarray(msg.data, np.uint8))
        png = data.find(b"\x89PNG")
        buf = np.frombuffer(data[png:] if png > 0 else data, np.uint8)
        image = cv2.imdecode(buf, cv2.IMREAD_UNCHANGED)
        if image is None:
            raise InputError(f"{where}: compressed image ({msg.format}) cannot be decoded")
        if image.ndim == 3:
            image = cv2.cvtColor(image[..., :3], cv2.COLOR_BGR2RGB)
        elif not depth and image.dtype == np.uint8:
            image = np.repeat(image[..., None], 3, axis=2)
        return image
    encoding = str(msg.encoding).lower()
    if encoding in ("rgb8", "bgr8", "rgba8", "bgra8", "mono8", "8uc3", "8uc1") and not depth:
        return convert.msg_to_rgb(msg, where)
    if encoding in ("16uc1", "mono16", "z16"):
        msg.encoding = "16UC1"
    elif encoding == "32fc1":
        msg.encoding = "32FC1"
    return convert.msg_to_array(msg, where)[0]


def _as_T(rotation: np.ndarray, translation: np.ndarray) -> np.ndarray:
    T = np.eye(4)
    T[:3, :3] = rotation
    T[:3, 3] = translation
    return T


def _quat_T(q: Any, t: Any) -> np.ndarray:
    from scipy.spatial.transform import Rotation

    return _as_T(Rotation.from_quat([q.x, q.y, q.z, q.w]).as_matrix(), [t.x, t.y, t.z])


def _tf_chain(edges: dict[tuple[str, str], np.ndarray], target: str, source: str) -> np.ndarray | None:
    """T_target_source through a graph of static transforms (parent, child) -> T_parent_child."""
    graph: dict[str, list[tuple[str, np.ndarray]]] = {}
    for (parent, child), T in edges.items():
        graph.setdefault(parent, []).append((child, T))  # T maps child -> parent
        graph.setdefault(child, []).append((parent, np.linalg.inv(T)))
    # T_x_source for every reachable x
    known = {source: np.eye(4)}
    stack = [source]
    while stack:
        frame = stack.pop()
        for other, T_other_frame in graph.get(frame, []):
            if other not in known:
                known[other] = T_other_frame @ known[frame]
                stack.append(other)
    return known.get(target)


class RosbagSource(Source):
    def __init__(self, path: Path, options: ImportOptions, kind: str) -> None:
        super().__init__(kind=kind, path=path)
        self._paths = [path]
        with self._reader() as reader:
            types = {c.topic: _norm(c.msgtype) for c in reader.connections}
            counts: dict[str, int] = {}
            for c in reader.connections:
                counts[c.topic] = counts.get(c.topic, 0) + c.msgcount
            self.topics = find_topics(types, dict(options.topic_map))
            self.types = types
            self.details = {"topics": {"color": self.topics.color, "depth": self.topics.depth,
                                       "color_info": self.topics.color_info, "depth_info": self.topics.depth_info}}
            self.num_frames = counts.get(self.topics.color) or None
            self._read_calibration(reader, types, options)
            self._match_depth(reader)
            first = next(self._iter_colour(reader), None)
        if first is None:
            raise InputError(f"bag {path}: no message on the colour topic {self.topics.color}")
        self.height, self.width = first.shape[:2]
        self.has_depth = self.topics.depth is not None

    def _reader(self):
        from rosbags.highlevel import AnyReader
        from rosbags.typesys import Stores, get_typestore

        try:
            return AnyReader(self._paths, default_typestore=get_typestore(Stores.ROS2_JAZZY))
        except Exception as exc:  # rosbags raises its own ReaderError family for unreadable bags
            raise InputError(f"bag {self.path}: cannot be read ({type(exc).__name__}: {exc})") from exc

    def _first(self, reader: Any, topic: str | None) -> Any:
        if topic is None:
            return None
        conns = [c for c in reader.connections if c.topic == topic]
        for conn, _, raw in reader.messages(connections=conns):
            return self._decode(reader, conn, raw, topic)
        return None

    def _decode(self, reader: Any, conn: Any, raw: bytes, topic: str, index: int | None = None) -> Any:
        try:
            return reader.deserialize(raw, conn.msgtype)
        except Exception as exc:
            where = f"message {index} " if index is not None else ""
            raise InputError(f"bag {self.path}: {where}on {topic} ({conn.msgtype}) cannot be decoded: {exc}") from exc

    def _read_calibration(self, reader: Any, types: dict[str, str], options: ImportOptions) -> None:
        t = self.topics
        info = self._first(reader, t.color_info)
        if info is not None:
            self.color = calibration_from_camera_info(info, f"source ({t.color_info})")
        if t.depth is None:
            return
        # reisom's own depth topic is registered to colour by definition (reisom_core.topics.DEPTH)
        self.depth_aligned = "align" in t.depth.lower() or "registered" in t.depth.lower() or t.depth == REISOM_DEPTH
        dinfo = self._first(reader, t.depth_info)
        if dinfo is not None:
            self.depth = calibration_from_camera_info(dinfo, f"source ({t.depth_info})")
            self.depth_size = (int(dinfo.width), int(dinfo.height))
        # depth units (realsense-viewer bags: /device_0/sensor_0/option/Depth Units/value)
        units = [topic for topic in types if topic.lower().endswith("depth units/value")]
        if units and options.depth_scale is None:
            msg = self._first(reader, units[0])
            if msg is not None and float(getattr(msg, "data", 0.0)) > 0:
                self.depth_scale = float(msg.data)
                self.notes.append(f"depth units {self.depth_scale:g} m from {units[0]}")
        if self.depth_aligned:
            return
        self.T_color_depth = self._extrinsics(reader, types)

    def _extrinsics(self, reader: Any, types: dict[str, str]) -> np.ndarray | None:
        t = self.topics
        ext = [topic for topic in types if "extrinsics" in topic.lower() and "depth_to_color" in topic.lower()]
        if ext:
            msg = self._first(reader, ext[0])
            if msg is not None:
                # realsense2_camera Extrinsics: librealsense's column-major rotation, p_color = R p_depth + t
                R = np.asarray(msg.rotation, np.float64).reshape(3, 3).T
                self.notes.append(f"depth->colour extrinsics from {ext[0]}")
                return _as_T(R, np.asarray(msg.translation, np.float64))
        color_msg, depth_msg = self._first(reader, t.color), self._first(reader, t.depth)
        statics = [topic for topic, m in types.items() if m == "tf2_msgs/msg/TFMessage" and "static" in topic]
        if statics and color_msg is not None and depth_msg is not None:
            edges = {}
            conns = [c for c in reader.connections if c.topic in statics]
            for conn, _, raw in reader.messages(connections=conns):
                for tf in self._decode(reader, conn, raw, conn.topic).transforms:
                    edges[(tf.header.frame_id.lstrip("/"), tf.child_frame_id.lstrip("/"))] = _quat_T(
                        tf.transform.rotation, tf.transform.translation)
            T = _tf_chain(edges, color_msg.header.frame_id.lstrip("/"), depth_msg.header.frame_id.lstrip("/"))
            if T is not None:
                self.notes.append(f"depth->colour extrinsics from /tf_static ({depth_msg.header.frame_id} -> "
                                  f"{color_msg.header.frame_id})")
                return T
        # realsense-viewer: <stream>/tf/0 = the stream's extrinsics to the device reference (stream -> reference)
        def stream_tf(image_topic: str) -> np.ndarray | None:
            base = image_topic.rsplit("/image/", 1)[0]
            tfs = [topic for topic, m in types.items() if topic.startswith(base + "/tf/")
                   and m == "geometry_msgs/msg/Transform"]
            msg = self._first(reader, tfs[0]) if tfs else None
            return None if msg is None else _quat_T(msg.rotation, msg.translation)

        T_ref_color, T_ref_depth = stream_tf(t.color), stream_tf(t.depth)
        if T_ref_color is not None and T_ref_depth is not None:
            self.notes.append("depth->colour extrinsics from the realsense-viewer stream tf topics")
            return np.linalg.inv(T_ref_color) @ T_ref_depth
        return None

    def _stamps(self, reader: Any, topic: str) -> list[int]:
        conns = [c for c in reader.connections if c.topic == topic]
        stamps = []
        for conn, _, raw in reader.messages(connections=conns):
            stamps.append(header_stamp_ns(raw))
        return stamps

    def _match_depth(self, reader: Any) -> None:
        """colour stamp -> depth stamp (nearest within half the colour period); unmatched colour frames dropped."""
        self.match: dict[int, int] | None = None
        color = self._stamps(reader, self.topics.color)
        if len(set(color)) != len(color):
            raise InputError(f"bag {self.path}: duplicate header stamps on {self.topics.color}")
        self.color_stamps = sorted(color)
        if self.topics.depth is None:
            return
        depth = np.array(sorted(self._stamps(reader, self.topics.depth)), np.int64)
        if depth.size == 0:
            raise InputError(f"bag {self.path}: no message on the depth topic {self.topics.depth}")
        period = float(np.median(np.diff(self.color_stamps))) if len(color) > 1 else 1e9 / 30
        self.match = {}
        for s in self.color_stamps:
            i = int(np.searchsorted(depth, s))
            near = [j for j in (i - 1, i) if 0 <= j < depth.size]
            j = min(near, key=lambda k: abs(int(depth[k]) - s))
            if abs(int(depth[j]) - s) <= period / 2:
                self.match[s] = int(depth[j])
        dropped = len(color) - len(self.match)
        if not self.match:
            raise InputError(f"bag {self.path}: no depth frame on {self.topics.depth} is within half a frame of a "
                             f"colour frame on {self.topics.color} (are their header stamps from the same clock?)")
        if dropped:
            self.notes.append(f"{dropped} colour frames without a depth frame within {period / 2e6:.1f} ms dropped")
        self.num_frames = len(self.match)

    def _iter_colour(self, reader: Any) -> Iterator[np.ndarray]:
        conns = [c for c in reader.connections if c.topic == self.topics.color]
        for i, (conn, _, raw) in enumerate(reader.messages(connections=conns)):
            yield decode_image(self._decode(reader, conn, raw, conn.topic, i), _norm(conn.msgtype),
                               f"bag {self.path}: message {i} on {conn.topic}")

    def frames(self) -> Iterator[SourceFrame]:
        t = self.topics
        wanted = {t.color} | ({t.depth} if t.depth else set())
        pending_color: dict[int, np.ndarray] = {}
        pending_depth: dict[int, np.ndarray] = {}
        needed_depth = set(self.match.values()) if self.match is not None else set()
        order = [s for s in self.color_stamps if self.match is None or s in self.match]
        k = 0
        counts = {t.color: 0, t.depth: 0}
        with self._reader() as reader:
            conns = [c for c in reader.connections if c.topic in wanted]
            for conn, _, raw in reader.messages(connections=conns):
                stamp = header_stamp_ns(raw)
                i = counts[conn.topic]
                counts[conn.topic] += 1
                where = f"bag {self.path}: message {i} on {conn.topic}"
                if conn.topic == t.color:
                    if self.match is not None and stamp not in self.match:
                        continue
                    pending_color[stamp] = decode_image(self._decode(reader, conn, raw, conn.topic, i),
                                                        _norm(conn.msgtype), where)
                elif stamp in needed_depth:
                    pending_depth[stamp] = decode_image(self._decode(reader, conn, raw, conn.topic, i),
                                                        _norm(conn.msgtype), where, depth=True)
                while k < len(order) and order[k] in pending_color and \
                        (self.match is None or self.match[order[k]] in pending_depth):
                    s = order[k]
                    depth = None if self.match is None else pending_depth.pop(self.match[s])
                    yield SourceFrame(k, pending_color.pop(s), depth, s, f"bag {self.path}: frame {k} ({s} ns)")
                    k += 1
        if k < len(order):
            raise InputError(f"bag {self.path}: frame {k} (colour stamp {order[k]} ns) never got its depth image")


def open_rosbag(path: Path, options: ImportOptions) -> Source:
    kind = "rosbag1" if path.suffix == ".bag" else "rosbag2"
    return RosbagSource(path, options, kind)
