"""Put the outputs of live perception stages on one timeline.

A live stage processes the newest frame it can and skips the rest, so the stages cover different subsets of the
camera's frames. The reconstruction's timeline is the hand stage's frames (the cheapest stage, hence the
densest); camera poses and object poses are interpolated there from the frames their stages did process
(translation linear and rotation geodesic in time), across gaps up to ``max_gap_s``; a frame further from any
processed one has no object pose (lost, as a tracker loss) and holds the nearest camera pose only within
``hold_s``. ``coverage`` says how much of the sequence each stage covered.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from jaxtyping import Bool, Float, Int

from reisom_core.errors import InputError
from reisom_core.geometry import so3


@dataclass
class AlignmentConfig:
    """How far a stage's output may be carried to a frame it did not process."""

    max_gap_s: float = 0.5  # interpolate between processed frames at most this far apart
    hold_s: float = 0.2  # before the first / after the last processed frame: hold it this long


def interpolate_poses(stamps_ns: Int[np.ndarray, "N"], T: Float[np.ndarray, "N 4 4"], query_ns: Int[np.ndarray, "M"],
                      config: AlignmentConfig | None = None) -> tuple[Float[np.ndarray, "M 4 4"], Bool[np.ndarray, "M"],
                                                                      Bool[np.ndarray, "M"]]:
    """Rigid transforms at ``query_ns`` from transforms known at ``stamps_ns`` (increasing): (T, valid, exact).

    ``exact``: the stage processed that frame itself; ``valid & ~exact``: interpolated or held; ``~valid``: too
    far from any processed frame (identity there)."""
    cfg = config or AlignmentConfig()
    stamps = np.asarray(stamps_ns, dtype=np.int64)
    query = np.asarray(query_ns, dtype=np.int64)
    T = np.asarray(T, dtype=np.float64)
    if stamps.ndim != 1 or T.shape != (len(stamps), 4, 4):
        raise InputError(f"interpolate_poses: {len(stamps)} stamps but transforms of shape {T.shape}")
    if len(stamps) > 1 and np.any(np.diff(stamps) <= 0):
        raise InputError("interpolate_poses: stamps must increase strictly")
    out = np.tile(np.eye(4), (len(query), 1, 1))
    valid = np.zeros(len(query), bool)
    exact = np.zeros(len(query), bool)
    if len(stamps) == 0:
        return out, valid, exact
    gap_ns, hold_ns = cfg.max_gap_s * 1e9, cfg.hold_s * 1e9
    pos = np.searchsorted(stamps, query)
    for i, (q, k) in enumerate(zip(query, pos)):
        if k < len(stamps) and stamps[k] == q:
            out[i], valid[i], exact[i] = T[k], True, True
        elif k == 0:
            if stamps[0] - q <= hold_ns:
                out[i], valid[i] = T[0], True
        elif k == len(stamps):
            if q - stamps[-1] <= hold_ns:
                out[i], valid[i] = T[-1], True
        else:
            a, b = k - 1, k
            if stamps[b] - stamps[a] <= gap_ns:
                s = float(q - stamps[a]) / float(stamps[b] - stamps[a])
                out[i, :3, :3] = so3.slerp(T[a, :3, :3], T[b, :3, :3], s)
                out[i, :3, 3] = (1 - s) * T[a, :3, 3] + s * T[b, :3, 3]
                valid[i] = True
    return out, valid, exact


def coverage(frame_ns: Int[np.ndarray, "F"], processed_ns: Int[np.ndarray, "P"],
             max_gap_s: float = 0.5) -> dict[str, float]:
    """How much of a sequence (all its frames ``frame_ns``) a stage covered with ``processed_ns``: the fraction of
    frames processed, and the fraction of the sequence's duration (one frame period per frame) spanned by
    processed frames at most ``max_gap_s`` apart, each processed frame counting for one period around it."""
    frames = np.unique(np.asarray(frame_ns, dtype=np.int64))
    done = np.unique(np.asarray(processed_ns, dtype=np.int64))
    done = done[np.isin(done, frames)]
    if len(frames) == 0:
        return {"frames": 0, "processed": 0, "frame_fraction": 0.0, "duration_fraction": 0.0}
    period = float(np.median(np.diff(frames))) if len(frames) > 1 else 0.0
    duration = float(frames[-1] - frames[0]) + period
    covered = 0.0
    if len(done):
        covered = period  # half a frame period around the first and the last processed frame
        for a, b in zip(done[:-1], done[1:]):
            if b - a <= max_gap_s * 1e9:
                covered += float(b - a)
            else:
                covered += period
    return {"frames": int(len(frames)), "processed": int(len(done)),
            "frame_fraction": float(len(done) / len(frames)),
            "duration_fraction": float(min(1.0, covered / duration)) if duration > 0 else 1.0}


__all__ = ["AlignmentConfig", "coverage", "interpolate_poses"]
