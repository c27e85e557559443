"""The stages' junction closed (optim.continuity.close_junction, ReconstructConfig.junction_bridge_frames) and the
release blend's min-jerk weight (optim.release.blend_released): neither adds the jerk spike of a velocity step."""

import numpy as np
import pytest

from reisom_core.optim.continuity import close_junction
from reisom_core.optim.release import blend_released


def _jerk(x):
    x = np.asarray(x, np.float64)
    return np.linalg.norm(x[3:] - 3 * x[2:-1] + 3 * x[1:-2] - x[:-3], axis=-1)


def test_a_smooth_trajectory_passes_the_junction_unchanged():
    t = np.arange(40.0)[:, None]
    x = np.hstack([0.3 * t + 0.01 * t**2, -0.2 * t, 0.05 * t**2])  # quadratic: both continuations are exact
    np.testing.assert_allclose(close_junction(x, 20, 4), x, atol=1e-12)


@pytest.mark.parametrize("first", [4, 20, 36])
def test_a_step_between_two_stages_is_spread_without_a_jerk_spike(first):
    # two pieces moving at different velocities that meet with a 5 cm step at ``first`` (a late grasp: the
    # approach at the estimator's speed, the interaction frames carried by the object from rest)
    t = np.arange(40.0)[:, None]
    x = np.where(t < first, 0.01 * t, 0.002 * (t - first) + 0.01 * first + 0.05) * np.array([[1.0, 0.5, 0.0]])
    y = close_junction(x, first, 4)
    np.testing.assert_array_equal(y[: max(first - 4, 0)], x[: max(first - 4, 0)])  # outside, nothing moves
    np.testing.assert_array_equal(y[first:], x[first:])  # the later (contact-placed) piece is kept
    assert _jerk(y).max() < 0.3 * _jerk(x).max()
    # no frame moves by more than the pieces' disagreement (the 5 cm step and the velocity change)
    assert np.linalg.norm(y - x, axis=1).max() < (0.05 + 0.01) * np.linalg.norm([1.0, 0.5])


def test_the_min_jerk_release_blend_has_less_jerk_than_the_ramp():
    n, first, blend = 30, 20, 5
    t = np.arange(n, dtype=np.float64)
    # the stage's last held frames drawn 5 mm per frame off the estimator's path (toward the object); the
    # released frames are the estimator's hand moved by the held frames' median correction, i.e. back on the path
    drift = np.clip(t - 13, 0, None) * 0.005
    t_stage = np.stack([0.004 * t, drift, np.zeros(n)], 1)
    t_in = t_stage - drift[:, None] * np.array([[0.0, 1.0, 0.0]]) + np.array([0.0, 0.03, 0.0])
    pose = np.zeros((n, 48))
    obs = np.ones(n, bool)
    _, lin = blend_released(pose, t_stage, pose, t_in, obs, first, blend, "linear")
    _, mj = blend_released(pose, t_stage, pose, t_in, obs, first, blend, "min_jerk")
    np.testing.assert_allclose(mj[first:], lin[first:])  # the released frames are the same
    np.testing.assert_allclose(mj[: first - blend - 1], t_stage[: first - blend - 1])
    assert _jerk(mj).max() < 0.9 * _jerk(lin).max()
    with pytest.raises(ValueError):
        blend_released(pose, t_stage, pose, t_in, obs, first, blend, "cubic")
