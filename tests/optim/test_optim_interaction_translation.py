"""The interaction stage's translation options (measured, not the defaults): L_reg pricing the translation
(InteractionConfig.reg_translation_weight > 0), so penetration the pose can remove does not move the whole hand; and
L_sdf's pose-led variant (sdf_moves_translation false)."""

import numpy as np
import torch

from reisom_core.optim.config import InteractionConfig
from reisom_core.optim.contacts import ContactPairs
from reisom_core.optim.fast_hand import FastHand
from reisom_core.optim.interaction import optimize_interaction
from reisom_core.optim.losses import sdf_loss, sdf_loss_pose_led

D = torch.float64


def _ball(centre, radius):
    c = torch.as_tensor(np.asarray(centre, np.float64))
    return lambda p: (p - c.to(p.dtype)).norm(dim=-1) - radius  # noqa: E731


def test_penetration_of_one_finger_does_not_translate_the_hand(hand_model):
    """A flat hand whose index finger dips into a 2 cm ball (tens of vertices, about 1 cm deep), no contacts, the
    wrist where the estimate put it: the paper's objective (no price on the translation, the default) moves the
    whole hand out of the ball, centimetres; with the translation held by L_reg (weight 10) it stays within a few
    millimetres (Adam's steps about the kink of the unsquared norm) and the finger's pose changes instead."""
    dt = hand_model.v_template.dtype
    fast = FastHand(hand_model, torch.zeros(10, dtype=dt))
    B = 3
    pose, transl = np.zeros((B, 48)), np.zeros((B, 3))
    with torch.no_grad():
        tip = fast(torch.zeros(1, 48, dtype=dt), torch.zeros(1, 3, dtype=dt)).joints[0, 17].double().numpy()
    sdf = _ball(tip + np.array([0.0, 0.0, -0.016]), 0.02)
    T = np.repeat(np.eye(4)[None], B, 0)
    moved = {}
    assert InteractionConfig().reg_translation_weight == 0.0  # the paper's L_reg by default
    for w in (0.0, 10.0):
        cfg = InteractionConfig(steps=80, reg_translation_weight=w)
        res = optimize_interaction(fast, pose, transl, pose, np.ones(B, bool), T, sdf, ContactPairs.empty(), cfg,
                                   dtype=dt)
        moved[w] = float(np.linalg.norm(res.transl - transl, axis=1).max())
        if w > 0:
            assert float(np.linalg.norm(res.hand_pose - pose, axis=1).min()) > 0.01  # the finger moved instead
    assert moved[0.0] > 0.02, moved  # the paper's L_reg: the whole hand leaves the ball
    assert moved[10.0] < 0.003, moved


def test_pose_led_sdf_loss_moves_the_translation_only_against_added_penetration():
    sdf = _ball([0.0, 0.0, 0.0], 1.0)
    posed0 = torch.tensor([[[0.5, 0, 0], [2.0, 0, 0], [0, 0.9, 0]]], dtype=D)  # v(theta): two inside, one outside
    start = torch.zeros(1, 3, dtype=D)
    T = torch.eye(4, dtype=D)[None]
    posed = posed0.clone().requires_grad_(True)
    tr = start.clone().requires_grad_(True)
    loss = sdf_loss_pose_led(posed + tr[:, None], tr, start, T, sdf, vertex_normaliser=3.0)
    assert abs(loss.item() - sdf_loss(posed0, sdf, 3.0).item()) < 1e-12  # the paper's value at the start
    loss.backward()
    assert tr.grad.abs().max() == 0  # the start's penetration does not pull the translation
    assert posed.grad[0, 0, 0] < 0 and posed.grad[0, 2, 1] < 0  # the pose is pushed out of the ball
    # a translation that adds penetration is pushed back; one that removes it is free (no pull further out)
    for shift, pushed_back in (([-0.2, 0.0, 0.0], True), ([0.0, 0.05, 0.0], False)):
        tr = (start + torch.tensor([shift], dtype=D)).requires_grad_(True)
        sdf_loss_pose_led(posed0 + tr[:, None], tr, start, T, sdf, 3.0).backward()
        if pushed_back:
            assert float(tr.grad[0] @ torch.tensor(shift, dtype=D)) > 0  # descent undoes the shift
        else:
            assert tr.grad.abs().max() == 0
