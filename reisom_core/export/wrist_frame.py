"""The exported wrist frame: an anatomical 4x4 pose per frame built from the hand joints, plus MANO's own root frame.

reisom's wrist frame ``wrist`` (both hands, right-handed, metres):
- origin: the wrist joint (MANO joint 0 = MediaPipe landmark 0);
- +z: from the wrist to the middle-finger MCP joint (MANO21 joint 4, MediaPipe 9), i.e. "wrist -> fingertips";
- +x: the palm normal, pointing out of the palm (the side the hand grasps with), orthogonalised against z;
- +y = z cross x: for a right hand it points from the pinky side to the thumb side; for a left hand, from the
  thumb side to the pinky side (the frame stays right-handed, so a mirrored hand mirrors y).
The palm normal is ``(index_MCP - wrist) x (pinky_MCP - wrist)`` for a right hand (negated for a left hand).
The axes are assigned as in the base links of the dex-urdf Allegro and LEAP hands (x out of the palm, y toward the
thumb, z along the fingers); Ability, Inspire and Schunk bases are turned 90 deg about z (thumb along -x). A
robot's base still sits at its own offset from a human wrist: retargeting solves for it (``T_world_robot_wrist``).

MANO's root frame ``mano_root`` is the frame the MANO global orientation rotates: rotation
``axis_angle_to_matrix(hand_pose[:, :3])``, origin at the posed wrist joint. Because the wrist and the MCP joints
move rigidly with the root, ``T_mano_root_wrist`` is one constant per sequence (it depends on the shape only).
"""

from __future__ import annotations

import numpy as np
from jaxtyping import Float

from reisom_core.errors import InputError
from reisom_core.geometry import so3

# MANO21 joint indices used (see reisom_core.hand.joints): 0 wrist, 1 index MCP, 4 middle MCP, 7 pinky MCP.
WRIST, INDEX_MCP, MIDDLE_MCP, PINKY_MCP = 0, 1, 4, 7


def _unit(v: np.ndarray, what: str) -> np.ndarray:
    n = np.linalg.norm(v, axis=-1, keepdims=True)
    if np.any(n < 1e-9):
        bad = int(np.flatnonzero(n[..., 0] < 1e-9)[0])
        raise InputError(f"degenerate hand joints at frame {bad}: {what} has zero length")
    return v / n


def wrist_pose_from_joints(joints_mano21: Float[np.ndarray, "T 21 3"], side: str) -> Float[np.ndarray, "T 4 4"]:
    """T_frame_wrist per frame (the joints' frame, e.g. world) in the convention of this module's docstring."""
    j = np.asarray(joints_mano21, dtype=np.float64)
    if j.ndim != 3 or j.shape[1:] != (21, 3):
        raise InputError(f"hand joints must be (T, 21, 3) in MANO21 order, got {j.shape}")
    if side not in ("right", "left"):
        raise InputError(f"hand side must be 'right' or 'left', got {side!r}")
    wrist = j[:, WRIST]
    z = _unit(j[:, MIDDLE_MCP] - wrist, "wrist -> middle MCP")
    normal = np.cross(j[:, INDEX_MCP] - wrist, j[:, PINKY_MCP] - wrist)
    if side == "left":
        normal = -normal
    x = _unit(normal - np.sum(normal * z, axis=-1, keepdims=True) * z, "palm normal")
    y = np.cross(z, x)
    T = np.tile(np.eye(4), (j.shape[0], 1, 1))
    T[:, :3, 0], T[:, :3, 1], T[:, :3, 2], T[:, :3, 3] = x, y, z, wrist
    return T


def mano_root_pose(hand_pose: Float[np.ndarray, "T 48"], joints_mano21: Float[np.ndarray, "T 21 3"]
                   ) -> Float[np.ndarray, "T 4 4"]:
    """T_frame_mano_root: MANO's global orientation as a rotation, placed at the posed wrist joint."""
    R = np.asarray(so3.axis_angle_to_matrix(np.asarray(hand_pose, dtype=np.float64)[:, :3]))
    T = np.tile(np.eye(4), (R.shape[0], 1, 1))
    T[:, :3, :3] = R
    T[:, :3, 3] = np.asarray(joints_mano21, dtype=np.float64)[:, WRIST]
    return T
