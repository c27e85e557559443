"""The final run's bookkeeping (reisom_core.live.refined): the runs of frames no window refined, and the
trajectory merged from the windows' rows (kept as they were) and the final run's rows (only where no window
reached)."""

from __future__ import annotations

import numpy as np
import pytest

from reisom_core.errors import InputError
from reisom_core.live.refined import RefinedFrames, merge_refined, unrefined_segments
from reisom_core.types import STAGE_GRASPING, STAGE_INTERACTION, HandTrajectory, ReconstructionResult

MS = 1_000_000


def _result(stamps_ms, value: float, grasp: int | None = None, side: str = "right") -> ReconstructionResult:
    n = len(stamps_ms)
    T = np.tile(np.eye(4), (n, 1, 1))
    T[:, 0, 3] = value
    return ReconstructionResult(
        stamps_s=np.asarray(stamps_ms, np.float64) / 1e3,
        hand=HandTrajectory(side, np.full((n, 48), value), np.full(10, value), np.full((n, 3), value),
                            joints=np.full((n, 21, 3), value)),
        T_world_obj=T, T_world_cam=T.copy(), T_world_scene=np.eye(4), grasp_frame=grasp,
        stage=np.zeros(n, np.int64), observed=np.ones(n, bool), hand_model="open",
        timings_s={"total_s": 1.0}, warnings=[f"run {value}"])


def test_the_runs_of_unrefined_frames_and_close_runs_joined():
    frames = [i * 100 * MS for i in range(20)]
    refined = {frames[i] for i in range(5, 12)} | {frames[i] for i in range(14, 16)}
    # frames 0-4 before the windows, 12-13 between, 16-19 after
    assert unrefined_segments(frames, refined, 150 * MS) == [(0, 400 * MS), (1200 * MS, 1300 * MS),
                                                              (1600 * MS, 1900 * MS)]
    # runs 300 ms apart (the refined 14, 15 between): one run when the gap allowed is 300 ms
    assert unrefined_segments(frames, refined, 300 * MS) == [(0, 400 * MS), (1200 * MS, 1900 * MS)]
    assert unrefined_segments(frames, set(frames), 300 * MS) == []


def test_the_merged_trajectory_keeps_the_windows_rows_and_takes_the_final_runs_only_where_none_reached():
    refined = RefinedFrames()
    refined.add(_result([300, 400, 500, 600], 1.0, grasp=1), [400 * MS, 500 * MS])  # published 400, 500
    refined.add(_result([500, 600, 700], 2.0), [600 * MS, 700 * MS])
    assert len(refined) == 4 and 500 * MS in refined and 300 * MS not in refined
    # the final run on 0..300 (context up to 500) and on 800..900 (context from 600)
    finals = [(_result([0, 100, 200, 300, 400, 500], 9.0, grasp=2), (0, 300 * MS)),
              (_result([600, 700, 800, 900], 8.0), (800 * MS, 900 * MS))]
    merged = merge_refined(refined, finals, grasp_stamp_s=0.45)
    np.testing.assert_allclose(merged.stamps_s, np.arange(10) * 0.1)
    want = [9, 9, 9, 9, 1, 1, 2, 2, 8, 8]  # the windows' own rows where they published; the final run's elsewhere
    np.testing.assert_allclose(merged.hand.hand_pose[:, 0], want)
    np.testing.assert_allclose(merged.hand.transl[:, 2], want)
    np.testing.assert_allclose(merged.hand.joints[:, 5, 1], want)
    np.testing.assert_allclose(merged.T_world_obj[:, 0, 3], want)
    np.testing.assert_allclose(merged.hand.betas, 8.0)  # the last final-run segment's shape
    assert merged.grasp_frame == 4  # the carried grasp (0.45 s): the last frame at or before it
    assert list(merged.stage) == [STAGE_GRASPING] * 5 + [STAGE_INTERACTION] * 5
    assert merged.timings_s["total_s"] == 2.0 and any("4 of 10 frames kept" in w for w in merged.warnings)
    # no carried grasp: the first segment's (its frame 2, 0.2 s)
    assert merge_refined(refined, finals, None).grasp_frame == 2
    # nothing to merge
    with pytest.raises(InputError, match="no frame refined"):
        merge_refined(RefinedFrames(), [], None)
    # only windows (every frame refined): their rows and the last window's shape
    only = merge_refined(refined, [], None)
    np.testing.assert_allclose(only.hand.hand_pose[:, 0], [1, 1, 2, 2])
    np.testing.assert_allclose(only.hand.betas, 2.0)
    assert only.grasp_frame is None and (only.stage == STAGE_GRASPING).all()


def test_a_window_of_the_other_hand_drops_the_earlier_rows():
    refined = RefinedFrames()
    refined.add(_result([100, 200], 1.0), [100 * MS, 200 * MS])
    refined.add(_result([300], 2.0, side="left"), [300 * MS])
    assert len(refined) == 1 and refined.side == "left"
