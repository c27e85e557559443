"""Per-stage acceptance (not in the paper): an optimized stage is kept only as far as it does not make the input worse.

Ground truth is not available at run time, but three things the objective is meant to improve can be checked on the
input and on the optimized result alike, with the same hand model, object SDF and object trajectory:

- ``penetration_m``: per frame the depth of the deepest hand vertex inside the object (0 when none), averaged over
  the stage's frames (the quantity L_sdf removes; the ID metric measured against the estimated object);
- ``contact_gap_m`` (interaction stage only, where the object moves and so must be held): per frame the distance
  from the hand's nearest vertex to the object surface (0 when touching or inside), averaged (what L_con closes);
- ``jerk``: the mean norm of the third finite difference of the 21 joints (m per frame^3), over every window of 4
  consecutive frames of the stage (the JM metric's quantity in the scene frame; L_sm's purpose).

A candidate passes when none of its terms is worse than the input's by more than the tolerance of that term
(``AcceptanceConfig``: penetration and gap in metres, jerk relative plus absolute). The optimized result is accepted when it
passes; otherwise the stage falls back toward the input along the straight line between them, x(a) = x_in +
a (x_opt - x_in), taking the largest a of ``AcceptanceConfig.fallback_steps`` that passes (a = 0, the input itself,
always passes): the hand is moved only as far as what can be checked supports. With a ``base`` (the interaction
stage: the input moved by the evidence gate's global contact offset, one translation of every frame, which adds no
jerk) the line toward the base, x(a) = x_base + a (x_opt - x_base), and the base itself (a = 0, decision
"shifted") are tried first, then the line toward the input, then the input; every candidate is checked against
the input. ``AcceptanceDecision.as_dict`` is
the per-stage record in summary.json (``evidence_gate.stages``).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch
from jaxtyping import Float

from .config import AcceptanceConfig
from .continuity import slerp_hand_pose, unwrap_hand_pose
from .fast_hand import FastHand
from .losses import to_object_frame
from .objectives import SdfFn


@dataclass(frozen=True)
class StageTerms:
    """The checkable terms of one stage's hand trajectory (see the module docstring); NaN where undefined."""

    penetration_m: float
    contact_gap_m: float
    jerk: float

    def as_dict(self) -> dict[str, float]:
        return {"penetration_mm": round(self.penetration_m * 1000.0, 4),
                "contact_gap_mm": round(self.contact_gap_m * 1000.0, 4) if np.isfinite(self.contact_gap_m) else None,
                "jerk_mm_per_frame3": round(self.jerk * 1000.0, 5) if np.isfinite(self.jerk) else None}


@dataclass(frozen=True)
class AcceptanceDecision:
    """One stage's decision: ``decision`` "optimized" (a = 1), "blended" (0 < a < 1), "shifted" (a = 0 on the
    base: the input moved by the global contact offset) or "input" (the input itself)."""

    stage: str
    decision: str
    alpha: float
    input: StageTerms
    optimized: StageTerms
    chosen: StageTerms
    worse: tuple[str, ...]  # the optimized result's terms that were worse than the input's
    reason: str

    def as_dict(self) -> dict:
        return {"decision": self.decision, "alpha": round(float(self.alpha), 4), "worse": list(self.worse),
                "input": self.input.as_dict(), "optimized": self.optimized.as_dict(),
                "chosen": self.chosen.as_dict(), "reason": self.reason}


def stage_terms(hand: FastHand, hand_pose: Float[np.ndarray, "B 48"], transl: Float[np.ndarray, "B 3"],
                T_obj_scene: Float[np.ndarray, "B 4 4"], sdf: SdfFn | None, contact: bool) -> StageTerms:
    """The terms of a B-frame hand trajectory (scene frame) against the object posed by ``T_obj_scene`` (one
    (4, 4) for an object at rest, or per frame); ``contact``: also the contact gap. Without ``sdf`` penetration and
    gap are NaN."""
    dtype = torch.float64
    with torch.no_grad():
        out = hand(torch.as_tensor(np.asarray(hand_pose), dtype=hand.dtype),
                   torch.as_tensor(np.asarray(transl), dtype=hand.dtype))
        joints = out.joints.to(dtype).cpu().numpy()
        pen = gap = float("nan")
        if sdf is not None:
            T = torch.as_tensor(np.asarray(T_obj_scene), dtype=out.vertices.dtype)
            d = sdf(to_object_frame(out.vertices, T)).to(dtype).cpu().numpy()  # (B, V) signed, m
            dmin = d.min(axis=1)
            pen = float(np.maximum(-dmin, 0.0).mean())
            gap = float(np.maximum(dmin, 0.0).mean()) if contact else float("nan")
    jerk = float("nan")
    if joints.shape[0] >= 4:
        j3 = joints[3:] - 3 * joints[2:-1] + 3 * joints[1:-2] - joints[:-3]
        jerk = float(np.linalg.norm(j3, axis=-1).mean())
    return StageTerms(pen, gap, jerk)


def _worse(cand: StageTerms, ref: StageTerms, config: AcceptanceConfig) -> tuple[str, ...]:
    out = []
    if np.isfinite(cand.penetration_m) and cand.penetration_m > ref.penetration_m + config.penetration_tol_m:
        out.append("penetration")
    if np.isfinite(cand.contact_gap_m) and cand.contact_gap_m > ref.contact_gap_m + config.contact_gap_tol_m:
        out.append("contact_gap")
    if np.isfinite(cand.jerk) and np.isfinite(ref.jerk) and cand.jerk > ref.jerk * (1.0 + config.jerk_rel_tol) + config.jerk_abs_tol:
        out.append("jerk")
    return tuple(out)


def accept_stage(stage: str, hand: FastHand,
                 input_pose: Float[np.ndarray, "B 48"], input_transl: Float[np.ndarray, "B 3"],
                 opt_pose: Float[np.ndarray, "B 48"], opt_transl: Float[np.ndarray, "B 3"],
                 T_obj_scene: Float[np.ndarray, "B 4 4"], sdf: SdfFn | None, contact: bool,
                 config: AcceptanceConfig, base_transl: Float[np.ndarray, "B 3"] | None = None
                 ) -> tuple[Float[np.ndarray, "B 48"], Float[np.ndarray, "B 3"], AcceptanceDecision]:
    """The stage's output (pose, translation) and the decision: the optimized result when it passes against the
    input, else the largest passing step of the fallback toward the base (``base_transl`` with the input's pose;
    default the input), then the base, then the input (module docstring). ``enabled`` false: the optimized result,
    decision "optimized", terms still reported."""
    p_in, t_in = np.asarray(input_pose, np.float64), np.asarray(input_transl, np.float64)
    p_op, t_op = np.asarray(opt_pose, np.float64), np.asarray(opt_transl, np.float64)
    ref = stage_terms(hand, p_in, t_in, T_obj_scene, sdf, contact)
    got = stage_terms(hand, p_op, t_op, T_obj_scene, sdf, contact)
    worse = _worse(got, ref, config)
    if not config.enabled or not worse:
        why = "acceptance check disabled" if not config.enabled else "no checked term worse than the input's"
        return p_op, t_op, AcceptanceDecision(stage, "optimized", 1.0, ref, got, got, worse, why)
    steps = sorted((float(a) for a in config.fallback_steps if 0.0 < a < 1.0), reverse=True)
    lines = [(t_in, steps, False)]
    if base_transl is not None:  # the line toward the base and the base itself first, then the one toward the input
        lines.insert(0, (np.asarray(base_transl, np.float64), steps + [0.0], True))
    alpha, chosen, kind, from_base = 0.0, ref, "input", False
    out_p, out_t = p_in, t_in
    for t_base, line_steps, is_base in lines:
        for a in line_steps:
            cp, ct = unwrap_hand_pose(slerp_hand_pose(p_in, p_op, a)), t_base + a * (t_op - t_base)
            cand = stage_terms(hand, cp, ct, T_obj_scene, sdf, contact)
            if not _worse(cand, ref, config):
                alpha, chosen, out_p, out_t, from_base = a, cand, cp, ct, is_base
                kind = "blended" if a > 0 else "shifted"
                break
        if kind != "input":
            break
    reason = (f"{stage} stage: optimized {', '.join(worse)} worse than the input's "
              f"({_fmt(got)} vs input {_fmt(ref)}): " +
              (f"the input moved by the global contact offset kept ({_fmt(chosen)})" if kind == "shifted" else
               f"{alpha:.2f} of the optimization's change kept" +
               (" (from the input moved by the global contact offset)" if from_base else "")))
    return out_p, out_t, AcceptanceDecision(stage, kind, alpha, ref, got, chosen, worse, reason)


def _fmt(t: StageTerms) -> str:
    parts = [f"penetration {t.penetration_m * 1000:.1f} mm"]
    if np.isfinite(t.contact_gap_m):
        parts.append(f"gap {t.contact_gap_m * 1000:.1f} mm")
    if np.isfinite(t.jerk):
        parts.append(f"jerk {t.jerk * 1000:.2f} mm/frame^3")
    return ", ".join(parts)
