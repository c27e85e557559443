"""Stage split: grasp frame t* on known trajectories (paper 3.3.1 with the index convention of stage_split)."""

import math

import numpy as np
import pytest

from reisom_core.geometry import so3
from reisom_core.optim.config import StageSplitConfig
from reisom_core.optim.stage_split import split_stages


def _poses(transl, rotvec=None):
    n = len(transl)
    T = np.tile(np.eye(4), (n, 1, 1))
    T[:, :3, 3] = transl
    if rotvec is not None:
        T[:, :3, :3] = so3.axis_angle_to_matrix(np.asarray(rotvec, dtype=np.float64))
    return T


def test_lift_after_rest_gives_last_resting_frame():
    cfg = StageSplitConfig()
    n = 30
    tr = np.zeros((n, 3)) + [0.1, 0.0, 0.6]
    tr[13:, 2] += 0.01 * np.arange(1, n - 12)  # frames 0..12 rest, 13.. move 1 cm/frame
    split = split_stages(_poses(tr), None, cfg)
    assert split.grasp_frame == 12
    assert split.t_o == 12 + cfg.m  # the paper's inf (end of the first run of m moving changes)
    assert list(split.interaction_frames) == list(range(13, n))


def test_rotation_only_motion_is_detected():
    cfg = StageSplitConfig()
    n = 20
    rv = np.zeros((n, 3))
    rv[8:, 2] = math.radians(5.0) * np.arange(1, n - 7)
    split = split_stages(_poses(np.zeros((n, 3)), rv), None, cfg)
    assert split.t_o is None
    assert split.grasp_frame == 7


def test_no_grasp_returns_none_with_warning():
    rng = np.random.default_rng(0)
    tr = 0.5 + rng.normal(scale=0.0005, size=(40, 3))  # 0.5 mm jitter: below eps_o
    split = split_stages(_poses(tr), None, StageSplitConfig())
    assert split.grasp_frame is None
    assert split.interaction_frames.size == 0
    assert any("no grasp" in w for w in split.warnings)


def test_noise_below_threshold_and_short_bumps_ignored():
    rng = np.random.default_rng(1)
    n = 40
    tr = 0.5 + rng.normal(scale=0.0007, size=(n, 3))
    tr[10, 0] += 0.02  # a single outlier: two moving changes in a row, fewer than m=3
    tr[25:, 1] += 0.01 * np.arange(1, n - 24)
    split = split_stages(_poses(tr), None, StageSplitConfig())
    assert split.grasp_frame == 24


def test_grasp_at_frame_zero():
    n = 10
    tr = np.zeros((n, 3))
    tr[:, 0] = 0.02 * np.arange(n)
    split = split_stages(_poses(tr), None, StageSplitConfig())
    assert split.grasp_frame == 0
    assert any("t* = 0" in w for w in split.warnings)


def test_lost_poses_are_interpolated_not_counted_as_motion():
    n = 30
    tr = np.zeros((n, 3)) + 0.4
    tr[20:, 2] += 0.01 * np.arange(1, n - 19)
    valid = np.ones(n, bool)
    valid[5:8] = False
    T = _poses(tr)
    T[5:8, :3, 3] = 9.0  # garbage where lost
    split = split_stages(T, valid, StageSplitConfig())
    assert split.grasp_frame == 19
    assert any("lost" in w for w in split.warnings)


@pytest.mark.parametrize("m", [1, 5])
def test_m_consecutive(m):
    n = 30
    tr = np.zeros((n, 3))
    tr[10:, 0] = 0.01 * np.arange(1, n - 9)
    split = split_stages(_poses(tr), None, StageSplitConfig(m=m))
    assert split.grasp_frame == 9
