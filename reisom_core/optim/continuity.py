"""Continuity of axis-angle trajectories: the same rotation has the vectors u (theta + 2 pi k); pick the nearest."""

from __future__ import annotations

import numpy as np
from jaxtyping import Float

from reisom_core.geometry import so3


def min_jerk_profile(s: Float[np.ndarray, "..."] | float) -> Float[np.ndarray, "..."]:
    """The minimum-jerk weight 10 s^3 - 15 s^4 + 6 s^5 at ``s`` in [0, 1]: 0 to 1 with zero velocity and
    acceleration at both ends."""
    s = np.asarray(s, dtype=np.float64)
    return 10 * s**3 - 15 * s**4 + 6 * s**5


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


def slerp_hand_pose(pose_a: Float[np.ndarray, "... 48"], pose_b: Float[np.ndarray, "... 48"],
                    t: Float[np.ndarray, "..."] | float) -> Float[np.ndarray, "... 48"]:
    """Per-joint geodesic interpolation of MANO poses: t = 0 gives ``pose_a``'s rotations, t = 1 ``pose_b``'s, along
    the shorter arc; ``pose_a``, ``pose_b`` and ``t`` broadcast over the leading dimensions (one pair of poses at
    N fractions: ``t`` of shape (N,)).

    A blend of the axis-angle vectors themselves is not a rotation between the two: the same rotation has the vectors
    u (theta + 2 pi k) (``unwrap_axis_angle``), and two trajectories unwrapped from different frames differ by
    2 pi u, so a quarter of their difference is a quarter turn. Angles come back in [0, pi]; unwrap a trajectory
    afterwards (``unwrap_hand_pose``).
    """
    a = np.asarray(pose_a, dtype=np.float64)
    b = np.asarray(pose_b, dtype=np.float64)
    lead = np.broadcast_shapes(a.shape[:-1], b.shape[:-1], np.shape(t))
    shape = (*lead, 48)
    tt = np.broadcast_to(np.asarray(t, dtype=np.float64), lead)[..., None].repeat(16, axis=-1)
    qa = so3.axis_angle_to_quaternion(np.broadcast_to(a, shape).reshape(*lead, 16, 3).copy())
    qb = so3.axis_angle_to_quaternion(np.broadcast_to(b, shape).reshape(*lead, 16, 3).copy())
    q = so3.quaternion_slerp(qa, qb, tt)
    return np.asarray(so3.quaternion_to_axis_angle(q)).reshape(shape)


def close_junction(x: Float[np.ndarray, "T D"], first: int, half_width: int) -> Float[np.ndarray, "T D"]:
    """``x`` with the step at a junction taken out of the frames before it: the frames before ``first`` (one
    piece, the grasping stage's) and from ``first`` on (another, optimized apart: the interaction stage's) are
    each continued by a quadratic over their three frames nearest the junction to the other side's nearest frame;
    the step D is the mean of the two continuations' misses (what the pieces disagree on beyond their own
    position, velocity and acceleration). The ``half_width`` frames before ``first`` are moved by D w(t), w rising
    from 0 to 1 at the junction with the minimum-jerk profile 10 s^3 - 15 s^4 + 6 s^5; the later piece, the one
    the contacts placed, is kept. No frame moves by more than |D|, the pieces' own motion (a hand decelerating
    into the grasp) is kept, and a trajectory that is a quadratic across the junction is unchanged. Returns a copy;
    unchanged when ``half_width`` < 1 or fewer than 3 frames lie on either side."""
    x = np.asarray(x, dtype=np.float64).copy()
    T = x.shape[0]
    f = int(first)
    k = int(half_width)
    if k < 1 or f < 3 or T - f < 3:
        return x
    pred_right = 3 * x[f - 1] - 3 * x[f - 2] + x[f - 3]  # the earlier piece continued to frame f
    pred_left = 3 * x[f] - 3 * x[f + 1] + x[f + 2]  # the later piece continued back to frame f - 1
    D = 0.5 * ((x[f] - pred_right) - (x[f - 1] - pred_left))
    n = min(k, f)
    s = np.arange(k - n + 1, k + 1) / (k + 1.0)  # the n frames before f: (k - n + 1) / (k + 1) .. k / (k + 1)
    w = min_jerk_profile(s)[:, None]
    x[f - n : f] += D * w
    return x
