"""Quality gates of a reconstruction: measures that say whether the input could support the result, documented
thresholds (``QualityConfig``), per-frame validity, and the ``quality`` block of summary.json.

A refusal beats a confident wrong answer. ``assess_quality`` measures, from the reconstruction's inputs and
outputs (no ROS):

- ``hand_coverage``: the fraction of the interaction frames (after the grasp frame t*; every frame when the object
  never moves) where the hand estimator saw the reconstructed hand. Frames it did not see are completed by a
  motion prior, which is a guess, not an observation.
- ``object_coverage``: the fraction of frames, from the first tracked one, with a valid object pose.
- ``mask_hand_overlap``: per frame with a detected hand (either side) and an object mask, the fraction of the hand's
  2D keypoints inside the object mask; the median over those frames. A mask that swallowed the hand (and the fused
  mesh built from it) has most keypoints inside.
- ``contact_pairs``: hand-object contact pairs the interaction stage found (``interaction/pairs``); a grasp with
  none is not supported by the images.
- ``mesh``: the posed object mesh against the object mask and the sensor depth on sampled tracked frames: the
  extent ratio (silhouette bounding-box diagonal / mask bounding-box diagonal, median), and the free-space
  violation: the fraction of the silhouette where the sensor sees more than ``free_space_tol_m`` behind the mesh
  surface, once the mesh's depth is aligned to the masked depth (median offset: a pose's depth error is not a
  wrong mesh) (a mesh larger than the object, or one that fused a hand that then moved away; needs depth). The masked
  depth's extent in the object frame is reported beside the mesh's.
- ``camera``: the optimizer's decision about the scene stage's camera track (static: snapped to one pose; moving:
  smoothed; with the noise, deviation, path and thresholds it was decided on; reisom_core.geometry.camera_track,
  configured by the optimizer's ``camera_track``) - reported, not gated. A result without that record (made before
  it existed) gets the decision measured here on the input track, with ``action: kept``.
- ``wrist_jump``: the largest excess of one frame-to-frame wrist step over the median step of its neighbours
  (two frames each side): a jump of 0.2 m in one frame amid steady motion is a failed fit or a switched hand, not
  motion; a fast but smooth reach is not a jump. The largest wrist speed is reported beside it.
- ``hand_choice``: which hand was reconstructed and why. The hand stage reports it (``details["hand_choice"]`` of
  the optimizer's RunReport: ``{"side", "reason", "confident"?, ...}``); without that report it is derived here
  from the detections (the side seen most often). ``confident: false`` from the hand stage fails the gate.

Each measure below (or above) its threshold adds a failed gate with a sentence naming it. ``reisom reconstruct``
exits with code 3 (``EXIT_POOR_QUALITY``) when any gate fails, unless ``--accept-poor`` is given; the block then
records ``accepted_poor: true`` and exports refuse the result unless it was accepted.

Per-frame validity (``frame_flags``, bit set = why the frame is not valid): the hand not observed within
``max_completed_gap_frames`` of the frame (a long completion), the object pose lost for longer than that around it
(a long interpolation), a wrist jump into the frame. ``frame_valid = flags == 0``.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from jaxtyping import Bool, Float, Int

from .geometry.camera_track import CameraTrackConfig, process_camera_track
from .types import STAGE_INTERACTION, PerceptionSequence, ReconstructionResult

EXIT_POOR_QUALITY = 3  # process exit code of a run whose quality gates failed (see README "Exit codes")
QUALITY_VERSION = 1

# frame_flags bits
FLAG_HAND_UNOBSERVED = 1  # the hand was completed far from any observation
FLAG_OBJECT_LOST = 2  # the object pose was interpolated far from any tracked pose
FLAG_WRIST_JUMP = 4  # the wrist jumped into this frame (step exceeds its neighbours' by max_wrist_jump_m)
FLAG_NAMES = {FLAG_HAND_UNOBSERVED: "hand_unobserved", FLAG_OBJECT_LOST: "object_lost",
              FLAG_WRIST_JUMP: "wrist_jump"}


@dataclass
class QualityConfig:
    """Thresholds of the quality gates (``--set quality.KEY=VALUE`` on ``reisom reconstruct``).

    The defaults are set on what a result needs to be usable, not tuned to a sequence: half of the interaction
    must be seen; the object tracked in most frames; a hand mostly outside the object's mask; at least one contact
    for a grasp; a posed mesh no larger than 1.5x the object's mask, solid where the sensor sees free space in
    at most 15 % of its silhouette; no wrist step 10 cm longer than the steps around it (3 m/s of sudden extra speed at 30 frames/s).
    """

    enabled: bool = True  # False: measure and report only, never fail
    min_hand_coverage: float = 0.5  # fraction of interaction frames with the reconstructed hand observed
    min_object_coverage: float = 0.5  # fraction of frames (from the first tracked) with a valid object pose
    max_mask_hand_overlap: float = 0.5  # median fraction of detected hand keypoints inside the object mask
    min_contact_pairs: int = 1  # when a grasp (t*) is reported and the contact term is on
    max_mesh_extent_ratio: float = 1.5  # posed mesh silhouette / object mask, bounding-box diagonals (median)
    max_free_space_violation: float = 0.15  # median fraction of the mesh silhouette where depth sees behind it
    free_space_tol_m: float = 0.02  # depth behind the mesh surface counted as seen-through
    max_wrist_jump_m: float = 0.1  # a wrist step this much longer than its neighbours' median step: a jump
    max_completed_gap_frames: int = 5  # a hand / object pose filled in farther than this from an observation: invalid
    mesh_frames: int = 16  # frames sampled for the mesh/depth comparison (evenly over the tracked frames)
    min_frames_for_ratio: int = 3  # a coverage / overlap over fewer frames than this is not judged


@dataclass
class QualityInputs:
    """What the measures need besides the sequence and the result (all optional)."""

    losses: dict[str, float] = field(default_factory=dict)
    detections: list[list[tuple[str, bool, np.ndarray | None]]] | None = None  # per frame: (side, valid, kp2d)
    depth_m: list[Float[np.ndarray, "H W"] | None] | None = None  # sensor depth per frame (None: none)
    hand_choice: dict[str, Any] | None = None  # the hand stage's choice, when it reports one


@dataclass
class QualityReport:
    """The measures, the failed gates and the per-frame flags."""

    measures: dict[str, Any]
    failures: list[dict[str, str]]  # [{"gate": name, "reason": sentence}]
    frame_flags: Int[np.ndarray, "T"]
    enabled: bool = True
    accepted_poor: bool = False

    @property
    def passed(self) -> bool:
        return not self.failures

    @property
    def frame_valid(self) -> Bool[np.ndarray, "T"]:
        return self.frame_flags == 0

    def as_dict(self) -> dict[str, Any]:
        """The ``quality`` block of summary.json."""
        flags = self.frame_flags
        invalid = {name: int(((flags & bit) != 0).sum()) for bit, name in FLAG_NAMES.items()}
        return {"version": QUALITY_VERSION, "passed": self.passed, "gates_enabled": self.enabled,
                "accepted_poor": self.accepted_poor, "failures": list(self.failures), "measures": self.measures,
                "valid_frames": int((flags == 0).sum()), "num_frames": int(flags.size),
                "invalid_frames_by_reason": invalid}

    def console_lines(self) -> list[str]:
        """The block as the console shows it: one line per measure, failed gates marked."""
        m = self.measures
        failed = {f["gate"] for f in self.failures}

        def mark(*gates: str) -> str:
            return "FAIL" if failed & set(gates) else "ok  "

        hc, oc, ov, cp = m["hand_coverage"], m["object_coverage"], m["mask_hand_overlap"], m["contact_pairs"]
        me, cam, ws, ch = m["mesh"], m["camera"], m["wrist_jump"], m["hand_choice"]

        def pct(x: float | None) -> str:
            return "n/a" if x is None else f"{100 * x:.1f} %"

        lines = [
            f"quality: {'passed' if self.passed else ('POOR, accepted (--accept-poor)' if self.accepted_poor else 'POOR')}"
            f"{'' if self.enabled else ' (gates disabled)'}; {int((self.frame_flags == 0).sum())} of "
            f"{self.frame_flags.size} frames valid",
            f"  {mark('hand_choice')} hand: {ch.get('side')} - {ch.get('reason', '')}",
            f"  {mark('hand_coverage')} hand coverage of the interaction: {pct(hc['value'])} "
            f"({hc['observed_frames']}/{hc['interaction_frames']} frames)",
            f"  {mark('object_coverage')} object track coverage: {pct(oc['value'])}",
            f"  {mark('mask_hand_overlap')} mask-hand overlap: {pct(ov['median'])} of hand keypoints in the mask "
            f"(median over {ov['frames']} frames)",
            f"  {mark('contact_pairs')} contact pairs: {cp['pairs']} (grasp frame {hc['grasp_frame']})",
            f"  {mark('mesh_extent', 'mesh_free_space')} object mesh {_cm(me['mesh_extent_m'])} cm ({me['source']}): "
            f"{me['extent_ratio']}x the mask's extent, sensor sees through {pct(me['free_space_violation'])}",
            f"  {mark('wrist_jump')} wrist: largest jump {round(1000 * (ws['max_excess_m'] or 0))} mm over its "
            f"neighbours (frame {ws['at_frame']}, step {round(1000 * (ws['step_m'] or 0))} mm); max speed "
            f"{ws['max_speed_m_s']} m/s",
            f"  info camera: {'static' if cam['static'] else 'moving'}, {cam.get('action', 'kept')} (at most "
            f"{cam['max_displacement_m']} m from its first pose, path {cam['path_m']} m -> {cam.get('path_out_m')} m, "
            f"rotation {cam['max_rotation_deg']} deg, noise {cam.get('noise_m')} m)",
        ]
        return lines

    def message(self) -> str:
        """One sentence per failed gate, and the way out."""
        lines = [f"  - {f['gate']}: {f['reason']}" for f in self.failures]
        return ("the result is below the quality gates:\n" + "\n".join(lines) +
                "\nthe result directory holds it for inspection (summary.json 'quality'); rerun with --accept-poor "
                "to accept a poor result (flagged in summary.json), or --set quality.<threshold>=... to change a "
                "threshold")


def _round(x: float | None, nd: int = 4) -> float | None:
    return None if x is None or not np.isfinite(x) else round(float(x), nd)


def interaction_frames(result: ReconstructionResult) -> Int[np.ndarray, "N"]:
    """Frames of the interaction stage (after t*), or every frame when no grasp was found."""
    stage = np.asarray(result.stage)
    idx = np.flatnonzero(stage == STAGE_INTERACTION)
    return idx if idx.size else np.arange(result.num_frames)


def hand_choice_from_detections(detections: list[list[tuple[str, bool, Any]]] | None, side: str) -> dict[str, Any]:
    """The hand choice when the hand stage reported none: the counts per side and the majority rule."""
    counts = {"right": 0, "left": 0}
    for per in detections or []:
        for s in {s for s, valid, _ in per if valid}:
            counts[s] = counts.get(s, 0) + 1
    other = "left" if side == "right" else "right"
    reason = (f"the side detected in most frames ({side} {counts.get(side, 0)}, {other} {counts.get(other, 0)} "
              f"of {len(detections or [])}); the hand stage gave no reason")
    return {"side": side, "reason": reason, "detections_per_side": counts, "source": "majority of detections"}


def _camera_record(seq: PerceptionSequence, result: ReconstructionResult) -> dict[str, Any]:
    """The optimizer's camera-track decision, or (a result without one) the decision measured on the input track,
    not applied."""
    if result.camera_track:
        return dict(result.camera_track)
    _, decision = process_camera_track(np.asarray(seq.T_scene_cam, dtype=np.float64),
                                       np.asarray(seq.stamps_s, dtype=np.float64), CameraTrackConfig(enabled=False))
    return decision.as_dict()


def _wrist(result: ReconstructionResult) -> np.ndarray:
    if result.hand.joints is not None:
        return np.asarray(result.hand.joints, dtype=np.float64)[:, 0]
    return np.asarray(result.hand.transl, dtype=np.float64)


def _wrist_steps(result: ReconstructionResult) -> tuple[np.ndarray, np.ndarray]:
    """(T,) step length into each frame (m; 0 for frame 0) and its excess over the median of the neighbouring
    steps (two each side)."""
    w = _wrist(result)
    step = np.zeros(len(w))
    if len(w) > 1:
        step[1:] = np.nan_to_num(np.linalg.norm(np.diff(w, axis=0), axis=1))
    excess = np.zeros(len(w))
    for t in range(1, len(w)):
        near = [step[i] for i in range(max(1, t - 2), min(len(w), t + 3)) if i != t]
        excess[t] = step[t] - (float(np.median(near)) if near else 0.0)
    return step, excess


def _wrist_speeds(result: ReconstructionResult) -> np.ndarray:
    """(T,) speed into each frame (m/s; 0 for frame 0)."""
    w = _wrist(result)
    out = np.zeros(len(w))
    if len(w) > 1:
        dt = np.diff(np.asarray(result.stamps_s, dtype=np.float64))
        dt = np.where(dt > 0, dt, np.nan)
        out[1:] = np.nan_to_num(np.linalg.norm(np.diff(w, axis=0), axis=1) / dt, nan=0.0)
    return out


def _mask_hand_overlap(masks: np.ndarray | None, detections, cfg: QualityConfig) -> dict[str, Any]:
    if masks is None or detections is None:
        return {"median": None, "max": None, "frames": 0}
    H, W = masks.shape[1:]
    per_frame = []
    for t, per in enumerate(detections[:len(masks)]):
        if not masks[t].any():
            continue
        kps = [kp for _, valid, kp in per if valid and kp is not None]
        if not kps:
            continue
        kp = np.concatenate(kps)
        kp = kp[np.isfinite(kp).all(1)]
        u, v = np.round(kp[:, 0]).astype(int), np.round(kp[:, 1]).astype(int)
        inside = (u >= 0) & (u < W) & (v >= 0) & (v < H)
        if inside.sum() < 3:
            continue
        per_frame.append(float(masks[t][v[inside], u[inside]].mean()))
    if not per_frame:
        return {"median": None, "max": None, "frames": 0}
    return {"median": _round(float(np.median(per_frame))), "max": _round(float(np.max(per_frame))),
            "frames": len(per_frame)}


def _bbox_diag(mask: np.ndarray) -> float:
    vv, uu = np.nonzero(mask)
    return float(np.hypot(np.ptp(uu) + 1, np.ptp(vv) + 1)) if len(uu) else 0.0


def mesh_sample_frames(seq: PerceptionSequence, cfg: QualityConfig) -> list[int]:
    """The frames the mesh is compared on: up to ``cfg.mesh_frames``, evenly over the tracked frames with a mask."""
    if seq.masks is None:
        return []
    valid = np.asarray(seq.obj.valid, dtype=bool)
    usable = [t for t in range(seq.num_frames) if valid[t] and seq.masks[t].sum() >= 20]
    if not usable:
        return []
    pick = np.unique(np.linspace(0, len(usable) - 1, min(cfg.mesh_frames, len(usable))).round().astype(int))
    return [usable[i] for i in pick]


def _mesh_vs_depth(seq: PerceptionSequence, depth: list | None, cfg: QualityConfig) -> dict[str, Any]:
    """The posed mesh against the object mask and the sensor depth on sampled tracked frames: the extent ratio
    (silhouette bounding-box diagonal / mask bounding-box diagonal, median), the free-space violation (median), and
    for the record the masked depth's extent in the object frame (5-95 % per axis, points within 0.3 m of the
    mask's median depth)."""
    from .geometry.camera import depth_to_points
    from .geometry.rasterize import render_depth_posed, render_mask
    from .geometry.raycast import MeshRaycaster
    from .geometry.se3 import transform_points

    v = np.asarray(seq.obj.vertices_obj, dtype=np.float64)
    f = np.asarray(seq.obj.faces, dtype=np.int64)
    ext_mesh = v.max(0) - v.min(0)
    out: dict[str, Any] = {"mesh_extent_m": [_round(x) for x in ext_mesh], "source": seq.obj.source,
                           "extent_ratio": None, "masked_depth_extent_m": None, "free_space_violation": None,
                           "frames": 0}
    frames = mesh_sample_frames(seq, cfg)
    if not frames:
        return out
    caster = MeshRaycaster(v, f) if depth is not None else None
    ratios, pts_obj, violations = [], [], []
    for t in frames:
        T_cam_obj = np.asarray(seq.obj.T_cam_obj[t], dtype=np.float64)
        sil = render_mask(transform_points(T_cam_obj, v), f, seq.intrinsics)
        mask_diag = _bbox_diag(seq.masks[t])
        if sil.any() and mask_diag > 0:
            ratios.append(_bbox_diag(sil) / mask_diag)
        if caster is None or t >= len(depth) or depth[t] is None:
            continue
        d = np.asarray(depth[t], dtype=np.float64)
        md = d[seq.masks[t] & np.isfinite(d) & (d > 0)]
        if md.size:
            near = seq.masks[t] & (np.abs(d - np.median(md)) < 0.3)
            p, _, _ = depth_to_points(d.astype(np.float32), seq.intrinsics, np.linalg.inv(T_cam_obj), mask=near,
                                      stride=2)
            pts_obj.append(p)
        rendered, hit = render_depth_posed(caster, T_cam_obj, seq.intrinsics, mask=sil)
        seen = hit & np.isfinite(d) & (d > 0)
        both = seen & seq.masks[t]
        if seen.sum() >= 20 and both.sum() >= 10:
            # the pose's depth error is not the mesh's: align the mesh's front to the masked depth first
            offset = float(np.median(d[both] - rendered[both]))
            violations.append(float((d[seen] > rendered[seen] + offset + cfg.free_space_tol_m).mean()))
    out["frames"] = len(frames)
    if ratios:
        out["extent_ratio"] = _round(float(np.median(ratios)), 3)
    if violations:
        out["free_space_violation"] = _round(float(np.median(violations)))
    if pts_obj and sum(len(p) for p in pts_obj):
        P = np.concatenate(pts_obj)
        out["masked_depth_extent_m"] = [_round(x) for x in np.percentile(P, 95, 0) - np.percentile(P, 5, 0)]
    return out


def _far_from(valid: np.ndarray, max_gap: int) -> np.ndarray:
    """(T,) True where the nearest True of ``valid`` is more than ``max_gap`` frames away (all True if none)."""
    idx = np.flatnonzero(valid)
    if idx.size == 0:
        return np.ones(valid.size, dtype=bool)
    return np.abs(np.arange(valid.size)[:, None] - idx[None, :]).min(1) > max_gap


def frame_flags(seq: PerceptionSequence, result: ReconstructionResult, cfg: QualityConfig,
                excess: np.ndarray | None = None) -> Int[np.ndarray, "T"]:
    """Per-frame validity bits (0 = valid): see the module docstring."""
    T = result.num_frames
    flags = np.zeros(T, dtype=np.int64)
    flags[_far_from(np.asarray(result.observed, dtype=bool), cfg.max_completed_gap_frames)] |= FLAG_HAND_UNOBSERVED
    flags[_far_from(np.asarray(seq.obj.valid, dtype=bool), cfg.max_completed_gap_frames)] |= FLAG_OBJECT_LOST
    excess = _wrist_steps(result)[1] if excess is None else excess
    flags[excess > cfg.max_wrist_jump_m] |= FLAG_WRIST_JUMP
    return flags


def assess_quality(seq: PerceptionSequence, result: ReconstructionResult, inputs: QualityInputs | None = None,
                   config: QualityConfig | None = None) -> QualityReport:
    """Measure the result against the gates (see the module docstring)."""
    cfg = config or QualityConfig()
    inputs = inputs or QualityInputs()
    T = result.num_frames
    m: dict[str, Any] = {}
    fails: list[dict[str, str]] = []

    def fail(gate: str, reason: str) -> None:
        fails.append({"gate": gate, "reason": reason})

    side = result.hand.side
    # which hand and why
    choice = dict(inputs.hand_choice) if inputs.hand_choice else hand_choice_from_detections(inputs.detections, side)
    choice.setdefault("side", side)
    m["hand_choice"] = choice
    if choice.get("confident") is False:
        fail("hand_choice", f"the hand stage is not confident which hand manipulates the object: "
                            f"{choice.get('reason', 'no reason given')}")

    # hand coverage of the interaction
    inter = interaction_frames(result)
    observed = np.asarray(result.observed, dtype=bool)
    seen = int(observed[inter].sum())
    cov = seen / max(1, inter.size)
    m["hand_coverage"] = {"value": _round(cov), "observed_frames": seen, "interaction_frames": int(inter.size),
                          "observed_frames_all": int(observed.sum()), "side": side,
                          "grasp_frame": result.grasp_frame}
    if cov < cfg.min_hand_coverage:
        fail("hand_coverage", f"the {side} hand was seen in {seen} of the {inter.size} interaction frames "
                              f"({100 * cov:.1f} % < {100 * cfg.min_hand_coverage:.0f} %): the rest is a motion "
                              f"prior's guess, not an observation")

    # object-track coverage
    ov = np.asarray(seq.obj.valid, dtype=bool)
    first = int(np.argmax(ov)) if ov.any() else 0
    span = max(1, T - first)
    ocov = float(ov[first:].sum()) / span if ov.any() else 0.0
    m["object_coverage"] = {"value": _round(ocov), "tracked_frames": int(ov.sum()), "from_frame": first,
                            "frames": span}
    if ocov < cfg.min_object_coverage:
        fail("object_coverage", f"the object pose was tracked in {int(ov[first:].sum())} of {span} frames from "
                                f"frame {first} ({100 * ocov:.1f} % < {100 * cfg.min_object_coverage:.0f} %)")

    # mask-hand overlap
    ovl = _mask_hand_overlap(seq.masks, inputs.detections, cfg)
    m["mask_hand_overlap"] = ovl
    if ovl["median"] is not None and ovl["frames"] >= cfg.min_frames_for_ratio \
            and ovl["median"] > cfg.max_mask_hand_overlap:
        fail("mask_hand_overlap", f"the object mask covers {100 * ovl['median']:.0f} % of the detected hand's "
                                  f"keypoints (median over {ovl['frames']} frames, > "
                                  f"{100 * cfg.max_mask_hand_overlap:.0f} %): the mask (and a mesh fused from it) "
                                  f"holds the hand")

    # contact pairs
    pairs = inputs.losses.get("interaction/pairs")
    frames_c = inputs.losses.get("interaction/frames_with_contacts")
    m["contact_pairs"] = {"pairs": None if pairs is None else int(pairs),
                          "frames_with_contacts": None if frames_c is None else int(frames_c)}
    if result.grasp_frame is not None and pairs is not None and pairs < cfg.min_contact_pairs:
        fail("contact_pairs", f"a grasp is reported at frame {result.grasp_frame} but the interaction stage found "
                              f"{int(pairs)} hand-object contact pairs (< {cfg.min_contact_pairs}): the hand is "
                              f"not where the object is")

    # mesh extent vs masked depth
    mesh = _mesh_vs_depth(seq, inputs.depth_m, cfg)
    m["mesh"] = mesh
    if mesh["extent_ratio"] is not None and mesh["extent_ratio"] > cfg.max_mesh_extent_ratio:
        fail("mesh_extent", f"the posed object mesh ({_cm(mesh['mesh_extent_m'])} cm) is {mesh['extent_ratio']:.2f}x "
                            f"the extent of the object's mask (median over {mesh['frames']} frames, > "
                            f"{cfg.max_mesh_extent_ratio:.2f}x; masked depth "
                            f"{_cm(mesh['masked_depth_extent_m'])} cm): it holds more than the object")
    fsv = mesh["free_space_violation"]
    if fsv is not None and fsv > cfg.max_free_space_violation:
        fail("mesh_free_space", f"the sensor sees through {100 * fsv:.0f} % of the posed mesh's silhouette "
                                f"(> {100 * cfg.max_free_space_violation:.0f} %): the mesh "
                                f"({_cm(mesh['mesh_extent_m'])} cm) is larger than the object or badly posed")

    # camera
    m["camera"] = _camera_record(seq, result)

    # wrist speed
    speeds = _wrist_speeds(result)
    step, excess = _wrist_steps(result)
    k = int(np.argmax(excess)) if excess.size else 0
    m["wrist_jump"] = {"max_excess_m": _round(float(excess[k]) if excess.size else 0.0), "at_frame": k,
                       "step_m": _round(float(step[k]) if step.size else 0.0),
                       "frames_over": int((excess > cfg.max_wrist_jump_m).sum()),
                       "max_speed_m_s": _round(float(speeds.max()) if speeds.size else 0.0, 3)}
    if excess.size and excess[k] > cfg.max_wrist_jump_m:
        fail("wrist_jump", f"the reconstructed wrist jumps {1000 * step[k]:.0f} mm into frame {k}, "
                           f"{1000 * excess[k]:.0f} mm more than the steps around it (> "
                           f"{1000 * cfg.max_wrist_jump_m:.0f} mm)")

    flags = frame_flags(seq, result, cfg, excess)
    report = QualityReport(measures=m, failures=fails if cfg.enabled else [], frame_flags=flags,
                           enabled=cfg.enabled)
    if not cfg.enabled:
        m["failures_if_enabled"] = fails
    return report


def quality_inputs_from_bags(seq: PerceptionSequence, result_bag: str | Path, input_bag: str | Path | None,
                             details: dict[str, Any] | None, cfg: QualityConfig) -> QualityInputs:
    """QualityInputs of a ``reisom reconstruct`` run: the optimizer's losses and hand choice (its RunReport
    details), every hand detection recorded in result.mcap, and the sensor depth of the sampled frames from the
    input bag (when it has depth)."""
    from .io.sequence_bag import read_depth_at, read_hand_detections

    details = details or {}
    hands = read_hand_detections(result_bag, seq.stamps_s)
    detections = [[(h.side, bool(h.valid), h.keypoints_2d) for h in per] for per in hands]
    depth = None
    frames = mesh_sample_frames(seq, cfg)
    if input_bag is not None and frames:
        depth = read_depth_at(input_bag, seq.stamps_s, frames)
    losses = {k: float(v) for k, v in dict(details.get("losses", {})).items() if isinstance(v, (int, float))}
    choice = details.get("hand_choice")
    return QualityInputs(losses=losses, detections=detections, depth_m=depth,
                         hand_choice=dict(choice) if isinstance(choice, dict) else None)


def _cm(ext: list | None) -> str:
    if not ext:
        return "?"
    return "x".join(f"{100 * x:.0f}" for x in ext)


__all__ = ["EXIT_POOR_QUALITY", "FLAG_HAND_UNOBSERVED", "FLAG_NAMES", "FLAG_OBJECT_LOST", "FLAG_WRIST_JUMP",
           "QualityConfig", "QualityInputs", "QualityReport", "assess_quality", "frame_flags",
           "hand_choice_from_detections", "interaction_frames", "mesh_sample_frames", "quality_inputs_from_bags"]
