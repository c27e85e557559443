"""MANO loader: round trip of a pkl in the official structure, refusal of foreign classes, validation, cache."""

from __future__ import annotations

import os
import pickle
import sys

import numpy as np
import pytest
import torch
import trimesh

from hand_fake_mano import make_fake_mano, write_fake_mano_pkl
from reisom_core.errors import InputError, ModelUnavailableError
from reisom_core.hand import load_hand_model
from reisom_core.hand.mano_loader import MANO_SHAPES, load_mano_arrays, load_mano_data, read_mano_pkl


@pytest.mark.parametrize("protocol", [0, 2, 4])
def test_round_trip_exact(tmp_path, protocol):
    arrays = make_fake_mano(3)
    path = write_fake_mano_pkl(tmp_path / "MANO_RIGHT.pkl", arrays, protocol=protocol)
    assert "chumpy" not in sys.modules
    got = read_mano_pkl(path)
    assert set(got) == set(MANO_SHAPES)
    for key in MANO_SHAPES:
        np.testing.assert_array_equal(got[key], np.asarray(arrays[key]), err_msg=key)
    assert "chumpy" not in sys.modules  # nothing imported chumpy-named modules


def test_python2_module_names(tmp_path):
    """The official files are Python 2 pickles: numpy.core.multiarray, copy_reg, scipy.sparse.csc, __builtin__."""
    arrays = make_fake_mano(2)
    path = write_fake_mano_pkl(tmp_path / "MANO_RIGHT.pkl", arrays, protocol=0)
    raw = path.read_bytes()
    for new, old in [(b"cnumpy.core.multiarray\n", b"cnumpy._core.multiarray\n"), (b"ccopy_reg\n", b"ccopyreg\n"),
                     (b"cscipy.sparse.csc\n", b"cscipy.sparse._csc\n"), (b"c__builtin__\n", b"cbuiltins\n")]:
        raw = raw.replace(old, new)  # (pickle's fix_imports already writes some of the Python 2 names)
        assert new in raw and old not in raw
    path.write_bytes(raw)
    got = read_mano_pkl(path)
    for key in MANO_SHAPES:
        np.testing.assert_array_equal(got[key], np.asarray(arrays[key]), err_msg=key)


def test_cache_written_and_used(tmp_path):
    arrays = make_fake_mano(4)
    path = write_fake_mano_pkl(tmp_path / "MANO_RIGHT.pkl", arrays)
    cache = tmp_path / "cache"
    first = load_mano_arrays(path, cache_dir=cache)
    files = list(cache.glob("MANO_RIGHT_*.npz"))
    assert len(files) == 1
    with np.load(files[0], allow_pickle=False) as z:  # the cache itself needs no pickle
        np.testing.assert_array_equal(z["shapedirs"], arrays["shapedirs"])
    # a changed pkl gets a new key (sha256), not the stale cache
    arrays2 = make_fake_mano(5)
    write_fake_mano_pkl(path, arrays2)
    second = load_mano_arrays(path, cache_dir=cache)
    assert len(list(cache.glob("MANO_RIGHT_*.npz"))) == 2
    np.testing.assert_array_equal(second["shapedirs"], arrays2["shapedirs"])
    assert not np.array_equal(first["shapedirs"], second["shapedirs"])


class _Evil:
    def __init__(self, cmd):
        self.cmd = cmd

    def __reduce__(self):
        return (os.system, (self.cmd,))


class _EvilEval:
    def __reduce__(self):
        return (eval, ("1+1",))


@pytest.mark.parametrize("payload", ["system", "eval", "ordered"])
def test_foreign_class_refused_and_not_executed(tmp_path, payload):
    marker = tmp_path / "pwned"
    arrays = {k: np.zeros(s) for k, s in MANO_SHAPES.items()}
    if payload == "system":
        arrays["bs_style"] = _Evil(f"touch {marker}")
    elif payload == "eval":
        arrays["bs_style"] = _EvilEval()
    else:
        from collections import OrderedDict
        arrays["bs_style"] = OrderedDict(a=1)
    path = tmp_path / "MANO_RIGHT.pkl"
    with open(path, "wb") as fh:
        pickle.dump(arrays, fh, protocol=2)
    with pytest.raises(InputError) as err:
        read_mano_pkl(path)
    msg = str(err.value)
    assert str(path) in msg and "refusing" in msg
    assert {"system": "system", "eval": "eval", "ordered": "OrderedDict"}[payload] in msg
    assert not marker.exists()


def test_wrong_shape_names_key(tmp_path):
    arrays = make_fake_mano(6)
    arrays["posedirs"] = arrays["posedirs"][:, :, :100]
    path = write_fake_mano_pkl(tmp_path / "MANO_RIGHT.pkl", arrays)
    with pytest.raises(InputError, match="posedirs.*expected \\(778, 3, 135\\)"):
        read_mano_pkl(path)
    arrays = make_fake_mano(6)
    del arrays["hands_mean"]
    path = write_fake_mano_pkl(tmp_path / "MANO_RIGHT.pkl", arrays)
    with pytest.raises(InputError, match="hands_mean"):
        read_mano_pkl(path)


def test_truncated_pkl_is_input_error(tmp_path):
    path = write_fake_mano_pkl(tmp_path / "MANO_RIGHT.pkl", make_fake_mano(7))
    data = path.read_bytes()
    path.write_bytes(data[: len(data) // 2])
    with pytest.raises(InputError, match="MANO_RIGHT.pkl"):
        read_mano_pkl(path)


def test_load_hand_model_mano_and_auto(fake_mano_dir, tmp_path, monkeypatch, caplog):
    monkeypatch.setenv("REISOM_MANO_CACHE_DIR", str(tmp_path / "cache"))
    with caplog.at_level("INFO", logger="reisom_core.hand"):
        m = load_hand_model("right", kind="mano", mano_dir=fake_mano_dir)
    assert m.name == "mano" and m.num_vertices == 778 and "MANO" in caplog.text
    assert m.contact_vertex_ids.shape == (115,)
    assert m.fingertip_vertex_ids.tolist() == [745, 317, 444, 556, 673]
    monkeypatch.setenv("REISOM_MANO_DIR", str(fake_mano_dir))
    assert load_hand_model("left", kind="auto").name == "mano"
    monkeypatch.setenv("REISOM_MANO_DIR", str(tmp_path / "nowhere"))
    assert load_hand_model("right", kind="auto").name == "open"
    with pytest.raises(ModelUnavailableError, match="MANO_RIGHT.pkl.*mano.is.tue.mpg.de.*REISOM_MANO_DIR"):
        load_hand_model("right", kind="mano")


def test_mano_closed_mesh_counts_and_watertight(fake_mano_dir, tmp_path):
    m = load_hand_model("right", kind="mano", mano_dir=fake_mano_dir, cache_dir=tmp_path)
    pose = torch.zeros(2, 48)
    pose[1] = 0.3 * torch.randn(48, generator=torch.Generator().manual_seed(0))
    out = m(pose)
    vc, fc = m.closed_mesh(out.vertices)
    assert vc.shape == (2, 779, 3) and fc.shape == (1554, 3)
    for b in range(2):
        mesh = trimesh.Trimesh(vc[b].numpy(), fc.numpy(), process=False)
        assert mesh.is_watertight and mesh.is_winding_consistent


def test_mano_matches_reference_lbs(fake_mano_dir, tmp_path):
    """Our batched LBS against a per-frame loop written from MANO's formulas (posedirs, FK, skinning)."""
    from scipy.spatial.transform import Rotation

    arrays = load_mano_arrays(fake_mano_dir / "MANO_RIGHT.pkl", cache_dir=tmp_path)
    m = load_hand_model("right", kind="mano", mano_dir=fake_mano_dir, cache_dir=tmp_path, dtype=torch.float64)
    rng = np.random.default_rng(0)
    pose = rng.normal(scale=0.4, size=(3, 48))
    betas = rng.normal(size=10)
    transl = rng.normal(scale=0.1, size=(3, 3))
    out = m(torch.tensor(pose), torch.tensor(betas), torch.tensor(transl))
    parents = arrays["kintree_table"][0].astype(np.int64)
    for t in range(3):
        vs = arrays["v_template"] + arrays["shapedirs"] @ betas
        J = arrays["J_regressor"] @ vs
        R = Rotation.from_rotvec(pose[t].reshape(16, 3)).as_matrix()
        feat = np.concatenate([(R[j] - np.eye(3)).ravel() for j in range(1, 16)])
        vp = vs + arrays["posedirs"] @ feat
        G = [None] * 16
        for j in range(16):
            L = np.eye(4)
            L[:3, :3] = R[j]
            L[:3, 3] = J[j] - (J[parents[j]] if j else 0)
            G[j] = L if j == 0 else G[parents[j]] @ L
        A = []
        for j in range(16):
            Gj = G[j].copy()
            Gj[:3, 3] -= Gj[:3, :3] @ J[j]
            A.append(Gj)
        A = np.stack(A)
        Tv = np.einsum("vj,jab->vab", arrays["weights"], A)
        v = np.einsum("vab,vb->va", Tv[:, :3, :3], vp) + Tv[:, :3, 3] + transl[t]
        np.testing.assert_allclose(out.vertices[t].numpy(), v, atol=1e-12)
        joints = np.stack([G[j][:3, 3] for j in range(16)]) + transl[t]
        np.testing.assert_allclose(out.joints[t, :16].numpy(), joints, atol=1e-12)
        np.testing.assert_allclose(out.joints[t, 16:].numpy(), v[[745, 317, 444, 556, 673]], atol=1e-12)


def test_left_shapedirs_fix(tmp_path):
    right = make_fake_mano(8)
    left = make_fake_mano(9)
    left["shapedirs"] = left["shapedirs"].copy()
    left["shapedirs"][:, 0, :] = right["shapedirs"][:, 0, :]  # the distributed left file's defect
    write_fake_mano_pkl(tmp_path / "MANO_RIGHT.pkl", right)
    write_fake_mano_pkl(tmp_path / "MANO_LEFT.pkl", left)
    data = load_mano_data(tmp_path / "MANO_LEFT.pkl", cache_dir=tmp_path / "c")
    np.testing.assert_array_equal(data.shapedirs[:, 0, :], -right["shapedirs"][:, 0, :])
    np.testing.assert_array_equal(data.shapedirs[:, 1:, :], left["shapedirs"][:, 1:, :])
    raw = load_mano_data(tmp_path / "MANO_LEFT.pkl", cache_dir=tmp_path / "c", fix_left_shapedirs=False)
    np.testing.assert_array_equal(raw.shapedirs, left["shapedirs"])


def test_pca_pose_conversion(fake_mano_dir, tmp_path):
    m = load_hand_model("right", kind="mano", mano_dir=fake_mano_dir, cache_dir=tmp_path, dtype=torch.float64)
    arrays = make_fake_mano(0)
    coeffs = torch.randn(2, 6, dtype=torch.float64)
    glob = torch.randn(2, 3, dtype=torch.float64)
    full = m.full_hand_pose(glob, coeffs)
    expect = coeffs.numpy() @ arrays["hands_components"][:6] + arrays["hands_mean"]
    np.testing.assert_allclose(full[:, 3:].numpy(), expect, atol=1e-12)
    np.testing.assert_array_equal(full[:, :3].numpy(), glob.numpy())
    flat = m.full_hand_pose(glob, coeffs, add_mean=False)
    np.testing.assert_allclose(flat[:, 3:].numpy(), coeffs.numpy() @ arrays["hands_components"][:6], atol=1e-12)


def test_matches_smplx_mano(fake_mano_dir, tmp_path):
    """Cross-check against smplx.MANO (flat_hand_mean=True) on the same arrays (skipped without smplx)."""
    smplx = pytest.importorskip("smplx")
    arrays = load_mano_arrays(fake_mano_dir / "MANO_RIGHT.pkl", cache_dir=tmp_path)
    npz = tmp_path / "MANO_RIGHT.npz"
    np.savez(npz, **arrays)
    ref = smplx.MANO(model_path=str(npz), is_rhand=True, ext="npz", use_pca=False, flat_hand_mean=True,
                     num_betas=10, dtype=torch.float64)
    ours = load_hand_model("right", kind="mano", mano_dir=fake_mano_dir, cache_dir=tmp_path, dtype=torch.float64)
    g = torch.Generator().manual_seed(0)
    pose = 0.5 * torch.randn(4, 48, generator=g, dtype=torch.float64)
    betas = torch.randn(4, 10, generator=g, dtype=torch.float64)
    transl = 0.1 * torch.randn(4, 3, generator=g, dtype=torch.float64)
    r = ref(betas=betas, global_orient=pose[:, :3], hand_pose=pose[:, 3:], transl=transl)
    o = ours(pose, betas, transl)
    # smplx's Rodrigues adds 1e-8 to the axis-angle before its norm: agreement to 0.1 micrometre, not to 1e-12
    torch.testing.assert_close(o.vertices, r.vertices, rtol=0, atol=1e-7)
    torch.testing.assert_close(o.joints[:, :16], r.joints[:, :16], rtol=0, atol=1e-7)
