"""A forearm for the rendered hand: an elliptical, tapering tube that leaves the hand at its wrist and moves rigidly
with the hand's root (global orientation + translation; the wrist is held neutral).

A real hand detector (MediaPipe's palm detector) is trained on hands attached to arms: a hand mesh cut off at the
wrist is a shape it rarely fires on. The tube is centred on the hand model's own wrist (the centroid of the rest
mesh's vertices in a thin slab at the wrist joint), its wrist cross-section is an ellipse sized from the hand's
palm width (index to pinky knuckle; adult wrists are about 0.85 x and 0.6 x as wide and thick as that), and toward
the elbow it widens to ``elbow_scale`` of that.

Rest frame = the hand model's (betas applied), posed like the model: v = R_root (v_rest - j_root) + j_root + transl.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch
from jaxtyping import Float, Int

from reisom_core.geometry import so3

# MANO21 joints that orient the tube: wrist, index/middle/pinky MCPs
_WRIST, _INDEX_MCP, _MIDDLE_MCP, _PINKY_MCP = 0, 1, 4, 7


@dataclass(frozen=True)
class ForearmConfig:
    """Shape of the synthetic forearm (metres)."""

    length_m: float = 0.26  # wrist to where the tube ends (about an elbow)
    overlap_m: float = 0.012  # the tube starts this far inside the palm (no gap at the seam)
    slab_m: float = 0.012  # thickness of the wrist slab whose vertices give the tube's centre
    wrist_width_to_palm: float = 0.85  # wrist width / palm width (index-pinky knuckles)
    wrist_thickness_to_palm: float = 0.6
    elbow_scale: tuple[float, float] = (1.3, 1.6)  # (width, thickness) at the elbow end relative to the wrist
    rings: int = 14
    segments: int = 28


@dataclass(frozen=True)
class Forearm:
    """Rest-frame tube mesh and the joint it turns about."""

    vertices: Float[np.ndarray, "V 3"]
    faces: Int[np.ndarray, "F 3"]
    j_root: Float[np.ndarray, "3"]


def build_forearm(hand_model, betas: Float[np.ndarray, "10"], config: ForearmConfig | None = None) -> Forearm:
    """The tube in the hand model's rest frame for shape ``betas``."""
    cfg = config or ForearmConfig()
    with torch.no_grad():
        b = torch.as_tensor(np.asarray(betas), dtype=hand_model.v_template.dtype)
        v = hand_model.shaped_template(b).double().numpy()
        j = hand_model.rest_joints(b).double().numpy()
    j0 = j[_WRIST]
    axis = j0 - j[_MIDDLE_MCP]  # toward the elbow
    axis /= np.linalg.norm(axis)
    width = j[_INDEX_MCP] - j[_PINKY_MCP]
    width -= axis * (width @ axis)
    width /= np.linalg.norm(width)
    thick = np.cross(axis, width)
    # the hand's centre at the wrist (vertices in a slab about the wrist joint's plane)
    s = (v - j0) @ axis
    slab = v[np.abs(s) < 0.5 * cfg.slab_m]
    if len(slab) < 8:  # a model whose mesh ends before the wrist joint: the nearest vertices instead
        slab = v[np.argsort(np.abs(s))[:64]]
    c = slab.mean(0)
    c -= axis * ((c - j0) @ axis)
    palm = float(np.linalg.norm(j[_INDEX_MCP] - j[_PINKY_MCP]))
    a_w, a_t = 0.5 * cfg.wrist_width_to_palm * palm, 0.5 * cfg.wrist_thickness_to_palm * palm
    t = np.linspace(-cfg.overlap_m, cfg.length_m, cfg.rings)
    f = np.clip(t / cfg.length_m, 0.0, 1.0)
    f = f * f * (3.0 - 2.0 * f)  # muscle bulk grows smoothly away from the wrist
    sw = a_w * (1.0 + (cfg.elbow_scale[0] - 1.0) * f)
    st = a_t * (1.0 + (cfg.elbow_scale[1] - 1.0) * f)
    ang = np.linspace(0.0, 2.0 * np.pi, cfg.segments, endpoint=False)
    ring = (c[None, None] + t[:, None, None] * axis + (sw[:, None, None] * np.cos(ang)[None, :, None]) * width
            + (st[:, None, None] * np.sin(ang)[None, :, None]) * thick)  # (rings, segments, 3)
    verts = ring.reshape(-1, 3)
    n, m = cfg.rings, cfg.segments
    faces = []
    for r in range(n - 1):
        for k in range(m):
            a, b2 = r * m + k, r * m + (k + 1) % m
            faces += [(a, b2, a + m), (b2, b2 + m, a + m)]
    # caps: fans to each end's centre
    ends = [c - cfg.overlap_m * axis, c + cfg.length_m * axis]
    base = len(verts)
    verts = np.concatenate([verts, np.array(ends)])
    for k in range(m):
        faces.append((base, (k + 1) % m, k))
        faces.append((base + 1, (n - 1) * m + k, (n - 1) * m + (k + 1) % m))
    return Forearm(verts, np.asarray(faces, np.int64), j0)


def pose_forearm(forearm: Forearm, hand_pose: Float[np.ndarray, "T 48"], transl: Float[np.ndarray, "T 3"]
                 ) -> Float[np.ndarray, "T V 3"]:
    """The tube's vertices per frame, moved with the hand's root joint like the hand model moves it."""
    R = so3.axis_angle_to_matrix(np.asarray(hand_pose, np.float64)[:, :3])  # (T, 3, 3)
    local = forearm.vertices - forearm.j_root
    return np.einsum("tij,vj->tvi", R, local) + (forearm.j_root + np.asarray(transl, np.float64))[:, None]
