"""Grasping-stage optimization (paper 3.3.3): align the approach to the grasp, complete it, then smooth it.

Frames 0..t* in the scene frame. (1) Grasp-frame alignment: the approach translations are shifted so frame t*
meets the optimized interaction frame t*+1, tau^[0:t*] <- tau^[0:t*] - tau^[t*] + tau*[t*+1]. (2) Frames
without a hand observation are completed by the motion prior, with the optimized frame t*+1 as the last
keyframe. (3) lambda5 L_sdf + lambda6 L_sm + lambda7 L_reg is minimised (Adam, lr 1e-2, up to 2000 steps);
L_sm runs on into the optimized interaction frames, held fixed, so the approach joins the interaction stage inside
the objective: the paper joins frame t*+1 (first differences); with second differences (``LossShapeConfig.sm_order``
2) frames t*+1 and t*+2, so that every difference touching a free frame, the ones across the junction included, is
penalised. (An earlier post-hoc Gaussian smoothing of the junction moved the optimized interaction frames back into
the object, outside the objective: issue 13's regression.)
"""

from __future__ import annotations

import numpy as np
import torch
from jaxtyping import Bool, Float

from .config import GraspingConfig, LossShapeConfig
from .fast_hand import FastHand
from .interaction import StageResult
from .motion_prior import MotionPrior
from .objectives import GraspAnchor, SdfFn, grasping_objective, grasping_weights, weighted_total
from .solver import ProgressFn, SolveReport, run_adam


def start_is_stationary(pose: torch.Tensor, transl: torch.Tensor, terms_of, weights: dict[str, float],
                        reg_translation_weight: float) -> bool:
    """Whether the start (where L_reg = 0) is a minimum of the grasping objective to first order.

    L_reg is a mean over the G frames of unsquared norms, |theta_k - theta^_k| + w |tau_k - tau^_k|: at the start
    it grows by lambda7 / G per radian (lambda7 w / G per metre) in any direction of one frame's pose (translation)
    however small the step. The start is a minimum when, in every frame, the gradient of the other terms
    (lambda5 L_sdf + lambda6 L_sm) is no longer than that: no step lowers the objective, and Adam, which keeps its
    best checked point, ends where it started after spending its minimum steps. That is the usual case when the
    approach penetrates nothing (issue 13: the stage returned its start on lr 1e-2, 1e-3 and 1e-4 alike)."""
    lam = weights.get("reg", 0.0)
    if lam <= 0:
        return False
    G = pose.shape[0]
    with torch.enable_grad():
        t = terms_of()
        smooth = [weights[k] * v for k, v in t.items() if k != "reg"]
        if not smooth:
            return True
        g_pose, g_tr = torch.autograd.grad(sum(smooth), [pose, transl], allow_unused=True)
    ok = True
    if g_pose is not None:
        ok &= bool((g_pose.norm(dim=-1) <= lam / G).all())
    if g_tr is not None:
        ok &= bool((g_tr.norm(dim=-1) <= lam * reg_translation_weight / G).all())
    return ok


def alignment_reference(
    transl_opt: Float[np.ndarray, "B 3"],
    transl_est: Float[np.ndarray, "B 3"],
    observed: Bool[np.ndarray, "B"],
    alignment: str,
) -> Float[np.ndarray, "3"] | None:
    """``align_and_complete``'s ``anchor_estimate_transl`` for the interaction frames t*+1.. (optimized and
    estimated translations, scene frame; GraspingConfig.alignment): the approach is then shifted by
    ``transl_opt[0]`` - the result. "correction": the estimate at t*+1 (the stage's change at that one frame);
    "median": ``transl_opt[0]`` - the median over the observed frames of optimized - estimated (the stage's
    sequence-level correction); "paper", or no estimate to use: None (the paper's shift to frame t*)."""
    obs = np.asarray(observed, dtype=bool)
    if alignment == "correction" and obs.size and obs[0]:
        return np.asarray(transl_est[0], dtype=np.float64).copy()
    if alignment == "median" and obs.any():
        corr = np.median(np.asarray(transl_opt)[obs] - np.asarray(transl_est)[obs], axis=0)
        return np.asarray(transl_opt[0], dtype=np.float64) - corr
    return None


def align_and_complete(
    hand_pose: Float[np.ndarray, "G 48"],
    transl: Float[np.ndarray, "G 3"],
    observed: Bool[np.ndarray, "G"],
    prior: MotionPrior,
    anchor_pose: Float[np.ndarray, "48"] | None = None,
    anchor_transl: Float[np.ndarray, "3"] | None = None,
    approach_dir: Float[np.ndarray, "3"] | None = None,
    anchor_estimate_transl: Float[np.ndarray, "3"] | None = None,
    stamps_s: Float[np.ndarray, "G"] | None = None,
) -> tuple[Float[np.ndarray, "G 48"], Float[np.ndarray, "G 3"], list[str]]:
    """Steps (1) and (2) of the module docstring for frames 0..t* (G = t* + 1 frames), scene frame.

    With an anchor (the optimized frame t*+1): the shift uses frame t* when it is observed, else the last
    observed frame before it (its offset is then carried to all approach frames, a warning says so). With
    ``anchor_estimate_transl`` (alignment_reference: GraspingConfig.alignment "correction" or "median") the
    shift is tau*[t*+1] - that estimate instead. Without an anchor (no grasp) only the completion runs.
    ``stamps_s``: the frames' times (G, or G + 1 with frame t*+1), passed to the prior (its speed cap).
    Returns (hand_pose, transl, warnings).
    """
    warnings: list[str] = []
    observed = np.asarray(observed, dtype=bool)
    pose = np.asarray(hand_pose, dtype=np.float64).copy()
    tr = np.asarray(transl, dtype=np.float64).copy()
    G = pose.shape[0]
    obs = np.flatnonzero(observed)
    if anchor_transl is not None:
        if obs.size and anchor_estimate_transl is not None:
            tr[observed] += np.asarray(anchor_transl) - np.asarray(anchor_estimate_transl)
        elif obs.size:
            r = int(obs[-1])
            if r != G - 1:
                warnings.append(f"grasp frame {G - 1} has no hand observation: the approach is aligned to the "
                                f"interaction stage through frame {r}")
            tr[observed] += np.asarray(anchor_transl) - tr[r]
        pose_ext = np.concatenate([pose, np.asarray(anchor_pose, dtype=np.float64)[None]], 0)
        tr_ext = np.concatenate([tr, np.asarray(anchor_transl, dtype=np.float64)[None]], 0)
        obs_ext = np.concatenate([observed, [True]])
        pose_c, tr_c = prior.complete(obs_ext, pose_ext, tr_ext, stamps_s=_stamps(stamps_s, G + 1),
                                      approach_dir=approach_dir)
        return pose_c[:G], tr_c[:G], warnings
    if obs.size == 0:
        raise ValueError("align_and_complete: no observed frame and no anchor")
    pose_c, tr_c = prior.complete(observed, pose, tr, stamps_s=_stamps(stamps_s, G), approach_dir=approach_dir)
    return pose_c, tr_c, warnings


def _stamps(stamps_s, n: int):
    """``stamps_s`` on n frames (one more frame extrapolated by the last period when one short), or None."""
    if stamps_s is None:
        return None
    st = np.asarray(stamps_s, dtype=np.float64)
    if st.size >= n:
        return st[:n]
    if st.size >= 2 and st.size == n - 1:
        return np.concatenate([st, [st[-1] + (st[-1] - st[-2])]])
    return None


def optimize_grasping(
    hand: FastHand,
    hand_pose0: Float[np.ndarray, "G 48"],
    transl0: Float[np.ndarray, "G 3"],
    T_obj_scene: Float[np.ndarray, "4 4"],
    sdf: SdfFn | None,
    config: GraspingConfig,
    anchor_pose: Float[np.ndarray, "K 48"] | Float[np.ndarray, "48"] | None = None,
    anchor_transl: Float[np.ndarray, "K 3"] | Float[np.ndarray, "3"] | None = None,
    shape: LossShapeConfig | None = None,
    progress: ProgressFn | None = None,
    dtype: torch.dtype = torch.float32,
    device: str = "cpu",
) -> StageResult:
    """Step (3): optimize the aligned, completed approach (G frames, scene frame, the object at rest).

    ``anchor_pose`` / ``anchor_transl``: the first K optimized interaction frames t*+1..t*+K (held fixed; one
    frame may be given as (48,) / (3,)); L_sm runs over 0..t*+K. L_reg is taken against this initialization (the
    estimator where it saw the hand, the prior elsewhere), on the pose and, with ``reg_translation``, on the
    translation (see GraspingConfig).
    """
    shape = shape or LossShapeConfig()
    terms = config.losses
    pose = torch.tensor(np.asarray(hand_pose0), dtype=dtype, device=device)
    transl = torch.tensor(np.asarray(transl0), dtype=dtype, device=device)
    ref_pose = pose.detach().clone()
    ref_transl = transl.detach().clone()
    T_os = torch.as_tensor(np.asarray(T_obj_scene), dtype=dtype, device=device)
    anchor = None
    if anchor_pose is not None and anchor_transl is not None:
        a_pose = torch.as_tensor(np.atleast_2d(np.asarray(anchor_pose)), dtype=dtype, device=device)
        a_tr = torch.as_tensor(np.atleast_2d(np.asarray(anchor_transl)), dtype=dtype, device=device)
        with torch.no_grad():
            anchor = GraspAnchor(a_pose, hand(a_pose, a_tr).joints)
    pose.requires_grad_(True)
    transl.requires_grad_(True)
    weights = grasping_weights(config)
    tw = config.reg_translation_weight if config.reg_translation else 0.0

    def terms_of() -> dict[str, torch.Tensor]:
        return grasping_objective(hand, pose, transl, T_os, sdf, ref_pose, ref_transl, terms, shape, tw, anchor)

    def total() -> torch.Tensor:
        t = terms_of()
        if not t:
            return pose.sum() * 0.0 + transl.sum() * 0.0
        return weighted_total(t, weights)

    def summary() -> dict[str, float]:
        with torch.no_grad():
            vals = {k: float(v) for k, v in terms_of().items()}
            vals["total"] = float(weighted_total(vals, weights))
        return vals

    initial = summary()
    if config.skip_stationary_start and start_is_stationary(pose, transl, terms_of, weights, tw):
        return StageResult(pose.detach().cpu().numpy().astype(np.float64),
                           transl.detach().cpu().numpy().astype(np.float64), initial,
                           SolveReport(0, False, initial.get("total", 0.0), 0.0, stationary_start=True), None, initial)
    report = run_adam([pose, transl], total, config.steps, config.lr, config.early_stop, "grasping", progress)
    return StageResult(pose.detach().cpu().numpy().astype(np.float64), transl.detach().cpu().numpy().astype(np.float64),
                       summary(), report, None, initial)

