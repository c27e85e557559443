"""Which hand manipulates the object: the one that comes close to it over time, never the one labelled most often.

Per side, over the frames where that hand and the object pose are both known: the distance (camera frame) from
the hand's 21 joints to the posed object surface (a vertex subset), the number of frames within
``contact_m`` (contact frames) and the median distance. The side with more contact frames wins; on a tie, the
nearer one (median). Without any object pose, the side seen in more frames, and the reason says so. The choice
and its reason are returned together so that a run can report which hand it took and why.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from jaxtyping import Bool, Float

SIDES = ("right", "left")


@dataclass
class HandChoice:
    side: str
    reason: str
    contact_frames: dict[str, int]
    median_distance_m: dict[str, float]
    frames_seen: dict[str, int]


def _subset(vertices: np.ndarray, n: int = 400) -> np.ndarray:
    v = np.asarray(vertices, np.float64)
    return v if len(v) <= n else v[np.linspace(0, len(v) - 1, n).astype(int)]


def choose_manipulating_side(hands: Sequence[Sequence[Any]], T_cam_obj: Float[np.ndarray, "T 4 4"] | None,
                             obj_valid: Bool[np.ndarray, "T"] | None, obj_vertices: Float[np.ndarray, "V 3"] | None,
                             contact_m: float = 0.03) -> HandChoice:
    """``hands[t]``: the hands seen in frame t (objects with ``side``, ``valid``, ``joints_cam`` (21, 3) or None)."""
    T = len(hands)
    seen = {s: 0 for s in SIDES}
    contact = {s: 0 for s in SIDES}
    dists: dict[str, list[float]] = {s: [] for s in SIDES}
    pts = _subset(obj_vertices) if obj_vertices is not None and len(obj_vertices) else None
    for t in range(T):
        have_obj = pts is not None and T_cam_obj is not None and obj_valid is not None and bool(obj_valid[t])
        if have_obj:
            P = pts @ T_cam_obj[t][:3, :3].T + T_cam_obj[t][:3, 3]
        best: dict[str, float] = {}
        for h in hands[t]:
            if not getattr(h, "valid", True) or h.side not in SIDES:
                continue
            j = getattr(h, "joints_cam", None)
            d = np.inf
            if have_obj and j is not None and np.isfinite(j).all():
                d = float(np.sqrt(((np.asarray(j)[:, None] - P[None]) ** 2).sum(-1)).min())
            best[h.side] = min(best.get(h.side, np.inf), d)
        for s, d in best.items():
            seen[s] += 1
            if np.isfinite(d):
                dists[s].append(d)
                contact[s] += int(d < contact_m)
    med = {s: float(np.median(dists[s])) if dists[s] else float("nan") for s in SIDES}
    if not any(seen.values()):
        return HandChoice("right", "no hand was seen in any frame (right assumed)", contact, med, seen)
    if not any(dists.values()):
        side = max(SIDES, key=lambda s: seen[s])
        return HandChoice(side, f"no object pose to measure contact: the {side} hand, seen in more frames "
                                f"({seen[side]} of {T})", contact, med, seen)
    key = {s: (contact[s], -med[s] if np.isfinite(med[s]) else -np.inf) for s in SIDES}
    side = max(SIDES, key=lambda s: key[s])
    other = "left" if side == "right" else "right"
    reason = (f"the {side} hand came within {contact_m * 100:.0f} cm of the object in {contact[side]} frames "
              f"(median distance {med[side] * 100:.1f} cm)")
    if seen[other]:
        reason += (f"; the {other} hand in {contact[other]} frames (median "
                   f"{med[other] * 100:.1f} cm)" if np.isfinite(med[other]) else f"; the {other} hand never "
                   "with a known object pose")
    return HandChoice(side, reason, contact, med, seen)
