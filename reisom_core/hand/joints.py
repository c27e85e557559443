"""Joint orders of the hand: MANO's 16 skeleton joints, the MANO21 order (skeleton + 5 fingertips) and MediaPipe's.

MANO21 (every reisom hand output): 0 wrist, 1-3 index (MCP, PIP, DIP), 4-6 middle, 7-9 pinky, 10-12 ring,
13-15 thumb (CMC, MCP, IP), then the fingertips 16 thumb, 17 index, 18 middle, 19 ring, 20 pinky.
MediaPipe: 0 wrist, 1-4 thumb (CMC, MCP, IP, TIP), 5-8 index (MCP, PIP, DIP, TIP), 9-12 middle, 13-16 ring,
17-20 pinky.
"""

from __future__ import annotations

import numpy as np

FINGER_NAMES: tuple[str, ...] = ("thumb", "index", "middle", "ring", "pinky")  # order of every fingertip array

MANO_NUM_JOINTS = 16
MANO21_NUM_JOINTS = 21

MANO21_JOINT_NAMES: tuple[str, ...] = (
    "wrist",
    "index1", "index2", "index3",
    "middle1", "middle2", "middle3",
    "pinky1", "pinky2", "pinky3",
    "ring1", "ring2", "ring3",
    "thumb1", "thumb2", "thumb3",
    "thumb_tip", "index_tip", "middle_tip", "ring_tip", "pinky_tip",
)
MANO16_JOINT_NAMES: tuple[str, ...] = MANO21_JOINT_NAMES[:16]

MEDIAPIPE_JOINT_NAMES: tuple[str, ...] = (
    "wrist",
    "thumb_cmc", "thumb_mcp", "thumb_ip", "thumb_tip",
    "index_mcp", "index_pip", "index_dip", "index_tip",
    "middle_mcp", "middle_pip", "middle_dip", "middle_tip",
    "ring_mcp", "ring_pip", "ring_dip", "ring_tip",
    "pinky_mcp", "pinky_pip", "pinky_dip", "pinky_tip",
)

# Kinematic tree of MANO's 16 joints (parent of each joint, -1 for the root).
MANO16_PARENTS = np.array([-1, 0, 1, 2, 0, 4, 5, 0, 7, 8, 0, 10, 11, 0, 13, 14], dtype=np.int64)
# Parents for drawing MANO21 (each fingertip hangs off its finger's last joint).
MANO21_PARENTS = np.array([-1, 0, 1, 2, 0, 4, 5, 0, 7, 8, 0, 10, 11, 0, 13, 14, 15, 3, 6, 12, 9], dtype=np.int64)
MEDIAPIPE_PARENTS = np.array([-1, 0, 1, 2, 3, 0, 5, 6, 7, 0, 9, 10, 11, 0, 13, 14, 15, 0, 17, 18, 19], dtype=np.int64)

# joints_mp = joints_mano21[..., MANO21_TO_MEDIAPIPE, :]
MANO21_TO_MEDIAPIPE = np.array([0, 13, 14, 15, 16, 1, 2, 3, 17, 4, 5, 6, 18, 10, 11, 12, 19, 7, 8, 9, 20],
                               dtype=np.int64)
# joints_mano21 = joints_mp[..., MEDIAPIPE_TO_MANO21, :]
MEDIAPIPE_TO_MANO21 = np.argsort(MANO21_TO_MEDIAPIPE).astype(np.int64)

# MANO21 indices of the fingertips (thumb, index, middle, ring, pinky) and of each finger's chain base->tip.
MANO21_FINGERTIPS = np.array([16, 17, 18, 19, 20], dtype=np.int64)
MANO21_FINGER_CHAINS: dict[str, tuple[int, ...]] = {
    "thumb": (13, 14, 15, 16),
    "index": (1, 2, 3, 17),
    "middle": (4, 5, 6, 18),
    "ring": (10, 11, 12, 19),
    "pinky": (7, 8, 9, 20),
}
# MANO16 joints of each finger (base to distal), in FINGER_NAMES order.
MANO16_FINGER_JOINTS = np.array([[13, 14, 15], [1, 2, 3], [4, 5, 6], [10, 11, 12], [7, 8, 9]], dtype=np.int64)

# Hand pose layout: hand_pose[:, 3*j:3*j+3] is joint j's axis-angle (j = 0 global orientation, 1..15 fingers).
HAND_POSE_DIM = 48
