"""The optimizer's output topics for a ReconstructionResult (what result.mcap holds), and reading them back.

Topics: /reisom/hand/trajectory (ManoTrajectory, once), /reisom/hand/state (HandState per frame),
/reisom/grasp (GraspEvent, once), /tf_static world -> scene (once), /tf world -> object per frame, and
/reisom/viz/markers: the object mesh once as a frame-locked marker in the ``object`` frame (viewers move it with
/tf) plus, when hand vertices are given, the hand mesh per frame in the world frame.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
from jaxtyping import Float, Int

from reisom_core import topics as T
from reisom_core.errors import InputError
from reisom_core.io import convert
from reisom_core.io.bag_reader import BagReader
from reisom_core.io.bag_writer import BagWriter
from reisom_core.io.convert.markers import HAND_COLOR, OBJECT_COLOR, marker_array, mesh_marker
from reisom_core.types import ReconstructionResult


def result_messages(result: ReconstructionResult, object_id: str = "object",
                    hand_vertices_world: Float[np.ndarray, "T V 3"] | None = None,
                    hand_faces: Int[np.ndarray, "F 3"] | None = None,
                    object_vertices_obj: Float[np.ndarray, "V 3"] | None = None,
                    object_faces: Int[np.ndarray, "F 3"] | None = None,
                    object_colors: Float[np.ndarray, "V 3"] | None = None,
                    translation_threshold_m: float = 0.0, rotation_threshold_rad: float = 0.0
                    ) -> list[tuple[T.Topic, Any, int]]:
    """(topic, rosbags message, stamp_ns) of everything the optimizer publishes for ``result``, in publish
    order: per-frame messages at their frame's stamp, the whole-sequence ones at the last stamp."""
    n = result.num_frames
    if n == 0:
        raise InputError("cannot publish an empty reconstruction (0 frames)")
    stamps = [convert.seconds_to_ns(s) for s in result.stamps_s]
    end = stamps[-1]
    world, obj_frame = T.FRAME_WORLD, T.FRAME_OBJECT
    out: list[tuple[T.Topic, Any, int]] = [
        (T.TF_STATIC, convert.T_to_tf_message(result.T_world_scene, stamps[0], world, T.FRAME_SCENE), stamps[0])]
    if object_vertices_obj is not None and object_faces is not None:
        marker = mesh_marker(object_vertices_obj, object_faces, stamps[0], obj_frame, "object", 1, OBJECT_COLOR,
                             object_colors)
        marker.frame_locked = True
        out.append((T.MARKERS, marker_array([marker]), stamps[0]))
    if hand_vertices_world is not None:
        if hand_faces is None or np.shape(hand_vertices_world)[0] != n:
            raise InputError(f"hand markers need faces and (T={n}, V, 3) vertices, got "
                             f"{np.shape(hand_vertices_world)}")
    for t, stamp in enumerate(stamps):
        out.append((T.HAND_STATE, convert.hand_state_to_msg(result, t, world), stamp))
        if np.all(np.isfinite(result.T_world_obj[t])):
            out.append((T.TF, convert.T_to_tf_message(result.T_world_obj[t], stamp, world, obj_frame), stamp))
        if hand_vertices_world is not None:
            out.append((T.MARKERS, marker_array([mesh_marker(hand_vertices_world[t], hand_faces, stamp, world, "hand",
                                                             0, HAND_COLOR)]), stamp))
    out.append((T.GRASP_EVENT, convert.grasp_event_to_msg(result, object_id, translation_threshold_m,
                                                          rotation_threshold_rad, world), end))
    out.append((T.HAND_TRAJECTORY, convert.result_to_trajectory_msg(result, object_id, end, world), end))
    return out


def write_result_topics(writer: BagWriter, result: ReconstructionResult, **kwargs: Any) -> None:
    """Add ``result_messages(result, **kwargs)`` to an open BagWriter."""
    for topic, msg, stamp in result_messages(result, **kwargs):
        writer.add(topic.name, topic.msgtype, msg, stamp)


def read_result_bag(path: str | Path) -> ReconstructionResult:
    """The ReconstructionResult in a result bag: the last ManoTrajectory, with T_world_scene from /tf_static
    (world -> scene) and T_world_cam = T_world_scene @ T_scene_cam from /tf (scene -> camera) at each stamp.
    Missing camera poses are NaN and listed in ``warnings``."""
    with BagReader(path) as reader:
        reader.require_topics([T.HAND_TRAJECTORY.name], why="published by the optimizer node at the end of a run")
        trajectory = None
        for _, _, trajectory in reader.messages(T.HAND_TRAJECTORY.name):
            pass
        T_world_scene = None
        if reader.has_topic(T.TF_STATIC.name):
            for _, _, msg in reader.messages(T.TF_STATIC.name):
                for tf in convert.tf_message_to_transforms(msg, T.TF_STATIC.name):
                    if tf.parent == T.FRAME_WORLD and tf.child == T.FRAME_SCENE:
                        T_world_scene = tf.T_parent_child
        T_scene_cam: dict[int, np.ndarray] = {}
        if reader.has_topic(T.TF.name):
            for _, _, msg in reader.messages(T.TF.name):
                for tf in convert.tf_message_to_transforms(msg, T.TF.name):
                    if tf.parent == T.FRAME_SCENE and tf.child == T.FRAME_CAMERA:
                        T_scene_cam[tf.stamp_ns] = tf.T_parent_child
    stamps = [convert.stamp_to_ns(s) for s in trajectory.stamps]
    T_world_cam = None
    missing: list[int] = []
    if T_world_scene is not None:
        T_world_cam = np.full((len(stamps), 4, 4), np.nan)
        for t, s in enumerate(stamps):
            if s in T_scene_cam:
                T_world_cam[t] = T_world_scene @ T_scene_cam[s]
            else:
                missing.append(t)
    result = convert.trajectory_msg_to_result(trajectory, T_world_cam, T_world_scene, str(path))
    if missing:
        result.warnings.append(f"no {T.FRAME_SCENE} -> {T.FRAME_CAMERA} transform on {T.TF.name} for frames "
                               f"{missing[:10]}{' ...' if len(missing) > 10 else ''}: T_world_cam is NaN there")
    return result
