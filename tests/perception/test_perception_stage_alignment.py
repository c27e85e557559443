"""Stage outputs on one timeline: interpolation between processed frames (exact where processed, geodesic in
between, held briefly at the ends, refused across long gaps) and coverage of a sequence."""

from __future__ import annotations

import numpy as np
import pytest

from reisom_core.errors import InputError
from reisom_core.geometry import so3
from reisom_core.perception.stage_alignment import AlignmentConfig, coverage, interpolate_poses

MS = 1_000_000


def _T(angle: float, x: float) -> np.ndarray:
    T = np.eye(4)
    T[:3, :3] = so3.axis_angle_to_matrix(np.array([0.0, 0.0, angle]))
    T[:3, 3] = [x, 0.0, 0.0]
    return T


def test_interpolation_between_processed_frames():
    stamps = np.array([0, 100 * MS, 200 * MS])
    Ts = np.stack([_T(0.0, 0.0), _T(0.2, 0.1), _T(0.4, 0.2)])
    query = np.array([0, 50 * MS, 150 * MS, 200 * MS])
    out, valid, exact = interpolate_poses(stamps, Ts, query)
    assert valid.all() and exact.tolist() == [True, False, False, True]
    np.testing.assert_allclose(out[1], _T(0.1, 0.05), atol=1e-9)
    np.testing.assert_allclose(out[2], _T(0.3, 0.15), atol=1e-9)


def test_long_gaps_and_far_ends_are_not_filled():
    stamps = np.array([0, 1000 * MS])
    Ts = np.stack([_T(0.0, 0.0), _T(1.0, 1.0)])
    cfg = AlignmentConfig(max_gap_s=0.5, hold_s=0.2)
    out, valid, _ = interpolate_poses(stamps, Ts, np.array([500 * MS, -100 * MS, 1150 * MS, 1300 * MS]), cfg)
    assert valid.tolist() == [False, True, True, False]
    np.testing.assert_allclose(out[2], Ts[1])
    out, valid, _ = interpolate_poses(np.zeros(0, np.int64), np.zeros((0, 4, 4)), np.array([0]))
    assert not valid.any()
    with pytest.raises(InputError, match="increase"):
        interpolate_poses(np.array([5, 5]), Ts, np.array([0]))


def test_coverage_of_a_sequence():
    frames = np.arange(30) * 33 * MS
    full = coverage(frames, frames)
    assert full["frame_fraction"] == 1.0 and full["duration_fraction"] == pytest.approx(1.0)
    every_third = coverage(frames, frames[::3])
    assert every_third["frame_fraction"] == pytest.approx(10 / 30)
    assert every_third["duration_fraction"] > 0.9  # 100 ms apart: the whole span is covered
    first_half = coverage(frames, frames[:15])
    assert first_half["duration_fraction"] == pytest.approx(0.5, abs=0.01)
    assert coverage(frames, [])["duration_fraction"] == 0.0
    sparse = coverage(frames, frames[::29], max_gap_s=0.5)  # two frames ~0.96 s apart: only their own periods
    assert sparse["duration_fraction"] == pytest.approx(2 / 30, abs=0.01)
