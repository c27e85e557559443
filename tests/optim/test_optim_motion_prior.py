"""Kinematic motion completion: observed frames unchanged, gaps smooth, leading frames from the initial pose."""

import numpy as np
import pytest

from reisom_core.errors import InputError, ModelUnavailableError
from reisom_core.geometry import so3
from reisom_core.optim.config import MotionPriorConfig
from reisom_core.optim.motion_prior import KinematicCompletion, MotionPrior, build_motion_prior


def test_interior_gap_slerp_and_min_jerk():
    n = 11
    pose = np.zeros((n, 48))
    pose[10, 3:6] = [0.0, 0.0, 1.0]
    transl = np.zeros((n, 3))
    transl[10] = [0.1, 0.0, 0.0]
    obs = np.zeros(n, bool)
    obs[[0, 10]] = True
    prior = KinematicCompletion(MotionPriorConfig())
    assert isinstance(prior, MotionPrior)
    p, t = prior.complete(obs, pose, transl)
    assert np.allclose(p[5, 3:6], [0, 0, 0.5], atol=1e-9)  # slerp halfway about a fixed axis
    assert np.allclose(t[5], [0.05, 0, 0], atol=1e-12)  # min-jerk is symmetric
    assert np.all(np.diff(t[:, 0]) >= -1e-12)  # monotone
    assert t[1, 0] < 0.01 * 0.2  # starts slowly (zero velocity, zero acceleration)
    assert np.allclose(p[obs], pose[obs]) and np.allclose(t[obs], transl[obs])


def test_leading_frames_start_back_along_the_approach():
    n = 10
    pose = np.zeros((n, 48))
    pose[:, 3:] = 0.4
    transl = np.zeros((n, 3))
    transl[:, 2] = 0.5 - 0.01 * np.arange(n)  # approaching along -z when observed
    obs = np.arange(n) >= 4
    cfg = MotionPriorConfig(approach_distance_m=0.1, relax_fingers=0.5)
    p, t = KinematicCompletion(cfg).complete(obs, pose, transl)
    assert np.allclose(t[0], transl[4] + [0, 0, 0.1], atol=1e-9)
    assert np.allclose(p[0, 3:], 0.2)
    assert np.allclose(p[4:], pose[4:])
    assert np.all(np.diff(t[:5, 2]) <= 1e-12)


def test_trailing_hold_and_errors():
    obs = np.array([True, True, False])
    p, t = KinematicCompletion().complete(obs, np.ones((3, 48)) * 0.1, np.arange(9.0).reshape(3, 3))
    assert np.allclose(t[2], t[1])
    with pytest.raises(InputError):
        KinematicCompletion().complete(np.zeros(3, bool), np.zeros((3, 48)), np.zeros((3, 3)))


def test_build_prior():
    assert build_motion_prior(MotionPriorConfig()).name == "kinematic"
    try:
        import reisom_core.perception.adapters.egoallo  # noqa: F401
    except ImportError:
        with pytest.raises(ModelUnavailableError):
            build_motion_prior(MotionPriorConfig(kind="egoallo"))
