"""What one live window's reconstruction hands to the next (``reconstruct(..., carry=...)``), so that a later
window extends the earlier ones instead of recomputing them from scratch:

* the grasp frame t* once a window found it (with at least ``min_frames_after`` frames after it, so the evidence
  gate's onset check had frames to look at): later windows impose it (no stage-split search, no evidence-gate
  onset search); a grasp before a window's first frame makes the whole window the interaction stage (t* = its
  first frame, a frame an earlier window already published);
* the world frame of the first window (``T_world_scene``): every window's hand states in one world frame (each
  window would otherwise derive it from its own first camera pose);
* the optimized hand of the frames already reconstructed, in the scene frame: a later window starts from its
  hand pose (the grasp pose) on the frames it shares with the earlier one; the translation is estimated again
  from the window's own contacts (the estimator's depth error drifts from frame to frame: starting from the
  earlier translations as well made the new frames worse, 30 vs 21 mm wrist error on the optimizer tests'
  sequence, where the pose-only start is on par with a from-scratch run).

``perceived_in_world`` puts a perceived hand into the carried world frame (the live graph's first, unrefined hand
state of a frame), ``interpolate_hands`` fills the frames the hand stage skipped between two perceived hands.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from jaxtyping import Float

# Stamps closer than this are the same frame (s).
SAME_FRAME_S = 1e-6


def _empty(*shape: int) -> np.ndarray:
    return np.zeros((0, *shape), dtype=np.float64)


@dataclass
class WindowCarry:
    """The state carried from a live window to the next one (scene frame, SI units)."""

    grasp_stamp_s: float | None = None  # t* found by an earlier window (imposed on later ones); None: none yet
    T_world_scene: Float[np.ndarray, "4 4"] | None = None  # the first window's world frame
    stamps_s: Float[np.ndarray, "N"] = field(default_factory=lambda: _empty())
    hand_pose_scene: Float[np.ndarray, "N 48"] = field(default_factory=lambda: _empty(48))
    transl_scene: Float[np.ndarray, "N 3"] = field(default_factory=lambda: _empty(3))
    windows: int = 0  # windows reconstructed so far
    min_frames_after: int = 5  # frames after a found t* for it to be carried (a grasp at a window's end waits)

    def grasp_index(self, stamps_s: Float[np.ndarray, "T"]) -> int | None:
        """The carried t* as an index of a window's frames ``stamps_s``: the last frame at or before the grasp
        stamp, the first frame when the grasp came before the window; None when no grasp is carried."""
        if self.grasp_stamp_s is None or len(stamps_s) == 0:
            return None
        i = int(np.searchsorted(np.asarray(stamps_s), self.grasp_stamp_s + SAME_FRAME_S, side="right")) - 1
        return max(i, 0)

    def rows(self, stamps_s: Float[np.ndarray, "T"]) -> tuple[np.ndarray, np.ndarray]:
        """(indices into ``stamps_s``, indices into the carried frames) of the frames both have."""
        stamps_s = np.asarray(stamps_s, dtype=np.float64)
        if self.stamps_s.size == 0 or stamps_s.size == 0:
            return np.zeros(0, np.int64), np.zeros(0, np.int64)
        j = np.clip(np.searchsorted(self.stamps_s, stamps_s), 0, self.stamps_s.size - 1)
        lo = np.clip(j - 1, 0, self.stamps_s.size - 1)
        j = np.where(np.abs(self.stamps_s[lo] - stamps_s) < np.abs(self.stamps_s[j] - stamps_s), lo, j)
        hit = np.abs(self.stamps_s[j] - stamps_s) <= SAME_FRAME_S
        return np.flatnonzero(hit), j[hit]

    def warm(self, stamps_s: Float[np.ndarray, "T"]) -> tuple[np.ndarray, np.ndarray, np.ndarray] | None:
        """(indices into ``stamps_s``, their carried pose (K, 48), translation (K, 3)), or None when no frame of
        ``stamps_s`` was reconstructed before."""
        wi, ci = self.rows(stamps_s)
        if wi.size == 0:
            return None
        return wi, self.hand_pose_scene[ci], self.transl_scene[ci]


def next_carry(carry: WindowCarry, stamps_s: np.ndarray, grasp_frame: int | None, grasp_carried: bool,
               T_world_scene: np.ndarray, hand_pose_scene: np.ndarray, transl_scene: np.ndarray) -> WindowCarry:
    """The carry after a window on frames ``stamps_s`` whose reconstruction found ``grasp_frame`` (imposed when
    ``grasp_carried``) and ended at these scene-frame hand parameters."""
    stamps_s = np.asarray(stamps_s, dtype=np.float64)
    grasp = carry.grasp_stamp_s
    if grasp is None and grasp_frame is not None and not grasp_carried \
            and stamps_s.size - 1 - grasp_frame >= carry.min_frames_after:
        grasp = float(stamps_s[grasp_frame])
    return WindowCarry(grasp_stamp_s=grasp,
                       T_world_scene=np.asarray(T_world_scene, np.float64).copy() if carry.T_world_scene is None
                       else carry.T_world_scene,
                       stamps_s=stamps_s.copy(), hand_pose_scene=np.asarray(hand_pose_scene, np.float64).copy(),
                       transl_scene=np.asarray(transl_scene, np.float64).copy(), windows=carry.windows + 1,
                       min_frames_after=carry.min_frames_after)


def perceived_in_world(hand_pose_cam: Float[np.ndarray, "48"], transl_cam: Float[np.ndarray, "3"],
                       joints_cam: Float[np.ndarray, "21 3"] | None, root_joint: Float[np.ndarray, "3"],
                       T_world_cam: Float[np.ndarray, "4 4"]
                       ) -> tuple[Float[np.ndarray, "48"], Float[np.ndarray, "3"], Float[np.ndarray, "21 3"] | None]:
    """A perceived hand (the hand stage's estimate, camera optical frame) in the world frame: what a live graph
    publishes for a frame at once, before a window refines it. ``root_joint``: ``HandModel.root_joint(betas)``
    of the estimate's betas. Returns (hand pose, translation, joints or None)."""
    from reisom_core.geometry import se3
    from reisom_core.hand.frames import transform_hand_params

    pose, transl = transform_hand_params(np.asarray(hand_pose_cam, np.float64)[None],
                                         np.asarray(transl_cam, np.float64)[None], root_joint,
                                         np.asarray(T_world_cam, np.float64))
    joints = None if joints_cam is None else \
        se3.transform_points(np.asarray(T_world_cam, np.float64), np.asarray(joints_cam, np.float64))
    return np.asarray(pose[0]), np.asarray(transl[0]), joints


def interpolate_hands(t0_s: float, pose0: np.ndarray, transl0: np.ndarray, joints0: np.ndarray | None,
                      t1_s: float, pose1: np.ndarray, transl1: np.ndarray, joints1: np.ndarray | None,
                      query_s: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray | None]:
    """Hands at ``query_s`` (between t0_s and t1_s) from two perceived hands: each joint's rotation geodesic,
    translation and joints linear in time -> (pose (Q, 48), transl (Q, 3), joints (Q, 21, 3) or None). The live
    graph's first state of a frame the hand stage skipped (not observed; a window refines it)."""
    import torch

    from reisom_core.geometry import so3

    s = np.clip((np.asarray(query_s, np.float64) - t0_s) / max(t1_s - t0_s, 1e-9), 0.0, 1.0)
    R0 = so3.axis_angle_to_matrix(torch.as_tensor(np.asarray(pose0, np.float64).reshape(16, 3)))
    R1 = so3.axis_angle_to_matrix(torch.as_tensor(np.asarray(pose1, np.float64).reshape(16, 3)))
    st = torch.as_tensor(s)[:, None].expand(-1, 16)
    R = so3.slerp(R0[None].expand(len(s), -1, -1, -1), R1[None].expand(len(s), -1, -1, -1), st)
    pose = so3.matrix_to_axis_angle(R).reshape(len(s), 48).numpy()
    transl = (1 - s)[:, None] * np.asarray(transl0)[None] + s[:, None] * np.asarray(transl1)[None]
    joints = None if joints0 is None or joints1 is None else \
        (1 - s)[:, None, None] * np.asarray(joints0)[None] + s[:, None, None] * np.asarray(joints1)[None]
    return pose, transl, joints


__all__ = ["WindowCarry", "interpolate_hands", "next_carry", "perceived_in_world"]
