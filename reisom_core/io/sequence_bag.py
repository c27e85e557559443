"""Perception sequences and raw camera frames as bag topics (reisom_core.topics), written and read back.

``write_raw_frames``: rgb8 Image, 32FC1 (or 16UC1) depth, CameraInfo per frame and the ObjectPrompt on its
frame. ``write_perception_sequence``: the perception topics of a PerceptionSequence (CameraInfo, object mask per
frame when masks exist, the scene cloud once, /tf scene -> camera optical frame per frame, the object model
once, the object pose per frame (NaN quaternion = lost), hand estimates per frame). Readers match per-frame
messages by header stamp and raise InputError for unsorted or duplicate stamps, missing frames, size
mismatches and missing topics (naming the stage that produces them).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable, Iterable, Iterator, Sequence

import numpy as np

from reisom_core import topics as T
from reisom_core.errors import InputError
from reisom_core.io import convert
from reisom_core.io.bag_reader import BagReader
from reisom_core.io.bag_writer import BagWriter
from reisom_core.types import CameraIntrinsics, Frame, ObjectObservations, ObjectPrompt, PerceptionSequence

# Which stage publishes each perception topic (for "missing topic" errors).
PRODUCER = {
    T.CAMERA_INFO.name: "the camera / input bag (sensor_msgs/CameraInfo)",
    T.RGB.name: "the camera / input bag",
    T.DEPTH.name: "the camera / input bag (or the scene stage's depth)",
    T.TF.name: "the scene stage (camera poses, reisom scene node)",
    T.SCENE_CLOUD.name: "the scene stage (reisom scene node)",
    T.OBJECT_MASK.name: "the mask stage (reisom mask node)",
    T.OBJECT_MODEL.name: "the object model stage (reisom object model node)",
    T.OBJECT_POSE.name: "the object pose stage (reisom object pose node)",
    T.HAND_ESTIMATES.name: "the hand stage (reisom hand node)",
    T.PROMPT.name: "the user / input bag (reisom_msgs/ObjectPrompt)",
}
PERCEPTION_REQUIRED = (T.CAMERA_INFO.name, T.TF.name, T.OBJECT_MODEL.name, T.OBJECT_POSE.name,
                       T.HAND_ESTIMATES.name)


def require_stage_topics(reader: BagReader, names: Iterable[str]) -> None:
    """InputError naming each missing topic, the stage that would produce it, and the topics present."""
    missing = [n for n in names if not reader.has_topic(n)]
    if missing:
        present = ", ".join(reader.topics) or "none"
        lines = "; ".join(f"{n} (from {PRODUCER.get(n, 'an unknown stage')})" for n in missing)
        raise InputError(f"bag {reader.path} lacks {lines}; topics present: {present}")


def _stamps_ns(stamps_s: np.ndarray, what: str) -> list[int]:
    stamps = convert.stamps.seconds_array_to_ns(np.asarray(stamps_s))
    for i in range(1, len(stamps)):
        if stamps[i] <= stamps[i - 1]:
            raise InputError(f"{what}: stamps must increase strictly; frame {i} ({stamps[i]} ns) follows "
                             f"{stamps[i - 1]} ns")
    return stamps


def _prompt_data(prompt: Any, stamp_ns: int) -> convert.PromptData:
    """PromptData of a perception ObjectPrompt (box_xyxy/points_uv/point_labels) or a PromptData."""
    if isinstance(prompt, convert.PromptData):
        return convert.PromptData(prompt.object_id, prompt.box, prompt.points, prompt.labels, stamp_ns)
    points = getattr(prompt, "points_uv", None)
    labels = getattr(prompt, "point_labels", None)
    return convert.PromptData(object_id=str(getattr(prompt, "object_id", "object")),
                              box=getattr(prompt, "box_xyxy", None),
                              points=np.zeros((0, 2)) if points is None else np.asarray(points),
                              labels=np.zeros(0, np.int8) if labels is None else np.asarray(labels),
                              stamp_ns=stamp_ns)


def write_raw_frames(writer: BagWriter, stamps_s: np.ndarray, rgb: Sequence[np.ndarray] | np.ndarray,
                     depth: Sequence[np.ndarray] | np.ndarray | None, intrinsics: CameraIntrinsics,
                     prompt: Any = None, prompt_frame: int | None = None, depth_encoding: str = "32FC1",
                     frame_id: str = T.FRAME_CAMERA) -> None:
    """The raw input topics per frame: CameraInfo, the prompt (on ``prompt_frame``, default the prompt's
    ``frame_index`` or 0), depth (metres; 32FC1 or 16UC1 mm), rgb8 Image."""
    stamps = _stamps_ns(stamps_s, "raw frames")
    if len(rgb) != len(stamps) or (depth is not None and len(depth) != len(stamps)):
        raise InputError(f"raw frames: {len(stamps)} stamps, {len(rgb)} rgb"
                         f"{'' if depth is None else f', {len(depth)} depth'} images")
    if prompt is not None and prompt_frame is None:
        prompt_frame = int(getattr(prompt, "frame_index", 0))
    for t, stamp in enumerate(stamps):
        write_raw_frame(writer, t, stamp, rgb[t], None if depth is None else depth[t], intrinsics,
                        prompt if prompt is not None and t == prompt_frame else None, depth_encoding, frame_id)
    if prompt is not None and not 0 <= prompt_frame < len(stamps):
        raise InputError(f"raw frames: prompt frame {prompt_frame} outside 0..{len(stamps) - 1}")


def write_raw_frame(writer: BagWriter, index: int, stamp_ns: int, rgb: np.ndarray, depth_m: np.ndarray | None,
                    intrinsics: CameraIntrinsics, prompt: Any = None, depth_encoding: str = "32FC1",
                    frame_id: str = T.FRAME_CAMERA, prompt_mask: np.ndarray | None = None) -> None:
    """One frame's raw topics at ``stamp_ns``: CameraInfo, the prompt (and its mask) when given, depth (metres,
    registered to ``rgb``), the rgb8 image."""
    image = np.asarray(rgb)
    convert.check_image_size(intrinsics, image.shape[1], image.shape[0], T.RGB.name, index)
    writer.add(T.CAMERA_INFO.name, T.CAMERA_INFO.msgtype, convert.intrinsics_to_msg(intrinsics, stamp_ns, frame_id),
               stamp_ns)
    if prompt is not None:
        writer.add(T.PROMPT.name, T.PROMPT.msgtype, convert.prompt_to_msg(_prompt_data(prompt, stamp_ns), frame_id),
                   stamp_ns)
        if prompt_mask is not None:
            if prompt_mask.shape != image.shape[:2]:
                raise InputError(f"prompt mask {prompt_mask.shape} != rgb {image.shape[:2]} at frame {index}")
            writer.add(T.PROMPT_MASK.name, T.PROMPT_MASK.msgtype, convert.mask_to_msg(prompt_mask, stamp_ns, frame_id),
                       stamp_ns)
    if depth_m is not None:
        d = np.asarray(depth_m)
        if d.shape != image.shape[:2]:
            raise InputError(f"raw frames: depth {d.shape} != rgb {image.shape[:2]} at frame {index}")
        writer.add(T.DEPTH.name, T.DEPTH.msgtype, convert.depth_to_msg(d, stamp_ns, frame_id, depth_encoding),
                   stamp_ns)
    writer.add(T.RGB.name, T.RGB.msgtype, convert.rgb_to_msg(image, stamp_ns, frame_id), stamp_ns)


def write_perception_sequence(writer: BagWriter, seq: PerceptionSequence, rgb: Sequence[np.ndarray] | None = None,
                              depth: Sequence[np.ndarray] | None = None, prompt: Any = None,
                              hand_model: str = "mano", depth_encoding: str = "32FC1") -> None:
    """The perception topics of ``seq`` (and, with ``rgb``, the raw frames too: CameraInfo comes with them)."""
    stamps = _stamps_ns(seq.stamps_s, f"sequence {seq.name!r}")
    n = len(stamps)
    _check_sequence_shapes(seq)
    cam = T.FRAME_CAMERA
    if rgb is not None:
        write_raw_frames(writer, seq.stamps_s, rgb, depth, seq.intrinsics, prompt, depth_encoding=depth_encoding)
    obj = seq.obj
    writer.add(T.OBJECT_MODEL.name, T.OBJECT_MODEL.msgtype,
               convert.object_model_to_msg(convert.object_mesh_from_observations(obj), stamps[0]), stamps[0])
    if seq.scene_points is not None:
        writer.add(T.SCENE_CLOUD.name, T.SCENE_CLOUD.msgtype,
                   convert.points_to_cloud(seq.scene_points, seq.scene_colors, stamps[0], T.FRAME_SCENE), stamps[0])
    for t in range(n):
        stamp = stamps[t]
        if rgb is None:
            writer.add(T.CAMERA_INFO.name, T.CAMERA_INFO.msgtype, convert.intrinsics_to_msg(seq.intrinsics, stamp, cam),
                       stamp)
        writer.add(T.TF.name, T.TF.msgtype, convert.T_to_tf_message(seq.T_scene_cam[t], stamp, T.FRAME_SCENE, cam),
                   stamp)
        if seq.masks is not None:
            writer.add(T.OBJECT_MASK.name, T.OBJECT_MASK.msgtype, convert.mask_to_msg(seq.masks[t], stamp, cam), stamp)
        pose = obj.T_cam_obj[t] if obj.valid[t] else None
        writer.add(T.OBJECT_POSE.name, T.OBJECT_POSE.msgtype, convert.T_to_pose_stamped(pose, stamp, cam), stamp)
        hand = convert.hand_frame_from_observations(seq.hand, t, hand_model)
        writer.add(T.HAND_ESTIMATES.name, T.HAND_ESTIMATES.msgtype, convert.hand_estimates_to_msg([hand], stamp, cam),
                   stamp)


def _check_sequence_shapes(seq: PerceptionSequence) -> None:
    n = seq.num_frames
    checks = {"T_scene_cam": (np.shape(seq.T_scene_cam), (n, 4, 4)),
              "obj.T_cam_obj": (np.shape(seq.obj.T_cam_obj), (n, 4, 4)), "obj.valid": (np.shape(seq.obj.valid), (n,)),
              "hand.hand_pose": (np.shape(seq.hand.hand_pose), (n, 48)),
              "hand.transl_cam": (np.shape(seq.hand.transl_cam), (n, 3)), "hand.valid": (np.shape(seq.hand.valid), (n,))}
    if seq.masks is not None:
        checks["masks"] = (np.shape(seq.masks), (n, seq.intrinsics.height, seq.intrinsics.width))
    for name, (have, want) in checks.items():
        if tuple(have) != want:
            raise InputError(f"sequence {seq.name!r}: {name} has shape {tuple(have)}, expected {want}")


# -- reading ----------------------------------------------------------------------------------------------------
def _by_stamp(reader: BagReader, topic: str, decode: Any) -> dict[int, Any]:
    """Header stamp -> decoded value of every message on ``topic``; unsorted or duplicate stamps are errors."""
    out: dict[int, Any] = {}
    last = -1
    for i, (_, _, msg) in enumerate(reader.messages(topic)):
        stamp = convert.header_stamp_ns(msg)
        if stamp in out:
            raise InputError(f"duplicate stamp {stamp} ns on {topic} in {reader.path} (message {i})")
        if stamp < last:
            raise InputError(f"unsorted stamps on {topic} in {reader.path}: message {i} has {stamp} ns after "
                             f"{last} ns")
        last = stamp
        out[stamp] = decode(msg)
    return out


def _last(reader: BagReader, topic: str) -> Any:
    msg = None
    for _, _, msg in reader.messages(topic):
        pass
    return msg


def read_perception_sequence(path: str | Path, side: str | None = None, name: str | None = None
                             ) -> PerceptionSequence:
    """The PerceptionSequence recorded in a bag; frames are the stamps of /reisom/hand/estimates.

    ``side``: the hand to take ("right"/"left"); default the hand that manipulates the object (nearest to it over
    time, ``reisom_core.hand.manipulating``)."""
    with BagReader(path) as reader:
        require_stage_topics(reader, PERCEPTION_REQUIRED)
        where = str(reader.path)
        hands = _by_stamp(reader, T.HAND_ESTIMATES.name,
                          lambda m: convert.msg_to_hand_estimates(m, T.HAND_ESTIMATES.name))
        stamps = sorted(hands)
        infos = _by_stamp(reader, T.CAMERA_INFO.name, lambda m: convert.msg_to_intrinsics(m, T.CAMERA_INFO.name))
        if len(set(infos.values())) != 1:
            raise InputError(f"{T.CAMERA_INFO.name} in {where} changes during the sequence "
                             f"({len(set(infos.values()))} different calibrations)")
        intrinsics = next(iter(infos.values()))
        poses = _by_stamp(reader, T.OBJECT_POSE.name, lambda m: convert.pose_stamped_to_T(m, T.OBJECT_POSE.name))
        tfs: dict[int, np.ndarray] = {}
        last_tf = -1
        for _, _, msg in reader.messages(T.TF.name):
            for tf in convert.tf_message_to_transforms(msg, T.TF.name):
                if tf.parent == T.FRAME_SCENE and tf.child == T.FRAME_CAMERA:
                    if tf.stamp_ns in tfs:
                        raise InputError(f"duplicate {T.FRAME_SCENE} -> {T.FRAME_CAMERA} transform at "
                                         f"{tf.stamp_ns} ns on {T.TF.name} in {where}")
                    if tf.stamp_ns < last_tf:
                        raise InputError(f"unsorted stamps on {T.TF.name} in {where}: {tf.stamp_ns} ns after "
                                         f"{last_tf} ns")
                    last_tf = tf.stamp_ns
                    tfs[tf.stamp_ns] = tf.T_parent_child
        masks = None
        if reader.has_topic(T.OBJECT_MASK.name):
            mask_by_stamp = _by_stamp(reader, T.OBJECT_MASK.name,
                                      lambda m: convert.msg_to_mask(m, T.OBJECT_MASK.name))
            masks = _per_frame(mask_by_stamp, stamps, T.OBJECT_MASK.name, where)
            for t, m in enumerate(masks):
                convert.check_image_size(intrinsics, m.shape[1], m.shape[0], T.OBJECT_MASK.name, t)
            masks = np.stack(masks)
        model = convert.msg_to_object_model(_last(reader, T.OBJECT_MODEL.name), T.OBJECT_MODEL.name)
        scene_points = scene_colors = None
        if reader.has_topic(T.SCENE_CLOUD.name):
            scene_points, scene_colors = convert.cloud_to_points(_last(reader, T.SCENE_CLOUD.name),
                                                                 T.SCENE_CLOUD.name)
    for topic, by_stamp in ((T.OBJECT_POSE.name, poses), (f"{T.TF.name} ({T.FRAME_SCENE} -> {T.FRAME_CAMERA})", tfs)):
        extra = sorted(set(by_stamp) - set(hands))
        if extra:
            raise InputError(f"{T.HAND_ESTIMATES.name} in {where} has no message at stamp(s) {extra[:5]} ns where "
                             f"{topic} has one (every frame needs a HandEstimateArray, empty when no hand is seen)")
    T_scene_cam = np.stack(_per_frame(tfs, stamps, f"{T.TF.name} ({T.FRAME_SCENE} -> {T.FRAME_CAMERA})", where))
    if not np.all(np.isfinite(T_scene_cam)):
        bad = int(np.flatnonzero(~np.isfinite(T_scene_cam).all(axis=(1, 2)))[0])
        raise InputError(f"camera pose on {T.TF.name} is not finite at frame {bad} in {where}")
    T_cam_obj = np.stack(_per_frame(poses, stamps, T.OBJECT_POSE.name, where))
    valid_obj = np.isfinite(T_cam_obj).all(axis=(1, 2))
    T_cam_obj[~valid_obj] = np.eye(4)  # lost tracks: valid=False, rows kept finite
    frames = [hands[s] for s in stamps]
    if side is None:
        from reisom_core.hand.manipulating import choose_manipulating_side

        side = choose_manipulating_side(frames, T_cam_obj, valid_obj, model.vertices_obj).side
    hand_obs = convert.hand_observations_from_frames(frames, side)
    obj = ObjectObservations(vertices_obj=model.vertices_obj, faces=model.faces, T_cam_obj=T_cam_obj,
                             valid=valid_obj, object_id=model.object_id, vertex_colors=model.vertex_colors,
                             source=model.source)
    seq = PerceptionSequence(stamps_s=np.array(stamps, dtype=np.int64) / 1e9, intrinsics=intrinsics,
                             T_scene_cam=T_scene_cam, hand=hand_obs, obj=obj, scene_points=scene_points,
                             scene_colors=scene_colors, masks=masks, name=name or Path(path).stem)
    check_scene_bounds(seq, where)
    return seq


# Beyond this distance (m) from the scene/camera origin a value is no hand-object manipulation but corrupt input.
SCENE_BOUND_M = 100.0


def check_scene_bounds(seq: PerceptionSequence, where: str, bound_m: float = SCENE_BOUND_M) -> None:
    """Absurd finite values at the edge: a camera pose or object mesh beyond ``bound_m`` is refused (InputError
    naming topic and frame); an object pose or hand translation beyond it marks that frame lost, and scene points
    beyond it are dropped, each with a warning in ``seq.warnings`` (never propagated into the result)."""
    t_cam = np.abs(seq.T_scene_cam[:, :3, 3]).max(axis=1)
    if np.any(t_cam > bound_m):
        bad = np.flatnonzero(t_cam > bound_m)
        raise InputError(f"camera pose on {T.TF.name} in {where} is {t_cam[bad[0]]:.3g} m from the scene origin at "
                         f"frame(s) {bad[:8].tolist()} (beyond {bound_m:g} m: corrupt input)")
    v = np.asarray(seq.obj.vertices_obj)
    if v.size and np.abs(v).max() > bound_m:
        raise InputError(f"object mesh on {T.OBJECT_MODEL.name} in {where} extends {np.abs(v).max():.3g} m from its "
                         f"origin (beyond {bound_m:g} m: corrupt input)")
    for label, topic, valid, transl in (
            ("object pose", T.OBJECT_POSE.name, seq.obj.valid, seq.obj.T_cam_obj[:, :3, 3]),
            ("hand translation", T.HAND_ESTIMATES.name, seq.hand.valid, seq.hand.transl_cam)):
        far = np.asarray(valid, dtype=bool) & (np.abs(np.asarray(transl)).max(axis=1) > bound_m)
        if far.any():
            valid[far] = False
            if label == "object pose":
                seq.obj.T_cam_obj[far] = np.eye(4)  # as lost tracks: rows kept finite and harmless
            else:
                seq.hand.transl_cam[far] = 0.0
            seq.warnings.append(f"{label} on {topic} beyond {bound_m:g} m from the camera in frame(s) "
                                f"{np.flatnonzero(far)[:8].tolist()}: treated as not observed")
    if seq.scene_points is not None and len(seq.scene_points):
        keep = np.isfinite(seq.scene_points).all(axis=1) & (np.abs(seq.scene_points).max(axis=1) <= bound_m)
        if not keep.all():
            seq.warnings.append(f"{int((~keep).sum())} scene points on {T.SCENE_CLOUD.name} non-finite or beyond "
                                f"{bound_m:g} m: dropped")
            seq.scene_points = seq.scene_points[keep]
            if seq.scene_colors is not None:
                seq.scene_colors = seq.scene_colors[keep]


def read_hand_detections(path: str | Path, stamps_s: Sequence[float]) -> list[list[convert.HandFrame]]:
    """Every hand on /reisom/hand/estimates (both sides, valid or not) at each of ``stamps_s`` ([] where none)."""
    wanted = {convert.seconds_to_ns(s): i for i, s in enumerate(stamps_s)}
    found = _decoded_at(path, T.HAND_ESTIMATES.name, wanted, convert.msg_to_hand_estimates)
    return [[] for _ in wanted] if found is None else [hands or [] for hands in found]


def read_depth_at(path: str | Path, stamps_s: Sequence[float], frames: Iterable[int]
                  ) -> list[np.ndarray | None] | None:
    """The sensor depth (m) of the frames ``frames`` (indices into ``stamps_s``) from the bag's depth topic; None
    when the bag has no depth (RGB-only input); None entries for frames without a depth image."""
    stamps = [convert.seconds_to_ns(s) for s in stamps_s]
    return _decoded_at(path, T.DEPTH.name, {stamps[i]: i for i in frames}, convert.msg_to_depth, len(stamps))


def _decoded_at(path: str | Path, topic: str, wanted: dict[int, int], decode: Callable[[Any, str], Any],
                size: int | None = None) -> list[Any] | None:
    """``decode(msg, topic)`` of the messages on ``topic`` whose header stamp (ns) is a key of ``wanted``, placed
    at its value in a list of ``size`` (default: len(wanted)) entries, None where none came; None when the bag has
    no such topic."""
    out: list[Any] = [None] * (len(wanted) if size is None else size)
    with BagReader(path) as reader:
        if not reader.has_topic(topic):
            return None
        for _, _, msg in reader.messages(topic):
            i = wanted.get(convert.header_stamp_ns(msg))
            if i is not None:
                out[i] = decode(msg, topic)
    return out


def _per_frame(by_stamp: dict[int, Any], stamps: list[int], topic: str, where: str) -> list[Any]:
    missing = [i for i, s in enumerate(stamps) if s not in by_stamp]
    if missing:
        raise InputError(f"{topic} in {where} has no message for frame(s) {missing[:10]}"
                         f"{' ...' if len(missing) > 10 else ''} (stamp {stamps[missing[0]]} ns); frames are the "
                         f"stamps of {T.HAND_ESTIMATES.name}")
    return [by_stamp[s] for s in stamps]


# -- raw frames -------------------------------------------------------------------------------------------------
@dataclass
class RawFrames:
    """The raw input of a bag: iterate for perception ``Frame`` objects (index, stamp_s, rgb, depth_m or None,
    intrinsics); ``prompt`` is the first ObjectPrompt (a perception ObjectPrompt with its frame index) or None."""

    path: Path
    num_frames: int
    has_depth: bool
    prompt: Any
    stamps_ns: list[int]

    def __iter__(self) -> Iterator[Any]:
        return _iter_raw_frames(self)

    def __len__(self) -> int:
        return self.num_frames


def read_raw_frames(path: str | Path) -> RawFrames:
    """The raw camera frames of a bag (rgb8/bgr8 Image, 32FC1/16UC1 depth if present, CameraInfo) + prompt."""
    with BagReader(path) as reader:
        require_stage_topics(reader, (T.RGB.name, T.CAMERA_INFO.name))
        stamps: list[int] = []
        for i, raw in enumerate(reader.raw_messages(T.RGB.name)):
            msg = reader.decode(raw)
            stamp = convert.header_stamp_ns(msg)
            if stamps and stamp <= stamps[-1]:
                kind = "duplicate" if stamp == stamps[-1] else "unsorted"
                raise InputError(f"{kind} stamps on {T.RGB.name} in {reader.path}: image {i} has {stamp} ns after "
                                 f"{stamps[-1]} ns")
            stamps.append(stamp)
        has_depth = reader.has_topic(T.DEPTH.name)
        prompt = None
        if reader.has_topic(T.PROMPT.name):
            data = convert.msg_to_prompt(next(reader.messages(T.PROMPT.name))[2], T.PROMPT.name)
            index = int(np.searchsorted(stamps, data.stamp_ns))
            if index >= len(stamps) or stamps[index] != data.stamp_ns:
                index = min(index, len(stamps) - 1)  # a prompt between images applies to the next image
            mask = None
            if reader.has_topic(T.PROMPT_MASK.name):
                msg = next(reader.messages(T.PROMPT_MASK.name))[2]
                if convert.header_stamp_ns(msg) == data.stamp_ns:
                    mask = convert.msg_to_mask(msg, T.PROMPT_MASK.name)
            prompt = ObjectPrompt(frame_index=index, box_xyxy=data.box,
                                  points_uv=data.points if len(data.points) else None,
                                  point_labels=data.labels if len(data.labels) else None, object_id=data.object_id,
                                  mask=mask)
    return RawFrames(Path(path), len(stamps), has_depth, prompt, stamps)


def _iter_raw_frames(frames: RawFrames) -> Iterator[Any]:

    index_of = {s: i for i, s in enumerate(frames.stamps_ns)}
    pending_rgb: dict[int, np.ndarray] = {}
    pending_depth: dict[int, np.ndarray] = {}
    intrinsics: CameraIntrinsics | None = None
    waiting: list[int] = []
    wanted = [T.RGB.name, T.CAMERA_INFO.name] + ([T.DEPTH.name] if frames.has_depth else [])
    with BagReader(frames.path, verify=False) as reader:
        for topic, _, msg in reader.messages(wanted):
            stamp = convert.header_stamp_ns(msg)
            if topic == T.CAMERA_INFO.name:
                intrinsics = convert.msg_to_intrinsics(msg, topic)
            elif topic == T.RGB.name:
                pending_rgb[stamp] = convert.msg_to_rgb(msg, topic)
                waiting.append(stamp)
            elif stamp in index_of:
                pending_depth[stamp] = convert.msg_to_depth(msg, topic)
            while waiting and intrinsics is not None and \
                    (not frames.has_depth or waiting[0] in pending_depth):
                s = waiting.pop(0)
                rgb = pending_rgb.pop(s)
                depth = pending_depth.pop(s) if frames.has_depth else None
                convert.check_image_size(intrinsics, rgb.shape[1], rgb.shape[0], T.RGB.name, index_of[s])
                if depth is not None and depth.shape != rgb.shape[:2]:
                    raise InputError(f"{frames.path}: depth on {T.DEPTH.name} is {depth.shape[1]}x{depth.shape[0]} "
                                     f"but the image on {T.RGB.name} is {rgb.shape[1]}x{rgb.shape[0]} at frame "
                                     f"{index_of[s]}")
                yield Frame(index=index_of[s], stamp_s=s / 1e9, rgb=rgb, depth_m=depth, intrinsics=intrinsics)
    if waiting:
        what = "depth image" if intrinsics is not None else "CameraInfo"
        raise InputError(f"{frames.path}: image at {waiting[0]} ns (frame {index_of[waiting[0]]}) has no {what} "
                         f"on {T.DEPTH.name if intrinsics is not None else T.CAMERA_INFO.name}")
