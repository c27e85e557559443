"""The surface check of the contact offset (not in the paper): does moving the hand by it make the hand more
consistent with the object?

The evidence gate (``evidence``) weighs the interaction stage's global contact offset d by how well the contact
pairs agree. The pairs are ray hits, so a consistent but wrong matching (a finger's ray grazing the object and
hitting a face behind it, a wrong object pose) gives a confident offset that moves a hand which already touches the
object. A second, independent observable says whether the hand needs moving at all: the object's SDF. Per
interaction frame where the estimator saw the hand, s(t) = the signed distance of the hand's deepest (or nearest)
vertex to the object surface (negative inside); a hand held in a grasp touches the object, s(t) ~ 0, and a depth
error of the estimator makes it float (s > 0) or penetrate (s < 0). The check evaluates
S(a) = median_t |s(t)| with the hand moved by a d for a in ``fractions`` (0 .. 1) and keeps the smallest a whose
S(a) is within ``tol_m`` of the least S: an input that already touches keeps its place (a = 0), a hand 10 cm off
is moved the whole way. The interaction stage applies min(gate weight, a) of d and weighs L_con by the same
fraction, so the optimization does not re-apply an offset the evidence does not support.

The release (the hand letting go at the end) is found in ``release``, with ``ray_surface_distance`` from here.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch
from jaxtyping import Bool, Float

from .fast_hand import FastHand
from .losses import to_object_frame
from .objectives import SdfFn


@dataclass(frozen=True)
class SurfaceCheck:
    """The check's outcome: the chosen fraction of the offset and the surface distances (metres)."""

    fraction: float  # a: the smallest fraction of the contact offset whose surface distance is near the best
    distance_input_m: float  # S(0): the input's median |s(t)|
    distance_chosen_m: float  # S(a)
    distance_full_m: float  # S(1): with the whole offset
    frames: int  # frames the median runs over

    def as_dict(self) -> dict:
        return {"fraction": round(self.fraction, 4), "distance_input_mm": round(self.distance_input_m * 1000, 3),
                "distance_chosen_mm": round(self.distance_chosen_m * 1000, 3),
                "distance_full_mm": round(self.distance_full_m * 1000, 3), "frames": self.frames}


def surface_distance(hand: FastHand, hand_pose: Float[np.ndarray, "B 48"], transl: Float[np.ndarray, "B 3"],
                     T_obj_scene: Float[np.ndarray, "B 4 4"], sdf: SdfFn) -> Float[np.ndarray, "B"]:
    """Per frame s(t): the minimum over the hand's vertices of the object's signed distance (m, negative inside)."""
    with torch.no_grad():
        out = hand(torch.as_tensor(np.asarray(hand_pose), dtype=hand.dtype),
                   torch.as_tensor(np.asarray(transl), dtype=hand.dtype))
        T = torch.as_tensor(np.asarray(T_obj_scene), dtype=out.vertices.dtype)
        d = sdf(to_object_frame(out.vertices, T))
        return d.min(dim=1).values.double().cpu().numpy()


def check_offset(hand: FastHand, hand_pose: Float[np.ndarray, "B 48"], transl: Float[np.ndarray, "B 3"],
                 offset: Float[np.ndarray, "3"], T_obj_scene: Float[np.ndarray, "B 4 4"], sdf: SdfFn,
                 use: Bool[np.ndarray, "B"], fractions: tuple[float, ...], tol_m: float) -> SurfaceCheck:
    """The smallest fraction a of ``offset`` (scene frame, added to every frame's translation) whose median
    surface distance over the ``use`` frames is within ``tol_m`` of the least over ``fractions`` (module
    docstring). No frame to use, or a zero offset: a = 1 (nothing to decide; the gate's weight stands)."""
    use = np.asarray(use, bool)
    off = np.asarray(offset, np.float64)
    if not use.any() or not np.linalg.norm(off) > 0:
        return SurfaceCheck(1.0, float("nan"), float("nan"), float("nan"), int(use.sum()))
    fr = sorted({float(np.clip(a, 0.0, 1.0)) for a in fractions} | {0.0, 1.0})
    p = np.asarray(hand_pose)[use]
    t = np.asarray(transl, np.float64)[use]
    T = np.asarray(T_obj_scene)[use]
    B = p.shape[0]
    # all fractions in one batch
    pa = np.concatenate([p] * len(fr))
    ta = np.concatenate([t + a * off[None] for a in fr])
    Ta = np.concatenate([T] * len(fr))
    s = np.abs(surface_distance(hand, pa, ta, Ta, sdf)).reshape(len(fr), B)
    S = np.median(s, axis=1)
    k = int(np.flatnonzero(S <= S.min() + tol_m)[0])
    return SurfaceCheck(fr[k], float(S[0]), float(S[k]), float(S[-1]), B)


def ray_surface_distance(hand: FastHand, hand_pose: Float[np.ndarray, "B 48"], transl: Float[np.ndarray, "B 3"],
                         T_obj_scene: Float[np.ndarray, "B 4 4"], sdf: SdfFn,
                         cam_centre_scene: Float[np.ndarray, "B 3"], reach_m: float, step_m: float
                         ) -> Float[np.ndarray, "B"]:
    """Per frame, the least |s| over the hand moved along its camera ray by -reach_m .. reach_m (``step_m``
    apart): how far the hand is from touching the object whatever the estimator's depth error, which moves the
    hand along that ray only (the 2D position in the image is right). A hand that lets go and moves away stays
    far at every depth."""
    p = np.asarray(hand_pose)
    t = np.asarray(transl, np.float64)
    B = p.shape[0]
    if B == 0:
        return np.zeros(0)
    with torch.no_grad():
        centre = hand(torch.as_tensor(p, dtype=hand.dtype),
                      torch.as_tensor(t, dtype=hand.dtype)).vertices.double().mean(1).cpu().numpy()
    u = centre - np.asarray(cam_centre_scene, np.float64)
    u /= np.maximum(np.linalg.norm(u, axis=1, keepdims=True), 1e-9)
    lam = np.arange(-reach_m, reach_m + 0.5 * step_m, step_m)
    pa = np.concatenate([p] * lam.size)
    ta = np.concatenate([t + a * u for a in lam])
    Ta = np.concatenate([np.asarray(T_obj_scene)] * lam.size)
    s = np.abs(surface_distance(hand, pa, ta, Ta, sdf)).reshape(lam.size, B)
    return s.min(axis=0)
