"""Continuity of axis-angle trajectories: the same rotation has the vectors u (theta + 2 pi k); pick the nearest."""

from __future__ import annotations

import numpy as np
from jaxtyping import Float


def unwrap_axis_angle(aa: Float[np.ndarray, "T 3"]) -> Float[np.ndarray, "T 3"]:
    """Per frame, the representative u (theta + 2 pi k), k in {-1, 0, 1}, closest to the previous frame's vector.

    Conversions return angles in [0, pi]; a rotation passing through pi then jumps by ~2 pi in axis-angle, which
    would dominate finite-difference smoothness terms. The rotations are unchanged.
    """
    aa = np.asarray(aa, dtype=np.float64).copy()
    for t in range(1, aa.shape[0]):
        th = float(np.linalg.norm(aa[t]))
        if th < 1e-12:
            continue
        u = aa[t] / th
        cands = np.stack([u * (th + 2 * np.pi * k) for k in (-1, 0, 1)])
        aa[t] = cands[int(np.argmin(np.linalg.norm(cands - aa[t - 1], axis=1)))]
    return aa


def unwrap_hand_pose(hand_pose: Float[np.ndarray, "T 48"]) -> Float[np.ndarray, "T 48"]:
    """``unwrap_axis_angle`` on each of the 16 joint rotations of a (T, 48) MANO pose trajectory."""
    hp = np.asarray(hand_pose, dtype=np.float64).copy()
    for j in range(16):
        hp[:, 3 * j : 3 * j + 3] = unwrap_axis_angle(hp[:, 3 * j : 3 * j + 3])
    return hp
