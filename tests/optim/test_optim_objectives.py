"""The named objectives: the terms each stage's objective returns, their weights, L_res, tensor contact pairs."""

import numpy as np
import pytest
import torch

from reisom_core.optim.config import GraspingConfig, InteractionConfig, LossShapeConfig, LossTermsConfig
from reisom_core.optim.contacts import ContactPairs
from reisom_core.optim.fast_hand import FastHand
from reisom_core.optim.losses import residual_loss
from reisom_core.optim.objectives import (GraspAnchor, grasping_objective, grasping_weights, interaction_objective,
                                          interaction_weights, weighted_total)

D = torch.float64


def test_residual_loss_is_curvature_plus_magnitude():
    r = torch.zeros(4, 2, dtype=D)
    r[1, 0] = 0.1  # second differences at t=1: -0.2, t=2: 0.1 -> mean 0.025; |r|^2 mean 0.0025
    assert abs(residual_loss(r, 1e4, 1e2).item() - (0.025 * 1e4 + 0.0025 * 1e2)) < 1e-9
    assert residual_loss(r, 0.0, 1.0).item() == pytest.approx(0.0025)


def test_contact_pairs_to_torch_reindexes_into_the_subset():
    pairs = ContactPairs(np.array([0, 1]), np.array([5, 7]), np.zeros((2, 3)), np.array([True, False]))
    local = torch.full((10,), -1, dtype=torch.long)
    local[[5, 7]] = torch.tensor([0, 1])
    t = pairs.to_torch(D, "cpu", local)
    assert t.vertex.tolist() == [0, 1] and t.point_obj.dtype == D and t.front.dtype == torch.bool
    assert t.num_pairs == 2 and t.per_frame_counts(3).tolist() == [1, 1, 0]
    local[7] = -1
    with pytest.raises(ValueError, match="not among the vertices"):
        pairs.to_torch(D, "cpu", local)


def test_objectives_return_the_enabled_terms_by_name(hand_model):
    B = 4
    fast = FastHand(hand_model, torch.zeros(10, dtype=hand_model.v_template.dtype))
    dt = hand_model.v_template.dtype
    pose = torch.zeros(B, 48, dtype=dt)
    transl = torch.zeros(B, 3, dtype=dt) + torch.tensor([0.0, 0.0, 0.5], dtype=dt)
    T_os = torch.eye(4, dtype=dt).repeat(B, 1, 1)
    v = int(hand_model.contact_vertex_ids[0])
    pairs = ContactPairs(np.array([0, 2]), np.array([v, v]), np.zeros((2, 3)), np.array([True, True]))
    sdf = lambda p: p.norm(dim=-1) - 0.05  # noqa: E731  a 5 cm ball at the object origin
    shape = LossShapeConfig()
    ic = InteractionConfig()
    terms = interaction_objective(fast, pose, transl, T_os, pairs.to_torch(dt, "cpu", fast.local_index), sdf,
                                  pose.clone(), torch.ones(B, dtype=torch.bool), LossTermsConfig(), shape,
                                  torch.zeros(B, 51, dtype=dt), ic)
    assert list(terms) == ["con", "sdf", "sm", "reg", "res"]
    assert terms["con"].item() > 0.3  # the hand is 0.5 m from its contact point
    assert terms["reg"].item() < 1e-3 and terms["res"].item() == 0.0
    total = weighted_total(terms, interaction_weights(ic))
    assert total.item() == pytest.approx(sum(interaction_weights(ic)[k] * v.item() for k, v in terms.items()))
    off = interaction_objective(fast, pose, transl, T_os, pairs.to_torch(dt, "cpu", fast.local_index), None,
                                pose.clone(), torch.ones(B, dtype=torch.bool),
                                LossTermsConfig(con=False, sdf=True, sm=False, reg=True), shape)
    assert list(off) == ["reg"]  # no SDF given, no residual
    gc = GraspingConfig()
    with torch.no_grad():
        anchor = GraspAnchor(pose[:1], fast(pose[:1], transl[:1]).joints)
    g = grasping_objective(fast, pose, transl, T_os[0], sdf, pose.clone(), transl + 0.01, gc.losses, shape,
                           gc.reg_translation_weight, anchor)
    assert list(g) == ["sdf", "sm", "reg"] and set(grasping_weights(gc)) == set(g)
    assert g["reg"].item() == pytest.approx(gc.reg_translation_weight * 0.01 * 3 ** 0.5, rel=1e-3)
