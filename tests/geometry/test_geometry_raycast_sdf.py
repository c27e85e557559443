"""Ray casting (first / all / first-and-last hits) and the signed distance grid against exact distances."""

import time

import numpy as np
import pytest
import torch
import trimesh

from reisom_core.errors import InputError
from reisom_core.geometry import MeshRaycaster, SdfGrid
from reisom_core.geometry.sdf import MeshDistance


def _box(extents=(0.1, 0.1, 0.1)):
    m = trimesh.creation.box(extents=extents)
    return np.asarray(m.vertices), np.asarray(m.faces)


def test_first_and_last_hits_on_box():
    v, f = _box()
    rc = MeshRaycaster(v, f)
    rng = np.random.default_rng(0)
    xy = rng.uniform(-0.045, 0.045, (1000, 2))
    o = np.c_[xy, np.full(1000, -1.0)]
    d = np.tile([0.0, 0.0, 2.0], (1000, 1))  # non-unit directions are fine
    o = np.vstack([o, [[0.5, 0.5, -1.0]]])  # one miss
    d = np.vstack([d, [[0.0, 0.0, 1.0]]])
    hit, first, last, ff, lf = rc.first_and_last_hits(o, d)
    assert hit[:1000].all() and not hit[1000]
    np.testing.assert_allclose(first[:1000, 2], -0.05, atol=1e-6)
    np.testing.assert_allclose(last[:1000, 2], 0.05, atol=1e-6)
    np.testing.assert_allclose(first[:1000, :2], xy, atol=1e-6)
    assert np.isnan(first[1000]).all() and ff[1000] == -1 and lf[1000] == -1
    # front face at entry, back face at exit
    assert (rc.facing(ff[:1000], d[:1000]) < 0).all()
    assert (rc.facing(lf[:1000], d[:1000]) > 0).all()
    h1, loc, face, dist = rc.first_hits(o, d)
    np.testing.assert_allclose(loc[:1000], first[:1000], atol=1e-6)
    np.testing.assert_allclose(dist[:1000], 0.95, atol=1e-6)
    assert np.isinf(dist[1000])
    hits = rc.all_hits(o, d)
    assert (hits.counts(1001)[:1000] == 2).all()
    assert (np.diff(hits.distance)[np.diff(hits.ray_index) == 0] > 0).all()


def test_raycast_rate_10k():
    v, f = _box()
    rc = MeshRaycaster(v, f)
    rng = np.random.default_rng(1)
    o = np.zeros((10_000, 3)) + [0, 0, -1.0]
    d = np.c_[rng.uniform(-0.04, 0.04, (10_000, 2)), np.ones(10_000)]
    t = time.perf_counter()
    rc.first_and_last_hits(o, d)
    assert time.perf_counter() - t < 1.0  # tens of ms normally; loose bound for a loaded machine


def test_raycaster_rejects_bad_input():
    with pytest.raises(InputError):
        MeshRaycaster(np.zeros((3, 2)), np.zeros((1, 3), int))


def _sphere(r=0.05):
    m = trimesh.creation.icosphere(subdivisions=4, radius=r)
    return np.asarray(m.vertices), np.asarray(m.faces)


def test_sdf_grid_against_exact_trimesh():
    m = trimesh.creation.box(extents=(0.1, 0.06, 0.08))
    m = m.union(trimesh.creation.icosphere(subdivisions=3, radius=0.04).apply_translation([0.05, 0, 0]),
                engine="manifold")
    v, f = np.asarray(m.vertices), np.asarray(m.faces)
    g = SdfGrid.from_mesh(v, f, resolution=64, padding_m=0.03)
    rng = np.random.default_rng(2)
    p = rng.uniform(g.lo, g.hi, (250, 3))
    exact = -trimesh.proximity.signed_distance(m, p)  # trimesh: positive inside
    approx = g.query_np(p)
    err = np.abs(approx - exact)
    assert err.mean() < 1e-3 and np.median(err) < 3e-4, (err.mean(), err.max())
    assert np.all(np.sign(approx[np.abs(exact) > 3e-3]) == np.sign(exact[np.abs(exact) > 3e-3]))
    np.testing.assert_allclose(MeshDistance(v, f).signed(p), exact, atol=1e-5)


def test_sdf_sample_sphere_outside_grid_and_gradient():
    v, f = _sphere(0.05)
    g = SdfGrid.from_mesh(v, f, resolution=48, padding_m=0.02)
    pts = torch.tensor([[0.015, 0.0, 0.0], [0.03, 0.0, 0.0], [0.0, 0.07, 0.0], [0.0, 0.0, 0.3]],
                       dtype=torch.float64, requires_grad=True)
    d = g.sample(pts)
    np.testing.assert_allclose(d.detach().numpy(), [-0.035, -0.02, 0.02, 0.25], atol=1.5e-3)
    d.sum().backward()
    assert torch.isfinite(pts.grad).all()
    gr = g.gradient(torch.tensor([[0.06, 0.0, 0.0], [0.0, 0.0, -0.035]], dtype=torch.float32))
    assert gr.dtype == torch.float32
    np.testing.assert_allclose(gr.numpy(), [[1, 0, 0], [0, 0, -1]], atol=0.05)
    # batched shapes
    assert g.sample(torch.zeros(2, 5, 3)).shape == (2, 5)
    # increases monotonically beyond the grid
    far = g.query_np(np.array([[0, 0, 0.2], [0, 0, 0.4], [0, 0, 0.8]]))
    np.testing.assert_allclose(np.diff(far), [0.2, 0.4], atol=1e-3)


def test_sdf_save_load(tmp_path):
    v, f = _sphere(0.03)
    g = SdfGrid.from_mesh(v, f, resolution=16)
    g.save_npz(tmp_path / "s.npz")
    g2 = SdfGrid.load_npz(tmp_path / "s.npz")
    np.testing.assert_array_equal(g.values, g2.values)
    np.testing.assert_allclose(g2.query_np(np.zeros((1, 3))), g.query_np(np.zeros((1, 3))))


def test_first_and_last_match_all_hits_on_concave_mesh():
    # a torus: rays through the hole area meet 2 or 4 surfaces; some rays start inside the bounding box
    m = trimesh.creation.torus(major_radius=0.05, minor_radius=0.015)
    v, f = np.asarray(m.vertices), np.asarray(m.faces)
    rc = MeshRaycaster(v, f)
    rng = np.random.default_rng(3)
    # side rays in the torus plane cross the tube twice (4 hits); some rays start inside the bounding box
    o = np.vstack([np.tile([-0.5, 0.0, 0.0], (800, 1)), rng.uniform(-0.03, 0.03, (200, 3))])
    d = np.vstack([rng.uniform([-0.01, -0.07, -0.02], [0.01, 0.07, 0.02], (800, 3)) - [-0.5, 0.0, 0.0],
                   rng.normal(size=(200, 3))])
    hit, first, last, ff, lf = rc.first_and_last_hits(o, d)
    h = rc.all_hits(o, d)
    counts = h.counts(len(o))
    assert (counts[:800][hit[:800]] % 2 == 0).all() and not counts[~hit].any() and (counts == 4).any()
    starts = np.r_[True, h.ray_index[1:] != h.ray_index[:-1]]
    ends = np.r_[h.ray_index[1:] != h.ray_index[:-1], True]
    np.testing.assert_allclose(first[h.ray_index[starts]], h.locations[starts], atol=1e-9)
    np.testing.assert_allclose(last[h.ray_index[ends]], h.locations[ends], atol=1e-9)
    np.testing.assert_array_equal(lf[h.ray_index[ends]], h.face_index[ends])
