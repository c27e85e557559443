"""The evidence gate (not in the paper): how far the contacts may move the estimated hand in one sequence.

The interaction stage corrects the hand estimator's depth error by one sequence-level offset d, the geometric
median over every contact pair of (object point - hand vertex) in the scene frame. Where the evidence for d is
weak, applying it makes the hand worse than its input: few frames with contacts, pairs that disagree from frame
to frame (wrong surfaces, a wrong object pose), a noisy object track, or an input that already touches the object
(d within its own uncertainty). The gate applies w d with

    w = |d|^2 / (|d|^2 + (z sigma)^2),   sigma^2 = sigma_pairs^2 + sigma_track^2 + floor^2,

sigma_pairs = the robust scatter of the per-frame offsets (with a per-frame floor) / sqrt(frames with contacts), sigma_track = the RMS
distance between the raw and the processed object positions over the interaction frames (the track's noise and
lag move every contact point with it), floor = the contact model's resolution; w = 0 with fewer than
``min_frames_with_contacts`` frames. A shrinkage estimator: a clear offset (|d| >> z sigma) passes whole, one
inside its noise is mostly withheld. The interaction objective holds no translation, so its L_con would close
a withheld offset anyway: the stage's own global translation is kept to the same fraction w (as far as taking it
back adds no penetration; ``EvidenceGateConfig.limit_optimized_offset``) and L_con weighed by w. The record also
carries the surface check's and the release check's outcomes (``optim.surface_check``).
``EvidenceDecision.as_dict`` is summary.json's ``evidence_gate`` block.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np
from jaxtyping import Float, Int

from .config import EvidenceGateConfig


@dataclass(frozen=True)
class EvidenceDecision:
    """The gate's decision for one sequence (metres)."""

    decision: str  # "contacts" (w >= 0.9), "partial", "input" (w <= 0.1), "off" (gate disabled), "no contacts",
    # "surface" (the surface check lowered w below the gate's, to > 0.1; "input" when to <= 0.1)
    weight: float  # w: the fraction of the contact offset applied
    offset_m: float  # |d|, the offset the contacts ask for
    applied_offset_m: float  # |w d|
    sigma_m: float  # its uncertainty sigma
    sigma_pairs_m: float
    sigma_track_m: float
    frames: int  # interaction frames
    frames_with_contacts: int
    pairs: int
    reason: str
    # the surface check's outcome (optim.surface_check.SurfaceCheck.as_dict) when it ran; ``weight`` is then
    # min(the gate's weight, its fraction) and ``gate_weight`` the gate's own
    surface: dict | None = None
    gate_weight: float | None = None
    release: dict | None = None  # the release check's outcome (optim.surface_check.Release.as_dict)
    # the interaction stage's own global translation beyond its start (|mean over observed frames|) and how much of
    # it was kept (EvidenceGateConfig.limit_optimized_offset: the gate's fraction, unless taking it back penetrates)
    optimized_offset_m: float | None = None
    optimized_offset_applied_m: float | None = None

    @property
    def surface_limited(self) -> bool:
        """The surface check lowered the gate's weight."""
        return self.gate_weight is not None and self.weight < self.gate_weight - 1e-9

    def as_dict(self) -> dict:
        return {k: (round(v, 6) if isinstance(v, float) else v) for k, v in asdict(self).items()
                if v is not None or k not in _OPTIONAL}


_OPTIONAL = ("surface", "gate_weight", "release", "optimized_offset_m", "optimized_offset_applied_m")


def _robust_scatter(x: Float[np.ndarray, "N 3"], center: Float[np.ndarray, "3"]) -> float:
    """sqrt(sum over axes of (1.4826 MAD)^2) of the rows of ``x`` about ``center`` (a robust 3D std)."""
    mad = 1.4826 * np.median(np.abs(x - center[None]), axis=0)
    return float(np.linalg.norm(mad))


def gate_contact_offset(
    offset: Float[np.ndarray, "3"],
    pair_offsets_scene: Float[np.ndarray, "P 3"],
    pair_frame: Int[np.ndarray, "P"],
    num_frames: int,
    t_scene_obj_raw: Float[np.ndarray, "B 3"],
    t_scene_obj: Float[np.ndarray, "B 3"],
    config: EvidenceGateConfig,
) -> EvidenceDecision:
    """The decision for the offset ``offset`` computed from the pairs' scene-frame offsets (o - v) of the
    ``num_frames`` interaction frames; the raw and processed object positions give the track's noise."""
    offset = np.asarray(offset, np.float64)
    d = np.asarray(pair_offsets_scene, np.float64).reshape(-1, 3)
    frames = np.asarray(pair_frame, np.int64)
    mag = float(np.linalg.norm(offset))
    uniq = np.unique(frames)
    n_f = int(uniq.size)
    sigma_track = float(np.sqrt(np.mean(np.sum((np.asarray(t_scene_obj_raw) - np.asarray(t_scene_obj)) ** 2, -1))))
    if n_f:
        per_frame = np.stack([np.median(d[frames == b], axis=0) for b in uniq])
        scatter = _robust_scatter(per_frame, offset) if n_f > 1 else mag
        sigma_pairs = float(np.hypot(scatter, config.frame_floor_m)) / np.sqrt(n_f)
    else:
        sigma_pairs = 0.0
    sigma = float(np.sqrt(sigma_pairs**2 + sigma_track**2 + config.floor_m**2))
    common = dict(offset_m=mag, sigma_m=sigma, sigma_pairs_m=float(sigma_pairs), sigma_track_m=sigma_track,
                  frames=int(num_frames), frames_with_contacts=n_f, pairs=int(d.shape[0]))
    if not config.enabled:
        return EvidenceDecision("off", 1.0, applied_offset_m=mag, reason="evidence gate disabled", **common)
    if n_f < config.min_frames_with_contacts:
        return EvidenceDecision("no contacts", 0.0, applied_offset_m=0.0,
                                reason=f"{n_f} frame(s) with contacts (< {config.min_frames_with_contacts}): the "
                                       "estimator's hand is kept", **common)
    w = mag**2 / (mag**2 + (config.z * sigma) ** 2) if mag > 0 else 0.0
    kind = "contacts" if w >= 0.9 else ("input" if w <= 0.1 else "partial")
    reason = (f"contact offset {mag * 1000:.1f} mm against its uncertainty {sigma * 1000:.1f} mm (pairs "
              f"{sigma_pairs * 1000:.1f}, object track {sigma_track * 1000:.1f}, floor {config.floor_m * 1000:.1f}) "
              f"over {n_f} of {num_frames} frames: {w:.2f} of it applied")
    return EvidenceDecision(kind, float(w), applied_offset_m=float(w * mag), reason=reason, **common)
