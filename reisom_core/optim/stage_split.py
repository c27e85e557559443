"""Grasp-frame detection (paper 3.3.1): the frame after which the object starts to move, from its pose changes.

Index convention. Frames are 0..T-1 and the change at k >= 1 is Delta_k = (frame k-1 -> frame k): the distance
|o_k - o_{k-1}| and the geodesic angle of r_{k-1}^T r_k. The paper's
    t_o = inf{ t >= m : min_{k in t-m+1..t} |Delta o_k| > eps_o }
is the END of the first run of m moving changes. We report the frame the motion starts FROM, so that the
paper's stationary average over frames [0 : t*] (inclusive, 1/(t*+1) sum) contains only resting poses and the
interaction stage is [t*+1 : T-1]:
    t* = min(t_o, t_r) - m,
the last resting frame; Delta_{t*+1} is the first change of the moving run ("starting at time t*, the changes
exceed these thresholds for m consecutive frames"). t* = 0 means the object moves from the first change on.
No run of m moving changes -> t* is None (no grasp): the whole sequence is the grasping/approach stage.
Lost object poses are filled by interpolation before the changes are computed (``fill_invalid_poses``).

Rotation of a symmetric object (not in the paper): a rotation about a symmetry axis moves no part of the object's
surface, so no image can show it, and a pose tracker's estimate of it jitters (real DexYCB, a coffee can: 9-37
deg between consecutive frames of a can at rest, which fired the rotation rule 11-31 frames before the lift). With
``StageSplitConfig.rotation_change`` "surface" and the object's mesh given, each rotation angle is scaled by the
share of the motion it gives the object's points that leaves the surface (``SurfaceRotation``): the same angle for
a rotation no point slides along the surface in, 0 for one about a symmetry axis.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import torch
from jaxtyping import Bool, Float

from reisom_core.geometry import so3

from .config import StageSplitConfig
from .object_trajectory import fill_invalid_poses


@dataclass
class StageSplit:
    """The split of a sequence: ``grasp_frame`` t* (None: no grasp) and the per-frame changes it came from."""

    grasp_frame: int | None
    t_o: int | None  # paper's t*_o (end of the first translational run), None if none
    t_r: int | None  # paper's t*_r
    delta_o_m: Float[np.ndarray, "T"]  # |o_k - o_{k-1}|, 0 at k = 0
    delta_r_rad: Float[np.ndarray, "T"]  # angle(r_{k-1}^T r_k), 0 at k = 0
    warnings: list[str] = field(default_factory=list)

    @property
    def interaction_frames(self) -> np.ndarray:
        """Frames t* + 1 .. T - 1 (empty without a grasp)."""
        n = self.delta_o_m.shape[0]
        if self.grasp_frame is None:
            return np.arange(0)
        return np.arange(self.grasp_frame + 1, n)


def _first_run_end(moving: np.ndarray, m: int) -> int | None:
    """The paper's inf{t >= m : moving[k] for all k in t-m+1..t} (``moving[0]`` is unused), or None."""
    run = 0
    for t in range(1, moving.shape[0]):
        run = run + 1 if moving[t] else 0
        if run >= m and t >= m:
            return t
    return None


class SurfaceRotation:
    """Rotation angles as far as the object's surface shows them: angle(R_a^T R_b) times the mean distance from
    the surface of ``points`` (farthest-point samples of the vertices) turned by R_a^T R_b about the vertices'
    centroid, over the mean distance they moved. 0 for a rotation about a symmetry axis; about the angle for one
    that moves points off the surface; in between where they partly slide along it. The share is computed only
    for angles above ``floor`` (it can only lower an angle, and every test here compares with a threshold at or
    above it); smaller ones are returned as they are."""

    def __init__(self, vertices_obj: np.ndarray, faces: np.ndarray, points: int, floor: float = 0.0):
        self._vertices = np.asarray(vertices_obj, dtype=np.float64)
        self._faces = np.asarray(faces, dtype=np.int64)
        self._count = int(points)
        self.floor = float(floor)
        self._mesh = None

    def _setup(self) -> None:
        from reisom_core.geometry.sdf import MeshDistance

        from .fast_hand import farthest_point_subset

        v = self._vertices
        self._mesh = MeshDistance(v, self._faces)
        self.centre = v.mean(axis=0)
        self.points = v[farthest_point_subset(torch.as_tensor(v), self._count).numpy()] - self.centre

    def __call__(self, R_a: np.ndarray, R_b: np.ndarray) -> np.ndarray:
        """Effective angles (radians) of the rotations R_a -> R_b, (K, 3, 3) each."""
        R_a, R_b = np.asarray(R_a).reshape(-1, 3, 3), np.asarray(R_b).reshape(-1, 3, 3)
        angle = np.atleast_1d(so3.geodesic_angle(R_a, R_b)).astype(np.float64)
        k = np.flatnonzero(angle > self.floor)
        if k.size == 0:
            return angle
        if self._mesh is None:
            self._setup()
        R_rel = np.einsum("kji,kjl->kil", R_a[k], R_b[k])  # R_a^T R_b
        q = np.einsum("kij,nj->kni", R_rel, self.points)
        moved = np.linalg.norm(q - self.points[None], axis=-1).mean(axis=1)
        off = self._mesh.unsigned((q + self.centre).reshape(-1, 3)).reshape(q.shape[:2]).mean(axis=1)
        share = np.where(moved > 1e-12, np.minimum(off / np.maximum(moved, 1e-12), 1.0), 0.0)
        out = angle.copy()
        out[k] = angle[k] * share
        return out


def _backtrack_onset(T: np.ndarray, grasp: int, config: StageSplitConfig,
                     surface: SurfaceRotation | None = None) -> int:
    """Move t* back to where the motion really starts: from the detected t*, step back while frame g is already
    away from where the object rested just before it, i.e. its position differs from the median position of
    the ``onset_window`` frames before g by more than ``onset_eps_o_m`` (or its rotation from their mean
    rotation by more than ``onset_eps_r_rad``), at most ``onset_backtrack_frames`` frames. The per-frame
    thresholds sit above a tracker's jitter, so an accelerating lift crosses them frames after it began."""
    w = max(1, int(config.onset_window))
    lo = max(w, grasp - int(config.onset_backtrack_frames))
    g = grasp
    while g > lo:
        prev = T[g - w : g]
        d_o = np.linalg.norm(T[g, :3, 3] - np.median(prev[:, :3, 3], axis=0))
        R_mean = so3.project_to_so3(torch.as_tensor(prev[:, :3, :3].mean(0))).numpy()
        d_r = float(surface(R_mean, T[g, :3, :3])[0]) if surface is not None else \
            float(so3.geodesic_angle(R_mean, T[g, :3, :3]))
        if d_o <= config.onset_eps_o_m and d_r <= config.onset_eps_r_rad:
            break
        g -= 1
    return g


def _moved_across_gap(T: np.ndarray, valid: np.ndarray, config: StageSplitConfig,
                      surface: SurfaceRotation | None = None) -> int | None:
    """The last valid frame before the first run of lost poses across which the object moved by more than m
    times the per-frame thresholds (the interpolation spreads that motion over the gap, below the per-frame
    thresholds), or None."""
    n = valid.shape[0]
    t = 0
    while t < n:
        if valid[t]:
            t += 1
            continue
        a = t
        while t < n and not valid[t]:
            t += 1
        if a == 0 or t >= n:
            continue
        d_o = np.linalg.norm(T[t, :3, 3] - T[a - 1, :3, 3])
        d_r = float(surface(T[a - 1, :3, :3], T[t, :3, :3])[0]) if surface is not None else \
            float(so3.geodesic_angle(T[a - 1, :3, :3], T[t, :3, :3]))
        if d_o > config.m * config.eps_o_m or d_r > config.m * config.eps_r_rad:
            return a - 1
    return None


def split_stages(
    T_scene_obj: Float[np.ndarray, "T 4 4"],
    valid: Bool[np.ndarray, "T"] | None,
    config: StageSplitConfig,
    mesh: tuple[np.ndarray, np.ndarray] | None = None,
) -> StageSplit:
    """Find the grasp frame t* of an object trajectory in the scene frame (see the module docstring).
    ``mesh`` (vertices in the object frame, faces): with ``config.rotation_change`` "surface", rotations are
    measured by what they do to its surface (``SurfaceRotation``); without it, by their angle."""
    T_scene_obj = np.asarray(T_scene_obj, dtype=np.float64)
    n = T_scene_obj.shape[0]
    warnings: list[str] = []
    if valid is None:
        valid = np.ones(n, dtype=bool)
    valid = np.asarray(valid, dtype=bool)
    if not valid.all():
        warnings.append(f"object pose lost in {int((~valid).sum())} of {n} frames; interpolated for the stage split")
    T = fill_invalid_poses(T_scene_obj, valid)
    surface = SurfaceRotation(*mesh, config.surface_points,
                              floor=min(config.eps_r_rad, config.onset_eps_r_rad, config.m * config.eps_r_rad)) \
        if mesh is not None and config.rotation_change == "surface" else None
    d_o = np.zeros(n)
    d_r = np.zeros(n)
    if n > 1:
        d_o[1:] = np.linalg.norm(np.diff(T[:, :3, 3], axis=0), axis=1)
        d_r[1:] = surface(T[:-1, :3, :3], T[1:, :3, :3]) if surface is not None else \
            so3.geodesic_angle(T[:-1, :3, :3], T[1:, :3, :3])
    m = int(config.m)
    t_o = _first_run_end(d_o > config.eps_o_m, m)
    t_r = _first_run_end(d_r > config.eps_r_rad, m)
    gap = _moved_across_gap(T, valid, config, surface) if config.gap_rule else None
    if gap is not None:
        warnings.append(f"the object moved while its pose was lost after frame {gap}: the grasp frame is at most {gap}")
    ends = [t for t in (t_o, t_r) if t is not None]
    if gap is not None and (not ends or gap < min(ends) - m):
        return StageSplit(gap, t_o, t_r, d_o, d_r, warnings)
    if not ends:
        warnings.append(
            f"no grasp detected: the object never moved more than {config.eps_o_m * 1000:.1f} mm or "
            f"{np.degrees(config.eps_r_rad):.1f} deg per frame for {m} consecutive frames; the whole sequence is "
            "treated as the approach (grasping) stage"
        )
        return StageSplit(None, t_o, t_r, d_o, d_r, warnings)
    grasp = min(ends) - m
    if config.onset_backtrack_frames > 0 and grasp > 0:
        grasp = _backtrack_onset(T, grasp, config, surface)
    if grasp == 0:
        warnings.append("the object moves from the first frames on (grasp frame t* = 0): its resting pose is frame 0")
    return StageSplit(grasp, t_o, t_r, d_o, d_r, warnings)
