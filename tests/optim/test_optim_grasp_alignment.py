"""The grasp-frame alignment's reference (grasping.alignment_reference): what the approach is shifted by."""

import numpy as np

from reisom_core.optim import ReconstructConfig
from reisom_core.optim.grasping import alignment_reference


def _stage(first_change):
    """Eight interaction frames whose optimized translation is the estimate moved by (-3, 0, 0) mm, except the
    first (t*+1), moved by ``first_change``; frame 5 unobserved (its optimized value is an interpolation)."""
    rng = np.random.default_rng(0)
    est = np.cumsum(rng.normal(0, 0.004, (8, 3)), 0) + np.array([0.1, 0.0, 0.6])
    opt = est + np.array([-0.003, 0.0, 0.0])
    opt[0] = est[0] + np.asarray(first_change)
    opt[5] += 0.05
    observed = np.ones(8, bool)
    observed[5] = False
    return opt, est, observed


def test_median_alignment_carries_the_stage_correction_not_its_first_frame():
    """The stage's change at t*+1 alone is 25 mm along z (the end of its smoothing window), the rest -3 mm in x:
    the approach (shifted by opt[0] - reference) gets the -3 mm of the stage with "median", the 25 mm of one frame
    with "correction" (the default)."""
    opt, est, observed = _stage([0.0, 0.0, 0.025])
    assert ReconstructConfig().grasping.alignment == "correction"
    shift_median = opt[0] - alignment_reference(opt, est, observed, "median")
    np.testing.assert_allclose(shift_median, [-0.003, 0.0, 0.0], atol=1e-12)
    shift_first = opt[0] - alignment_reference(opt, est, observed, "correction")
    np.testing.assert_allclose(shift_first, [0.0, 0.0, 0.025], atol=1e-12)
    assert alignment_reference(opt, est, observed, "paper") is None


def test_alignment_reference_without_observations_falls_back_to_the_paper():
    opt, est, observed = _stage([0.0, 0.0, 0.0])
    none = np.zeros(8, bool)
    assert alignment_reference(opt, est, none, "median") is None
    first_missing = observed.copy()
    first_missing[0] = False
    assert alignment_reference(opt, est, first_missing, "correction") is None
    # the median ignores the unobserved frames' values (frame 5 is 5 cm off)
    np.testing.assert_allclose(opt[0] - alignment_reference(opt, est, observed, "median"), [-0.003, 0.0, 0.0],
                               atol=1e-12)
