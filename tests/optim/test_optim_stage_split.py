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


def _mesh(kind):
    import trimesh

    m = trimesh.creation.cylinder(radius=0.05, height=0.12, sections=64) if kind == "cylinder" else \
        trimesh.creation.box(extents=(0.16, 0.08, 0.04))
    return np.asarray(m.vertices, np.float64), np.asarray(m.faces, np.int64)


def test_surface_rotation_ignores_a_symmetry_axis_and_keeps_other_rotations():
    from reisom_core.optim.stage_split import SurfaceRotation

    surf = SurfaceRotation(*_mesh("cylinder"), points=300)
    I = np.eye(3)[None]
    about_axis = so3.axis_angle_to_matrix(np.array([[0.0, 0.0, math.radians(25.0)]]))  # trimesh's axis is z
    tilt = so3.axis_angle_to_matrix(np.array([[math.radians(10.0), 0.0, 0.0]]))
    assert surf(I, about_axis)[0] < math.radians(0.5)
    assert surf(I, tilt)[0] > math.radians(3.0)
    box = SurfaceRotation(*_mesh("box"), points=300)
    yaw = so3.axis_angle_to_matrix(np.array([[0.0, 0.0, math.radians(10.0)]]))
    assert box(I, yaw)[0] > math.radians(3.0)  # no symmetry there: most of it shows


def test_a_symmetric_objects_rotation_jitter_at_rest_is_not_a_grasp():
    """A can at rest whose tracked rotation about its axis jitters by up to 30 deg per frame (real DexYCB), lifted
    from frame 30: measured by its surface, the grasp is the lift; by the angle, the jitter fires the rule early."""
    rng = np.random.default_rng(5)
    n = 45
    tr = np.zeros((n, 3)) + [0.0, 0.0, 0.6]
    tr[31:, 2] += 0.01 * np.arange(1, n - 30)
    rv = np.zeros((n, 3))
    rv[:, 2] = rng.uniform(-0.5, 0.5, n)  # about the can's axis
    rv[:, :2] = rng.normal(0, math.radians(0.2), (n, 2))  # a little tilt jitter
    T = _poses(tr, rv)
    cfg = StageSplitConfig(rotation_change="surface")
    assert split_stages(T, None, cfg, _mesh("cylinder")).grasp_frame == 30
    assert split_stages(T, None, StageSplitConfig(rotation_change="angle"), _mesh("cylinder")).grasp_frame < 20
    assert split_stages(T, None, cfg).grasp_frame < 20  # no mesh: the angle, as the paper


def test_surface_rotation_still_detects_an_in_place_turn_of_an_asymmetric_object():
    n = 20
    rv = np.zeros((n, 3))
    rv[8:, 2] = math.radians(5.0) * np.arange(1, n - 7)
    T = _poses(np.zeros((n, 3)) + [0, 0, 0.6], rv)
    split = split_stages(T, None, StageSplitConfig(rotation_change="surface"), _mesh("box"))
    assert split.t_o is None and split.grasp_frame in (7, 8)
