"""Loading the user's MANO_RIGHT.pkl / MANO_LEFT.pkl without chumpy, through an allow-listed unpickler, cached as npz.

A pkl is code: ``pickle`` calls whatever callables the file names. ``_RestrictedUnpickler.find_class`` resolves
only the classes the official MANO files use (numpy array/dtype/scalar reconstruction, scipy.sparse csc/csr
matrices, chumpy ``Ch`` and ``Select``, ``copy_reg._reconstructor``, latin-1 ``_codecs.encode``, and the inert
``set``/``frozenset``/``slice`` builtins), mapping the
scipy and chumpy ones to small stand-in classes that only record their pickled state; anything else raises
``InputError`` naming the class and the file before it can run. Stand-ins are then turned into arrays: a ``Ch``
becomes its ``x``, a ``Select`` becomes ``a.ravel()[idxs].reshape(preferred_shape)``, a sparse matrix becomes the
dense array of its (data, indices, indptr, shape).

Every array's shape is validated (error naming the key and the file). The arrays are cached as npz in
``cache_dir`` ($REISOM_MANO_CACHE_DIR, default ~/.cache/reisom/mano) keyed by the pkl's sha256, and the cache is
read with ``allow_pickle=False``.
"""

from __future__ import annotations

import codecs
import hashlib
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


def _safe_reconstructor(cls: Any, base: Any, state: Any) -> Any:
    """copy_reg._reconstructor restricted to the stand-ins (protocol 0/1 pickles of new-style objects)."""
    if not (isinstance(cls, type) and issubclass(cls, _StandIn)) or base is not object:
        raise pickle.UnpicklingError(f"copy_reg._reconstructor of {cls!r} (base {base!r}) is not allowed")
    obj = cls.__new__(cls)
    _StandIn.__init__(obj)
    return obj


def _latin1_encode(text: str, encoding: str = "utf-8") -> bytes:
    """_codecs.encode as protocol-2 pickles use it for bytes: only latin-1 of a str."""
    if not isinstance(text, str) or codecs.lookup(encoding).name != "iso8859-1":
        raise pickle.UnpicklingError(f"_codecs.encode({type(text).__name__}, {encoding!r}) is not allowed")
    return text.encode("latin-1")


def _numpy_reconstruct() -> Any:
    try:
        from numpy._core.multiarray import _reconstruct
    except ImportError:  # numpy < 2
        from numpy.core.multiarray import _reconstruct  # type: ignore[no-redef]
    return _reconstruct


def _numpy_scalar() -> Any:
    try:
        from numpy._core.multiarray import scalar
    except ImportError:  # numpy < 2
        from numpy.core.multiarray import scalar  # type: ignore[no-redef]
    return scalar


_ALLOWED: dict[tuple[str, str], Any] = {
    ("numpy", "ndarray"): np.ndarray,
    ("numpy", "dtype"): np.dtype,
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
    _ALLOWED[(_mod, "_reconstruct")] = _numpy_reconstruct()
    _ALLOWED[(_mod, "scalar")] = _numpy_scalar()
for _mod in ("scipy.sparse.csc", "scipy.sparse._csc", "scipy.sparse"):
    _ALLOWED[(_mod, "csc_matrix")] = _CscStandIn
for _mod in ("scipy.sparse.csr", "scipy.sparse._csr", "scipy.sparse"):
    _ALLOWED[(_mod, "csr_matrix")] = _CsrStandIn


class _RestrictedUnpickler(pickle.Unpickler):
    """An unpickler that resolves only ``_ALLOWED`` names (anything else: InputError naming class and file)."""

    def __init__(self, file: Any, path: Path) -> None:
        super().__init__(file, encoding="latin1")
        self._path = path

    def find_class(self, module: str, name: str) -> Any:
        try:
            return _ALLOWED[(module, name)]
        except KeyError:
            raise InputError(f"{self._path}: refusing to unpickle {module}.{name} (not on the MANO allow-list: "
                             "numpy arrays, scipy.sparse csc/csr, chumpy Ch/Select); is this a genuine MANO "
                             "file?") from None

    def persistent_load(self, pid: Any) -> Any:
        raise InputError(f"{self._path}: persistent ids are not allowed in a MANO file")


def _to_array(obj: Any, path: Path, key: str) -> Any:
    """Turn stand-ins (recursively) into numpy arrays; other values pass through."""
    if isinstance(obj, _ChStandIn):
        state = obj.state if isinstance(obj.state, dict) else {}
        if "x" not in state:
            raise InputError(f"{path}: {key}: chumpy Ch without an 'x' array")
        return np.asarray(_to_array(state["x"], path, key))
    if isinstance(obj, _SelectStandIn):
        state = obj.state if isinstance(obj.state, dict) else {}
        if "a" not in state or "idxs" not in state:
            raise InputError(f"{path}: {key}: chumpy Select without 'a'/'idxs'")
        a = np.asarray(_to_array(state["a"], path, key))
        out = a.ravel()[np.asarray(_to_array(state["idxs"], path, key)).ravel()]
        shape = state.get("preferred_shape")
        return out.reshape(tuple(shape)) if shape is not None else out
    if isinstance(obj, _SparseStandIn):
        import scipy.sparse as sp

        st = obj.state if isinstance(obj.state, dict) else {}
        try:
            shape = tuple(st.get("_shape", st.get("shape")))
            parts = (np.asarray(st["data"]), np.asarray(st["indices"]), np.asarray(st["indptr"]))
        except (KeyError, TypeError) as exc:
            raise InputError(f"{path}: {key}: sparse matrix state lacks {exc}") from None
        cls = sp.csc_matrix if obj.fmt == "csc" else sp.csr_matrix
        return np.asarray(cls(parts, shape=shape).toarray())
    if isinstance(obj, _StandIn):
        raise InputError(f"{path}: {key}: unexpected object {type(obj).__name__}")
    if isinstance(obj, dict):
        return {k: _to_array(v, path, f"{key}.{k}" if key else str(k)) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return type(obj)(_to_array(v, path, key) for v in obj)
    return obj


def read_mano_pkl(path: str | os.PathLike[str]) -> dict[str, np.ndarray]:
    """The validated MANO arrays of a pkl (keys of ``MANO_SHAPES``), read with the restricted unpickler."""
    path = Path(path)
    try:
        with open(path, "rb") as fh:
            raw = _RestrictedUnpickler(fh, path).load()
    except InputError:
        raise
    except OSError as exc:
        raise InputError(f"{path}: cannot read ({exc})") from None
    except Exception as exc:  # noqa: BLE001 - an untrusted file: whatever broke, report the file, not a traceback
        raise InputError(f"{path}: not a readable MANO pkl ({type(exc).__name__}: {exc})") from None
    if not isinstance(raw, dict):
        raise InputError(f"{path}: a MANO pkl holds a dict, found {type(raw).__name__}")
    data = _to_array(raw, path, "")
    out: dict[str, np.ndarray] = {}
    for key, shape in MANO_SHAPES.items():
        if key not in data:
            raise InputError(f"{path}: key {key!r} is missing (keys: {sorted(map(str, data))})")
        try:
            arr = np.asarray(data[key])
        except Exception as exc:  # noqa: BLE001 - any conversion failure is a malformed file
            raise InputError(f"{path}: key {key!r} is not an array ({exc})") from None
        if arr.dtype == object or tuple(arr.shape) != shape:
            raise InputError(f"{path}: key {key!r} has shape {arr.shape} ({arr.dtype}), expected {shape}")
        out[key] = arr
    return out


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
            if str(arrays.get("sha256")) == digest and all(
                    tuple(arrays[k].shape) == s for k, s in MANO_SHAPES.items() if k in arrays) \
                    and set(MANO_SHAPES) <= set(arrays):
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
