"""The frames the live windows refined, kept for the end of the stream: the final run then reconstructs only the
frames no window reached (``unrefined_segments``: runs of them, each with context on both sides) and the
trajectory it publishes is the windows' rows and its own, merged by stamp (``merge_refined``). No ROS.

The merged trajectory has one shape (``betas``): the final run's where it ran, else the last window's; each row
keeps the pose, translation and joints its run optimized (each window's published states had its own betas).
The grasp frame is the carried one (the windows' t*) when there is one, else the first final-run segment's; the
stage of each frame follows from it (grasping up to t* inclusive, interaction after).
"""

from __future__ import annotations

import bisect
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field
import numpy as np

from reisom_core.types import STAGE_GRASPING, STAGE_INTERACTION, HandTrajectory, ReconstructionResult


def _ns(stamp_s: float) -> int:
    return int(round(float(stamp_s) * 1e9))


@dataclass
class _Row:
    hand_pose: np.ndarray  # (48,)
    transl: np.ndarray  # (3,)
    joints: np.ndarray | None  # (21, 3) or None
    T_world_obj: np.ndarray  # (4, 4)
    T_world_cam: np.ndarray  # (4, 4)
    observed: bool


def _rows_of(result: ReconstructionResult, keep: set[int] | None = None) -> dict[int, _Row]:
    out = {}
    joints = result.hand.joints
    for t, s in enumerate(result.stamps_s):
        stamp = _ns(s)
        if keep is None or stamp in keep:
            out[stamp] = _Row(np.array(result.hand.hand_pose[t], np.float64),
                              np.array(result.hand.transl[t], np.float64),
                              None if joints is None else np.array(joints[t], np.float64),
                              np.array(result.T_world_obj[t], np.float64), np.array(result.T_world_cam[t], np.float64),
                              bool(result.observed[t]))
    return out


@dataclass
class RefinedFrames:
    """The rows (world frame) of the frames live windows published, by stamp (ns)."""

    rows: dict[int, _Row] = field(default_factory=dict)
    side: str | None = None
    hand_model: str | None = None
    betas: np.ndarray | None = None  # the last window's
    T_world_scene: np.ndarray | None = None

    def add(self, result: ReconstructionResult, stamps_ns: Iterable[int]) -> None:
        """A window's rows of ``stamps_ns`` (the frames it published)."""
        if self.side is not None and result.hand.side != self.side:  # another hand: the earlier rows go
            self.rows.clear()
        self.rows.update(_rows_of(result, {int(s) for s in stamps_ns}))
        self.side, self.hand_model = result.hand.side, result.hand_model
        self.betas = np.array(result.hand.betas, np.float64)
        self.T_world_scene = np.array(result.T_world_scene, np.float64)

    def __len__(self) -> int:
        return len(self.rows)

    def __contains__(self, stamp_ns: int) -> bool:
        return int(stamp_ns) in self.rows

    def clear(self) -> None:
        self.rows.clear()
        self.side = self.hand_model = self.betas = self.T_world_scene = None


def unrefined_segments(frames_ns: Sequence[int], refined: RefinedFrames | set[int], merge_gap_ns: int
                       ) -> list[tuple[int, int]]:
    """(first, last) stamps of the runs of ``frames_ns`` (sorted) no window refined; runs separated by fewer than
    ``merge_gap_ns`` of refined frames are one (one reconstruction's fixed cost instead of two)."""
    out: list[list[int]] = []
    for s in frames_ns:
        if s in refined:
            continue
        if out and s - out[-1][1] <= merge_gap_ns:
            out[-1][1] = s
        else:
            out.append([s, s])
    return [(a, b) for a, b in out]


def merge_refined(refined: RefinedFrames, finals: Sequence[tuple[ReconstructionResult, tuple[int, int]]],
                  grasp_stamp_s: float | None) -> ReconstructionResult:
    """One result of the windows' rows and each final-run result's rows inside its segment (first, last) that no
    window refined (see the module docstring)."""
    rows = dict(refined.rows)
    betas, side, model = refined.betas, refined.side, refined.hand_model
    T_world_scene = refined.T_world_scene
    losses: dict[str, float] = {}
    timings: dict[str, float] = {}
    warnings: list[str] = []
    evidence: dict = {}
    camera: dict = {}
    first_grasp: float | None = None
    for result, (a, b) in finals:
        new = {s for s in (_ns(x) for x in result.stamps_s) if a <= s <= b and s not in refined}
        rows.update(_rows_of(result, new))
        betas, side, model = np.array(result.hand.betas, np.float64), result.hand.side, result.hand_model
        if T_world_scene is None:
            T_world_scene = np.array(result.T_world_scene, np.float64)
        for k, v in result.timings_s.items():
            timings[k] = timings.get(k, 0.0) + float(v)
        losses.update(result.losses)
        warnings += [w for w in result.warnings if w not in warnings]
        evidence, camera = evidence or result.evidence_gate, camera or result.camera_track
        if first_grasp is None and result.grasp_frame is not None:
            first_grasp = float(result.stamps_s[result.grasp_frame])
    if not rows or side is None or betas is None or T_world_scene is None:
        from reisom_core.errors import InputError

        raise InputError("live final run: no frame refined by a window or by the final run to publish")
    stamps = sorted(rows)
    stamps_s = np.array(stamps, np.float64) / 1e9
    grasp_s = grasp_stamp_s if grasp_stamp_s is not None else first_grasp
    grasp = None
    if grasp_s is not None:
        grasp = max(0, bisect.bisect_right(stamps, _ns(grasp_s)) - 1)
    n = len(stamps)
    stage = np.full(n, STAGE_GRASPING, np.int64)
    if grasp is not None:
        stage[grasp + 1:] = STAGE_INTERACTION
    joints = None
    if all(rows[s].joints is not None for s in stamps):
        joints = np.stack([rows[s].joints for s in stamps])
    hand = HandTrajectory(side=side, hand_pose=np.stack([rows[s].hand_pose for s in stamps]), betas=betas,
                          transl=np.stack([rows[s].transl for s in stamps]), frame="world", joints=joints)
    from_windows = sum(1 for s in stamps if s in refined)
    warnings.append(f"live final run: {from_windows} of {n} frames kept as the windows refined them, "
                    f"{n - from_windows} reconstructed after the stream")
    return ReconstructionResult(stamps_s=stamps_s, hand=hand,
                                T_world_obj=np.stack([rows[s].T_world_obj for s in stamps]),
                                T_world_cam=np.stack([rows[s].T_world_cam for s in stamps]),
                                T_world_scene=T_world_scene, grasp_frame=grasp, stage=stage,
                                observed=np.array([rows[s].observed for s in stamps], bool), hand_model=model or "",
                                losses=losses, timings_s=timings, warnings=warnings, evidence_gate=evidence,
                                camera_track=camera)


__all__ = ["RefinedFrames", "merge_refined", "unrefined_segments"]
