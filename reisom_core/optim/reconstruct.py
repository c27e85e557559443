"""``reconstruct``: the paper's pipeline from a PerceptionSequence to a scene-aligned hand trajectory (3.3).

Order: validate -> split the stages (t*) on the object trajectory in the scene frame -> stationary mean / One-Euro
object trajectory -> object SDF grid (once) -> hand observations into the scene frame -> interaction stage
(frames t*+1..T-1: contacts, L_con + L_sdf + L_sm + L_reg) -> grasping stage (frames 0..t*: alignment to t*+1,
motion completion, L_sdf + L_sm + L_reg) -> everything expressed in the object-centred, z-up ``world`` frame.
"""

from __future__ import annotations

import contextlib
import time
from collections.abc import Callable

import numpy as np
import torch

from reisom_core.errors import InputError
from reisom_core.geometry import se3
from reisom_core.types import (
    STAGE_GRASPING,
    STAGE_INTERACTION,
    HandTrajectory,
    PerceptionSequence,
    ReconstructionResult,
)

from .config import MotionPriorConfig, ReconstructConfig
from .continuity import unwrap_hand_pose
from .contacts import ContactPairs, match_contacts
from .fast_hand import FastHand, farthest_point_subset
from .grasping import align_and_complete, optimize_grasping
from .interaction import global_contact_offset, optimize_interaction
from .motion_prior import KinematicCompletion, MotionContext, build_motion_prior
from .object_frame_init import smooth_hand_in_object_frame
from .object_trajectory import fill_invalid_poses, smooth_object_trajectory
from .stage_split import split_stages
from .world_frame import world_from_scene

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


def _forward_np(hand_model, pose, betas, transl, normals: bool = False):
    dt = hand_model.v_template.dtype
    with torch.no_grad():
        out = hand_model(torch.as_tensor(pose, dtype=dt), torch.as_tensor(betas, dtype=dt),
                         torch.as_tensor(transl, dtype=dt))
        v = out.vertices.double().numpy()
        n = hand_model.vertex_normals(out.vertices).double().numpy() if normals else None
        j = out.joints.double().numpy()
    return v, n, j


@contextlib.contextmanager
def _threads(n: int):
    if n <= 0:
        yield
        return
    old = torch.get_num_threads()
    torch.set_num_threads(n)
    try:
        yield
    finally:
        torch.set_num_threads(old)


def reconstruct(
    sequence: PerceptionSequence,
    config: ReconstructConfig | None = None,
    hand_model: torch.nn.Module | None = None,
    progress: ProgressFn | None = None,
) -> ReconstructionResult:
    """Run the two-stage optimization on one sequence; see the module docstring. Raises InputError on bad input.

    ``hand_model`` defaults to ``load_hand_model(sequence.hand.side)`` (MANO when its files are found, else the
    open hand). ``progress(stage, step, total)`` is called during both optimizations ("interaction",
    "grasping"). The result's ``losses`` hold, per stage ("interaction/...", "grasping/..."), the final
    unweighted terms (con, sdf, sm, reg: only those enabled), the weighted ``total``, their ``initial_*`` values
    (after the contact-closing initialization), ``steps`` run, and for the interaction stage the number of
    contact ``pairs`` and ``frames_with_contacts``. ``timings_s``: split_s, sdf_s, contacts_s, interaction_s,
    grasping_s, total_s. ``warnings`` say what was completed, interpolated or not found (no grasp, lost poses,
    frames without the hand, the world frame's fallback).
    """
    config = config or ReconstructConfig()
    t_start = time.perf_counter()
    timings: dict[str, float] = {}
    warnings: list[str] = []
    losses: dict[str, float] = {}
    validate_sequence(sequence)
    from reisom_core.geometry.sdf import SdfGrid
    from reisom_core.hand import load_hand_model
    from reisom_core.hand.frames import transform_hand_params

    if hand_model is None:
        hand_model = load_hand_model(sequence.hand.side, dtype=getattr(torch, config.dtype))
    if getattr(hand_model, "side", sequence.hand.side) != sequence.hand.side:
        raise InputError(f"hand model is a {hand_model.side} hand but the sequence's hand is {sequence.hand.side}")
    dtype = hand_model.v_template.dtype
    dev = config.device
    T = sequence.num_frames
    h, o = sequence.hand, sequence.obj
    observed = np.asarray(h.valid, dtype=bool)
    betas = np.asarray(h.betas, dtype=np.float64)
    T_scene_cam = np.asarray(sequence.T_scene_cam, dtype=np.float64)
    T_cam_scene = se3.invert_T(T_scene_cam)

    # --- stage split and object trajectory (scene frame)
    t0 = time.perf_counter()
    obj_valid = np.asarray(o.valid, dtype=bool)
    T_cam_obj_in = np.where(obj_valid[:, None, None], np.asarray(o.T_cam_obj, dtype=np.float64), np.eye(4))
    T_scene_obj_raw = fill_invalid_poses(T_scene_cam @ T_cam_obj_in, obj_valid)
    split = split_stages(T_scene_obj_raw, obj_valid, config.stage_split)  # warns about lost poses itself
    warnings.extend(split.warnings)
    t_star = split.grasp_frame
    T_scene_obj = smooth_object_trajectory(T_scene_obj_raw, t_star, config.one_euro, sequence.stamps_s)
    T_obj_scene = se3.invert_T(T_scene_obj)
    T_cam_obj = T_cam_scene @ T_scene_obj
    timings["split_s"] = time.perf_counter() - t0

    # --- object SDF grid, once
    t0 = time.perf_counter()
    obj_v = np.asarray(o.vertices_obj, dtype=np.float64)
    obj_f = np.asarray(o.faces, dtype=np.int64)
    grid = SdfGrid.from_mesh(obj_v, obj_f, resolution=config.sdf_resolution, padding_m=config.sdf_padding_m)
    sdf = grid.sample
    timings["sdf_s"] = time.perf_counter() - t0

    # --- hand observations in the scene frame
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
    if config.object_relative_hand:
        # hand and object come from the same image: relative to the raw object pose the camera-pose estimate's
        # error cancels; carried by the processed object trajectory instead of the camera trajectory
        pose_sc, transl_sc = smooth_hand_in_object_frame(pose_sc, transl_sc, observed, root,
                                                         se3.invert_T(T_scene_obj_raw), T_scene_obj,
                                                         config.object_relative_sigma_frames)
        pose_sc[obs_idx] = unwrap_hand_pose(pose_sc[obs_idx])

    ids = farthest_point_subset(hand_model.v_template, config.sdf_hand_vertices,
                                torch.cat([hand_model.contact_vertex_ids, hand_model.fingertip_vertex_ids]))
    fast = FastHand(hand_model, torch.as_tensor(betas, dtype=dtype), vertex_ids=ids)

    final_pose = pose_sc.copy()
    final_transl = transl_sc.copy()
    hold = KinematicCompletion(MotionPriorConfig(approach_distance_m=0.0, relax_fingers=0.0))

    # --- interaction stage
    anchor_pose = anchor_transl = anchor_estimate = None
    with _threads(config.num_threads):
        if t_star is not None:
            t0 = time.perf_counter()
            I = np.arange(t_star + 1, T)
            obs_I = observed[I]
            if obs_I.any():
                p0, tr0 = hold.complete(obs_I, pose_sc[I], transl_sc[I])
                p0 = unwrap_hand_pose(p0)
            else:
                near = int(np.flatnonzero(observed)[-1])
                warnings.append(f"hand not observed in any interaction frame: initialised from frame {near}")
                p0 = np.repeat(pose_sc[near][None], I.size, 0)
                tr0 = np.repeat(transl_sc[near][None], I.size, 0)
            if config.interaction.object_frame_sigma_frames > 0:
                # smoothed relative to the processed object trajectory (relative to the raw object poses, which
                # cancels the camera-pose error, moved the grasp anchor with the One-Euro lag: MRPE 31 vs 12 mm
                # on the synthetic DexYCB-like seed 1000)
                p0, tr0 = smooth_hand_in_object_frame(p0, tr0, obs_I, root, T_obj_scene[I],
                                                      T_scene_obj[I], config.interaction.object_frame_sigma_frames)
                p0 = unwrap_hand_pose(p0)
            cand = hand_model.contact_vertex_ids.cpu().numpy()
            from reisom_core.geometry.raycast import MeshRaycaster

            caster = MeshRaycaster(obj_v, obj_f)

            def match(pose_scene: np.ndarray, transl_scene: np.ndarray, max_dist: float | None = None) -> ContactPairs:
                pc, tc = transform_hand_params(pose_scene, transl_scene, root, T_cam_scene[I])
                v, n, _ = _forward_np(hand_model, np.asarray(pc), betas, np.asarray(tc), normals=True)
                use = np.flatnonzero(obs_I)  # contacts only where the estimator saw the hand
                pairs = match_contacts(v[use], n[use], cand, obj_v, obj_f, T_cam_obj[I][use], sequence.intrinsics,
                                       config.contacts.side_rule,
                                       config.contacts.max_pair_distance_m if max_dist is None else max_dist, caster,
                                       config.contacts.consensus_m)
                return ContactPairs(use[pairs.frame], pairs.vertex, pairs.point_obj, pairs.front)

            tr_est = tr0
            ic, cc = config.interaction, config.contacts
            if ic.losses.con and ic.contact_init and ic.contact_init_mode == "global" \
                    and cc.init_pair_distance_m > cc.max_pair_distance_m:
                # wide first matching -> one sequence-level offset -> the real matching around the shifted hand
                wide = match(p0, tr0, cc.init_pair_distance_m)
                if wide.num_pairs:
                    with torch.no_grad():
                        off = global_contact_offset(fast, torch.as_tensor(p0, dtype=dtype, device=dev),
                                                    torch.as_tensor(tr0, dtype=dtype, device=dev), T_obj_scene[I], wide)
                    tr0 = tr0 + off[None]
                    losses["interaction/global_offset_m"] = float(np.linalg.norm(off))
            pairs = match(p0, tr0) if config.interaction.losses.con else ContactPairs.empty()
            timings["contacts_s"] = time.perf_counter() - t0
            if config.interaction.losses.con and pairs.num_pairs == 0:
                warnings.append("no hand-object contact candidates fell on the object in the interaction stage")
            res = optimize_interaction(
                fast, p0, tr0, p0, obs_I, T_obj_scene[I], sdf if config.interaction.losses.sdf else None,
                pairs, config.interaction, config.loss_shape,
                rematch=match if config.contacts.rematch_contacts else None,
                rematch_every=config.contacts.rematch_every, progress=progress, dtype=dtype, device=dev)
            final_pose[I] = res.hand_pose
            final_transl[I] = res.transl
            anchor_pose, anchor_transl = res.hand_pose[0], res.transl[0]
            anchor_estimate = tr_est[0] if (config.grasping.alignment == "correction" and obs_I[0]) else None
            for k, val in res.losses.items():
                losses[f"interaction/{k}"] = val
            for k, val in res.initial_losses.items():
                losses[f"interaction/initial_{k}"] = val
            losses["interaction/steps"] = float(res.report.steps)
            timings["interaction_s"] = time.perf_counter() - t0

        # --- grasping stage
        t0 = time.perf_counter()
        G = np.arange(0, (t_star + 1) if t_star is not None else T)
        obs_G = observed[G]
        prior = build_motion_prior(config.motion_prior, MotionContext(T_scene_cam, h.side, sequence.scene_points))
        if obs_G.any() or anchor_transl is not None:
            first = int(np.flatnonzero(observed)[0])
            approach_dir = transl_sc[first] - T_scene_cam[first, :3, 3]
            gp, gt, w = align_and_complete(pose_sc[G], transl_sc[G], obs_G, prior, anchor_pose, anchor_transl,
                                           approach_dir, anchor_estimate)
            warnings.extend(w)
            # continuity towards the fixed anchor: unwrap backwards from frame t*+1
            gp = unwrap_hand_pose(np.concatenate([anchor_pose[None], gp[::-1]]))[1:][::-1].copy() \
                if anchor_pose is not None else unwrap_hand_pose(gp)
            res_g = optimize_grasping(
                fast, gp, gt, T_obj_scene[0], sdf if config.grasping.losses.sdf else None,
                config.grasping, anchor_pose, anchor_transl, config.loss_shape, progress, dtype, dev)
            final_pose[G] = res_g.hand_pose
            final_transl[G] = res_g.transl
            for k, val in res_g.losses.items():
                losses[f"grasping/{k}"] = val
            for k, val in res_g.initial_losses.items():
                losses[f"grasping/initial_{k}"] = val
            losses["grasping/steps"] = float(res_g.report.steps)
        timings["grasping_s"] = time.perf_counter() - t0

    # --- world frame
    T_world_scene, w = world_from_scene(T_scene_cam[0], T_scene_obj[0, :3, 3], sequence.scene_points, config.world)
    warnings.extend(w)
    pose_w, transl_w = transform_hand_params(final_pose, final_transl, root, T_world_scene)
    pose_w = np.asarray(pose_w, dtype=np.float64)
    transl_w = np.asarray(transl_w, dtype=np.float64)
    _, _, joints_w = _forward_np(hand_model, pose_w, betas, transl_w)
    stage = np.full(T, STAGE_GRASPING, dtype=np.int64)
    if t_star is not None:
        stage[t_star + 1 :] = STAGE_INTERACTION
    timings["total_s"] = time.perf_counter() - t_start
    return ReconstructionResult(
        stamps_s=np.asarray(sequence.stamps_s, dtype=np.float64).copy(),
        hand=HandTrajectory(h.side, pose_w, betas.copy(), transl_w, frame="world", joints=joints_w),
        T_world_obj=T_world_scene @ T_scene_obj,
        T_world_cam=T_world_scene @ T_scene_cam,
        T_world_scene=T_world_scene,
        grasp_frame=t_star,
        stage=stage,
        observed=observed.copy(),
        hand_model=str(getattr(hand_model, "name", "unknown")),
        losses=losses,
        timings_s=timings,
        warnings=warnings,
    )
