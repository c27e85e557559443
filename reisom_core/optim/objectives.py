"""The paper's two objectives as named terms: the interaction stage's (3.3.2) and the grasping stage's (3.3.3).

    interaction:  lambda1 L_con + lambda2 L_sdf + lambda3 L_sm + lambda4 L_reg  (+ lambda_residual L_res, not in
                  the paper: the penalty on the per-frame residual of the temporal parametrisation)
    grasping:     lambda5 L_sdf + lambda6 L_sm + lambda7 L_reg  (L_reg also on the translation, see GraspingConfig)

``interaction_objective`` / ``grasping_objective`` evaluate the hand once and return the enabled terms by name
(``con``, ``sdf``, ``sm``, ``reg``, ``res``: unweighted); ``interaction_weights`` / ``grasping_weights`` give
their lambdas from the config and ``weighted_total`` combines the two. The terms themselves are in ``losses``.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass

import torch
from jaxtyping import Bool, Float
from torch import Tensor

from .config import GraspingConfig, InteractionConfig, LossShapeConfig, LossTermsConfig
from .contacts import ContactPairs
from .fast_hand import FastHand
from .losses import (contact_loss, regularization_loss, residual_loss, sdf_loss, sdf_loss_pose_led, smoothness_loss,
                     to_object_frame)

SdfFn = Callable[[Tensor], Tensor]


@dataclass(frozen=True)
class GraspAnchor:
    """The optimized first interaction frames t*+1..t*+K that the grasping stage's smoothness joins (held fixed)."""

    hand_pose: Float[Tensor, "K 48"]
    joints: Float[Tensor, "K 21 3"]


def interaction_weights(config: InteractionConfig) -> dict[str, float]:
    """lambda1..lambda4 and lambda_residual by term name."""
    return {"con": config.lambda_con, "sdf": config.lambda_sdf, "sm": config.lambda_sm, "reg": config.lambda_reg,
            "res": config.lambda_residual}


def grasping_weights(config: GraspingConfig) -> dict[str, float]:
    """lambda5..lambda7 by term name."""
    return {"sdf": config.lambda_sdf, "sm": config.lambda_sm, "reg": config.lambda_reg}


def weighted_total(terms: Mapping[str, Tensor], weights: Mapping[str, float]) -> Tensor:
    """sum_k weights[k] * terms[k] (in the terms' order); a non-empty ``terms`` is required."""
    return sum(weights[k] * v for k, v in terms.items())  # type: ignore[return-value]


def interaction_objective(
    hand: FastHand,
    hand_pose: Float[Tensor, "B 48"],
    transl: Float[Tensor, "B 3"],
    T_obj_scene: Float[Tensor, "B 4 4"],
    pairs: ContactPairs,
    sdf: SdfFn | None,
    ref_pose: Float[Tensor, "B 48"],
    observed: Bool[Tensor, "B"],
    terms: LossTermsConfig,
    shape: LossShapeConfig,
    residual: Float[Tensor, "B 51"] | None = None,
    config: InteractionConfig | None = None,
    transl_start: Float[Tensor, "B 3"] | None = None,
) -> dict[str, Tensor]:
    """The interaction stage's terms on B frames (scene-frame parameters, the object moving with T_obj_scene).

    ``pairs``: tensor contact pairs with vertices indexed into ``hand``'s subset (ContactPairs.to_torch with
    local_index). L_sm is measured in the scene frame or the object frame (LossShapeConfig.sm_frame).
    ``residual`` (scaled, masked; None = none): adds ``res`` with ``config``'s L_res weights when B >= 3.
    ``transl_start``: the stage's starting translation; with ``config.sdf_moves_translation`` false, L_sdf is
    ``losses.sdf_loss_pose_led`` against it (None: the paper's L_sdf).
    """
    out = hand(hand_pose, transl)
    verts_obj = to_object_frame(out.vertices, T_obj_scene)
    t: dict[str, Tensor] = {}
    if terms.con:
        t["con"] = contact_loss(verts_obj, pairs.frame, pairs.vertex, pairs.point_obj, pairs.front, eps=shape.eps)
    if terms.sdf and sdf is not None:
        if config is not None and not config.sdf_moves_translation and transl_start is not None:
            t["sdf"] = sdf_loss_pose_led(out.vertices, transl, transl_start, T_obj_scene, sdf,
                                         shape.sdf_vertex_normaliser)
        else:
            t["sdf"] = sdf_loss(verts_obj, sdf, shape.sdf_vertex_normaliser)
    if terms.sm:
        t["sm"] = smoothness_loss(hand_pose, out.joints, shape.eps, T_obj_scene if shape.sm_frame == "object" else None,
                                  shape.sm_order)
    if terms.reg:
        tw = config.reg_translation_weight if config is not None and transl_start is not None else 0.0
        t["reg"] = regularization_loss(hand_pose, ref_pose, observed, transl, transl_start, tw, eps=shape.eps)
    if residual is not None and residual.shape[0] >= 3:
        cfg = config or InteractionConfig()
        t["res"] = residual_loss(residual, cfg.residual_curvature_weight, cfg.residual_magnitude_weight)
    return t


def grasping_objective(
    hand: FastHand,
    hand_pose: Float[Tensor, "G 48"],
    transl: Float[Tensor, "G 3"],
    T_obj_scene: Float[Tensor, "4 4"],
    sdf: SdfFn | None,
    ref_pose: Float[Tensor, "G 48"],
    ref_transl: Float[Tensor, "G 3"],
    terms: LossTermsConfig,
    shape: LossShapeConfig,
    reg_translation_weight: float = 0.0,
    anchor: GraspAnchor | None = None,
) -> dict[str, Tensor]:
    """The grasping stage's terms on frames 0..t* (G frames, scene frame, the object at rest at T_obj_scene).

    With ``anchor`` L_sm runs over 0..t*+K with frames t*+1..t*+K held fixed. L_reg is against the aligned/completed
    initialization (``ref_pose``, ``ref_transl``), the translation weighted ``reg_translation_weight`` per metre.
    """
    out = hand(hand_pose, transl)
    t: dict[str, Tensor] = {}
    if terms.sdf and sdf is not None:
        t["sdf"] = sdf_loss(to_object_frame(out.vertices, T_obj_scene), sdf, shape.sdf_vertex_normaliser)
    if terms.sm:
        if anchor is not None:
            t["sm"] = smoothness_loss(torch.cat([hand_pose, anchor.hand_pose], 0),
                                      torch.cat([out.joints, anchor.joints], 0), shape.eps, order=shape.sm_order)
        else:
            t["sm"] = smoothness_loss(hand_pose, out.joints, shape.eps, order=shape.sm_order)
    if terms.reg:
        t["reg"] = regularization_loss(hand_pose, ref_pose, None, transl, ref_transl, reg_translation_weight,
                                       shape.eps)
    return t
