"""The open hand asset: regenerated to a stated tolerance, watertight, MANO-like contact zones on the palmar side."""

from __future__ import annotations

import numpy as np
import pytest
import torch
import trimesh

from reisom_core.hand import CONTACT_ZONE_COUNTS, CONTACT_ZONE_NAMES, load_hand_model, mano_contact_candidates
from reisom_core.hand.open_hand import _load_asset_arrays, generate_open_hand


# Regeneration tolerance, stated for any CPU/BLAS and manifold3d 3.5-4.x: positions and regressed joints to 1 um,
# per-vertex weights / shape basis to 1e-6, volume and area to 1e-6 relative. The level set's vertex order and
# triangulation are not compared (manifold3d 4 orders and triangulates the same surface differently from 3.5).
POS_ATOL_M = 1e-6
ATTR_ATOL = 1e-6
MEASURE_RTOL = 1e-6


def _nearest(src: np.ndarray, dst: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    from scipy.spatial import cKDTree

    d, i = cKDTree(dst.astype(np.float64)).query(src.astype(np.float64))
    return d, i


def test_regenerating_gives_the_shipped_hand():
    shipped = _load_asset_arrays()
    fresh = generate_open_hand()
    assert set(shipped) == set(fresh)
    for key in ("parents", "generator_version"):
        np.testing.assert_array_equal(fresh[key], shipped[key], err_msg=key)
    np.testing.assert_allclose(fresh["designed_joints"], shipped["designed_joints"], rtol=0, atol=POS_ATOL_M)
    for key in fresh:
        assert fresh[key].shape == shipped[key].shape, key
    # the same surface: every vertex has a shipped vertex at the same place and vice versa
    Vf, Vs = fresh["v_template"], shipped["v_template"]
    d_fs, match = _nearest(Vf, Vs)
    d_sf, _ = _nearest(Vs, Vf)
    assert d_fs.max() <= POS_ATOL_M and d_sf.max() <= POS_ATOL_M, (d_fs.max(), d_sf.max())
    mf = trimesh.Trimesh(Vf.astype(np.float64), fresh["faces"], process=False)
    ms = trimesh.Trimesh(Vs.astype(np.float64), shipped["faces"], process=False)
    assert mf.is_watertight and mf.is_winding_consistent and mf.euler_number == ms.euler_number
    np.testing.assert_allclose([mf.volume, mf.area], [ms.volume, ms.area], rtol=MEASURE_RTOL)
    # the same rig at corresponding vertices (attributes are functions of position, so coincident ones agree)
    np.testing.assert_allclose(fresh["weights"], shipped["weights"][match], rtol=0, atol=ATTR_ATOL)
    np.testing.assert_allclose(fresh["shapedirs"], shipped["shapedirs"][match], rtol=0, atol=ATTR_ATOL)
    np.testing.assert_allclose(fresh["J_regressor"] @ Vf, shipped["J_regressor"] @ Vs, rtol=0, atol=POS_ATOL_M)
    # contact candidates and fingertips at the same places, in the same zones
    for key in ("contact_vertex_ids", "fingertip_vertex_ids"):
        np.testing.assert_allclose(Vf[fresh[key]], Vs[shipped[key]], rtol=0, atol=POS_ATOL_M, err_msg=key)
    np.testing.assert_array_equal(fresh["contact_zone_of_candidate"], shipped["contact_zone_of_candidate"])


def test_template_is_a_closed_adult_hand():
    m = load_hand_model("right", kind="open")
    assert 1500 <= m.num_vertices <= 3000
    mesh = trimesh.Trimesh(m.v_template.numpy(), m.faces.numpy(), process=False)
    assert mesh.is_watertight and mesh.is_winding_consistent and mesh.is_volume
    assert len(mesh.split(only_watertight=False)) == 1
    assert 200e-6 < mesh.volume < 500e-6  # m^3: an adult hand is a few hundred cm^3
    ext = mesh.bounds[1] - mesh.bounds[0]
    assert 0.17 < ext[0] < 0.22  # wrist to middle fingertip along x
    assert m.posedirs.abs().max() == 0 and not m.has_pose_correctives


def test_skinning_weights_are_convex_and_sparse():
    m = load_hand_model("right", kind="open", dtype=torch.float64)
    W = m.weights
    assert torch.all(W >= 0)
    torch.testing.assert_close(W.sum(-1), torch.ones(m.num_vertices, dtype=torch.float64), rtol=0, atol=1e-12)
    assert int((W > 0).sum(-1).max()) <= 4
    # shape basis: metres per unit beta, each component a real, bounded deformation
    S = m.shapedirs
    assert S.shape == (m.num_vertices, 3, 10)
    mags = S.norm(dim=1).max(0).values
    assert torch.all(mags > 5e-4) and torch.all(mags < 0.02)


@pytest.mark.parametrize("side", ["right", "left"])
def test_contact_candidates_zones_and_palmar_side(side):
    m = load_hand_model(side, kind="open", dtype=torch.float64)
    ids, zones = m.contact_vertex_ids, m.contact_zone_of_candidate
    assert ids.shape == (115,) and len(set(ids.tolist())) == 115
    assert np.bincount(zones.numpy(), minlength=6).tolist() == list(CONTACT_ZONE_COUNTS)
    n = m.vertex_normals(m.v_template[None])[0]
    assert torch.all(n[ids, 1] < 0)  # palmar side: the palm faces -y
    rest = m(torch.zeros(1, 48, dtype=torch.float64)).joints[0]
    chains = {"thumb": [13, 14, 15, 16], "index": [1, 2, 3, 17], "middle": [4, 5, 6, 18], "ring": [10, 11, 12, 19],
              "pinky": [7, 8, 9, 20]}
    names = list(chains)

    def finger_distance(p, chain):
        out = []
        for a, b in zip(chain[:-1], chain[1:]):
            A, Bp = rest[a], rest[b]
            t = ((p - A) @ (Bp - A) / ((Bp - A) @ (Bp - A))).clamp(0, 1)
            out.append((p - (A + t[:, None] * (Bp - A))).norm(dim=-1))
        return torch.stack(out, -1).min(-1).values

    for z, name in enumerate(CONTACT_ZONE_NAMES):
        pts = m.v_template[ids[zones == z]]
        if name == "palm":
            assert torch.all((pts - rest[0]).norm(dim=-1) < 0.09)
            assert torch.all(pts[:, 0].abs() < rest[4, 0].abs())  # between the wrist and the knuckles
            continue
        d = torch.stack([finger_distance(pts, chains[n]) for n in names], -1)
        assert torch.all(d.argmin(-1) == names.index(name)), name  # on its own finger
        assert torch.all((pts - rest[chains[name][-1]]).norm(dim=-1) < 0.045), name  # around the pad


def test_mano_contact_set_is_obman_115():
    ids, zones = mano_contact_candidates()
    assert ids.shape == (115,) and len(set(ids.tolist())) == 115 and ids.min() >= 0 and ids.max() < 778
    assert np.bincount(zones, minlength=6).tolist() == [19, 28, 19, 7, 25, 17]
