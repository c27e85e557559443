"""Continuity of axis-angle trajectories: the same rotation has the vectors u (theta + 2 pi k); pick the nearest."""

from __future__ import annotations

import numpy as np
from jaxtyping import Float

from reisom_core.geometry import so3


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


def quintic_bridge(x: Float[np.ndarray, "T D"], first: int, half_width: int) -> Float[np.ndarray, "T D"]:
    """``x`` with the frames around a junction replaced by the quintic that continues both sides with their own
    position, velocity and acceleration (C2): the frames ``first - half_width .. first + half_width - 1`` lie
    between the kept ends a = ``first - half_width - 1`` and b = ``first + half_width``. The ends' velocity and
    acceleration are one-sided finite differences over the two frames beyond each end (fewer where the
    trajectory ends; none: 0). Two pieces optimized apart (the grasping and the interaction stage) then join
    without a step in velocity or acceleration, which the third difference (jerk) turns into a spike. Returns a
    copy; unchanged when ``half_width`` < 1 or fewer than two frames lie between the ends."""
    x = np.asarray(x, dtype=np.float64).copy()
    T = x.shape[0]
    if half_width < 1:
        return x
    a = max(int(first) - int(half_width) - 1, 0)
    b = min(int(first) + int(half_width), T - 1)
    if b - a < 3:
        return x

    def ends(i: int, step: int) -> tuple[np.ndarray, np.ndarray]:
        # velocity and acceleration at frame i from frames i, i - step, i - 2 step (per frame, pointing forward)
        n = i if step > 0 else T - 1 - i  # frames beyond the end
        if n >= 2:
            v = (3 * x[i] - 4 * x[i - step] + x[i - 2 * step]) / 2.0
            acc = x[i] - 2 * x[i - step] + x[i - 2 * step]
        elif n == 1:
            v, acc = x[i] - x[i - step], np.zeros_like(x[i])
        else:
            v, acc = np.zeros_like(x[i]), np.zeros_like(x[i])
        return v * step, acc

    va, aa = ends(a, 1)
    vb, ab = ends(b, -1)
    L = float(b - a)
    p0, p1 = x[a], x[b]
    v0, v1 = va * L, vb * L  # derivatives in the unit parameter s = (t - a) / L
    a0, a1 = aa * L * L, ab * L * L
    s = (np.arange(a + 1, b) - a) / L
    s = s[:, None]
    h0 = 1 - 10 * s**3 + 15 * s**4 - 6 * s**5
    h1 = s - 6 * s**3 + 8 * s**4 - 3 * s**5
    h2 = 0.5 * s**2 - 1.5 * s**3 + 1.5 * s**4 - 0.5 * s**5
    h3 = 0.5 * s**3 - s**4 + 0.5 * s**5
    h4 = -4 * s**3 + 7 * s**4 - 3 * s**5
    h5 = 10 * s**3 - 15 * s**4 + 6 * s**5
    x[a + 1 : b] = h0 * p0 + h1 * v0 + h2 * a0 + h3 * a1 + h4 * v1 + h5 * p1
    return x
