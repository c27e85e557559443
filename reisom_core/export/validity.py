"""What an export may take from a reconstruction: a result below its quality gates is refused (unless it was, or
is now, accepted as poor), and frames that are not valid (summary.json ``quality`` / trajectory.npz
``frame_flags``, see reisom_core.quality) are refused, cut away, or kept with their flags, as the caller says.

``cut`` keeps the longest run of consecutive valid frames: every export format (a LeRobot episode's actions, a
simulator replay, a retargeted joint trajectory) needs a trajectory without holes.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from reisom_core.errors import ConfigError, InputError, PoorQualityError
from reisom_core.io.export_source import ExportSource
from reisom_core.quality import FLAG_NAMES

INVALID_FRAME_POLICIES = ("refuse", "cut", "keep")


def check_quality(src: ExportSource, accept_poor: bool = False) -> list[str]:
    """Refuse (PoorQualityError, exit 3) a result whose quality gates failed and that nobody accepted; the lines
    to print otherwise."""
    q = src.quality
    if not q:
        return []
    if q.get("passed", True):
        return [f"quality: passed; {q.get('valid_frames', '?')} of {q.get('num_frames', '?')} frames valid"]
    gates = "; ".join(f"{f.get('gate')}: {f.get('reason')}" for f in q.get("failures", []))
    if q.get("accepted_poor") or accept_poor:
        how = "accepted at reconstruction (--accept-poor)" if q.get("accepted_poor") else "accepted now (--accept-poor)"
        return [f"quality: POOR, {how}: {gates}"]
    where = src.result_dir or src.name
    raise PoorQualityError(f"{where} is below the quality gates ({gates}); export refused: pass --accept-poor to "
                           f"export a poor result anyway")


def _runs(valid: np.ndarray) -> list[tuple[int, int]]:
    """(start, stop) of every run of True."""
    out, start = [], None
    for t, v in enumerate(valid):
        if v and start is None:
            start = t
        if not v and start is not None:
            out.append((start, t))
            start = None
    if start is not None:
        out.append((start, len(valid)))
    return out


def _describe_invalid(src: ExportSource) -> str:
    flags = np.asarray(src.frame_flags)
    idx = src.frame_indices
    parts = []
    for bit, name in FLAG_NAMES.items():
        bad = np.flatnonzero(flags & bit)
        if bad.size:
            runs = _runs(np.isin(np.arange(flags.size), bad))
            spans = ", ".join(f"{idx[a]}" if b - a == 1 else f"{idx[a]}-{idx[b - 1]}" for a, b in runs[:6])
            parts.append(f"{name} in {bad.size} (frames {spans}{', ...' if len(runs) > 6 else ''})")
    return "; ".join(parts)


def slice_source(src: ExportSource, start: int, stop: int) -> ExportSource:
    """Frames ``start:stop`` of ``src`` (grasp frame and frame indices re-based; per-sequence fields kept)."""
    res = src.result
    sl = slice(start, stop)
    hand = dataclasses.replace(res.hand, hand_pose=np.asarray(res.hand.hand_pose)[sl],
                               transl=np.asarray(res.hand.transl)[sl],
                               joints=None if res.hand.joints is None else np.asarray(res.hand.joints)[sl])
    grasp = res.grasp_frame
    if grasp is not None:
        grasp = grasp - start if start <= grasp < stop else None
    result = dataclasses.replace(res, stamps_s=np.asarray(res.stamps_s)[sl], hand=hand,
                                 T_world_obj=np.asarray(res.T_world_obj)[sl],
                                 T_world_cam=np.asarray(res.T_world_cam)[sl], grasp_frame=grasp,
                                 stage=np.asarray(res.stage)[sl], observed=np.asarray(res.observed)[sl])
    return dataclasses.replace(
        src, result=result, joints_mano21_world=np.asarray(src.joints_mano21_world)[sl],
        vertices_world=None if src.vertices_world is None else np.asarray(src.vertices_world)[sl],
        frame_index=src.frame_indices[sl],
        frame_flags=None if src.frame_flags is None else np.asarray(src.frame_flags)[sl])


def apply_invalid_frames(src: ExportSource, policy: str = "refuse") -> tuple[ExportSource, list[str]]:
    """``refuse``: InputError naming the invalid frames and why, when there are any; ``cut``: the longest run of
    valid frames; ``keep``: every frame, the flags exported beside them. Returns the source and lines to print."""
    if policy not in INVALID_FRAME_POLICIES:
        raise ConfigError(f"invalid-frame policy must be one of {INVALID_FRAME_POLICIES}, got {policy!r}")
    valid = src.frame_valid
    if valid.all():
        return src, []
    n_bad, T = int((~valid).sum()), src.num_frames
    why = _describe_invalid(src)
    if policy == "keep":
        return src, [f"{n_bad} of {T} frames are not valid ({why}); exported with their flags (frame_valid)"]
    runs = _runs(valid)
    if policy == "refuse":
        best = max(runs, key=lambda r: r[1] - r[0]) if runs else None
        hint = (f"--invalid-frames cut exports the longest valid run (frames {src.frame_indices[best[0]]}-"
                f"{src.frame_indices[best[1] - 1]}, {best[1] - best[0]} frames)" if best else
                "no frame is valid")
        raise InputError(f"{n_bad} of {T} frames are not valid: {why}. Export refused: {hint}, "
                         f"--invalid-frames keep exports every frame with its frame_valid flag")
    if not runs:
        raise InputError(f"none of the {T} frames is valid ({why}): nothing to export")
    start, stop = max(runs, key=lambda r: r[1] - r[0])
    out = slice_source(src, start, stop)
    idx = src.frame_indices
    return out, [f"cut to frames {idx[start]}-{idx[stop - 1]} ({stop - start} of {T}): the longest run of valid "
                 f"frames ({why} elsewhere)"]


__all__ = ["INVALID_FRAME_POLICIES", "apply_invalid_frames", "check_quality", "slice_source"]
