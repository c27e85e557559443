"""Ray casting against a triangle mesh with Embree (trimesh + embreex): first hit, all hits, first and last hits.

A hit is "front" when the ray enters the surface (face_normal . dir < 0) and "back" when it leaves (> 0), for an
outward-oriented mesh. Directions need not be unit length; distances are along the unit direction.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import trimesh
from jaxtyping import Bool, Float, Int

from ..errors import InputError


@dataclass
class RayHits:
    """All hits of a batch of rays, sorted by ray index then distance (M hits in total)."""

    ray_index: Int[np.ndarray, "M"]
    locations: Float[np.ndarray, "M 3"]
    face_index: Int[np.ndarray, "M"]
    distance: Float[np.ndarray, "M"]
    facing: Float[np.ndarray, "M"]  # face_normal . unit dir: < 0 front (entering), > 0 back (leaving)

    def counts(self, num_rays: int) -> Int[np.ndarray, "N"]:
        """Number of hits per ray."""
        return np.bincount(self.ray_index, minlength=num_rays)


class MeshRaycaster:
    """Embree-accelerated ray queries on a fixed mesh (vertices in metres, any frame; rays in the same frame)."""

    def __init__(self, vertices: Float[np.ndarray, "V 3"], faces: Int[np.ndarray, "F 3"]):
        vertices = np.asarray(vertices, dtype=np.float64)
        faces = np.asarray(faces, dtype=np.int64)
        if vertices.ndim != 2 or vertices.shape[1] != 3 or faces.ndim != 2 or faces.shape[1] != 3 or len(faces) == 0:
            raise InputError(f"MeshRaycaster: need vertices (V,3) and faces (F,3), got {vertices.shape}, {faces.shape}")
        self.mesh = trimesh.Trimesh(vertices=vertices, faces=faces, process=False, validate=False)
        if not trimesh.ray.has_embree:
            raise InputError("MeshRaycaster: embreex is not installed (pip install embreex); rays would be 100x slower")
        self._intersector = trimesh.ray.ray_pyembree.RayMeshIntersector(self.mesh)
        self.face_normals = np.asarray(self.mesh.face_normals)
        self._box = np.stack([vertices.min(0), vertices.max(0)])

    @staticmethod
    def _prep(origins, dirs) -> tuple[np.ndarray, np.ndarray]:
        o = np.asarray(origins, dtype=np.float64)
        d = np.asarray(dirs, dtype=np.float64)
        o, d = np.broadcast_arrays(o.reshape(-1, 3) if o.size == 3 else o, d)
        if o.ndim != 2 or o.shape[1] != 3:
            raise InputError(f"MeshRaycaster: origins/dirs must be (N,3), got {o.shape}")
        n = np.linalg.norm(d, axis=1, keepdims=True)
        if np.any(n == 0):
            raise InputError("MeshRaycaster: zero-length ray direction")
        return np.ascontiguousarray(o), np.ascontiguousarray(d / n)

    def first_hits(
        self, origins: Float[np.ndarray, "N 3"] | Float[np.ndarray, "3"], dirs: Float[np.ndarray, "N 3"]
    ) -> tuple[Bool[np.ndarray, "N"], Float[np.ndarray, "N 3"], Int[np.ndarray, "N"], Float[np.ndarray, "N"]]:
        """(hit, location (NaN if none), face (-1 if none), distance (inf if none)) of the nearest hit per ray."""
        o, d = self._prep(origins, dirs)
        N = len(o)
        tri, ray, loc = self._intersector.intersects_id(o, d, multiple_hits=False, return_locations=True)
        hit = np.zeros(N, bool)
        hit[ray] = True
        locations = np.full((N, 3), np.nan)
        locations[ray] = loc
        face = np.full(N, -1, np.int64)
        face[ray] = tri
        dist = np.full(N, np.inf)
        dist[ray] = np.einsum("ij,ij->i", loc - o[ray], d[ray])
        return hit, locations, face, dist

    def all_hits(self, origins: Float[np.ndarray, "N 3"], dirs: Float[np.ndarray, "N 3"], max_hits: int = 64) -> RayHits:
        """Every hit along every ray (up to ``max_hits`` per ray), sorted by ray then distance."""
        o, d = self._prep(origins, dirs)
        tri, ray, loc = self._intersector.intersects_id(o, d, multiple_hits=True, max_hits=max_hits,
                                                        return_locations=True)
        tri = np.asarray(tri, np.int64)
        ray = np.asarray(ray, np.int64)
        loc = np.asarray(loc, np.float64).reshape(-1, 3)
        dist = np.einsum("ij,ij->i", loc - o[ray], d[ray])
        order = np.lexsort((dist, ray))
        tri, ray, loc, dist = tri[order], ray[order], loc[order], dist[order]
        facing = np.einsum("ij,ij->i", self.face_normals[tri], d[ray])
        return RayHits(ray, loc, tri, dist, facing)

    def first_and_last_hits(
        self, origins: Float[np.ndarray, "N 3"], dirs: Float[np.ndarray, "N 3"]
    ) -> tuple[Bool[np.ndarray, "N"], Float[np.ndarray, "N 3"], Float[np.ndarray, "N 3"],
               Int[np.ndarray, "N"], Int[np.ndarray, "N"]]:
        """(hit, first (N,3), last (N,3), first_face, last_face); NaN / -1 where a ray misses the mesh.

        For a camera ray, ``first`` is the visible surface point and ``last`` the far side of the object.
        Rays starting outside the mesh's bounding box take two Embree casts (forward, and backward from beyond
        the box); rays starting inside it walk through all hits.
        """
        o, d = self._prep(origins, dirs)
        N = len(o)
        hit = np.zeros(N, bool)
        first = np.full((N, 3), np.nan)
        last = np.full((N, 3), np.nan)
        ff = np.full(N, -1, np.int64)
        lf = np.full(N, -1, np.int64)
        pad = 1e-6 * float(np.ptp(self._box, axis=0).max()) + 1e-9
        lo, hi = self._box[0] - pad, self._box[1] + pad
        d_safe = np.where(np.abs(d) < 1e-15, 1e-15, d)
        t1, t2 = (lo - o) / d_safe, (hi - o) / d_safe
        tmin = np.minimum(t1, t2).max(1)
        tmax = np.maximum(t1, t2).min(1)
        meets_box = tmax >= np.maximum(tmin, 0.0)
        inside_box = np.all((o > lo) & (o < hi), axis=1)
        fast = np.nonzero(meets_box & ~inside_box)[0]
        slow = np.nonzero(meets_box & inside_box)[0]
        if len(fast):
            h, loc, face, _ = self.first_hits(o[fast], d[fast])
            fh = fast[h]
            hit[fh], first[fh], ff[fh] = True, loc[h], face[h]
            back_o = o[fh] + d[fh] * (tmax[fh] + 2 * pad)[:, None]
            hb, locb, faceb, _ = self.first_hits(back_o, -d[fh])
            last[fh[hb]], lf[fh[hb]] = locb[hb], faceb[hb]
            # A reverse ray that misses (grazing precision) keeps the forward hit as the last one too.
            last[fh[~hb]], lf[fh[~hb]] = first[fh[~hb]], ff[fh[~hb]]
        if len(slow):
            hs = self.all_hits(o[slow], d[slow])
            if len(hs.ray_index):
                starts = np.r_[True, hs.ray_index[1:] != hs.ray_index[:-1]]
                ends = np.r_[hs.ray_index[1:] != hs.ray_index[:-1], True]
                r0, r1 = slow[hs.ray_index[starts]], slow[hs.ray_index[ends]]
                hit[r0] = True
                first[r0], ff[r0] = hs.locations[starts], hs.face_index[starts]
                last[r1], lf[r1] = hs.locations[ends], hs.face_index[ends]
        return hit, first, last, ff, lf

    def facing(self, face_index: Int[np.ndarray, "N"], dirs: Float[np.ndarray, "N 3"]) -> Float[np.ndarray, "N"]:
        """face_normal . unit(dir): negative for a front (entering) hit, positive for a back one; NaN for -1."""
        d = np.asarray(dirs, np.float64)
        d = d / np.linalg.norm(d, axis=-1, keepdims=True)
        out = np.full(len(face_index), np.nan)
        ok = face_index >= 0
        out[ok] = np.einsum("ij,ij->i", self.face_normals[face_index[ok]], d[ok])
        return out

    def contains(self, points: Float[np.ndarray, "N 3"]) -> Bool[np.ndarray, "N"]:
        """Inside test for a watertight mesh (ray parity, Embree)."""
        return np.asarray(self._intersector.contains_points(np.asarray(points, np.float64)), bool)
