"""Signed distance to a watertight mesh (positive outside): a precomputed grid sampled differentiably in torch,
and exact queries (open3d RaycastingScene, Embree) for metrics.

Grid construction (``SdfGrid.from_mesh``): exact closest points (open3d) for the grid points within a narrow band
around the surface (voxels near dense surface samples); every other grid point takes the distance to the closest
surface point of its nearest band voxel (scipy's Euclidean distance-transform feature map), an upper bound on the
true distance that is exact in practice; the sign comes from ray-parity occupancy (open3d, several rays voting
when the mesh is not watertight). This is ~10x faster than exact queries at every grid point.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch
import torch.nn.functional as F_nn
from jaxtyping import Float, Int

from ..errors import InputError

Tensor = torch.Tensor


def _o3d():
    import open3d as o3d  # imported lazily: ~1 s

    return o3d


def _check_mesh(vertices, faces, where: str) -> tuple[np.ndarray, np.ndarray]:
    v = np.asarray(vertices, dtype=np.float64)
    f = np.asarray(faces, dtype=np.int64)
    if v.ndim != 2 or v.shape[1] != 3 or f.ndim != 2 or f.shape[1] != 3 or len(f) == 0 or len(v) < 3:
        raise InputError(f"{where}: need vertices (V,3) and faces (F,3), got {v.shape} and {f.shape}")
    if f.min() < 0 or f.max() >= len(v):
        raise InputError(f"{where}: face indices out of range [0, {len(v)})")
    if not np.isfinite(v).all():
        raise InputError(f"{where}: non-finite vertex coordinates")
    return v, f


class MeshDistance:
    """Exact point-to-mesh queries (open3d RaycastingScene): unsigned / signed distance and closest points.

    Signed distance is positive outside. The sign is ray-parity occupancy; ``nsamples`` > 1 takes a majority
    vote over that many ray directions, which tolerates small holes in a not-quite-watertight mesh.
    """

    def __init__(self, vertices: Float[np.ndarray, "V 3"], faces: Int[np.ndarray, "F 3"], nsamples: int | None = None):
        v, f = _check_mesh(vertices, faces, "MeshDistance")
        self.bounds = (v.min(0), v.max(0))  # axis-aligned box of the mesh: nothing outside it is inside
        o3d = _o3d()
        self._o3d = o3d
        self.scene = o3d.t.geometry.RaycastingScene()
        self.scene.add_triangles(o3d.core.Tensor(v.astype(np.float32)), o3d.core.Tensor(f.astype(np.uint32)))
        if nsamples is None:
            nsamples = 1 if _is_watertight(f) else 3
        self.nsamples = int(nsamples)

    def _t(self, points) -> "object":
        p = np.asarray(points, dtype=np.float32).reshape(-1, 3)
        return self._o3d.core.Tensor(np.ascontiguousarray(p))

    def unsigned(self, points: Float[np.ndarray, "N 3"]) -> Float[np.ndarray, "N"]:
        return self.scene.compute_distance(self._t(points)).numpy().astype(np.float64)

    def inside(self, points: Float[np.ndarray, "N 3"]) -> np.ndarray:
        return self.scene.compute_occupancy(self._t(points), nsamples=self.nsamples).numpy() > 0.5

    def signed(self, points: Float[np.ndarray, "... 3"]) -> Float[np.ndarray, "..."]:
        """Exact signed distance (m), positive outside, shaped like ``points[..., 0]``."""
        shape = np.shape(points)[:-1]
        if int(np.prod(shape)) == 0:
            return np.zeros(shape)
        d = self.unsigned(points)
        d[self.inside(points)] *= -1.0
        return d.reshape(shape)

    def closest_points(self, points: Float[np.ndarray, "N 3"]) -> tuple[Float[np.ndarray, "N 3"], Int[np.ndarray, "N"]]:
        """(closest surface point, face index) per query point."""
        r = self.scene.compute_closest_points(self._t(points))
        return r["points"].numpy().astype(np.float64), r["primitive_ids"].numpy().astype(np.int64)


def _is_watertight(faces: np.ndarray) -> bool:
    """Every undirected edge is shared by exactly two faces."""
    e = np.sort(np.concatenate([faces[:, [0, 1]], faces[:, [1, 2]], faces[:, [2, 0]]]), axis=1)
    _, counts = np.unique(e, axis=0, return_counts=True)
    return bool(np.all(counts == 2))


def _propagate_closest(grid: np.ndarray, closest: np.ndarray, dist: np.ndarray, fixed: np.ndarray,
                       iterations: int = 1, neighbours: int = 26) -> None:
    """Closest-point propagation (in place): each non-fixed grid point adopts a neighbour's surface point when
    that one is nearer to it, over the 26 neighbour directions, ``iterations`` sweeps (one removes most of the
    error of the distance-transform assignment: 0.05 mm mean at 64^3 on YCB meshes)."""
    R = dist.shape
    shifts = [(a, b, c) for a in (-1, 0, 1) for b in (-1, 0, 1) for c in (-1, 0, 1)
              if 0 < abs(a) + abs(b) + abs(c) <= (1 if neighbours == 6 else 3)]

    def sl(s: int, n: int, src: bool) -> slice:
        if s == 0:
            return slice(0, n)
        if s > 0:
            return slice(0, n - s) if src else slice(s, n)
        return slice(-s, n) if src else slice(0, n + s)

    free = ~fixed
    slab = 8  # destination slabs along x keep each shift's working set in cache (~20 % faster at 128^3)
    for _ in range(iterations):
        for x0 in range(0, R[0], slab):
            x1 = min(R[0], x0 + slab)
            for a, b, c in shifts:
                lo = max(x0, a if a > 0 else 0)
                hi = min(x1, R[0] + a if a < 0 else R[0])
                if hi <= lo:
                    continue
                dst = (slice(lo, hi), sl(b, R[1], False), sl(c, R[2], False))
                src = (slice(lo - a, hi - a), sl(b, R[1], True), sl(c, R[2], True))
                cand = closest[src]
                diff = grid[dst] - cand
                dc = np.sqrt(np.einsum("...i,...i->...", diff, diff))
                dv = dist[dst]  # views: assignments below write through
                better = (dc < dv) & free[dst]
                dv[better] = dc[better]
                cv = closest[dst]
                cv[better] = cand[better]


def _inside_grid(md: MeshDistance, grid: np.ndarray, band: np.ndarray, h: np.ndarray) -> np.ndarray:
    """Inside/outside of every grid point with few ray queries: band points are queried one by one; each
    connected region of the rest (the band separates inside from outside) takes the vote of up to 16 of its
    points, and is queried in full if they disagree (a mesh with holes)."""
    import scipy.ndimage as ndi

    R = band.shape
    inside = np.zeros(R, bool)
    bi = np.nonzero(band)
    inside[bi] = md.inside(grid[bi])
    labels, n = ndi.label(~band)
    if n == 0:
        return inside
    flat = labels.reshape(-1)
    order = np.argsort(flat, kind="stable")
    starts = np.searchsorted(flat[order], np.arange(1, n + 1))
    ends = np.searchsorted(flat[order], np.arange(1, n + 1), side="right")
    rng = np.random.default_rng(0)
    picks, owner = [], []
    for lab, (a, b) in enumerate(zip(starts, ends)):
        k = min(16, b - a)
        picks.append(order[a + rng.choice(b - a, k, replace=False)])
        owner.append(np.full(k, lab))
    picks_a, owner_a = np.concatenate(picks), np.concatenate(owner)
    votes = md.inside(grid.reshape(-1, 3)[picks_a])
    ins_count = np.bincount(owner_a, votes.astype(float), minlength=n)
    tot = np.bincount(owner_a, minlength=n)
    flat_inside = inside.reshape(-1)
    for lab in range(n):
        members = order[starts[lab]:ends[lab]]
        if ins_count[lab] == tot[lab]:
            flat_inside[members] = True
        elif ins_count[lab] > 0:  # disagreement: query every point of this region
            flat_inside[members] = md.inside(grid.reshape(-1, 3)[members])
    return flat_inside.reshape(R)


def signed_distance_exact(
    vertices: Float[np.ndarray, "V 3"], faces: Int[np.ndarray, "F 3"], points: Float[np.ndarray, "... 3"]
) -> Float[np.ndarray, "..."]:
    """Exact signed distance (m, positive outside) of points to a mesh; builds a ``MeshDistance`` each call."""
    return MeshDistance(vertices, faces).signed(points)


@dataclass
class SdfGrid:
    """A signed distance grid over an axis-aligned box (positive outside), in the mesh's frame.

    ``values[i, j, k]`` is the signed distance at ``lo + (i, j, k) * spacing`` (x, y, z indexing). Sampling is
    trilinear; outside the box the value at the clamped point plus the distance to the box is returned, so it
    keeps growing away from the object.
    """

    values: Float[np.ndarray, "X Y Z"]
    lo: Float[np.ndarray, "3"]
    hi: Float[np.ndarray, "3"]

    def __post_init__(self) -> None:
        self.values = np.asarray(self.values, dtype=np.float32)
        self.lo = np.asarray(self.lo, dtype=np.float64)
        self.hi = np.asarray(self.hi, dtype=np.float64)
        self._cache: dict[tuple, tuple[Tensor, Tensor, Tensor]] = {}

    @property
    def resolution(self) -> tuple[int, int, int]:
        return tuple(int(n) for n in self.values.shape)  # type: ignore[return-value]

    @property
    def spacing(self) -> Float[np.ndarray, "3"]:
        return (self.hi - self.lo) / (np.array(self.values.shape) - 1)

    @classmethod
    def from_mesh(
        cls,
        vertices: Float[np.ndarray, "V 3"],
        faces: Int[np.ndarray, "F 3"],
        resolution: int = 64,
        padding_m: float = 0.03,
        band_voxels: int = 2,
        propagation_iterations: int = 1,
        propagation_neighbours: int = 26,
    ) -> "SdfGrid":
        """Grid of ``resolution`` points per axis over the mesh's bounding box grown by ``padding_m``.

        ``band_voxels``: dilation (voxels) of the exactly computed band around the surface;
        ``propagation_iterations`` / ``propagation_neighbours`` (26 or 6): closest-point propagation sweeps for
        the points outside it (more = closer to exact).
        """
        import scipy.ndimage as ndi
        import trimesh

        v, f = _check_mesh(vertices, faces, "SdfGrid.from_mesh")
        if resolution < 4:
            raise InputError(f"SdfGrid.from_mesh: resolution must be >= 4, got {resolution}")
        lo = v.min(0) - padding_m
        hi = v.max(0) + padding_m
        R = int(resolution)
        h = (hi - lo) / (R - 1)
        axes = [lo[k] + h[k] * np.arange(R) for k in range(3)]
        grid = np.stack(np.meshgrid(*axes, indexing="ij"), -1)  # (R, R, R, 3)
        md = MeshDistance(v, f)

        # Narrow band: grid points around dense surface samples (spacing well under a voxel) and vertices.
        mesh = trimesh.Trimesh(v, f, process=False, validate=False)
        area = float(mesh.area)
        count = int(min(2_000_000, max(1000, 4.0 * area / float(h.min()) ** 2)))
        samples, _ = trimesh.sample.sample_surface(mesh, count, seed=0)
        samples = np.vstack([samples, v])
        cell = np.clip(np.floor((samples - lo) / h).astype(np.int64), 0, R - 2)
        band = np.zeros((R, R, R), bool)
        for dx in (0, 1):
            for dy in (0, 1):
                for dz in (0, 1):
                    band[cell[:, 0] + dx, cell[:, 1] + dy, cell[:, 2] + dz] = True
        if band_voxels > 0:
            band = ndi.binary_dilation(band, iterations=band_voxels)
        band_idx = np.nonzero(band)
        cp, _ = md.closest_points(grid[band_idx])
        closest = np.zeros((R, R, R, 3))
        closest[band_idx] = cp
        # Every other grid point starts from the closest surface point of its nearest band point (Euclidean
        # feature transform); one propagation sweep then fixes most of that assignment's error.
        _, nearest = ndi.distance_transform_edt(~band, sampling=h, return_indices=True)
        closest_all = closest.astype(np.float32)[nearest[0], nearest[1], nearest[2]]
        grid32 = grid.astype(np.float32)
        dist = np.linalg.norm(grid32 - closest_all, axis=-1)
        _propagate_closest(grid32, closest_all, dist, band, iterations=propagation_iterations,
                           neighbours=propagation_neighbours)
        inside = _inside_grid(md, grid, band, h)
        dist[inside] *= -1.0
        return cls(dist.astype(np.float32), lo, hi)

    def _tensors(self, dtype: torch.dtype, device: torch.device) -> tuple[Tensor, Tensor, Tensor]:
        key = (dtype, str(device))
        if key not in self._cache:
            vol = torch.as_tensor(self.values, dtype=dtype, device=device).permute(2, 1, 0)[None, None].contiguous()
            lo = torch.as_tensor(self.lo, dtype=dtype, device=device)
            hi = torch.as_tensor(self.hi, dtype=dtype, device=device)
            self._cache[key] = (vol, lo, hi)
        return self._cache[key]

    def sample(self, points: Float[Tensor, "... 3"]) -> Float[Tensor, "..."]:
        """Signed distance (m) at points in the mesh frame; differentiable w.r.t. ``points`` (trilinear)."""
        if points.shape[-1] != 3:
            raise InputError(f"SdfGrid.sample: points must be (..., 3), got {tuple(points.shape)}")
        dtype = points.dtype if points.dtype in (torch.float32, torch.float64) else torch.float32
        pts = points.to(dtype)
        vol, lo, hi = self._tensors(dtype, pts.device)
        clamped = torch.minimum(torch.maximum(pts, lo), hi)
        sq = ((pts - clamped) ** 2).sum(-1)
        outside = torch.where(sq > 0, sq.clamp_min(1e-30).sqrt(), torch.zeros_like(sq))  # finite gradient at 0
        coords = 2.0 * (clamped - lo) / (hi - lo) - 1.0
        flat = coords.reshape(1, -1, 1, 1, 3)
        d = F_nn.grid_sample(vol, flat, mode="bilinear", padding_mode="border", align_corners=True)
        return d.reshape(points.shape[:-1]) + outside

    def gradient(self, points: Float[Tensor, "... 3"]) -> Float[Tensor, "... 3"]:
        """d sdf / d point at points (autograd through ``sample``); not unit length in general."""
        p = points.detach().clone().requires_grad_(True)
        with torch.enable_grad():
            d = self.sample(p)
            (g,) = torch.autograd.grad(d.sum(), p)
        return g

    def query_np(self, points: Float[np.ndarray, "... 3"]) -> Float[np.ndarray, "..."]:
        """``sample`` for numpy points (float64 math), without autograd."""
        with torch.no_grad():
            return self.sample(torch.as_tensor(np.asarray(points, dtype=np.float64))).numpy()

    def save_npz(self, path) -> None:
        """Write values/lo/hi to an .npz atomically."""
        import os
        import tempfile

        path = os.fspath(path)
        d = os.path.dirname(os.path.abspath(path))
        fd, tmp = tempfile.mkstemp(dir=d, suffix=".npz.tmp")
        os.close(fd)
        with open(tmp, "wb") as fh:
            np.savez(fh, values=self.values, lo=self.lo, hi=self.hi)
        os.replace(tmp, path)

    @classmethod
    def load_npz(cls, path) -> "SdfGrid":
        with np.load(path) as z:
            return cls(z["values"], z["lo"], z["hi"])
