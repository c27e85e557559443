"""Loading the user's MANO_RIGHT.pkl / MANO_LEFT.pkl without chumpy, memory-safe, cached as npz.

A pkl is code: ``pickle`` calls whatever callables the file names, and numpy's own reconstructors trust the
bytes they are given (a tampered dtype state turns raw bytes into object pointers; a sparse matrix with an
out-of-range index writes past its buffer). So ``_RestrictedUnpickler.find_class`` resolves only the names the
official MANO files use (numpy ``_reconstruct``/``dtype``/``scalar``, scipy.sparse csc/csr, chumpy ``Ch`` and
``Select``, ``copy_reg._reconstructor``, latin-1 ``_codecs.encode``, inert ``set``/``frozenset``/``slice``) and
maps EVERY one of them to a small stand-in that only records its arguments and pickled state: pickle never builds
a numpy or scipy object. Anything else raises ``InputError`` naming the class and the file before it can run.

Each required array is then rebuilt from validated primitives (``_Builder``): a dtype from an allow-list of
plain numeric dtypes, a bounded shape, a byte count that matches, sparse indices/indptr bounds-checked before a
dense matrix is filled, Select indices in range, finite values, faces and kinematic tree that index what they
should; the file is read whole (size-capped) and unpickled from memory. Every failure is an ``InputError``
naming the file and the key.

The arrays are cached as npz in ``cache_dir`` ($REISOM_MANO_CACHE_DIR, default ~/.cache/reisom/mano) keyed by
the pkl's sha256, and the cache is read with ``allow_pickle=False`` and the same dtype/shape/finiteness checks.
"""

from __future__ import annotations

import codecs
import hashlib
import io
import logging
import os
import pickle
import tempfile
from pathlib import Path
from typing import Any

import numpy as np

from reisom_core.errors import InputError
from reisom_core.hand.contacts import mano_contact_candidates
from reisom_core.hand.layout import HandModelData
from reisom_core.types import HandSide

log = logging.getLogger(__name__)

CACHE_DIR_ENV = "REISOM_MANO_CACHE_DIR"
CACHE_VERSION = 1

# MANO's fingertip vertices (thumb, index, middle, ring, pinky), as commonly used with the 21-joint MANO hand.
MANO_FINGERTIP_VERTEX_IDS = np.array([745, 317, 444, 556, 673], dtype=np.int64)

# Expected shapes of the MANO arrays (key in the pkl -> shape).
MANO_SHAPES: dict[str, tuple[int, ...]] = {
    "v_template": (778, 3),
    "f": (1538, 3),
    "J_regressor": (16, 778),
    "weights": (778, 16),
    "posedirs": (778, 3, 135),
    "shapedirs": (778, 3, 10),
    "kintree_table": (2, 16),
    "hands_components": (45, 45),
    "hands_mean": (45,),
}


class _StandIn:
    """Records the pickled state of an allow-listed foreign class; converted to an array after loading."""

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        self.args = args
        self.state: Any = None

    def __setstate__(self, state: Any) -> None:
        self.state = state


class _ChStandIn(_StandIn):
    """chumpy.ch.Ch: its value is the array in its state's ``x``."""


class _SelectStandIn(_StandIn):
    """chumpy.reordering.Select: ``a.ravel()[idxs].reshape(preferred_shape)``."""


class _SparseStandIn(_StandIn):
    """scipy.sparse csc/csr matrix: rebuilt from (data, indices, indptr, shape) as a dense array."""

    fmt = "csc"


class _CscStandIn(_SparseStandIn):
    fmt = "csc"


class _CsrStandIn(_SparseStandIn):
    fmt = "csr"


class _NdarrayClass:
    """Stands for ``numpy.ndarray`` as the first argument of ``_reconstruct``; never instantiated."""


class _ArrayStandIn(_StandIn):
    """numpy.core.multiarray._reconstruct(ndarray, shape, typecode) + BUILD state (version, shape, dtype,
    is_fortran, rawdata): recorded only; numpy builds nothing until ``_array_of`` validated every part."""


class _DtypeStandIn(_StandIn):
    """numpy.dtype(spec, align, copy) + BUILD state (version, byteorder, subarray, names, fields, ...)."""


class _ScalarStandIn(_StandIn):
    """numpy.core.multiarray.scalar(dtype, bytes)."""


# What an array value of a restricted pickle is before ``rebuild_array`` (for readers of other pkl formats).
ARRAY_STANDINS = (_ArrayStandIn, _ScalarStandIn)


def _reconstruct_standin(cls: Any, shape: Any = None, typecode: Any = None) -> _ArrayStandIn:
    if cls is not _NdarrayClass:
        raise pickle.UnpicklingError(f"_reconstruct of {cls!r} is not allowed (only numpy.ndarray)")
    return _ArrayStandIn(cls, shape, typecode)


def _safe_reconstructor(cls: Any, base: Any, state: Any) -> Any:
    """copy_reg._reconstructor restricted to the stand-ins (protocol 0/1 pickles of new-style objects)."""
    if not (isinstance(cls, type) and issubclass(cls, _StandIn)) or base is not object:
        raise pickle.UnpicklingError(f"copy_reg._reconstructor of {cls!r} (base {base!r}) is not allowed")
    obj = cls.__new__(cls)
    _StandIn.__init__(obj)
    return obj


def _latin1_encode(text: str, encoding: str = "utf-8") -> bytes:
    """_codecs.encode as protocol-2 pickles use it for bytes: only latin-1 of a str."""
    if not isinstance(text, str) or not isinstance(encoding, str) or codecs.lookup(encoding).name != "iso8859-1":
        raise pickle.UnpicklingError(f"_codecs.encode({type(text).__name__}, {encoding!r}) is not allowed")
    return text.encode("latin-1")


# Nothing here is a numpy or scipy callable: pickle only ever builds stand-ins and inert builtins.
_ALLOWED: dict[tuple[str, str], Any] = {
    ("numpy", "ndarray"): _NdarrayClass,
    ("numpy", "dtype"): _DtypeStandIn,
    ("copy_reg", "_reconstructor"): _safe_reconstructor,
    ("copyreg", "_reconstructor"): _safe_reconstructor,
    ("__builtin__", "object"): object,
    ("builtins", "object"): object,
    # plain data containers that chumpy objects' state may hold (no side effects when called)
    ("__builtin__", "set"): set,
    ("builtins", "set"): set,
    ("__builtin__", "frozenset"): frozenset,
    ("builtins", "frozenset"): frozenset,
    ("__builtin__", "slice"): slice,
    ("builtins", "slice"): slice,
    ("_codecs", "encode"): _latin1_encode,
    ("chumpy.ch", "Ch"): _ChStandIn,
    ("chumpy", "Ch"): _ChStandIn,
    ("chumpy.reordering", "Select"): _SelectStandIn,
}
for _mod in ("numpy.core.multiarray", "numpy._core.multiarray"):
    _ALLOWED[(_mod, "_reconstruct")] = _reconstruct_standin
    _ALLOWED[(_mod, "scalar")] = _ScalarStandIn
for _mod in ("scipy.sparse.csc", "scipy.sparse._csc", "scipy.sparse"):
    _ALLOWED[(_mod, "csc_matrix")] = _CscStandIn
for _mod in ("scipy.sparse.csr", "scipy.sparse._csr", "scipy.sparse"):
    _ALLOWED[(_mod, "csr_matrix")] = _CsrStandIn

# Limits checked before anything is allocated (the official files are ~4 MB with arrays of <= 315k elements).
MAX_FILE_BYTES = 64 << 20
MAX_ELEMENTS = 4_000_000  # per array, dense sparse matrices included
_MAX_DEPTH = 16
# Plain numeric dtypes an array may have (no object, void/structured, string, complex or datetime).
_ALLOWED_DTYPES = frozenset({"b1", "i1", "u1", "i2", "u2", "i4", "u4", "i8", "u8", "f4", "f8"})


class _RestrictedUnpickler(pickle.Unpickler):
    """An unpickler that resolves only ``_ALLOWED`` names (anything else: InputError naming class and file)."""

    def __init__(self, file: Any, path: Path, what: str = "MANO") -> None:
        super().__init__(file, encoding="latin1")
        self._path = path
        self._what = what

    def find_class(self, module: str, name: str) -> Any:
        try:
            return _ALLOWED[(module, name)]
        except (KeyError, TypeError):
            raise InputError(f"{self._path}: refusing to unpickle {module}.{name} (not on the {self._what} "
                             "allow-list: numpy arrays, scipy.sparse csc/csr, chumpy Ch/Select); is this a genuine "
                             f"{self._what} file?") from None

    def persistent_load(self, pid: Any) -> Any:
        raise InputError(f"{self._path}: persistent ids are not allowed in a {self._what} file")


class _Builder:
    """Turns the stand-ins of one key into a numpy array, validating every primitive first."""

    def __init__(self, path: Path, key: str) -> None:
        self.path, self.key = path, key

    def fail(self, what: str) -> InputError:
        return InputError(f"{self.path}: {self.key}: {what}")

    def dtype(self, obj: Any) -> np.dtype:
        if not isinstance(obj, _DtypeStandIn) or not obj.args or not isinstance(obj.args[0], str):
            raise self.fail(f"array dtype is not a numpy dtype ({type(obj).__name__})")
        spec = obj.args[0]
        code = spec.lstrip("<>|=")
        if code not in _ALLOWED_DTYPES:
            raise self.fail(f"dtype {spec!r} is not allowed (plain numeric dtypes only: "
                            f"{', '.join(sorted(_ALLOWED_DTYPES))})")
        order = "="
        st = obj.state
        if st is not None:
            if not isinstance(st, tuple) or len(st) < 5:
                raise self.fail("malformed dtype state")
            if st[2] is not None or st[3] is not None or st[4] is not None:
                raise self.fail(f"dtype {spec!r} with sub-arrays or fields is not allowed")
            if st[1] not in ("<", ">", "|", "="):
                raise self.fail(f"dtype byte order {st[1]!r} is not valid")
            order = st[1]
        dt = np.dtype(code)
        return dt.newbyteorder(order) if order in ("<", ">") and dt.itemsize > 1 else dt

    def shape(self, value: Any, what: str = "shape") -> tuple[int, ...]:
        if not isinstance(value, (tuple, list)) or len(value) > 8 or \
                not all(isinstance(v, int) and not isinstance(v, bool) and 0 <= v <= MAX_ELEMENTS for v in value):
            raise self.fail(f"{what} {value!r:.80} is not a tuple of at most 8 sizes in 0..{MAX_ELEMENTS}")
        n = 1
        for v in value:
            n *= v
        if n > MAX_ELEMENTS:
            raise self.fail(f"{what} {tuple(value)} has {n} elements, more than the {MAX_ELEMENTS} allowed")
        return tuple(value)

    def raw_array(self, obj: _ArrayStandIn) -> np.ndarray:
        st = obj.state
        if not isinstance(st, tuple) or len(st) not in (4, 5):
            raise self.fail("malformed ndarray state")
        if len(st) == 5:
            st = st[1:]  # (version, shape, dtype, is_fortran, rawdata)
        shape, dtype, fortran, raw = self.shape(st[0]), self.dtype(st[1]), st[2], st[3]
        if isinstance(raw, str):
            raw = raw.encode("latin-1")  # Python 2 str read with encoding="latin1"
        if not isinstance(raw, (bytes, bytearray)) or not isinstance(fortran, (bool, int)):
            raise self.fail(f"ndarray data is {type(raw).__name__}, not bytes (object arrays are not allowed)")
        n = 1
        for v in shape:
            n *= v
        if len(raw) != n * dtype.itemsize:
            raise self.fail(f"ndarray of shape {shape} {dtype} needs {n * dtype.itemsize} bytes, the file has "
                            f"{len(raw)}")
        arr = np.frombuffer(bytes(raw), dtype=dtype).reshape(shape, order="F" if fortran else "C")
        return arr.astype(dtype.newbyteorder("="), copy=True)

    def array(self, obj: Any, depth: int = 0) -> np.ndarray:
        if depth > _MAX_DEPTH:
            raise self.fail(f"nested deeper than {_MAX_DEPTH} levels")
        if isinstance(obj, _ArrayStandIn):
            return self.raw_array(obj)
        if isinstance(obj, _ChStandIn):
            state = obj.state if isinstance(obj.state, dict) else {}
            if "x" not in state:
                raise self.fail("chumpy Ch without an 'x' array")
            return self.array(state["x"], depth + 1)
        if isinstance(obj, _SelectStandIn):
            return self.select(obj, depth)
        if isinstance(obj, _SparseStandIn):
            return self.sparse(obj, depth)
        if isinstance(obj, _ScalarStandIn):
            if len(obj.args) != 2:
                raise self.fail("malformed numpy scalar")
            dtype, raw = self.dtype(obj.args[0]), obj.args[1]
            raw = raw.encode("latin-1") if isinstance(raw, str) else raw
            if not isinstance(raw, bytes) or len(raw) != dtype.itemsize:
                raise self.fail(f"numpy scalar of {dtype} needs {dtype.itemsize} bytes")
            return np.frombuffer(raw, dtype=dtype).astype(dtype.newbyteorder("="))
        if isinstance(obj, _StandIn):
            raise self.fail(f"unexpected object {type(obj).__name__}")
        raise self.fail(f"is a {type(obj).__name__}, not an array")

    def select(self, obj: _SelectStandIn, depth: int) -> np.ndarray:
        state = obj.state if isinstance(obj.state, dict) else {}
        if "a" not in state or "idxs" not in state:
            raise self.fail("chumpy Select without 'a'/'idxs'")
        a = self.array(state["a"], depth + 1).ravel()
        idxs = self.array(state["idxs"], depth + 1).ravel()
        if idxs.dtype.kind not in "iu":
            raise self.fail(f"chumpy Select indices are {idxs.dtype}, not integers")
        if idxs.size and (int(idxs.min()) < 0 or int(idxs.max()) >= a.size):
            raise self.fail(f"chumpy Select index out of range 0..{a.size - 1} "
                            f"(min {int(idxs.min())}, max {int(idxs.max())})")
        out = a[idxs.astype(np.int64)]
        shape = state.get("preferred_shape")
        if shape is None:
            return out
        shape = self.shape(tuple(shape) if isinstance(shape, (list, tuple)) else shape, "preferred_shape")
        if int(np.prod(shape)) != out.size:
            raise self.fail(f"chumpy Select preferred_shape {shape} does not hold its {out.size} values")
        return out.reshape(shape)

    def sparse(self, obj: _SparseStandIn, depth: int) -> np.ndarray:
        st = obj.state if isinstance(obj.state, dict) else {}
        missing = [k for k in ("data", "indices", "indptr") if k not in st]
        if missing or ("_shape" not in st and "shape" not in st):
            raise self.fail(f"sparse matrix state lacks {missing or ['shape']}")
        shape = self.shape(st.get("_shape", st.get("shape")), "sparse shape")
        if len(shape) != 2:
            raise self.fail(f"sparse shape {shape} is not 2-D")
        data = self.array(st["data"], depth + 1).ravel()
        indices = self.array(st["indices"], depth + 1).ravel()
        indptr = self.array(st["indptr"], depth + 1).ravel()
        if indices.dtype.kind not in "iu" or indptr.dtype.kind not in "iu":
            raise self.fail("sparse indices/indptr are not integers")
        major, minor = (shape[1], shape[0]) if obj.fmt == "csc" else shape
        if indptr.size != major + 1:
            raise self.fail(f"sparse indptr has {indptr.size} entries, a {obj.fmt} matrix of shape {shape} needs "
                            f"{major + 1}")
        indptr = indptr.astype(np.int64)
        if indptr[0] != 0 or np.any(np.diff(indptr) < 0) or indptr[-1] != indices.size or indices.size != data.size:
            raise self.fail(f"sparse indptr is not 0..nnz non-decreasing (nnz {data.size}, {indices.size} indices)")
        if indices.size and (int(indices.min()) < 0 or int(indices.max()) >= minor):
            raise self.fail(f"sparse index out of range 0..{minor - 1} (min {int(indices.min())}, "
                            f"max {int(indices.max())})")
        dense = np.zeros(shape, dtype=np.result_type(data.dtype, np.float64) if data.dtype.kind == "f"
                         else data.dtype)
        majors = np.repeat(np.arange(major), np.diff(indptr))
        rows, cols = (indices.astype(np.int64), majors) if obj.fmt == "csc" else (majors, indices.astype(np.int64))
        np.add.at(dense, (rows, cols), data)  # duplicates sum, as scipy's toarray does
        return dense


def read_restricted_pickle(path: Path, max_bytes: int = MAX_FILE_BYTES, what: str = "MANO") -> dict[Any, Any]:
    """The top-level dict of an untrusted pkl, unpickled from memory (size-capped) by the restricted unpickler:
    its values are inert stand-ins, builtins (str, int, float, None, containers) or nested dicts; turn the
    stand-ins into arrays with ``rebuild_array``. Shared by the MANO loader and dataset importers (HO-3D metas).
    Every failure is an InputError naming the file."""
    try:
        size = path.stat().st_size
        if size > max_bytes:
            raise InputError(f"{path}: {size} bytes, more than a {what} file's {max_bytes} limit")
        with open(path, "rb") as fh:
            blob = fh.read(max_bytes + 1)
    except OSError as exc:
        raise InputError(f"{path}: cannot read ({exc})") from None
    try:
        raw = _RestrictedUnpickler(io.BytesIO(blob), path, what).load()
    except InputError:
        raise
    except Exception as exc:  # noqa: BLE001 - an untrusted file: whatever broke, report the file, not a traceback
        raise InputError(f"{path}: not a readable {what} pkl ({type(exc).__name__}: {str(exc)[:200]})") from None
    if not isinstance(raw, dict):
        raise InputError(f"{path}: a {what} pkl holds a dict, found {type(raw).__name__}")
    return raw


def rebuild_array(path: Path, key: str, obj: Any) -> np.ndarray:
    """The numpy array of one value of ``read_restricted_pickle``, rebuilt from validated primitives (allow-listed
    dtype, bounded shape, matching byte count); InputError naming the file and key."""
    try:
        return _Builder(path, key).array(obj)
    except InputError:
        raise
    except (RecursionError, MemoryError, ValueError, TypeError, IndexError, OverflowError) as exc:
        raise InputError(f"{path}: {key}: malformed ({type(exc).__name__}: {str(exc)[:200]})") from None


def read_mano_pkl(path: str | os.PathLike[str]) -> dict[str, np.ndarray]:
    """The validated MANO arrays of a pkl (keys of ``MANO_SHAPES``), read with the restricted unpickler.

    Memory-safe by construction: the file is read whole (size-capped) and unpickled from memory; pickle builds
    only stand-ins that record primitives; each required array is then made by ``numpy.frombuffer`` from bytes
    whose count matches its allow-listed dtype and bounded shape, sparse indices are bounds-checked before the
    dense matrix is filled, and values must be finite. Every failure is an InputError naming the file and key.
    """
    path = Path(path)
    raw = read_restricted_pickle(path)
    out: dict[str, np.ndarray] = {}
    for key, shape in MANO_SHAPES.items():
        if key not in raw:
            raise InputError(f"{path}: key {key!r} is missing (keys: {sorted(map(str, raw))[:20]})")
        arr = rebuild_array(path, key, raw[key])
        if tuple(arr.shape) != shape:
            raise InputError(f"{path}: key {key!r} has shape {arr.shape} ({arr.dtype}), expected {shape}")
        if arr.dtype.kind == "f" and not np.all(np.isfinite(arr)):
            raise InputError(f"{path}: key {key!r} has {int((~np.isfinite(arr)).sum())} non-finite values")
        out[key] = arr
    _check_topology(out, path)
    return out


def _check_topology(arrays: dict[str, np.ndarray], path: Path) -> None:
    """Index arrays must index: faces into the vertices, kintree parents before their children."""
    f = arrays["f"]
    if f.dtype.kind not in "iu" or int(f.min()) < 0 or int(f.max()) >= MANO_SHAPES["v_template"][0]:
        raise InputError(f"{path}: key 'f' must hold vertex indices 0..{MANO_SHAPES['v_template'][0] - 1} "
                         f"({f.dtype}, range {f.min()}..{f.max()})")
    kin = arrays["kintree_table"]
    if kin.dtype.kind not in "iu":
        raise InputError(f"{path}: key 'kintree_table' must be integers, got {kin.dtype}")
    parents = kin[0, 1:].astype(np.int64)
    if np.any(parents < 0) or np.any(parents >= np.arange(1, kin.shape[1])):
        raise InputError(f"{path}: key 'kintree_table' row 0 must name each joint's parent before it, got "
                         f"{kin[0].tolist()}")


def _sha256(path: Path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as fh:
        for chunk in iter(lambda: fh.read(1 << 20), b""):
            h.update(chunk)
    return h.hexdigest()


def default_cache_dir() -> Path:
    return Path(os.environ.get(CACHE_DIR_ENV) or Path.home() / ".cache" / "reisom" / "mano")


def load_mano_arrays(path: str | os.PathLike[str], cache_dir: str | os.PathLike[str] | None = None,
                     use_cache: bool = True) -> dict[str, np.ndarray]:
    """MANO arrays of a pkl, through the npz cache keyed by the pkl's sha256 (written atomically)."""
    path = Path(path)
    if not path.is_file():
        raise InputError(f"MANO file {path} does not exist")
    cache = Path(cache_dir) if cache_dir is not None else default_cache_dir()
    digest = _sha256(path)
    cached = cache / f"{path.stem}_{digest[:24]}_v{CACHE_VERSION}.npz"
    if use_cache and cached.is_file():
        try:
            with np.load(cached, allow_pickle=False) as z:
                arrays = {k: z[k] for k in z.files}
            if str(arrays.get("sha256")) == digest and set(MANO_SHAPES) <= set(arrays) and all(
                    tuple(arrays[k].shape) == s and arrays[k].dtype.kind in "biuf"
                    and (arrays[k].dtype.kind != "f" or np.all(np.isfinite(arrays[k])))
                    for k, s in MANO_SHAPES.items()):
                return {k: arrays[k] for k in MANO_SHAPES}
            log.warning("ignoring stale MANO cache %s", cached)
        except (OSError, ValueError) as exc:
            log.warning("ignoring unreadable MANO cache %s (%s)", cached, exc)
    arrays = read_mano_pkl(path)
    if use_cache:
        try:
            cache.mkdir(parents=True, exist_ok=True)
            fd, tmp = tempfile.mkstemp(prefix=cached.name + ".", suffix=".tmp.npz", dir=cache)
            os.close(fd)
            try:
                np.savez_compressed(tmp, sha256=np.asarray(digest), **arrays)
                os.replace(tmp, cached)
            finally:
                if os.path.exists(tmp):
                    os.unlink(tmp)
        except OSError as exc:
            log.warning("could not write the MANO cache in %s (%s); continuing without it", cache, exc)
    return arrays


def _side_of(path: Path) -> HandSide:
    stem = path.stem.upper()
    if "LEFT" in stem:
        return "left"
    if "RIGHT" in stem:
        return "right"
    raise InputError(f"{path}: cannot tell the hand side from the name (expected MANO_RIGHT.pkl / MANO_LEFT.pkl)")


def mano_data_from_arrays(arrays: dict[str, np.ndarray], side: HandSide, source: str) -> HandModelData:
    """HandModelData of validated MANO arrays (kintree's root 2**32-1 becomes -1)."""
    kin = np.asarray(arrays["kintree_table"]).astype(np.int64)
    ids = kin[1]
    if not np.array_equal(ids, np.arange(16)):
        raise InputError(f"{source}: kintree_table row 1 must be 0..15, got {ids.tolist()}")
    parents = kin[0].copy()
    parents[0] = -1
    contact_ids, contact_zones = mano_contact_candidates()
    return HandModelData(
        name="mano", side=side,
        v_template=np.asarray(arrays["v_template"], dtype=np.float64),
        shapedirs=np.asarray(arrays["shapedirs"], dtype=np.float64),
        posedirs=np.asarray(arrays["posedirs"], dtype=np.float64),
        J_regressor=np.asarray(arrays["J_regressor"], dtype=np.float64),
        weights=np.asarray(arrays["weights"], dtype=np.float64),
        parents=parents,
        faces=np.asarray(arrays["f"]).astype(np.int64),
        fingertip_vertex_ids=MANO_FINGERTIP_VERTEX_IDS.copy(),
        contact_vertex_ids=contact_ids,
        contact_zone_of_candidate=contact_zones,
        hands_mean=np.asarray(arrays["hands_mean"], dtype=np.float64),
        hands_components=np.asarray(arrays["hands_components"], dtype=np.float64),
        source=source,
    ).validate()


def load_mano_data(path: str | os.PathLike[str], side: HandSide | None = None,
                   cache_dir: str | os.PathLike[str] | None = None, use_cache: bool = True,
                   fix_left_shapedirs: bool = True) -> HandModelData:
    """HandModelData of a MANO pkl (side from the file name unless given).

    ``fix_left_shapedirs``: the distributed MANO_LEFT.pkl carries the right hand's x-component of ``shapedirs``
    (a known defect: its shapes do not mirror the right hand's). When MANO_RIGHT.pkl sits beside it and the two
    x-components agree, the left one is negated (logged), as hand-object works do with smplx.
    """
    path = Path(path)
    side = side or _side_of(path)
    arrays = load_mano_arrays(path, cache_dir=cache_dir, use_cache=use_cache)
    if side == "left" and fix_left_shapedirs:
        right = path.with_name(path.name.upper().replace("LEFT", "RIGHT").replace(".PKL", ".pkl"))
        if right.is_file() and right != path:
            r = load_mano_arrays(right, cache_dir=cache_dir, use_cache=use_cache)
            if np.abs(arrays["shapedirs"][:, 0, :] - r["shapedirs"][:, 0, :]).sum() < 1.0:
                log.info("MANO left: negating shapedirs[:, 0, :] (the left pkl's x-shape basis equals the right's)")
                arrays = dict(arrays)
                sd = np.array(arrays["shapedirs"], dtype=np.float64)
                sd[:, 0, :] *= -1
                arrays["shapedirs"] = sd
    return mano_data_from_arrays(arrays, side, source=str(path))
