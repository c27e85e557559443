"""Hostile MANO pickles for the fault campaign and the loader's fuzz tests: crafted cases (each a known way a
pkl can crash, exhaust or fool a loader) and seeded random mutations of a valid, structure-faithful pkl.

Crafted objects pickle under the real numpy/scipy/chumpy names through ``__reduce__`` (or hand-written opcodes
where pickle itself would recurse), so the loader sees exactly what a tampered file would hold. Nothing here
unpickles anything: the mutants are only written to disk, for ``probe.classify_files`` to load in a worker
process.
"""

from __future__ import annotations

import os
import pickle
import random
import struct
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from reisom_core.bench.faults.fake_mano import (_fake_chumpy_modules, make_fake_mano, modules_installed,
                                                write_fake_mano_pkl)

try:
    from numpy._core.multiarray import _reconstruct as _np_reconstruct
    from numpy._core.multiarray import scalar as _np_scalar
except ImportError:  # numpy < 2
    from numpy.core.multiarray import _reconstruct as _np_reconstruct  # type: ignore[no-redef]
    from numpy.core.multiarray import scalar as _np_scalar  # type: ignore[no-redef]


class RawDtype:
    """Pickles as ``numpy.dtype(spec, False, True)`` with an arbitrary BUILD state."""

    def __init__(self, spec: str, state: tuple | None = None) -> None:
        self.spec = spec
        self.state = state if state is not None else (3, "<" if spec not in ("b1", "i1", "u1") else "|", None,
                                                      None, None, -1, -1, 0)

    def __reduce__(self) -> tuple:
        return (np.dtype, (self.spec, False, True), self.state)


class RawArray:
    """Pickles as ``_reconstruct(ndarray, (0,), b'b')`` + BUILD (1, shape, dtype, fortran, data): any parts."""

    def __init__(self, shape: Any, dtype: Any, data: Any, fortran: bool = False) -> None:
        self.shape, self.dtype, self.data, self.fortran = shape, dtype, data, fortran

    def __reduce__(self) -> tuple:
        return (_np_reconstruct, (np.ndarray, (0,), b"b"), (1, self.shape, self.dtype, self.fortran, self.data))


class RawScalar:
    def __init__(self, dtype: Any, data: Any) -> None:
        self.dtype, self.data = dtype, data

    def __reduce__(self) -> tuple:
        return (_np_scalar, (self.dtype, self.data))


class _Global:
    """Pickles as a call of any global (the code-execution cases): ``fn(*args)``."""

    def __init__(self, fn: Any, *args: Any) -> None:
        self.fn, self.args = fn, args

    def __reduce__(self) -> tuple:
        return (self.fn, self.args)


def _raw(arr: np.ndarray, spec: str | None = None, **kw: Any) -> RawArray:
    arr = np.ascontiguousarray(arr)
    return RawArray(arr.shape, RawDtype(spec or arr.dtype.str.lstrip("<>|=")), arr.tobytes(), **kw)


def _sparse_state(m: np.ndarray) -> dict:
    import scipy.sparse as sp

    c = sp.csc_matrix(m)
    return {"data": c.data.copy(), "indices": c.indices.copy(), "indptr": c.indptr.copy(), "_shape": c.shape,
            "maxprint": 50}


def _dump(obj: Any, protocol: int = 2) -> bytes:
    """Pickle with the fake chumpy modules importable (they name the classes as the real files do)."""
    with modules_installed(_chumpy_modules()):
        return pickle.dumps(obj, protocol=protocol)


_MODS: dict = {}


def _chumpy_modules() -> dict:
    if not _MODS:
        _MODS.update(_fake_chumpy_modules())
    return _MODS


def _with_chumpy(fn: Callable[[Any, Any], Any]) -> Any:
    mods = _chumpy_modules()
    return fn(mods["chumpy.ch"].Ch, mods["chumpy.reordering"].Select)


def _base(seed: int = 0) -> dict:
    return make_fake_mano(seed)


def _deep_ch_pickle(depth: int) -> bytes:
    """A dict whose 'v_template' is a chumpy Ch nested ``depth`` deep (opcodes by hand: pickle.dumps would
    itself recurse)."""
    def uni(s: str) -> bytes:
        b = s.encode()
        return b"X" + struct.pack("<I", len(b)) + b

    out = [b"\x80\x02}", uni("v_template")]
    for _ in range(depth):
        out += [b"cchumpy.ch\nCh\n)\x81}", uni("x")]
    out.append(b"N")
    out += [b"sb"] * depth
    out.append(b"s.")
    return b"".join(out)


def crafted_cases(marker: Path) -> dict[str, bytes]:
    """Named hostile pickles. ``marker``: a file the code-execution cases would create if they ever ran."""
    cases: dict[str, Any] = {}

    def mano(**changes: Any) -> dict:
        d = _base()
        d.update(changes)
        return d

    v = _base()["v_template"]
    cases["dtype_fields_object_pointers"] = mano(v_template=RawArray(
        (778, 3), RawDtype("V8", (3, "|", None, ("a",), {"a": (np.dtype("O"), 0)}, 8, 1, 0)),
        b"\x41" * (778 * 3 * 8)))
    cases["dtype_object_list_data"] = mano(v_template=RawArray((778, 3), RawDtype("O"), [0] * (778 * 3)))
    cases["dtype_subarray"] = mano(v_template=RawArray((778,), RawDtype("V24", (3, "|", (np.dtype("f8"), (3,)),
                                                                             None, None, 24, 8, 0)),
                                                        v.tobytes()))
    cases["dtype_complex"] = mano(posedirs=_raw(np.zeros((778, 3, 135), np.complex128)))
    cases["dtype_datetime"] = mano(hands_mean=RawArray((45,), RawDtype("M8[s]"), b"\0" * 360))
    cases["dtype_bad_byteorder"] = mano(hands_mean=RawArray((45,), RawDtype("f8", (3, "?", None, None, None,
                                                                                 -1, -1, 0)), b"\0" * 360))
    cases["dtype_not_a_string"] = mano(hands_mean=RawArray((45,), RawDtype(12345), b"\0" * 360))  # type: ignore
    cases["shape_huge_tiny_data"] = mano(v_template=RawArray((100000, 100000), RawDtype("f8"), b"\0" * 64))
    cases["shape_negative"] = mano(v_template=RawArray((-778, 3), RawDtype("f8"), v.tobytes()))
    cases["shape_not_ints"] = mano(v_template=RawArray(("778", 3), RawDtype("f8"), v.tobytes()))
    cases["bytes_short"] = mano(v_template=RawArray((778, 3), RawDtype("f8"), v.tobytes()[:-8]))
    cases["bytes_long"] = mano(v_template=RawArray((778, 3), RawDtype("f8"), v.tobytes() + b"\0" * 8))
    cases["data_not_bytes"] = mano(v_template=RawArray((778, 3), RawDtype("f8"), 3.5))
    cases["nan_values"] = mano(v_template=np.full((778, 3), np.nan))
    cases["inf_values"] = mano(posedirs=np.full((778, 3, 135), np.inf))
    cases["scalar_bad_bytes"] = mano(hands_mean=RawScalar(RawDtype("f8"), b"\0\0"))
    j = _base()["J_regressor"]
    st = _sparse_state(j)
    st_oob = dict(st, indices=st["indices"].copy())
    st_oob["indices"][0] = 10 ** 6
    cases["csc_index_out_of_bounds"] = mano(J_regressor=RawSparseCsc(st_oob))
    st_neg = dict(st, indices=st["indices"].copy())
    st_neg["indices"][3] = -5
    cases["csc_index_negative"] = mano(J_regressor=RawSparseCsc(st_neg))
    st_ptr = dict(st, indptr=st["indptr"][::-1].copy())
    cases["csc_indptr_decreasing"] = mano(J_regressor=RawSparseCsc(st_ptr))
    cases["csc_indptr_short"] = mano(J_regressor=RawSparseCsc(dict(st, indptr=st["indptr"][:10].copy())))
    cases["csc_huge_shape_74GiB"] = mano(J_regressor=RawSparseCsc(dict(
        st, _shape=(100000, 100000), indptr=np.concatenate([st["indptr"], np.full(100000 - 778, st["indptr"][-1])]))))
    cases["csc_shape_missing"] = mano(J_regressor=RawSparseCsc({k: v_ for k, v_ in st.items() if k != "_shape"}))
    cases["csc_float_indices"] = mano(J_regressor=RawSparseCsc(dict(st, indices=st["indices"].astype(np.float64))))

    def select(Ch: Any, Select: Any, idxs_fn: Callable, shape: Any) -> Any:
        w = _base()["weights"]
        idxs = idxs_fn(np.arange(w.size))
        return Select(Ch(w.ravel()), idxs, shape)

    cases["select_index_out_of_bounds"] = _with_chumpy(lambda Ch, Se: mano(
        weights=select(Ch, Se, lambda i: np.where(i == 7, 10 ** 9, i), (778, 16))))
    cases["select_index_negative"] = _with_chumpy(lambda Ch, Se: mano(
        weights=select(Ch, Se, lambda i: np.where(i == 7, -10 ** 9, i), (778, 16))))
    cases["select_shape_mismatch"] = _with_chumpy(lambda Ch, Se: mano(
        weights=select(Ch, Se, lambda i: i, (778, 17))))
    cases["ch_without_x"] = _with_chumpy(lambda Ch, Se: mano(shapedirs=_ch_without_x(Ch)))
    f = _base()["f"].astype(np.int64)
    f[5, 1] = 10 ** 6
    cases["faces_out_of_range"] = mano(f=f)
    kin = _base()["kintree_table"].copy()
    kin[0, 3] = 9
    cases["kintree_parent_after_child"] = mano(kintree_table=kin)
    cases["value_is_string"] = mano(v_template="not an array")
    cases["value_is_list"] = mano(v_template=[[0.0, 0.0, 0.0]] * 778)
    cases["key_missing"] = {k: val for k, val in _base().items() if k != "posedirs"}
    cases["top_level_list"] = [1, 2, 3]
    cases["exec_os_system"] = mano(bs_style=_Global(os.system, f"touch {marker}"))
    cases["exec_eval"] = mano(bs_style=_Global(eval, f"open({str(marker)!r}, 'w')"))
    cases["exec_getattr"] = mano(bs_style=_Global(getattr, _Global(__import__, "os"), "system"))
    cases["exec_numpy_load"] = mano(bs_style=_Global(np.load, str(marker)))
    out = {name: _dump(obj) for name, obj in cases.items()}
    out["deep_ch_nesting"] = _deep_ch_pickle(5000)
    out["truncated"] = _valid_bytes()[:4096]
    out["empty_file"] = b""
    out["not_a_pickle"] = b"PK\x03\x04 this is a zip, not a pickle" * 10
    out["memo_get_undefined"] = b"\x80\x02}h\x07."
    out["long_opcode_huge_length"] = b"\x80\x02\x8b\xff\xff\xff\x7f" + b"\0" * 64
    out["binbytes_huge_length"] = b"\x80\x03B\xff\xff\xff\x7f" + b"\0" * 64
    return out


def _ch_without_x(Ch: Any) -> Any:
    c = Ch(np.zeros(1))
    del c.x
    return c


class RawSparseCsc:
    """Pickles as ``copy_reg._reconstructor(scipy.sparse.csc_matrix, object, None)`` + BUILD with the given
    state (the protocol-0/1 form of a sparse matrix)."""

    def __init__(self, state: dict) -> None:
        self.state = state

    def __reduce_ex__(self, protocol: int) -> tuple:
        import copyreg

        import scipy.sparse as sp

        return (copyreg._reconstructor, (sp.csc_matrix, object, None), self.state)


def _valid_bytes(seed: int = 0) -> bytes:
    import tempfile

    with tempfile.TemporaryDirectory() as tmp:
        path = write_fake_mano_pkl(Path(tmp) / "MANO_RIGHT.pkl", make_fake_mano(seed))
        return path.read_bytes()


_INTERESTING = (0, 1, 2, 3, 255, 778, 1538, 0x7FFFFFFF, 0xFFFFFFFF, 10 ** 6, -1)


def mutate_bytes(data: bytes, rng: random.Random) -> tuple[str, bytes]:
    """One seeded random mutation of a pkl's bytes: (what was done, the mutant)."""
    b = bytearray(data)
    kind = rng.choice(("flip", "flip", "int", "truncate", "delete", "duplicate", "opcode"))
    if kind == "flip":
        n = rng.choice((1, 1, 2, 8))
        for _ in range(n):
            i = rng.randrange(len(b))
            b[i] ^= 1 << rng.randrange(8)
        return f"flip {n} bit(s)", bytes(b)
    if kind == "int":
        i = rng.randrange(max(1, len(b) - 4))
        v = rng.choice(_INTERESTING)
        b[i:i + 4] = struct.pack("<I", v & 0xFFFFFFFF)
        return f"int {v} at {i}", bytes(b)
    if kind == "truncate":
        n = rng.randrange(len(b))
        return f"truncate at {n}", bytes(b[:n])
    if kind == "delete":
        i = rng.randrange(len(b))
        n = rng.randrange(1, 64)
        del b[i:i + n]
        return f"delete {n} at {i}", bytes(b)
    if kind == "duplicate":
        i = rng.randrange(len(b))
        n = rng.randrange(1, 256)
        b[i:i] = b[i:i + n]
        return f"duplicate {n} at {i}", bytes(b)
    # overwrite an opcode position with another opcode byte
    i = rng.randrange(len(b))
    b[i] = rng.choice(b"()]}lNtsbRcq\x81\x85\x86\x87hjrXBCKMJ.")
    return f"opcode at {i}", bytes(b)


def random_mutants(count: int, seed: int) -> dict[str, bytes]:
    """``count`` seeded byte-level mutants of a valid official-structure pkl (protocols 2 and 0 alternate)."""
    rng = random.Random(seed)
    valid = {2: _valid_bytes(0), 0: _pkl0_bytes()}
    out = {}
    for i in range(count):
        protocol = 2 if i % 3 else 0
        what, data = mutate_bytes(valid[protocol], rng)
        out[f"random_{i:04d} (protocol {protocol}: {what})"] = data
    return out


def _pkl0_bytes() -> bytes:
    import tempfile

    with tempfile.TemporaryDirectory() as tmp:
        return write_fake_mano_pkl(Path(tmp) / "MANO_RIGHT.pkl", make_fake_mano(0), protocol=0).read_bytes()


__all__ = ["crafted_cases", "mutate_bytes", "random_mutants"]
