"""``reconstruct``: the paper's pipeline from a PerceptionSequence to a scene-aligned hand trajectory (3.3).

``reconstruct`` runs these named steps, one function each (paper section in brackets):

0. the camera track (not in the paper, ``geometry.camera_track``): the scene stage's T_scene_cam snapped to one
   pose when the camera is static, smoothed on SE(3) when it moves; every later step uses that track;
1. ``object_trajectory_step`` [3.3.1 "Stage split" + supplementary "Object pose processing"]: the grasp frame t*
   on the object trajectory in the scene frame, the stationary mean before it, One-Euro after it;
2. ``hand_in_scene_step`` [3.3]: the hand estimator's observations mapped into the scene frame;
3. ``interaction_stage_step`` [3.3.2]: frames t*+1..T-1, contacts (``ContactMatcher``), the interaction objective
   lambda1 L_con + lambda2 L_sdf + lambda3 L_sm + lambda4 L_reg;
4. ``grasping_stage_step`` [3.3.3]: frames 0..t*, alignment to t*+1, motion completion, the grasping objective
   lambda5 L_sdf + lambda6 L_sm + lambda7 L_reg;
5. ``world_frame_step`` [supplementary "Application of Egoallo"]: everything in the object-centred, z-up
   ``world`` frame.
"""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
import torch
from jaxtyping import Bool, Float

from reisom_core.determinism import torch_threads
from reisom_core.errors import InputError
from reisom_core.geometry import se3
from reisom_core.geometry.camera_track import process_camera_track
from reisom_core.geometry.raycast import MeshRaycaster
from reisom_core.hand import load_hand_model
from reisom_core.hand.frames import transform_hand_params
from reisom_core.types import (
    STAGE_GRASPING,
    STAGE_INTERACTION,
    CameraIntrinsics,
    HandTrajectory,
    PerceptionSequence,
    ReconstructionResult,
)

from .acceptance import AcceptanceDecision, accept_stage
from .config import MotionPriorConfig, ReconstructConfig
from .continuity import close_junction, unwrap_hand_pose
from .contacts import ContactPairs, match_contacts
from .fast_hand import FastHand, farthest_point_subset
from .grasping import align_and_complete, alignment_reference, optimize_grasping
from .hand_outliers import translation_outliers
from .evidence import EvidenceDecision, gate_contact_offset
from .interaction import StageResult, contact_offsets_scene, geometric_median, optimize_interaction
from .motion_prior import KinematicCompletion, MotionContext, build_motion_prior
from .object_frame_init import smooth_hand_in_object_frame
from .object_trajectory import fill_invalid_poses, smooth_object_trajectory
from .setup_cache import object_sdf_grid
from .stage_split import split_stages
from .release import blend_released, detect_release, trailing_ray_distance
from .surface_check import SurfaceCheck, check_offset, surface_distance
from .window_carry import WindowCarry, next_carry
from .world_frame import support_points, world_from_scene

ProgressFn = Callable[[str, int, int], None]


def _check(name: str, arr: np.ndarray, shape: tuple, rows: np.ndarray | None = None) -> np.ndarray:
    arr = np.asarray(arr)
    if arr.shape != shape:
        raise InputError(f"sequence.{name}: expected shape {shape}, got {arr.shape}")
    a = arr.astype(np.float64)
    bad = ~np.isfinite(a.reshape(a.shape[0], -1) if a.ndim > 1 else a[:, None]).all(1)
    if rows is not None:
        bad &= rows
    if bad.any():
        raise InputError(f"sequence.{name}: non-finite values at frame {int(np.flatnonzero(bad)[0])}"
                         f" ({int(bad.sum())} frame(s))")
    return a


def validate_sequence(seq: PerceptionSequence) -> None:
    """Shapes and finiteness of everything ``reconstruct`` reads; InputError names the field and frame."""
    T = seq.num_frames
    if T < 1:
        raise InputError("sequence: no frames")
    h, o = seq.hand, seq.obj
    hv = np.asarray(h.valid, dtype=bool)
    if hv.shape != (T,):
        raise InputError(f"sequence.hand.valid: expected shape ({T},), got {hv.shape}")
    if not hv.any():
        raise InputError(f"sequence.hand: the hand estimator saw no hand in any of the {T} frames")
    _check("hand.hand_pose", h.hand_pose, (T, 48), hv)
    _check("hand.transl_cam", h.transl_cam, (T, 3), hv)
    b = np.asarray(h.betas, dtype=np.float64)
    if b.shape != (10,) or not np.isfinite(b).all():
        raise InputError(f"sequence.hand.betas: expected 10 finite values, got shape {b.shape}")
    ov = np.asarray(o.valid, dtype=bool)
    if ov.shape != (T,):
        raise InputError(f"sequence.obj.valid: expected shape ({T},), got {ov.shape}")
    if not ov.any():
        raise InputError(f"sequence.obj: the object pose is lost in all {T} frames")
    _check("obj.T_cam_obj", o.T_cam_obj, (T, 4, 4), ov)
    _check("T_scene_cam", seq.T_scene_cam, (T, 4, 4))
    _check("stamps_s", seq.stamps_s, (T,))
    v = np.asarray(o.vertices_obj)
    f = np.asarray(o.faces)
    if v.ndim != 2 or v.shape[1] != 3 or len(v) < 4 or not np.isfinite(v).all():
        raise InputError(f"sequence.obj.vertices_obj: expected finite (V>=4, 3), got {v.shape}")
    if f.ndim != 2 or f.shape[1] != 3 or len(f) < 4 or f.min() < 0 or f.max() >= len(v):
        raise InputError(f"sequence.obj.faces: expected (F>=4, 3) indices into {len(v)} vertices")


def _rows_ok(a: np.ndarray, valid: np.ndarray) -> np.ndarray:
    a = np.asarray(a, dtype=np.float64).copy()
    a[~valid] = 0.0
    a[~np.isfinite(a)] = 0.0
    return a


def _warm_rows(frames: np.ndarray, warm: tuple[np.ndarray, np.ndarray, np.ndarray] | None
               ) -> tuple[np.ndarray, np.ndarray, np.ndarray] | None:
    """The part of ``warm`` (sequence frame indices, pose, translation) on ``frames`` (sorted sequence indices):
    (positions in ``frames``, pose, translation), or None when they share no frame."""
    if warm is None or frames.size == 0:
        return None
    idx, pose, transl = warm
    k = np.minimum(np.searchsorted(frames, idx), frames.size - 1)
    hit = frames[k] == idx
    return (k[hit], pose[hit], transl[hit]) if hit.any() else None


def _forward_np(hand_model, pose, betas, transl, normals: bool = False):
    dt = hand_model.v_template.dtype
    with torch.no_grad():
        out = hand_model(torch.as_tensor(pose, dtype=dt), torch.as_tensor(betas, dtype=dt),
                         torch.as_tensor(transl, dtype=dt))
        v = out.vertices.double().numpy()
        n = hand_model.vertex_normals(out.vertices).double().numpy() if normals else None
        j = out.joints.double().numpy()
    return v, n, j


@dataclass
class ObjectTrack:
    """Step 1's output: the object trajectory the optimizer trusts (scene frame) and the grasp frame t*."""

    T_scene_obj_raw: Float[np.ndarray, "T 4 4"]  # tracker poses, lost ones interpolated
    T_scene_obj: Float[np.ndarray, "T 4 4"]  # stationary mean before t*, One-Euro after
    T_obj_scene: Float[np.ndarray, "T 4 4"]
    T_cam_obj: Float[np.ndarray, "T 4 4"]  # the processed trajectory seen from each camera
    grasp_frame: int | None  # t*
    warnings: list[str] = field(default_factory=list)


@dataclass
class HandInScene:
    """Step 2's output: the estimator's hand in the scene frame (unobserved rows zero) and its fixed shape."""

    hand_pose: Float[np.ndarray, "T 48"]
    transl: Float[np.ndarray, "T 3"]
    observed: Bool[np.ndarray, "T"]
    betas: Float[np.ndarray, "10"]
    root: Float[np.ndarray, "3"]  # the root joint of the rest hand with these betas (hand-parameter transforms)
    warnings: list[str] = field(default_factory=list)


@dataclass
class InteractionOutcome:
    """Step 3's output: the optimized interaction frames and the anchor the grasping stage joins."""

    frames: np.ndarray  # t*+1 .. T-1
    result: StageResult
    anchor_pose: Float[np.ndarray, "48"]
    anchor_transl: Float[np.ndarray, "3"]
    anchor_estimate: Float[np.ndarray, "3"] | None  # grasping.alignment_reference (None: the paper's alignment)
    losses: dict[str, float] = field(default_factory=dict)
    timings_s: dict[str, float] = field(default_factory=dict)
    warnings: list[str] = field(default_factory=list)
    evidence: EvidenceDecision | None = None  # the evidence gate's decision on the contact offset
    acceptance: AcceptanceDecision | None = None  # the optimized stage against its input (optim.acceptance)


ContactOracle = Callable[[np.ndarray], ContactPairs]


def object_trajectory_step(sequence: PerceptionSequence, config: ReconstructConfig,
                           grasp_frame: int | None = -1) -> ObjectTrack:
    """Step 1 (3.3.1 + "Object pose processing"): lost poses filled, t* found on the scene-frame trajectory, the
    stationary mean before t* and the One-Euro filter after it. ``grasp_frame`` >= 0 imposes t* (the evidence
    gate's contact-confirmed onset) instead of detecting it."""
    o = sequence.obj
    T_scene_cam = np.asarray(sequence.T_scene_cam, dtype=np.float64)
    obj_valid = np.asarray(o.valid, dtype=bool)
    T_cam_obj_in = np.where(obj_valid[:, None, None], np.asarray(o.T_cam_obj, dtype=np.float64), np.eye(4))
    T_scene_obj_raw = fill_invalid_poses(T_scene_cam @ T_cam_obj_in, obj_valid)
    split = split_stages(T_scene_obj_raw, obj_valid, config.stage_split,  # warns about lost poses itself
                         (np.asarray(o.vertices_obj, dtype=np.float64), np.asarray(o.faces, dtype=np.int64)))
    t_star = split.grasp_frame if grasp_frame is None or grasp_frame < 0 else int(grasp_frame)
    T_scene_obj = smooth_object_trajectory(T_scene_obj_raw, t_star, config.one_euro, sequence.stamps_s)
    return ObjectTrack(T_scene_obj_raw, T_scene_obj, se3.invert_T(T_scene_obj),
                       se3.invert_T(T_scene_cam) @ T_scene_obj, t_star, list(split.warnings))


def hand_in_scene_step(sequence: PerceptionSequence, hand_model: torch.nn.Module, track: ObjectTrack,
                       config: ReconstructConfig) -> HandInScene:
    """Step 2: the camera-frame hand estimates mapped into the scene frame by T_scene_cam (axis-angle unwrapped
    over the observed frames); with ``config.object_relative_hand`` carried by the object trajectory instead."""
    h = sequence.hand
    T = sequence.num_frames
    dtype = hand_model.v_template.dtype
    observed = np.asarray(h.valid, dtype=bool)
    betas = np.asarray(h.betas, dtype=np.float64)
    T_scene_cam = np.asarray(sequence.T_scene_cam, dtype=np.float64)
    warnings: list[str] = []
    root = hand_model.root_joint(torch.as_tensor(betas, dtype=dtype)).detach().double().numpy()
    pose_cam = _rows_ok(h.hand_pose, observed)
    transl_cam = _rows_ok(h.transl_cam, observed)
    pose_sc, transl_sc = transform_hand_params(pose_cam, transl_cam, root, T_scene_cam)
    pose_sc = np.asarray(pose_sc, dtype=np.float64)
    obs_idx = np.flatnonzero(observed)
    pose_sc[obs_idx] = unwrap_hand_pose(pose_sc[obs_idx])
    transl_sc = np.asarray(transl_sc, dtype=np.float64)
    if (~observed).any():
        warnings.append(f"hand not observed in {int((~observed).sum())} of {T} frames: completed")
    st = np.asarray(sequence.stamps_s, dtype=np.float64)
    period = float(np.median(np.diff(st))) if T > 1 else 0.0
    outliers, thr, res = translation_outliers(transl_sc, observed, config.hand_outliers, period)
    if outliers.any():
        # the estimates the observations around them contradict are completed like missed frames
        bad = np.flatnonzero(outliers)
        warnings.append(f"hand estimate rejected in {bad.size} frame(s) ({', '.join(str(int(b)) for b in bad)}): "
                        f"its translation departs {', '.join(f'{res[b] * 1000:.0f}' for b in bad)} mm from the "
                        f"line of the observations around it (threshold {', '.join(f'{thr[b] * 1000:.0f}' for b in bad)} "
                        "mm): completed")
        observed = observed & ~outliers
        obs_idx = np.flatnonzero(observed)
    if config.object_relative_hand:
        # hand and object come from the same image: relative to the raw object pose the camera-pose estimate's
        # error cancels; carried by the processed object trajectory instead of the camera trajectory
        pose_sc, transl_sc = smooth_hand_in_object_frame(pose_sc, transl_sc, observed, root,
                                                         se3.invert_T(track.T_scene_obj_raw), track.T_scene_obj,
                                                         config.object_relative_sigma_frames)
        pose_sc[obs_idx] = unwrap_hand_pose(pose_sc[obs_idx])
    return HandInScene(pose_sc, transl_sc, observed, betas, root, warnings)


class ContactMatcher:
    """Contact matching of the interaction frames (3.3.2, Fig. 3) for scene-frame hand parameters: the hand is
    posed in each frame's camera, matched against the object at its processed pose; only frames where the
    estimator saw the hand get pairs. Pair frames index the interaction frames."""

    def __init__(self, hand_model: torch.nn.Module, hand: HandInScene, frames: np.ndarray, T_cam_scene: np.ndarray,
                 track: ObjectTrack, obj_vertices: np.ndarray, obj_faces: np.ndarray, intrinsics: CameraIntrinsics,
                 config: ReconstructConfig):
        self.hand_model = hand_model
        self.hand = hand
        self.T_cam_scene = T_cam_scene[frames]
        self.T_cam_obj = track.T_cam_obj[frames]
        self.use = np.flatnonzero(hand.observed[frames])  # contacts only where the estimator saw the hand
        self.candidates = hand_model.contact_vertex_ids.cpu().numpy()
        self.obj_vertices = obj_vertices
        self.obj_faces = obj_faces
        self.caster = MeshRaycaster(obj_vertices, obj_faces)
        self.intrinsics = intrinsics
        self.config = config.contacts

    def __call__(self, pose_scene: np.ndarray, transl_scene: np.ndarray, max_dist: float | None = None
                 ) -> ContactPairs:
        """Pairs for (B, 48) / (B, 3) scene-frame parameters; ``max_dist`` overrides the pair-distance filter."""
        cc = self.config
        pc, tc = transform_hand_params(pose_scene, transl_scene, self.hand.root, self.T_cam_scene)
        v, n, _ = _forward_np(self.hand_model, np.asarray(pc), self.hand.betas, np.asarray(tc), normals=True)
        use = self.use
        pairs = match_contacts(v[use], n[use], self.candidates, self.obj_vertices, self.obj_faces, self.T_cam_obj[use],
                               self.intrinsics, cc.side_rule, cc.max_pair_distance_m if max_dist is None else max_dist,
                               self.caster, cc.consensus_m)
        return ContactPairs(use[pairs.frame], pairs.vertex, pairs.point_obj, pairs.front)


def held_input(hand: HandInScene, frames: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The estimator's hand on ``frames`` as it came in (scene frame), held through unobserved frames (from the
    nearest observed frame when none of them is observed): the reference the acceptance check compares with."""
    hold = KinematicCompletion(MotionPriorConfig(approach_distance_m=0.0, relax_fingers=0.0))
    obs = hand.observed[frames]
    if obs.any():
        p, t = hold.complete(obs, hand.hand_pose[frames], hand.transl[frames])
        return unwrap_hand_pose(p), t
    near = np.flatnonzero(hand.observed)
    k = int(near[np.argmin(np.abs(near - frames[0]))])
    return np.repeat(hand.hand_pose[k][None], frames.size, 0), np.repeat(hand.transl[k][None], frames.size, 0)


def interaction_init(hand: HandInScene, track: ObjectTrack, frames: np.ndarray, config: ReconstructConfig
                     ) -> tuple[np.ndarray, np.ndarray, list[str]]:
    """The interaction stage's initialisation on ``frames``: the observations held through unobserved frames,
    global rotation and translation smoothed relative to the processed object trajectory."""
    warnings: list[str] = []
    hold = KinematicCompletion(MotionPriorConfig(approach_distance_m=0.0, relax_fingers=0.0))
    obs_I = hand.observed[frames]
    if obs_I.any():
        p0, tr0 = hold.complete(obs_I, hand.hand_pose[frames], hand.transl[frames])
        p0 = unwrap_hand_pose(p0)
    else:
        near = int(np.flatnonzero(hand.observed)[-1])
        warnings.append(f"hand not observed in any interaction frame: initialised from frame {near}")
        p0 = np.repeat(hand.hand_pose[near][None], frames.size, 0)
        tr0 = np.repeat(hand.transl[near][None], frames.size, 0)
    if config.interaction.object_frame_sigma_frames > 0:
        # smoothed relative to the processed object trajectory (relative to the raw object poses, which
        # cancels the camera-pose error, moved the grasp anchor with the One-Euro lag)
        p0, tr0 = smooth_hand_in_object_frame(p0, tr0, obs_I, hand.root, track.T_obj_scene[frames],
                                              track.T_scene_obj[frames], config.interaction.object_frame_sigma_frames,
                                              config.interaction.finger_sigma_frames)
        p0 = unwrap_hand_pose(p0)
    return p0, tr0, warnings


def contact_confirmed_grasp_frame(sequence: PerceptionSequence, hand_model: torch.nn.Module, fast: FastHand,
                                  hand: HandInScene, track: ObjectTrack, config: ReconstructConfig
                                  ) -> tuple[int | None, str | None]:
    """The evidence gate's check of t* (not in the paper): the grasp needs the hand on the object. The hand is
    matched with the wide contact matching over t*+1..T-1; a frame counts as touching when the offset closing its
    pairs is within ``evidence.onset_contact_m`` of the median offset of the frames just after it (a held hand
    keeps its offset from the estimate, an approaching one changes it by its speed); the onset is the first of
    ``evidence.onset_frames`` consecutive touching observed frames. Returns (the later grasp frame, a reason)
    when the onset is 2..``evidence.onset_max_shift_frames`` frames after t*+1, else (None, None): a noisy
    object track made the object 'move' while the hand had not reached it yet."""
    ec = config.evidence
    t_star = track.grasp_frame
    if t_star is None or not ec.enabled or ec.onset_frames <= 0:
        return None, None
    T = sequence.num_frames
    I = np.arange(t_star + 1, T)
    p0, tr0, _ = interaction_init(hand, track, I, config)
    T_cam_scene = se3.invert_T(np.asarray(sequence.T_scene_cam, dtype=np.float64))
    match = ContactMatcher(hand_model, hand, I, T_cam_scene, track, np.asarray(sequence.obj.vertices_obj, np.float64),
                           np.asarray(sequence.obj.faces, np.int64), sequence.intrinsics, config)
    wide = match(p0, tr0, config.contacts.init_pair_distance_m)
    if wide.num_pairs == 0:
        return None, None
    dtype = hand_model.v_template.dtype
    with torch.no_grad():
        d = contact_offsets_scene(fast, torch.as_tensor(p0, dtype=dtype), torch.as_tensor(tr0, dtype=dtype),
                                  track.T_obj_scene[I], wide)
    # per frame, the offset that closes its pairs; held, the hand keeps its offset from the estimate (the
    # estimator's slowly drifting depth error) while an approaching hand's changes by its speed: a frame touches
    # when its offset is within onset_contact_m of the median offset of the onset_frames frames from it on
    fr = np.asarray(wide.frame)
    has = np.unique(fr)
    med = {int(b): np.median(d[fr == b], axis=0) for b in has}
    touching = np.zeros(I.size, bool)
    for k, b in enumerate(has):
        ahead = [med[int(c)] for c in has[k:k + ec.onset_frames + 2]]
        if len(ahead) > ec.onset_frames:
            touching[b] = np.linalg.norm(med[int(b)] - np.median(np.stack(ahead), axis=0)) <= ec.onset_contact_m
    obs = np.flatnonzero(hand.observed[I])
    run = 0
    onset = None
    for k, b in enumerate(obs):  # consecutive among the observed frames
        run = run + 1 if touching[b] else 0
        if run >= ec.onset_frames:
            onset = int(obs[k - ec.onset_frames + 1])
            break
    if onset is None or onset < 2 or onset > ec.onset_max_shift_frames:
        return None, None
    new = t_star + onset
    return new, (f"evidence gate: the object track moves from frame {t_star + 1} but the hand touches it from frame "
                 f"{new + 1} on (contact residual <= {ec.onset_contact_m * 1000:.0f} mm): grasp frame {t_star} -> {new}")


def _surface_limited(gate: EvidenceDecision, check: SurfaceCheck) -> EvidenceDecision:
    """The gate's decision with the surface check's fraction applied: weight min(gate, check)."""
    w = min(gate.weight, check.fraction)
    limited = w < gate.weight - 1e-9
    reason = gate.reason + (f"; surface check: {check.fraction:.2f} of it brings the hand nearest the object's "
                            f"surface (median distance {check.distance_input_m * 1000:.1f} mm as estimated, "
                            f"{check.distance_chosen_m * 1000:.1f} mm moved, "
                            f"{check.distance_full_m * 1000:.1f} mm with all of it): {w:.2f} applied"
                            if limited else "")
    kind = ("surface" if w > 0.1 else "input") if limited else gate.decision
    return dataclasses.replace(gate, decision=kind, weight=float(w), applied_offset_m=float(w * gate.offset_m),
                               reason=reason, surface=check.as_dict(), gate_weight=float(gate.weight))


def _take_back(fast: FastHand, pose: np.ndarray, transl: np.ndarray, drift: np.ndarray, most: float,
               T_obj_scene: np.ndarray, sdf, tol_m: float, steps: int = 10) -> float:
    """The largest b in [0, ``most``] (``steps`` equal steps down) such that ``transl`` - b ``drift`` penetrates
    the object (mean over frames of the deepest vertex) no more than ``transl`` does plus ``tol_m``."""
    if most <= 0:
        return 0.0
    if sdf is None:
        return float(most)
    bs = [most * (steps - i) / steps for i in range(steps)] + [0.0]
    pa = np.concatenate([pose] * len(bs))
    ta = np.concatenate([transl - b * drift[None] for b in bs])
    Ta = np.concatenate([T_obj_scene] * len(bs))
    pen = np.maximum(-surface_distance(fast, pa, ta, Ta, sdf), 0.0).reshape(len(bs), -1).mean(axis=1)
    ok = np.flatnonzero(pen <= pen[-1] + tol_m)
    return float(bs[int(ok[0])])


def interaction_stage_step(sequence: PerceptionSequence, hand_model: torch.nn.Module, fast: FastHand,
                           hand: HandInScene, track: ObjectTrack, sdf, config: ReconstructConfig,
                           progress: ProgressFn | None = None, contact_oracle: ContactOracle | None = None,
                           warm: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None) -> InteractionOutcome:
    """Step 3 (3.3.2) on frames t*+1..T-1: the initialisation (held through unobserved frames, smoothed relative
    to the object), the global contact offset from a wide first matching applied as far as the evidence gate
    allows (``evidence``), the contacts, then the interaction objective minimised (``optimize_interaction``).
    ``contact_oracle(frames) -> ContactPairs`` replaces both matchings (pair frames index ``frames``; the
    accuracy bench's ground-truth contacts). ``warm`` (live windows, ``WindowCarry.warm``): (sequence frame
    indices, scene-frame pose, translation) an earlier window optimized; those frames start from
    its hand pose (the grasp pose), the translation is estimated again from this window's contacts (starting
    from the earlier translation too made the new frames worse: 30 vs 21 mm wrist error on the optimizer
    tests' sequence, the estimator's depth error drifting from frame to frame)."""
    t0 = time.perf_counter()
    dtype = hand_model.v_template.dtype
    dev = config.device
    T = sequence.num_frames
    t_star = track.grasp_frame
    assert t_star is not None
    warnings: list[str] = []
    losses: dict[str, float] = {}
    timings: dict[str, float] = {}
    observed, pose_sc, transl_sc = hand.observed, hand.hand_pose, hand.transl
    I = np.arange(t_star + 1, T)
    obs_I = observed[I]
    p0, tr0, w = interaction_init(hand, track, I, config)
    warnings.extend(w)
    T_cam_scene = se3.invert_T(np.asarray(sequence.T_scene_cam, dtype=np.float64))
    match = ContactMatcher(hand_model, hand, I, T_cam_scene, track, np.asarray(sequence.obj.vertices_obj, np.float64),
                           np.asarray(sequence.obj.faces, np.int64), sequence.intrinsics, config)
    tr_est = tr0
    ic, cc = config.interaction, config.contacts
    # frames whose pairs count (ContactConfig.tracked_poses_only): the tracker's, not interpolated object poses
    pose_tracked = np.asarray(sequence.obj.valid, dtype=bool)[I] if cc.tracked_poses_only else np.ones(I.size, bool)
    gate = None
    carried = _warm_rows(I, warm)
    if carried is not None:  # the grasp pose an earlier window optimized (the translation is re-estimated below)
        at, wpose, _ = carried
        p0 = p0.copy()
        p0[at] = wpose
        p0 = unwrap_hand_pose(p0)
        losses["interaction/carried_frames"] = float(at.size)
    if ic.losses.con and ic.contact_init and ic.contact_init_mode == "global" \
            and cc.init_pair_distance_m > cc.max_pair_distance_m:
        # wide first matching -> one sequence-level offset, applied as far as the evidence supports -> the real
        # matching around the shifted hand
        wide = contact_oracle(I) if contact_oracle is not None else \
            match(p0, tr0, cc.init_pair_distance_m).on_frames(pose_tracked)
        with torch.no_grad():
            d = contact_offsets_scene(fast, torch.as_tensor(p0, dtype=dtype, device=dev),
                                      torch.as_tensor(tr0, dtype=dtype, device=dev), track.T_obj_scene[I], wide)
        off = geometric_median(d) if wide.num_pairs else np.zeros(3)
        gate = gate_contact_offset(off, d, np.asarray(wide.frame), I.size, track.T_scene_obj_raw[I, :3, 3],
                                   track.T_scene_obj[I, :3, 3], config.evidence)
        if wide.num_pairs and gate.weight > 0 and ic.losses.sdf and config.evidence.enabled \
                and config.evidence.surface_check:
            gate = _surface_limited(gate, check_offset(
                fast, p0, tr0, off, track.T_obj_scene[I], sdf, obs_I, config.evidence.surface_fractions,
                config.evidence.surface_tol_m))
        if wide.num_pairs:
            tr0 = tr0 + gate.weight * off[None]
            losses["interaction/global_offset_m"] = float(np.linalg.norm(off))
    if contact_oracle is not None:
        pairs = contact_oracle(I)
    else:
        pairs = match(p0, tr0).on_frames(pose_tracked) if ic.losses.con else ContactPairs.empty()
    timings["contacts_s"] = time.perf_counter() - t0
    if ic.losses.con and pairs.num_pairs == 0:
        warnings.append("no hand-object contact candidates fell on the object in the interaction stage")
    ic_run = ic
    if gate is not None and config.evidence.enabled and config.evidence.scale_contact_loss and gate.weight < 1.0:
        # L_con weighed by the applied fraction: the optimization does not re-apply a withheld offset
        ic_run = dataclasses.replace(ic, lambda_con=ic.lambda_con * gate.weight)
    res = optimize_interaction(
        fast, p0, tr0, p0, obs_I, track.T_obj_scene[I], sdf if ic.losses.sdf else None,
        pairs, ic_run, config.loss_shape,
        rematch=(lambda p, t: match(p, t).on_frames(pose_tracked)) if cc.rematch_contacts else None,
        rematch_every=cc.rematch_every, progress=progress, dtype=dtype, device=dev,
        contact_offset_weight=0.0 if gate is not None and gate.surface_limited else
        (gate.weight if gate is not None else 1.0))
    if gate is not None and config.evidence.enabled and config.evidence.limit_optimized_offset and gate.weight < 1.0:
        # the interaction objective holds no translation (L_reg is on the pose), so L_con closes the pairs the gate
        # withheld whatever the start: the optimization's global translation (its mean over the observed frames)
        # is applied to the same fraction w as the contact offset; the per-frame changes stay
        # is applied to the same fraction w as the contact offset, as far as taking it back does not push the hand
        # into the object (L_sdf's part of it stays); the per-frame changes stay
        drift = (res.transl - tr0)[obs_I].mean(axis=0) if obs_I.any() else np.zeros(3)
        back = _take_back(fast, res.hand_pose, res.transl, drift, 1.0 - gate.weight, track.T_obj_scene[I],
                          sdf if ic.losses.sdf else None, config.acceptance.penetration_tol_m)
        res.transl = res.transl - back * drift[None]
        losses["interaction/optimized_offset_m"] = float(np.linalg.norm(drift))
        losses["interaction/optimized_offset_applied_m"] = float((1.0 - back) * np.linalg.norm(drift))
        gate = dataclasses.replace(gate, optimized_offset_m=losses["interaction/optimized_offset_m"],
                                   optimized_offset_applied_m=losses["interaction/optimized_offset_applied_m"])
    # kept only as far as the checkable terms are not worse than the estimator's own hand (held through the
    # unobserved frames) on these frames
    p_in, t_in = held_input(hand, I)
    # the fallback runs toward the input moved by the gated global offset (one translation of every frame: no jerk)
    shift = gate.weight * off if gate is not None and wide.num_pairs else None
    res.hand_pose, res.transl, accepted = accept_stage(
        "interaction", fast, p_in, t_in, res.hand_pose, res.transl, track.T_obj_scene[I],
        sdf if ic.losses.sdf else None, True, config.acceptance,
        base_transl=None if shift is None else t_in + shift[None])
    if accepted.decision != "optimized":
        warnings.append(f"acceptance: {accepted.reason}")
    ec = config.evidence
    release = None
    if sdf is not None and ic.losses.sdf and ec.enabled and ec.release_gap_m > 0 and I.size > 1:
        t_cam = np.asarray(sequence.T_scene_cam, dtype=np.float64)[I, :3, 3]
        base_in = t_in + (shift[None] if shift is not None else 0.0)
        release = detect_release(trailing_ray_distance(fast, p_in, base_in, track.T_obj_scene[I], sdf, t_cam,
                                                        obs_I, ec.release_reach_m, ec.release_step_m, ec.release_gap_m),
                                 obs_I, ec.release_gap_m, ec.release_min_frames)
        if release.first is not None and release.first > 0:
            res.hand_pose, res.transl = blend_released(res.hand_pose, res.transl, p_in, t_in, obs_I, release.first,
                                                       ec.release_blend_frames, ec.release_blend_shape)
            warnings.append(f"release: the hand is more than {ec.release_gap_m * 1000:.0f} mm from the object at any "
                            f"depth from frame {int(I[release.first])} on ({release.frames} frames): the estimator's "
                            "hand moved by the held frames' correction")
        if gate is not None:
            gate = dataclasses.replace(gate, release=release.as_dict())
    # the estimator's own translation at t*+1 (not the initialisation smoothed relative to the object): the approach
    # then joins the interaction stage with the estimator's velocity, no step at the junction
    anchor_estimate = alignment_reference(res.transl, transl_sc[I], obs_I, config.grasping.alignment)
    for k, val in res.losses.items():
        losses[f"interaction/{k}"] = val
    for k, val in res.initial_losses.items():
        losses[f"interaction/initial_{k}"] = val
    losses["interaction/steps"] = float(res.report.steps)
    timings["interaction_s"] = time.perf_counter() - t0
    if gate is not None and gate.decision in ("input", "partial", "no contacts", "surface"):
        warnings.append(f"evidence gate: {gate.reason}")
    return InteractionOutcome(I, res, res.hand_pose[0], res.transl[0], anchor_estimate, losses, timings, warnings,
                              gate, accepted)


def grasping_stage_step(fast: FastHand, hand: HandInScene, track: ObjectTrack, sequence: PerceptionSequence, sdf,
                        interaction: InteractionOutcome | None, config: ReconstructConfig,
                        progress: ProgressFn | None = None, dtype: torch.dtype = torch.float32,
                        warm: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None
                        ) -> tuple[np.ndarray, StageResult | None, list[str], dict[str, float],
                                   AcceptanceDecision | None]:
    """Step 3.3.3 on frames 0..t* (all frames without a grasp): the approach aligned to the interaction stage's
    first frame, completed by the motion prior, then the grasping objective minimised (``optimize_grasping``),
    kept as far as the acceptance check allows against the aligned, completed approach (with the interaction
    frames its smoothness joins, so the junction's jerk counts). ``warm`` (live windows): frames an earlier
    window optimized start from its hand pose (see ``interaction_stage_step``). Returns (frames, result or None
    when there is nothing to optimize, warnings, losses, the acceptance decision or None)."""
    T = hand.observed.shape[0]
    T_scene_cam = np.asarray(sequence.T_scene_cam, dtype=np.float64)
    side, scene_points = sequence.hand.side, sequence.scene_points
    t_star = track.grasp_frame
    G = np.arange(0, (t_star + 1) if t_star is not None else T)
    observed = hand.observed
    obs_G = observed[G]
    prior = build_motion_prior(config.motion_prior, MotionContext(T_scene_cam, side, scene_points))
    anchor_pose = interaction.anchor_pose if interaction is not None else None
    anchor_transl = interaction.anchor_transl if interaction is not None else None
    anchor_estimate = interaction.anchor_estimate if interaction is not None else None
    warnings: list[str] = []
    losses: dict[str, float] = {}
    if not (obs_G.any() or anchor_transl is not None):
        return G, None, warnings, losses, None
    first = int(np.flatnonzero(observed)[0])
    approach_dir = hand.transl[first] - T_scene_cam[first, :3, 3]
    stamps = np.asarray(sequence.stamps_s, dtype=np.float64)
    gp, gt, w = align_and_complete(hand.hand_pose[G], hand.transl[G], obs_G, prior, anchor_pose, anchor_transl,
                                   approach_dir, anchor_estimate, stamps[:min(T, G.size + 1)])
    warnings.extend(w)
    # continuity towards the fixed anchor: unwrap backwards from frame t*+1
    gp = unwrap_hand_pose(np.concatenate([anchor_pose[None], gp[::-1]]))[1:][::-1].copy() \
        if anchor_pose is not None else unwrap_hand_pose(gp)
    carried = _warm_rows(G, warm)
    if carried is not None:  # the hand pose an earlier window optimized (the approach is aligned again)
        at, wpose, _ = carried
        gp[at] = wpose
        gp = unwrap_hand_pose(np.concatenate([anchor_pose[None], gp[::-1]]))[1:][::-1].copy() \
            if anchor_pose is not None else unwrap_hand_pose(gp)
        losses["grasping/carried_frames"] = float(at.size)
    # L_sm runs on into the first sm_order optimized interaction frames (held fixed): every difference that
    # touches a free frame, across the junction too, is in the objective
    join = max(1, min(int(config.loss_shape.sm_order), len(interaction.frames))) if interaction is not None else 0
    res = optimize_grasping(
        fast, gp, gt, track.T_obj_scene[0], sdf if config.grasping.losses.sdf else None, config.grasping,
        interaction.result.hand_pose[:join] if interaction is not None else None,
        interaction.result.transl[:join] if interaction is not None else None,
        config.loss_shape, progress, dtype, config.device)
    # the acceptance check on 0..t*+join: the approach as aligned and completed (its input) against the optimized
    # one, both joined to the same fixed interaction frames
    F = np.arange(0, G.size + join)
    a_pose = interaction.result.hand_pose[:join] if interaction is not None else np.zeros((0, 48))
    a_tr = interaction.result.transl[:join] if interaction is not None else np.zeros((0, 3))
    p_ok, t_ok, accepted = accept_stage(
        "grasping", fast, np.concatenate([gp, a_pose]), np.concatenate([gt, a_tr]),
        np.concatenate([res.hand_pose, a_pose]), np.concatenate([res.transl, a_tr]), track.T_obj_scene[F],
        sdf if config.grasping.losses.sdf else None, False, config.acceptance)
    res.hand_pose, res.transl = p_ok[:G.size], t_ok[:G.size]
    if accepted.decision != "optimized":
        warnings.append(f"acceptance: {accepted.reason}")
    for k, val in res.losses.items():
        losses[f"grasping/{k}"] = val
    for k, val in res.initial_losses.items():
        losses[f"grasping/initial_{k}"] = val
    losses["grasping/steps"] = float(res.report.steps)
    losses["grasping/stationary_start"] = float(res.report.stationary_start)
    return G, res, warnings, losses, accepted


def world_frame_step(sequence: PerceptionSequence, hand_model: torch.nn.Module, hand: HandInScene,
                     track: ObjectTrack, hand_pose_scene: np.ndarray, transl_scene: np.ndarray,
                     config: ReconstructConfig, T_world_scene: np.ndarray | None = None):
    """Step 5 (supplementary, "Application of Egoallo"): the object-centred, z-up world frame from the support
    plane (or the given ``T_world_scene``: an earlier live window's); returns (T_world_scene, hand pose,
    translation and joints in the world frame, warnings)."""
    T_scene_cam = np.asarray(sequence.T_scene_cam, dtype=np.float64)
    w: list[str] = []
    if T_world_scene is None:
        scene_points, w0 = support_points(sequence, track.T_scene_obj[0], config.world)
        T_world_scene, w = world_from_scene(T_scene_cam[0], track.T_scene_obj[0, :3, 3], scene_points, config.world)
        w = list(w0) + list(w)
    pose_w, transl_w = transform_hand_params(hand_pose_scene, transl_scene, hand.root, T_world_scene)
    pose_w = np.asarray(pose_w, dtype=np.float64)
    transl_w = np.asarray(transl_w, dtype=np.float64)
    _, _, joints_w = _forward_np(hand_model, pose_w, hand.betas, transl_w)
    return T_world_scene, pose_w, transl_w, joints_w, list(w)


def evidence_record(inter: InteractionOutcome | None, grasping: AcceptanceDecision | None) -> dict:
    """summary.json's ``evidence_gate`` block: the contact-offset gate's decision (when there is a grasp) and,
    under ``stages``, each stage's acceptance decision against its input."""
    out = inter.evidence.as_dict() if inter is not None and inter.evidence is not None else {}
    stages = {}
    if inter is not None and inter.acceptance is not None:
        stages["interaction"] = inter.acceptance.as_dict()
    if grasping is not None:
        stages["grasping"] = grasping.as_dict()
    if stages:
        out["stages"] = stages
    return out


def reconstruct(
    sequence: PerceptionSequence,
    config: ReconstructConfig | None = None,
    hand_model: torch.nn.Module | None = None,
    progress: ProgressFn | None = None,
    contact_oracle: ContactOracle | None = None,
    carry: WindowCarry | None = None,
) -> ReconstructionResult:
    """Run the two-stage optimization on one sequence; see the module docstring. Raises InputError on bad input.

    ``hand_model`` defaults to ``load_hand_model(sequence.hand.side)`` (MANO when its files are found, else the
    open hand). ``progress(stage, step, total)`` is called during both optimizations ("interaction",
    "grasping"). The result's ``losses`` hold, per stage ("interaction/...", "grasping/..."), the final
    unweighted terms (con, sdf, sm, reg: only those enabled), the weighted ``total``, their ``initial_*`` values
    (after the contact-closing initialization), ``steps`` run (``grasping/stationary_start`` 1: the grasping stage's
    start was already a minimum of its objective, so it ran no step; grasping.start_is_stationary), and for the
    interaction stage the number of
    contact ``pairs`` and ``frames_with_contacts``. ``timings_s``: split_s, sdf_s, contacts_s, interaction_s,
    grasping_s, total_s. ``warnings`` say what was completed, interpolated or not found (no grasp, lost poses,
    frames without the hand, the world frame's fallback). ``evidence_gate``: the evidence gate's decision
    (reisom_core.optim.evidence; empty without a grasp) and, under ``stages``, each stage's acceptance against
    its input (reisom_core.optim.acceptance). ``camera_track``: what was decided about the camera track and done
    to it (reisom_core.geometry.camera_track; summary.json ``quality.measures.camera``); ``T_world_cam`` is the
    processed track. ``contact_oracle``: see ``interaction_stage_step``.
    ``carry`` (live windows, reisom_core.optim.window_carry): what earlier windows found (grasp frame, world
    frame, optimized hand) is reused instead of recomputed; the result's ``carry`` is then the next window's.
    """
    config = config or ReconstructConfig()
    t_start = time.perf_counter()
    timings: dict[str, float] = {}
    warnings: list[str] = []
    losses: dict[str, float] = {}
    validate_sequence(sequence)
    if hand_model is None:
        hand_model = load_hand_model(sequence.hand.side, dtype=getattr(torch, config.dtype))
    if getattr(hand_model, "side", sequence.hand.side) != sequence.hand.side:
        raise InputError(f"hand model is a {hand_model.side} hand but the sequence's hand is {sequence.hand.side}")
    dtype = hand_model.v_template.dtype
    T = sequence.num_frames

    # 0. the camera track every step below uses: a static camera snapped, a moving one smoothed
    T_scene_cam, camera = process_camera_track(sequence.T_scene_cam, sequence.stamps_s, config.camera_track)
    sequence = dataclasses.replace(sequence, T_scene_cam=T_scene_cam)

    # 1. object trajectory and stage split (3.3.1)
    t0 = time.perf_counter()
    stamps = np.asarray(sequence.stamps_s, dtype=np.float64)
    carried_t = carry.grasp_index(stamps) if carry is not None else None
    track = object_trajectory_step(sequence, config, grasp_frame=-1 if carried_t is None else carried_t)
    if carried_t is not None:
        warnings.append(f"grasp frame carried from an earlier window (at {carry.grasp_stamp_s:.3f} s): frame "
                        f"{carried_t}" + (" (the grasp came before this window)" if stamps[carried_t] <
                                          carry.grasp_stamp_s - 1e-6 else ""))
    warnings[:0] = list(getattr(sequence, "warnings", []))  # values masked at the edge
    warnings.extend(track.warnings)
    t_star = track.grasp_frame
    timings["split_s"] = time.perf_counter() - t0

    # the object's SDF grid, once (both stages' L_sdf)
    t0 = time.perf_counter()
    grid = object_sdf_grid(np.asarray(sequence.obj.vertices_obj, dtype=np.float64),  # once per mesh and process
                           np.asarray(sequence.obj.faces, dtype=np.int64), config.sdf_resolution, config.sdf_padding_m)
    sdf = grid.sample
    timings["sdf_s"] = time.perf_counter() - t0

    # 2. the hand in the scene frame
    hand = hand_in_scene_step(sequence, hand_model, track, config)
    warnings.extend(hand.warnings)
    ids = farthest_point_subset(hand_model.v_template, config.sdf_hand_vertices,
                                torch.cat([hand_model.contact_vertex_ids, hand_model.fingertip_vertex_ids]))
    fast = FastHand(hand_model, torch.as_tensor(hand.betas, dtype=dtype), vertex_ids=ids)
    later, why = None, None
    if carried_t is None:  # a carried grasp was confirmed when it was found
        with torch_threads(config.num_threads):
            later, why = contact_confirmed_grasp_frame(sequence, hand_model, fast, hand, track, config)
    if later is not None:
        track = object_trajectory_step(sequence, config, grasp_frame=later)
        t_star = track.grasp_frame
        warnings.append(why)
    final_pose = hand.hand_pose.copy()
    final_transl = hand.transl.copy()
    warm = carry.warm(stamps) if carry is not None else None

    with torch_threads(config.num_threads):
        # 3. interaction stage (3.3.2)
        inter = None
        if t_star is not None and t_star + 1 >= T:  # a live window ending at the grasp: no frame after it yet
            warnings.append(f"grasp at the last frame ({t_star}): no frame after it for the interaction stage; "
                            "the grasping stage alone optimizes the hand")
        elif t_star is not None:
            inter = interaction_stage_step(sequence, hand_model, fast, hand, track, sdf, config, progress,
                                           contact_oracle, warm=warm)
            final_pose[inter.frames] = inter.result.hand_pose
            final_transl[inter.frames] = inter.result.transl
            losses.update(inter.losses)
            timings.update(inter.timings_s)
            warnings.extend(inter.warnings)
        # 4. grasping stage (3.3.3)
        t0 = time.perf_counter()
        G, res_g, w, gl, accepted_g = grasping_stage_step(fast, hand, track, sequence, sdf, inter, config, progress,
                                                          dtype, warm=warm)
        warnings.extend(w)
        if res_g is not None:
            final_pose[G] = res_g.hand_pose
            final_transl[G] = res_g.transl
            losses.update(gl)
        timings["grasping_s"] = time.perf_counter() - t0
    if inter is not None and config.junction_bridge_frames > 0:
        # the step between the stages taken out of the approach's last frames
        # (ReconstructConfig.junction_bridge_frames); the translation only: the finger pose's own fast closing into
        # the grasp is not a step between the stages
        final_transl = close_junction(final_transl, t_star + 1, config.junction_bridge_frames)

    # 5. world frame
    T_world_scene, pose_w, transl_w, joints_w, w = world_frame_step(
        sequence, hand_model, hand, track, final_pose, final_transl, config,
        T_world_scene=carry.T_world_scene if carry is not None else None)
    warnings.extend(w)
    stage = np.full(T, STAGE_GRASPING, dtype=np.int64)
    if t_star is not None:
        stage[t_star + 1 :] = STAGE_INTERACTION
    timings["total_s"] = time.perf_counter() - t_start
    return ReconstructionResult(
        stamps_s=np.asarray(sequence.stamps_s, dtype=np.float64).copy(),
        hand=HandTrajectory(sequence.hand.side, pose_w, hand.betas.copy(), transl_w, frame="world", joints=joints_w),
        T_world_obj=T_world_scene @ track.T_scene_obj,
        T_world_cam=T_world_scene @ T_scene_cam,
        T_world_scene=T_world_scene,
        grasp_frame=t_star,
        stage=stage,
        observed=hand.observed.copy(),
        hand_model=str(getattr(hand_model, "name", "unknown")),
        losses=losses,
        timings_s=timings,
        warnings=warnings,
        evidence_gate=evidence_record(inter, accepted_g),
        camera_track=camera.as_dict(),
        carry=None if carry is None else next_carry(carry, stamps, t_star, carried_t is not None, T_world_scene,
                                                    final_pose, final_transl),
    )
