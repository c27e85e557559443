"""The optimization's loss terms (paper 3.3.2-3.3.3), vectorized over frames: L_con, L_sdf, L_sm, L_reg, and the
temporal residual's penalty L_res (not in the paper). ``objectives`` combines them into the two stages' objectives.

Conventions. Batches are frames B; hand vertices (B, V, 3) and joints (B, 21, 3) in metres; poses (B, 48)
axis-angle. Norms are Euclidean (not squared) as printed in the paper, computed as sqrt(x.x + eps) so a zero
difference still has a gradient.
"""

from __future__ import annotations

from collections.abc import Callable

import torch
from jaxtyping import Bool, Float, Int
from torch import Tensor

from reisom_core.geometry.so3 import axis_angle_to_matrix

FINGERTIP_JOINTS = (16, 17, 18, 19, 20)  # MANO21 order: thumb, index, middle, ring, pinky tips


def to_object_frame(verts_scene: Float[Tensor, "B V 3"], T_obj_scene: Float[Tensor, "B 4 4"] | Float[Tensor, "4 4"]
                    ) -> Float[Tensor, "B V 3"]:
    """Points (B, V, 3) in the scene frame -> the object frame with T_obj_scene, per frame (B, 4, 4) or one (4, 4)."""
    R = T_obj_scene[..., :3, :3]
    t = T_obj_scene[..., :3, 3]
    if R.ndim == 2:
        return verts_scene @ R.T + t
    return torch.einsum("bij,bvj->bvi", R, verts_scene) + t[:, None]


def _norm(x: Tensor, eps: float) -> Tensor:
    return torch.sqrt((x * x).sum(-1) + eps)


def contact_loss(
    verts_obj: Float[Tensor, "B V 3"],
    pair_frame: Int[Tensor, "P"],
    pair_vertex: Int[Tensor, "P"],
    pair_point_obj: Float[Tensor, "P 3"],
    pair_front: Bool[Tensor, "P"],
    eps: float = 1e-9,
) -> Tensor:
    """L_con = 1/|V_b| sum |v_b - o_b| + 1/|V_f| sum |v_f - o_f| per frame, averaged over frames with contacts.

    ``pair_front`` marks the paper's front set V_f (hand normal facing the camera); the others form V_b. A frame
    with pairs of one set only contributes that set's mean. Returns 0 (with a graph) when there are no pairs.
    """
    B = verts_obj.shape[0]
    if pair_frame.numel() == 0:
        return verts_obj.sum() * 0.0
    d = _norm(verts_obj[pair_frame, pair_vertex] - pair_point_obj, eps)  # (P,)
    slot = pair_frame * 2 + pair_front.long()
    sums = torch.zeros(2 * B, dtype=d.dtype, device=d.device).index_add(0, slot, d)
    counts = torch.zeros(2 * B, dtype=d.dtype, device=d.device).index_add(0, slot, torch.ones_like(d))
    means = torch.where(counts > 0, sums / counts.clamp_min(1.0), torch.zeros_like(sums)).reshape(B, 2)
    has = counts.reshape(B, 2).sum(-1) > 0
    return means.sum(-1)[has].mean()


def sdf_loss(
    verts_obj: Float[Tensor, "B V 3"],
    sdf: Callable[[Tensor], Tensor],
    vertex_normaliser: float = 778.0,
    frame_mask: Bool[Tensor, "B"] | None = None,
) -> Tensor:
    """Penetration: per frame sum_v relu(-d(v)) * (vertex_normaliser / V), averaged over the frames.

    The paper prints L_sdf = sum_v d(v), which taken literally rewards pushing the whole hand away from the
    object (d > 0 outside); its stated purpose, "preventing finger-object interpenetration", is the penalty on
    the negative part only, as EasyHOI and MagicHOI implement it. The sum (not the mean) over vertices follows the
    printed formula; the factor makes it independent of the hand model's vertex count (MANO's 778 by default).
    ``sdf`` maps points in the object frame (..., 3) to signed distances (...) in metres, positive outside.
    """
    d = sdf(verts_obj)  # (B, V)
    per_frame = torch.relu(-d).sum(-1) * (vertex_normaliser / verts_obj.shape[1])
    if frame_mask is not None:
        if not bool(frame_mask.any()):
            return per_frame.sum() * 0.0
        per_frame = per_frame[frame_mask]
    return per_frame.mean()


def sdf_loss_pose_led(
    verts_scene: Float[Tensor, "B V 3"],
    transl: Float[Tensor, "B 3"],
    transl_start: Float[Tensor, "B 3"],
    T_obj_scene: Float[Tensor, "B 4 4"],
    sdf: Callable[[Tensor], Tensor],
    vertex_normaliser: float = 778.0,
) -> Tensor:
    """L_sdf whose penetration the pose removes and the translation may only not add to (not in the paper).

    ``verts_scene`` = the hand's vertices at (pose, ``transl``) in the scene frame, i.e. the posed vertices
    v(theta) plus the translation. Two terms, each ``sdf_loss``'s per-frame sum over vertices:
    - pose: relu(-d(v(theta) + tau)) with no gradient into tau: the paper's penetration, removed by the fingers'
      articulation and the global rotation (which L_reg prices);
    - translation: relu(p(v(theta) + tau) - p(v(theta) + tau_start)) with no gradient into theta, p = relu(-d): the
      penetration a vertex gains by the translation's departure from ``transl_start`` at the current pose. It is 0
      at the start and wherever the translation moves a vertex out of the object, so a translation is never
      pulled to remove the input's penetration (what the contacts, the evidence of where the hand is, do), and is
      held back where another term (L_con, L_sm) would move the hand into the object.
    The value equals the paper's L_sdf at the start translation."""
    tr = transl[:, None].to(verts_scene.dtype)
    posed = verts_scene - tr  # v(theta)
    d_pose = sdf(to_object_frame(posed + tr.detach(), T_obj_scene))
    d_tr = sdf(to_object_frame(posed.detach() + tr, T_obj_scene))
    with torch.no_grad():
        d_ref = sdf(to_object_frame(posed + transl_start[:, None].to(verts_scene.dtype), T_obj_scene))
    pen = torch.relu(-d_pose).sum(-1) + torch.relu(torch.relu(-d_tr) - torch.relu(-d_ref)).sum(-1)
    return (pen * (vertex_normaliser / verts_scene.shape[1])).mean()


def smoothness_loss(
    hand_pose: Float[Tensor, "B 48"],
    joints: Float[Tensor, "B 21 3"],
    eps: float = 1e-9,
    T_frame_scene: Float[Tensor, "B 4 4"] | None = None,
    order: int = 1,
) -> Tensor:
    """L_sm = mean over consecutive pairs of |Delta theta| + mean over the 5 fingertips of |Delta j|.

    Delta theta, the rotational change of the pose from t to t+1: the 15 finger joints' axis-angle difference
    and the global rotation's change, |R_{t+1} - R_t|_F / sqrt(2) (= 2 sin(angle/2), the angle for small steps;
    no axis-angle wrap-around), combined as sqrt(|d_fingers|^2 + d_global^2). Delta j is the fingertip joint
    displacement (m). The paper's 1/(T - t* - 2) over t = t*+1..T-1 is this mean over the B - 1 pairs.

    ``T_frame_scene`` (B, 4, 4): measure the global rotation and the fingertips in that frame per frame (the
    interaction stage passes T_obj_scene, so a hand carried rigidly by the moving object has no change: the
    smoothness acts on the hand-object motion, not on the manipulation itself, which a first-difference
    penalty in the scene frame would flatten). None = the frame of the inputs.
    ``order`` 2 replaces the first differences by second differences (x_{t+1} - 2 x_t + x_{t-1}; for the
    global rotation R_{t+1} - 2 R_t + R_{t-1}): it penalises jitter, not steady motion (not in the paper).
    """
    if hand_pose.shape[0] < 2:
        return hand_pose.sum() * 0.0
    R = axis_angle_to_matrix(hand_pose[:, :3])
    tips = joints[:, list(FINGERTIP_JOINTS)]
    if T_frame_scene is not None:
        Rf = T_frame_scene[:, :3, :3].to(R.dtype)
        R = Rf @ R
        tips = torch.einsum("bij,bkj->bki", Rf, tips) + T_frame_scene[:, None, :3, 3].to(R.dtype)
    fing = hand_pose[:, 3:]
    if order == 2:
        if hand_pose.shape[0] < 3:
            return hand_pose.sum() * 0.0
        dR = R[2:] - 2 * R[1:-1] + R[:-2]
        d_fing = fing[2:] - 2 * fing[1:-1] + fing[:-2]
        d_tip = tips[2:] - 2 * tips[1:-1] + tips[:-2]
    else:
        dR = R[1:] - R[:-1]
        d_fing = fing[1:] - fing[:-1]
        d_tip = tips[1:] - tips[:-1]
    d_glob2 = (dR**2).sum((-1, -2)) * 0.5
    d_pose = torch.sqrt((d_fing * d_fing).sum(-1) + d_glob2 + eps)
    d_tips = _norm(d_tip, eps).mean(-1)
    return (d_pose + d_tips).mean()


def regularization_loss(
    hand_pose: Float[Tensor, "B 48"],
    ref_pose: Float[Tensor, "B 48"],
    mask: Bool[Tensor, "B"] | None = None,
    transl: Float[Tensor, "B 3"] | None = None,
    ref_transl: Float[Tensor, "B 3"] | None = None,
    transl_weight: float = 0.0,
    eps: float = 1e-9,
) -> Tensor:
    """L_reg = mean over (masked) frames of |theta^ - theta| (the 48-vector), the estimator's pose as reference.

    The paper normalises by the frame count 1/(T - t* - 1). Frames where the estimator saw no hand are masked
    out (their reference is only an interpolation). With ``transl_weight > 0`` the translation deviation
    ``transl_weight * |tau - tau^|`` is added per frame (used by the grasping stage, see GraspingConfig).
    """
    per = _norm(hand_pose - ref_pose, eps)
    if transl_weight > 0 and transl is not None and ref_transl is not None:
        per = per + transl_weight * _norm(transl - ref_transl, eps)
    if mask is not None:
        if not bool(mask.any()):
            return per.sum() * 0.0
        per = per[mask]
    return per.mean()


def residual_loss(
    residual: Float[Tensor, "B D"],
    curvature_weight: float = 1e4,
    magnitude_weight: float = 1e2,
) -> Tensor:
    """L_res = curvature_weight mean_t |r_{t+1} - 2 r_t + r_{t-1}|^2 + magnitude_weight mean_t |r_t|^2 (not in the
    paper): holds the per-frame residual of the interaction stage's temporal parametrisation smooth and small
    (units: m and rad of the 51 hand parameters; see InteractionConfig.temporal_basis). Needs B >= 3."""
    r = residual
    return ((r[2:] - 2 * r[1:-1] + r[:-2]) ** 2).sum(-1).mean() * curvature_weight \
        + (r * r).sum(-1).mean() * magnitude_weight
