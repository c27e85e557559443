"""The reconstruction's per-process setup reuse (reisom_core.optim.setup_cache): a live run worker's later windows
get the object SDF grid and the hand-vertex subset the first one built, and what they get is what a fresh build
gives (the offline results cannot change)."""

from __future__ import annotations

import numpy as np
import torch
import trimesh

from reisom_core.geometry.sdf import SdfGrid
from reisom_core.optim.fast_hand import _farthest_point_subset, farthest_point_subset
from reisom_core.optim.setup_cache import SDF_GRIDS, SUBSETS, object_sdf_grid


def _box(size: float):
    m = trimesh.creation.box((size, size * 0.8, size * 0.6))
    return np.asarray(m.vertices, np.float64), np.asarray(m.faces, np.int64)


def test_the_object_sdf_grid_is_built_once_per_mesh_and_grid_and_equals_a_fresh_build():
    SDF_GRIDS.clear()
    v, f = _box(0.08)
    first = object_sdf_grid(v, f, 16, 0.03)
    again = object_sdf_grid(v.copy(), f.copy(), 16, 0.03)  # the same mesh in new arrays (the next window's)
    assert again is first and SDF_GRIDS.hits == 1 and SDF_GRIDS.misses == 1
    fresh = SdfGrid.from_mesh(v, f, resolution=16, padding_m=0.03)
    np.testing.assert_array_equal(first.values, fresh.values)
    np.testing.assert_array_equal(first.lo, fresh.lo)
    # another mesh, resolution or padding is another grid
    v2, f2 = _box(0.1)
    assert object_sdf_grid(v2, f2, 16, 0.03) is not first
    assert object_sdf_grid(v, f, 20, 0.03).resolution == (20, 20, 20)
    assert object_sdf_grid(v, f, 16, 0.04) is not first
    assert SDF_GRIDS.misses == 4


def test_the_vertex_subset_is_computed_once_and_each_call_gets_its_own_tensor():
    SUBSETS.clear()
    g = torch.Generator().manual_seed(3)
    points = torch.rand(300, 3, generator=g, dtype=torch.float64)
    include = torch.tensor([5, 299])
    a = farthest_point_subset(points, 40, include)
    assert torch.equal(a, _farthest_point_subset(points, 40, include))
    a[0] = -1  # a caller changing its result does not change the next caller's
    b = farthest_point_subset(points.clone(), 40, include.clone())
    assert torch.equal(b, _farthest_point_subset(points, 40, include)) and SUBSETS.hits == 1
    assert farthest_point_subset(points, 41, include).numel() != b.numel() or SUBSETS.misses == 2
    assert SUBSETS.misses == 2
    assert torch.equal(farthest_point_subset(points, 0), torch.arange(300))  # all ids: nothing to cache


def test_the_object_mask_of_a_frame_is_rendered_once_and_equals_a_fresh_render():
    """match_contacts renders the object per frame; the interaction stage matches the same frames two or three
    times (onset check, wide matching, matching) and a live window its context frames again."""
    from reisom_core.geometry import se3
    from reisom_core.geometry.rasterize import render_mask
    from reisom_core.optim.contacts import OBJECT_MASKS, object_mask
    from reisom_core.optim.setup_cache import digest
    from reisom_core.types import CameraIntrinsics

    OBJECT_MASKS.clear()
    v, f = _box(0.08)
    K = CameraIntrinsics(200.0, 200.0, 80.0, 60.0, 160, 120)
    T = np.eye(4)
    T[:3, 3] = [0.01, -0.02, 0.4]
    key = digest(v, f)
    a = object_mask(key, v, f, T, K)
    np.testing.assert_array_equal(a, render_mask(se3.transform_points(T, v), f, K))
    assert a.shape == (120, 160) and a.dtype == bool and 0 < a.sum() < a.size
    a[:] = False  # a caller's change does not reach the next caller
    b = object_mask(key, v.copy(), f.copy(), T.copy(), K)
    np.testing.assert_array_equal(b, render_mask(se3.transform_points(T, v), f, K))
    assert OBJECT_MASKS.hits == 1 and OBJECT_MASKS.misses == 1
    T2 = T.copy()
    T2[0, 3] += 0.02  # another pose: rendered
    np.testing.assert_array_equal(object_mask(key, v, f, T2, K), render_mask(se3.transform_points(T2, v), f, K))
    assert OBJECT_MASKS.misses == 2
