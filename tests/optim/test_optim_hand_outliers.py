"""Hand estimates whose translation their neighbours contradict (optim.hand_outliers): a monocular estimator's
one- or two-frame depth jumps are rejected, a real reach (accelerating, jittering) never is, and the optimizer
completes the rejected frames like missed ones."""

from dataclasses import replace

import numpy as np

from reisom_core.optim.config import HandOutlierConfig, ReconstructConfig
from reisom_core.optim.hand_outliers import theil_sen_predict, translation_outliers
from reisom_core.optim.reconstruct import hand_in_scene_step


def _reach(n: int = 60, fps: float = 30.0, dist: float = 0.5, dur_s: float = 0.6, seed: int = 0):
    """A minimum-jerk reach of ``dist`` metres in ``dur_s`` (peak speed 1.875 dist / dur_s, peak acceleration
    5.77 dist / dur_s^2: 1.6 m/s and 8 m/s^2 by default), then held, plus a smooth 3 mm jitter."""
    t = np.arange(n) / fps
    s = np.clip(t / dur_s, 0, 1)
    prof = 10 * s**3 - 15 * s**4 + 6 * s**5
    rng = np.random.default_rng(seed)
    jit = rng.normal(0, 0.003, (n, 3))
    jit = (jit + np.roll(jit, 1, 0) + np.roll(jit, -1, 0)) / 3
    return np.stack([dist * prof, 0.1 * prof, 0.6 - 0.2 * prof], 1) + jit


def test_theil_sen_ignores_one_outlier():
    x = np.arange(6.0)
    y = np.stack([0.02 * x, -0.01 * x], 1)
    y[2] += [0.3, 0.0]
    assert np.allclose(theil_sen_predict(x, y, 7.0), [0.14, -0.07], atol=1e-12)


def test_a_real_reach_is_never_rejected():
    for seed in range(5):
        transl = _reach(seed=seed)
        obs = np.ones(len(transl), bool)
        obs[np.random.default_rng(seed).choice(len(transl), 6, replace=False)] = False  # dropouts
        bad, thr, _ = translation_outliers(transl, obs, HandOutlierConfig(), 1 / 30)
        assert not bad.any(), (seed, np.flatnonzero(bad), thr)
        # the first observation included, however fast the hand enters
        first = np.flatnonzero(obs)[0]
        assert not bad[first]


def test_depth_jumps_are_rejected_at_the_first_estimate_and_in_pairs():
    transl = _reach()
    obs = np.arange(len(transl)) >= 5
    ray = transl / np.linalg.norm(transl, axis=1, keepdims=True)
    jumped = transl.copy()
    jumped[5] += 0.2 * ray[5]  # the first estimate 20 cm too deep
    jumped[[20, 21]] += 0.12 * ray[[20, 21]]  # two consecutive frames 12 cm too deep
    bad, thr, res = translation_outliers(jumped, obs, HandOutlierConfig(), 1 / 30)
    assert np.flatnonzero(bad).tolist() == [5, 20, 21], (np.flatnonzero(bad), thr)
    assert (thr[obs] >= HandOutlierConfig().floor_m).all()
    assert not translation_outliers(jumped, obs, HandOutlierConfig(enabled=False), 1 / 30)[0].any()
    # a cap on how many frames may go: the one whose residual exceeds its threshold most
    few = translation_outliers(jumped, obs, HandOutlierConfig(max_fraction=1.5 / obs.sum()), 1 / 30)[0]
    assert np.flatnonzero(few).size == 1
    assert int(np.flatnonzero(few)[0]) == int(np.nanargmax(np.where(bad, res - thr, -np.inf)))


def test_the_optimizer_completes_a_rejected_first_estimate(hand_model, gt_sequence):
    """The first estimate of the test sequence (stamped at 30 fps) jumps 25 cm along the camera ray: the hand stage
    of the optimizer marks it unobserved (and says so) so the completion, not the jump, fills it; without the check
    it is kept. At the sequence's own 15 fps a hand may depart 4x farther from its neighbours' line: kept."""
    s = gt_sequence.sequence
    slow = s
    s = replace(s, stamps_s=np.arange(s.num_frames) / 30.0)
    h = s.hand
    valid = np.asarray(h.valid, bool)
    f = int(np.flatnonzero(valid)[0])
    tc = np.asarray(h.transl_cam, np.float64).copy()
    tc[f] *= 1.0 + 0.25 / np.linalg.norm(tc[f])
    seq = replace(s, hand=replace(h, transl_cam=tc))
    cfg = ReconstructConfig()
    hs = hand_in_scene_step(seq, hand_model, None, cfg)
    assert not hs.observed[f] and hs.observed[valid].sum() == valid.sum() - 1
    assert any("rejected" in w and str(f) in w for w in hs.warnings)
    cfg.hand_outliers.enabled = False
    assert hand_in_scene_step(seq, hand_model, None, cfg).observed[f]
    assert hand_in_scene_step(replace(seq, stamps_s=slow.stamps_s), hand_model, None, ReconstructConfig()).observed[f]
    # the unmodified sequence keeps every estimate
    assert (hand_in_scene_step(s, hand_model, None, ReconstructConfig()).observed == valid).all()


def test_a_fast_entry_is_not_rejected():
    """A fast reach (0.5 m in 0.35 s: 2.7 m/s peak, 24 m/s^2 peak acceleration) seen from any frame of its
    deceleration on (a hand entering the view while it slows down): its first observation is real motion. A bound
    at a typical reach's peak acceleration (15 m/s^2) rejected it."""
    transl = _reach(dist=0.5, dur_s=0.35, seed=3)
    for start in range(5, 11):
        obs = np.arange(len(transl)) >= start
        bad, thr, res = translation_outliers(transl, obs, HandOutlierConfig(), 1 / 30)
        assert not bad.any(), (start, np.flatnonzero(bad), res[bad], thr[bad])
