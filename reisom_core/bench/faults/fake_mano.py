"""Fake MANO arrays and a pkl in the official structure (chumpy-style objects, a scipy csc J_regressor): for the
hand tests and the fault campaign (a structure-faithful file to mutate), since the real files are not shipped."""

from __future__ import annotations

import pickle
import sys
import types
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

import numpy as np
import scipy.sparse as sp


@contextmanager
def modules_installed(mods: dict[str, types.ModuleType]) -> Iterator[dict[str, types.ModuleType]]:
    """``mods`` importable under their names (``sys.modules``) inside the block, so pickle names their classes
    as the real modules' (chumpy); afterwards every name is as before (removed, or the module it had)."""
    saved = {k: sys.modules.get(k) for k in mods}
    sys.modules.update(mods)
    try:
        yield mods
    finally:
        for k, v in saved.items():
            if v is None:
                sys.modules.pop(k, None)
            else:
                sys.modules[k] = v


def _fake_chumpy_modules() -> dict[str, types.ModuleType]:
    """Modules named like chumpy's, holding classes that pickle the way chumpy objects do."""
    ch_mod = types.ModuleType("chumpy.ch")
    reo_mod = types.ModuleType("chumpy.reordering")
    root = types.ModuleType("chumpy")

    class Ch:  # chumpy.ch.Ch: state is its __dict__ minus weak dictionaries, with the value in 'x'
        def __init__(self, x):
            self.x = np.asarray(x)
            self._status = "undefined"
            self._itr = None
            self._depends_on_deps = {}
            self._dirty_vars = set()

        def __getstate__(self):
            return dict(self.__dict__)

    class Select(Ch):  # chumpy.reordering.Select: a.ravel()[idxs].reshape(preferred_shape)
        def __init__(self, a, idxs, preferred_shape):
            self.a = a
            self.idxs = np.asarray(idxs)
            self.preferred_shape = preferred_shape
            self._status = "undefined"
            self._dirty_vars = set()

    Ch.__module__, Ch.__qualname__ = "chumpy.ch", "Ch"
    Select.__module__, Select.__qualname__ = "chumpy.reordering", "Select"
    ch_mod.Ch = Ch
    reo_mod.Select = Select
    root.ch, root.reordering, root.Ch = ch_mod, reo_mod, Ch
    return {"chumpy": root, "chumpy.ch": ch_mod, "chumpy.reordering": reo_mod}


def _disk_mesh(rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """A topological disk with MANO's counts: 778 vertices, 1538 faces, one 16-edge boundary (the 'wrist')."""
    n_ring, per = 48, 16
    verts = []
    for r in range(n_ring):
        x = -0.004 * r
        rad = 0.02 * np.sqrt(1.0 - (r / n_ring) ** 2) + 0.002
        for k in range(per):
            a = 2 * np.pi * k / per
            verts.append((x, rad * np.cos(a), rad * np.sin(a)))
    verts.append((-0.004 * n_ring, 0.0, 0.0))  # apex closes the far end
    faces = []
    for r in range(n_ring - 1):
        for k in range(per):
            a, b = r * per + k, r * per + (k + 1) % per
            c, d = a + per, b + per
            faces += [(a, b, d), (a, d, c)]
    apex = len(verts) - 1
    last = (n_ring - 1) * per
    for k in range(per):
        faces.append((last + k, last + (k + 1) % per, apex))
    verts_l, faces_l = [list(v) for v in verts], [list(f) for f in faces]
    for i in range(9):  # split 9 faces 1 -> 3 to reach 778 vertices / 1538 faces
        f = faces_l.pop(100 * i + 7)
        c = np.mean([verts_l[j] for j in f], axis=0)
        verts_l.append(list(c))
        m = len(verts_l) - 1
        faces_l += [[f[0], f[1], m], [f[1], f[2], m], [f[2], f[0], m]]
    V = np.asarray(verts_l)
    F = np.asarray(faces_l, dtype=np.uint32)
    # orient outward (the winding above goes inward or outward depending on ring direction): check volume sign
    v0, v1, v2 = V[F[:, 0]], V[F[:, 1]], V[F[:, 2]]
    if np.einsum("ij,ij->i", v0, np.cross(v1, v2)).sum() < 0:
        F = F[:, [0, 2, 1]]
    return V, F


def make_fake_mano(seed: int = 0) -> dict:
    """Arrays of MANO's shapes, random but plausible (convex weights/regressor), in a dict like the real pkl."""
    rng = np.random.default_rng(seed)
    V, F = _disk_mesh(rng)
    weights = rng.dirichlet(np.full(16, 0.3), size=778)
    jreg = np.zeros((16, 778))
    for j in range(16):
        cols = rng.choice(778, size=12, replace=False)
        jreg[j, cols] = rng.dirichlet(np.ones(12))
    kintree = np.array([[4294967295, 0, 1, 2, 0, 4, 5, 0, 7, 8, 0, 10, 11, 0, 13, 14], np.arange(16)], dtype=np.int64)
    return {
        "v_template": V,
        "f": F,
        "J_regressor": jreg,
        "weights": weights,
        "posedirs": rng.normal(scale=1e-3, size=(778, 3, 135)),
        "shapedirs": rng.normal(scale=1e-3, size=(778, 3, 10)),
        "kintree_table": kintree,
        "hands_components": rng.normal(size=(45, 45)),
        "hands_mean": rng.normal(scale=0.1, size=45),
        "J": jreg @ V,
        "hands_coeffs": rng.normal(size=(10, 45)),
        "bs_style": "lbs",
        "bs_type": "lrotmin",
    }


def write_fake_mano_pkl(path: Path, arrays: dict, protocol: int = 2) -> Path:
    """Pickle ``arrays`` the way the official file is structured: shapedirs a chumpy Ch, weights a chumpy
    Select over a Ch, J_regressor a scipy csc matrix, the rest numpy arrays and strings."""
    with modules_installed(_fake_chumpy_modules()) as mods:
        Ch = mods["chumpy.ch"].Ch
        Select = mods["chumpy.reordering"].Select
        d = dict(arrays)
        d["shapedirs"] = Ch(arrays["shapedirs"])
        w = np.asarray(arrays["weights"])
        perm = np.random.default_rng(1).permutation(w.size)
        shuffled = np.empty(w.size)
        shuffled[perm] = w.ravel()
        d["weights"] = Select(Ch(shuffled), perm, w.shape)  # a.ravel()[idxs].reshape(shape) == weights
        d["J_regressor"] = sp.csc_matrix(arrays["J_regressor"])
        with open(path, "wb") as fh:
            pickle.dump(d, fh, protocol=protocol)
    return path
