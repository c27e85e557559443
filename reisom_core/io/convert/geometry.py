"""geometry_msgs Pose/PoseStamped/TransformStamped and tf2_msgs/TFMessage <-> (4, 4) transforms T_a_b.

A lost track is a pose with a NaN quaternion (and NaN position); it reads back as an all-NaN matrix
(``is_lost(T)``). Quaternions in messages are (x, y, z, w), as ROS orders them.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Iterable

import numpy as np
from jaxtyping import Float

from reisom_core.errors import InputError
from reisom_core.geometry import so3
from reisom_core.io.convert.stamps import header, stamp_to_ns
from reisom_core.io.messages import new_msg

_QUAT_TOLERANCE = 1e-3


def lost_T() -> Float[np.ndarray, "4 4"]:
    """The all-NaN matrix standing for a lost track."""
    return np.full((4, 4), np.nan)


def is_lost(T: np.ndarray) -> bool:
    """True when ``T`` is not a finite transform (a lost track)."""
    return not bool(np.all(np.isfinite(T)))


def _check_T(T: np.ndarray) -> np.ndarray:
    T = np.asarray(T, dtype=np.float64)
    if T.shape != (4, 4):
        raise InputError(f"a transform must be (4, 4), got {T.shape}")
    return T


def quat_xyzw_from_matrix(R: Float[np.ndarray, "3 3"]) -> Float[np.ndarray, "4"]:
    """Unit quaternion (x, y, z, w) of a rotation matrix, w >= 0."""
    wxyz = so3.matrix_to_quaternion(np.asarray(R, dtype=np.float64))  # w >= 0
    return np.concatenate([wxyz[1:], wxyz[:1]])


def matrix_from_quat_xyzw(q: Float[np.ndarray, "4"], where: str = "") -> Float[np.ndarray, "3 3"]:
    """Rotation matrix of a quaternion (x, y, z, w); InputError if it is far from unit length."""
    q = np.asarray(q, dtype=np.float64)
    norm = float(np.linalg.norm(q))
    if not np.isfinite(norm) or abs(norm - 1.0) > _QUAT_TOLERANCE:
        raise InputError(f"quaternion {q.tolist()}{' ' + where if where else ''} is not unit length (|q| = {norm})")
    return so3.quaternion_to_matrix(np.concatenate([q[3:], q[:3]]) / norm)


def T_to_pose(T: Float[np.ndarray, "4 4"]) -> Any:
    """geometry_msgs/Pose of a transform; a non-finite T (lost) gives NaN position and quaternion."""
    T = _check_T(T)
    if is_lost(T):
        position = new_msg("geometry_msgs/msg/Point", x=np.nan, y=np.nan, z=np.nan)
        orientation = new_msg("geometry_msgs/msg/Quaternion", x=np.nan, y=np.nan, z=np.nan, w=np.nan)
    else:
        x, y, z = (float(v) for v in T[:3, 3])
        qx, qy, qz, qw = (float(v) for v in quat_xyzw_from_matrix(T[:3, :3]))
        position = new_msg("geometry_msgs/msg/Point", x=x, y=y, z=z)
        orientation = new_msg("geometry_msgs/msg/Quaternion", x=qx, y=qy, z=qz, w=qw)
    return new_msg("geometry_msgs/msg/Pose", position=position, orientation=orientation)


def _rt_to_T(translation: Any, rotation: Any, where: str) -> np.ndarray:
    t = np.array([translation.x, translation.y, translation.z], dtype=np.float64)
    q = np.array([rotation.x, rotation.y, rotation.z, rotation.w], dtype=np.float64)
    if not (np.all(np.isfinite(q)) and np.all(np.isfinite(t))):
        return lost_T()
    T = np.eye(4)
    T[:3, :3] = matrix_from_quat_xyzw(q, where)
    T[:3, 3] = t
    return T


def pose_to_T(pose: Any, where: str = "") -> Float[np.ndarray, "4 4"]:
    """(4, 4) of a geometry_msgs/Pose; NaN anywhere (lost track) gives ``lost_T()``."""
    return _rt_to_T(pose.position, pose.orientation, where)


def T_to_pose_stamped(T: Float[np.ndarray, "4 4"] | None, stamp_ns: int, frame_id: str) -> Any:
    """PoseStamped of T (pose of the child in ``frame_id``); None or non-finite T = lost (NaN quaternion)."""
    return new_msg("geometry_msgs/msg/PoseStamped", header=header(stamp_ns, frame_id),
                   pose=T_to_pose(lost_T() if T is None else T))


def pose_stamped_to_T(msg: Any, where: str = "") -> Float[np.ndarray, "4 4"]:
    """(4, 4) of a PoseStamped (``lost_T()`` for a lost track); the frame is ``msg.header.frame_id``."""
    return pose_to_T(msg.pose, where)


@dataclass(frozen=True)
class StampedTransform:
    """One transform of a TF message: ``T_parent_child`` at ``stamp_ns``."""

    parent: str
    child: str
    stamp_ns: int
    T_parent_child: Float[np.ndarray, "4 4"]


def T_to_transform_stamped(T_parent_child: Float[np.ndarray, "4 4"], stamp_ns: int, parent: str, child: str) -> Any:
    """geometry_msgs/TransformStamped (header.frame_id = parent, child_frame_id = child)."""
    T = _check_T(T_parent_child)
    if is_lost(T):
        raise InputError(f"transform {parent} -> {child} at {stamp_ns} ns is not finite")
    qx, qy, qz, qw = (float(v) for v in quat_xyzw_from_matrix(T[:3, :3]))
    x, y, z = (float(v) for v in T[:3, 3])
    transform = new_msg("geometry_msgs/msg/Transform",
                        translation=new_msg("geometry_msgs/msg/Vector3", x=x, y=y, z=z),
                        rotation=new_msg("geometry_msgs/msg/Quaternion", x=qx, y=qy, z=qz, w=qw))
    return new_msg("geometry_msgs/msg/TransformStamped", header=header(stamp_ns, parent), child_frame_id=str(child),
                   transform=transform)


def transform_stamped_to_T(msg: Any, where: str = "") -> Float[np.ndarray, "4 4"]:
    return _rt_to_T(msg.transform.translation, msg.transform.rotation, where)


def tf_message(transforms: Iterable[Any]) -> Any:
    """tf2_msgs/TFMessage of TransformStamped messages."""
    return new_msg("tf2_msgs/msg/TFMessage", transforms=list(transforms))


def T_to_tf_message(T_parent_child: Float[np.ndarray, "4 4"], stamp_ns: int, parent: str, child: str) -> Any:
    """A TFMessage with the one transform ``T_parent_child``."""
    return tf_message([T_to_transform_stamped(T_parent_child, stamp_ns, parent, child)])


def tf_message_to_transforms(msg: Any, where: str = "") -> list[StampedTransform]:
    """Every transform of a TFMessage."""
    return [StampedTransform(str(t.header.frame_id), str(t.child_frame_id), stamp_to_ns(t.header.stamp),
                             transform_stamped_to_T(t, where)) for t in msg.transforms]
