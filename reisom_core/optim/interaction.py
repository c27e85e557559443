"""Interaction-stage optimization (paper 3.3.2): frames after t*, hand against the moving object, all in one batch.

The hand is optimized in the ``scene`` frame (camera motion removed, so smoothness is physical); for the contact
and SDF terms its vertices are mapped into the object frame of each frame with ``T_obj_scene = inv(T_scene_obj)``
(the smoothed object trajectory). Minimises lambda1 L_con + lambda2 L_sdf + lambda3 L_sm + lambda4 L_reg over
``hand_pose`` (B, 48) and ``transl`` (B, 3) with Adam (lr 5e-3, up to 8000 steps) and early stopping; by default
(not in the paper) the unknowns are a smooth temporal correction of the initialisation: a few DCT coefficients
plus a per-frame residual held by a second-difference penalty (``InteractionConfig.temporal_basis``).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
import torch
from jaxtyping import Bool, Float

from .config import InteractionConfig, LossShapeConfig
from .contacts import ContactPairs
from .fast_hand import FastHand
from .losses import to_object_frame
from .objectives import SdfFn, interaction_objective, interaction_weights, weighted_total
from .solver import ProgressFn, SolveReport, run_adam


@dataclass
class StageResult:
    """Optimized parameters of one stage (scene frame) and how the run went."""

    hand_pose: Float[np.ndarray, "B 48"]
    transl: Float[np.ndarray, "B 3"]
    losses: dict[str, float]  # final unweighted terms and the weighted "total"
    report: SolveReport
    pairs: ContactPairs | None = None
    initial_losses: dict[str, float] = field(default_factory=dict)


def geometric_median(x: Float[np.ndarray, "N 3"], iters: int = 50, tol: float = 1e-7) -> Float[np.ndarray, "3"]:
    """argmin_c sum_i |x_i - c| (Weiszfeld's iteration from the coordinate-wise median)."""
    c = np.median(x, axis=0)
    for _ in range(iters):
        d = np.linalg.norm(x - c, axis=1)
        w = 1.0 / np.maximum(d, 1e-9)
        c_new = (w[:, None] * x).sum(0) / w.sum()
        if np.linalg.norm(c_new - c) < tol:
            return c_new
        c = c_new
    return c


def contact_translation_init(
    verts_obj: Float[np.ndarray, "B V 3"],
    pairs: ContactPairs,
    R_scene_obj: Float[np.ndarray, "B 3 3"],
    smoothing_frames: float = 0.0,
) -> tuple[Float[np.ndarray, "B 3"], Bool[np.ndarray, "B"]]:
    """Per-frame translation (scene frame) that best closes the frame's contact pairs: the translation-only
    minimiser of sum |v + d - o| over its pairs (geometric median of o - v). Frames without pairs get the
    linear interpolation of their neighbours' (held at the ends); all zero when no frame has pairs. With
    ``smoothing_frames`` > 0 the offsets are then averaged over time with a Gaussian of that sigma (frames),
    weighted by each frame's pair count: an estimator's depth error drifts slowly, the per-frame matches are
    noisy. Returns (offsets, frames_with_pairs)."""
    B = verts_obj.shape[0]
    off = np.zeros((B, 3))
    has = np.zeros(B, bool)
    for b in np.unique(pairs.frame):
        sel = pairs.frame == b
        d_obj = geometric_median(pairs.point_obj[sel] - verts_obj[b, pairs.vertex[sel]])
        off[b] = R_scene_obj[b] @ d_obj
        has[b] = True
    if has.any() and smoothing_frames > 0:
        t = np.arange(B)
        w = np.exp(-0.5 * ((t[:, None] - t[None]) / smoothing_frames) ** 2) * np.bincount(pairs.frame, minlength=B)[None]
        off = (w @ off) / np.maximum(w.sum(1, keepdims=True), 1e-12)
        has_w = w.sum(1) > 1e-6
        if not has_w.all():
            idx = np.flatnonzero(has_w)
            for k in range(3):
                off[:, k] = np.interp(t, idx, off[idx, k])
    elif has.any() and not has.all():
        idx = np.flatnonzero(has)
        for k in range(3):
            off[:, k] = np.interp(np.arange(B), idx, off[idx, k])
    return off, has


def dct_basis(B: int, K: int) -> Float[torch.Tensor, "B K"]:
    """The first K DCT-II cosines over B frames, cos(pi k (t + 1/2) / B), k = 0..K-1, scaled to orthonormal
    columns: a smooth temporal basis for the per-frame corrections (K = B spans every sequence). Orthonormal,
    so an Adam step of lr on every coefficient moves a frame by about K sqrt(2/B) lr, not K lr."""
    t = torch.arange(B, dtype=torch.float64)[:, None] + 0.5
    k = torch.arange(K, dtype=torch.float64)[None]
    phi = torch.cos(np.pi * k * t / B)
    return phi / phi.norm(dim=0, keepdim=True)


def contact_offsets_scene(
    hand: FastHand,
    pose: Float[torch.Tensor, "B 48"],
    transl: Float[torch.Tensor, "B 3"],
    T_obj_scene: Float[np.ndarray, "B 4 4"],
    pairs: ContactPairs,
) -> Float[np.ndarray, "P 3"]:
    """Per pair, the scene-frame translation that closes it: (o - v) rotated from the object into the scene."""
    if pairs.num_pairs == 0:
        return np.zeros((0, 3))
    T_os = torch.as_tensor(T_obj_scene, dtype=pose.dtype, device=pose.device)
    v_obj = to_object_frame(hand(pose, transl).vertices, T_os).double().cpu().numpy()
    local = hand.local_index[torch.as_tensor(pairs.vertex)].cpu().numpy()
    R_so = np.swapaxes(np.asarray(T_obj_scene)[:, :3, :3], 1, 2)
    d_obj = pairs.point_obj - v_obj[pairs.frame, local]
    return np.einsum("nij,nj->ni", R_so[pairs.frame], d_obj)


def global_contact_offset(
    hand: FastHand,
    pose: Float[torch.Tensor, "B 48"],
    transl: Float[torch.Tensor, "B 3"],
    T_obj_scene: Float[np.ndarray, "B 4 4"],
    pairs: ContactPairs,
) -> Float[np.ndarray, "3"]:
    """The one scene-frame translation that best closes all frames' contact pairs together: the geometric
    median over every pair of (o - v) in the scene frame (robust to the few gross mismatches; an estimator's
    depth error moves all frames alike, while per-frame medians of 2-5 pairs jump from frame to frame)."""
    if pairs.num_pairs == 0:
        return np.zeros(3)
    return geometric_median(contact_offsets_scene(hand, pose, transl, T_obj_scene, pairs))


def optimize_interaction(
    hand: FastHand,
    hand_pose0: Float[np.ndarray, "B 48"],
    transl0: Float[np.ndarray, "B 3"],
    ref_pose: Float[np.ndarray, "B 48"],
    observed: Bool[np.ndarray, "B"],
    T_obj_scene: Float[np.ndarray, "B 4 4"],
    sdf: SdfFn | None,
    pairs: ContactPairs,
    config: InteractionConfig,
    shape: LossShapeConfig | None = None,
    rematch: Callable[[np.ndarray, np.ndarray], ContactPairs] | None = None,
    rematch_every: int = 0,
    progress: ProgressFn | None = None,
    dtype: torch.dtype = torch.float32,
    device: str = "cpu",
    contact_offset_weight: float = 1.0,
) -> StageResult:
    """Run the interaction stage on B frames (scene frame in and out). See the module docstring.

    ``hand`` evaluates the hand (fixed betas) on the vertices L_sdf uses and the contact candidates.
    ``rematch(hand_pose, transl) -> ContactPairs`` (scene-frame parameters) re-matches the contacts every
    ``rematch_every`` steps when given. ``sdf`` samples the object's SDF at object-frame points (None: no L_sdf).
    ``contact_offset_weight``: the fraction of the contact-closing initial offset applied (the evidence gate's w).
    """
    shape = shape or LossShapeConfig()
    terms = config.losses
    B = hand_pose0.shape[0]
    pose = torch.tensor(np.asarray(hand_pose0), dtype=dtype, device=device)
    transl = torch.tensor(np.asarray(transl0), dtype=dtype, device=device)
    ref = torch.as_tensor(np.asarray(ref_pose), dtype=dtype, device=device)
    obs = torch.as_tensor(np.asarray(observed, dtype=bool), device=device)
    T_os = torch.as_tensor(np.asarray(T_obj_scene), dtype=dtype, device=device)

    def pairs_t(pr: ContactPairs) -> ContactPairs:
        return pr.to_torch(dtype, device, hand.local_index)

    state = {"pairs": pairs, "pt": pairs_t(pairs)}
    if config.contact_init and pairs.num_pairs and config.contact_init_mode == "global":
        # one sequence-level offset (scene frame): the geometric median over all pairs of o - v
        with torch.no_grad():
            off = global_contact_offset(hand, pose, transl, np.asarray(T_obj_scene), pairs)
            transl += torch.as_tensor(contact_offset_weight * off, dtype=dtype, device=device)
    elif config.contact_init and pairs.num_pairs:
        # start from the translations that close the contacts (see contact_translation_init)
        with torch.no_grad():
            v0 = to_object_frame(hand(pose, transl).vertices, T_os).double().cpu().numpy()
        local = ContactPairs(pairs.frame, hand.local_index[torch.as_tensor(pairs.vertex)].cpu().numpy(),
                             pairs.point_obj, pairs.front)
        R_so = np.swapaxes(np.asarray(T_obj_scene)[:, :3, :3], 1, 2)
        off, _ = contact_translation_init(v0, local, R_so, config.contact_init_smoothing_frames)
        with torch.no_grad():
            transl += torch.as_tensor(contact_offset_weight * off, dtype=dtype, device=device)
    K = min(int(config.temporal_basis), B)
    base = torch.cat([pose, transl], 1)  # (B, 51): the initialisation the corrections are added to
    transl_start = transl.detach().clone()  # L_sdf's reference (InteractionConfig.sdf_moves_translation)
    free = slice(48, 51) if config.translation_only else slice(0, 51)
    if K > 0:
        phi = dct_basis(B, K).to(dtype=dtype, device=device)
        coef = torch.zeros(K, 51, dtype=dtype, device=device, requires_grad=True)
        resid = torch.zeros(B, 51, dtype=dtype, device=device, requires_grad=config.lambda_residual > 0)
        params = [coef, resid] if config.lambda_residual > 0 else [coef]
        mask = torch.zeros(51, dtype=dtype, device=device)
        mask[free] = 1.0

        def params_now() -> tuple[torch.Tensor, torch.Tensor]:
            x = base + (phi @ coef + config.residual_step_scale * resid) * mask
            return x[:, :48], x[:, 48:]
    else:
        params = [transl] if config.translation_only else [pose, transl]
        for p in params:
            p.requires_grad_(True)

        def params_now() -> tuple[torch.Tensor, torch.Tensor]:
            return pose, transl

    weights = interaction_weights(config)
    with_residual = K > 0 and config.lambda_residual > 0

    def terms_of() -> dict[str, torch.Tensor]:
        pose, transl = params_now()
        r = config.residual_step_scale * resid * mask if with_residual else None
        return interaction_objective(hand, pose, transl, T_os, state["pt"], sdf, ref, obs, terms, shape, r, config,
                                     transl_start)

    def total() -> torch.Tensor:
        t = terms_of()
        if not t:
            return pose.sum() * 0.0 + transl.sum() * 0.0
        return weighted_total(t, weights)

    def summary() -> dict[str, float]:
        with torch.no_grad():
            t = terms_of()
            vals = {k: float(v) for k, v in t.items()}
            vals["total"] = float(weighted_total(vals, weights))
            vals["pairs"] = float(state["pairs"].num_pairs)
            vals["frames_with_contacts"] = float((state["pairs"].per_frame_counts(B) > 0).sum())
        return vals

    def on_step(step: int) -> None:
        if rematch is not None and rematch_every > 0 and step > 1 and step % rematch_every == 0:
            with torch.no_grad():
                pn, tn = params_now()
            new = rematch(pn.detach().cpu().numpy().astype(np.float64), tn.detach().cpu().numpy().astype(np.float64))
            state["pairs"] = new
            state["pt"] = pairs_t(new)

    initial = summary()
    report = run_adam(params, total, config.steps, config.lr, config.early_stop, "interaction", progress,
                      on_step if rematch is not None else None)
    final = summary()
    with torch.no_grad():
        pose, transl = params_now()
    return StageResult(pose.detach().cpu().numpy().astype(np.float64), transl.detach().cpu().numpy().astype(np.float64),
                       final, report, state["pairs"], initial)
