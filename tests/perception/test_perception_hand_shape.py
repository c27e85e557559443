"""The evidence-checked per-sequence hand shape (perception/hand_shape.py): a shape the observations support is kept,
one they contradict (bone lengths from a wrongly scaled detector) falls back to betas 0, and the betas stay bounded."""

import numpy as np
import pytest
import torch

from reisom_core.hand import load_hand_model
from reisom_core.perception.config import MediaPipeHandConfig
from reisom_core.perception.hand_fit import HandEvidence, HandFitter, PointSkeleton, bone_lengths, fit_betas_to_bones
from reisom_core.perception.hand_shape import SequenceShape

K = np.array([[600.0, 0, 320], [0, 600.0, 240], [0, 0, 1]])


def _views(model, betas, n, seed=0):
    """n frames of one hand of shape ``betas``: exact 2D keypoints, relative 3D, camera-facing surface points."""
    torch.manual_seed(seed)
    out = []
    for k in range(n):
        pose = torch.zeros(1, 48)
        pose[0, :3] = torch.tensor([0.3, -1.2, 0.4]) + 0.2 * torch.randn(3)
        pose[0, 3:] = torch.randn(45) * 0.15
        o = model(pose, torch.as_tensor(betas, dtype=torch.float32), torch.tensor([[0.03 * k - 0.05, -0.02, 0.6]]))
        gt, V = o.joints[0].double().numpy(), o.vertices[0].double().numpy()
        nrm = model.vertex_normals(o.vertices)[0].numpy()
        px = gt[:, :2] / gt[:, 2:] * 600 + [320, 240]
        out.append((gt, HandEvidence(px, gt - gt.mean(0), K, V[(nrm * V).sum(-1) < 0][::3], gt + [0, 0, 0.02])))
    return out


def _run(fitter, shape, frames, bones_of):
    def evidence_of_frame(ev):
        def evidence_of(betas):
            keep = fitter.betas.copy()
            fitter.set_betas(betas)
            try:
                return fitter.fit(ev, warm=False).evidence_cost
            finally:
                fitter.set_betas(keep)
        return evidence_of

    for gt, ev in frames:
        new = shape.observe(bones_of(gt), evidence_of_frame(ev))
        if new is not None:
            fitter.set_betas(new)
    return shape


@pytest.mark.slow
def test_a_shape_the_evidence_supports_is_kept_and_a_contradicted_one_falls_back_to_zero():
    model = load_hand_model("right", kind="open")
    cfg = MediaPipeHandConfig(betas_frames=3, betas_check_frames=3, betas_attempts=2)
    true = np.zeros(10)
    true[[0, 2, 6]] = [2.0, -1.5, 1.5]  # a larger hand, shorter palm, longer middle finger
    # the bone lengths are the true hand's: the candidate (shrunk toward the template by the prior) is accepted
    fitter = HandFitter(model, cfg)
    shape = _run(fitter, SequenceShape(fitter.skeleton, cfg), _views(model, true, 6), bone_lengths)
    assert shape.done and shape.attempts[0].chosen_scale == 1.0, shape.summary()
    assert (np.sign(shape.betas[[0, 2, 6]]) == np.sign(true[[0, 2, 6]])).all(), shape.summary()
    assert shape.betas[0] > 0.5 and np.abs(shape.betas).max() <= cfg.betas_max, shape.summary()
    assert fitter.betas.tolist() == shape.betas.tolist()
    # a template hand, but the detector's bone lengths read 25 % short (a far, small hand): every candidate is
    # contradicted by the 2D keypoints + depth points of frames it was not fitted to, and the shape stays 0
    fitter = HandFitter(model, cfg)
    shape = _run(fitter, SequenceShape(fitter.skeleton, cfg), _views(model, np.zeros(10), 9, seed=1),
                 lambda gt: 0.75 * bone_lengths(gt))
    assert shape.done and len(shape.attempts) == 2, shape.summary()
    assert all(a.chosen_scale == 0.0 and a.candidate[0] < -2.0 for a in shape.attempts), shape.summary()
    assert not shape.betas.any() and not fitter.betas.any()


def test_shape_candidates_are_bounded_and_the_skeleton_is_left_as_it_was():
    model = load_hand_model("right", kind="open")
    sk = PointSkeleton(model, np.arange(5))
    start = np.full(10, 0.3)
    sk.set_betas(start)
    target = 0.5 * bone_lengths(sk(np.zeros((1, 51)))[0, :21])  # a hand half the size: far beyond 3 sd
    b = fit_betas_to_bones(sk, target, bound=3.0)
    assert np.abs(b).max() <= 3.0 + 1e-12 and b[0] == pytest.approx(-3.0)
    np.testing.assert_array_equal(sk.betas, start)


def test_no_shape_is_fitted_when_disabled_and_unchecked_candidates_are_taken_as_they_are():
    model = load_hand_model("right", kind="open")
    sk = PointSkeleton(model, np.arange(5))
    bones = bone_lengths(sk(np.zeros((1, 51)))[0, :21]) * 1.1
    never = lambda b: pytest.fail("no check asked for")  # noqa: E731
    off = SequenceShape(sk, MediaPipeHandConfig(betas_frames=0))
    assert off.done and off.observe(bones, never) is None
    unchecked = SequenceShape(sk, MediaPipeHandConfig(betas_frames=2, betas_check_frames=0))
    assert unchecked.observe(bones, never) is None
    b = unchecked.observe(bones, never)
    assert b is not None and b[0] > 0.5 and unchecked.done
