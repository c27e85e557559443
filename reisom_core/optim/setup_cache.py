"""Per-process reuse of the reconstruction's setup that depends only on its inputs' fixed parts, so that a live
optimizer's run worker, which reconstructs one sliding window after another of the same object with the same hand
model, builds it once instead of once per window.

* ``object_sdf_grid``: the object's SDF grid (``geometry.sdf.SdfGrid.from_mesh``; both stages' L_sdf). The mesh
  does not change between windows (one object model per stream), the grid costs 0.04-0.06 s of CPU per window
  at the window's resolution (32) and seconds at the offline one (64).
* ``fast_hand.farthest_point_subset`` (``SUBSETS``): the hand vertices L_sdf uses (0.02-0.05 s of CPU per
  window) and the object points of the stage split's effective angle.
* ``contacts.object_mask`` (``contacts.OBJECT_MASKS``, packed bits): the object's rendered mask of a frame, which
  the contact matching needs per frame (10-20 ms of CPU each) and the interaction stage asks for two or three
  times per frame (the evidence gate's onset check, the wide matching, the matching).

Entries are keyed by the inputs' bytes (a digest), so a hit returns what a fresh build returns (the builds are
deterministic); the caches are small LRUs (a process reconstructs one object at a time). Grids are shared, not
copied: ``SdfGrid`` is never changed after it is built (its tensor cache only adds entries).
"""

from __future__ import annotations

import hashlib
import threading
from collections import OrderedDict
from collections.abc import Callable
from typing import Any

import numpy as np


def digest(*arrays: Any) -> tuple:
    """A key for numpy arrays or torch tensors: their dtypes, shapes and a digest of their bytes."""
    h = hashlib.blake2b(digest_size=16)
    parts: list[Any] = []
    for a in arrays:
        if a is None:
            parts.append(None)
            continue
        if hasattr(a, "detach"):  # a torch tensor
            a = a.detach().cpu().numpy()
        a = np.ascontiguousarray(a)
        h.update(a.view(np.uint8).reshape(-1) if a.size else b"")
        h.update(b"|")
        parts.append((str(a.dtype), a.shape))
    return (h.hexdigest(), tuple(parts))


class LruCache:
    """A thread-safe least-recently-used map of at most ``size`` entries, filled by ``get(key, build)``."""

    def __init__(self, size: int) -> None:
        self.size = int(size)
        self._items: OrderedDict[Any, Any] = OrderedDict()
        self._lock = threading.Lock()
        self.hits = 0
        self.misses = 0

    def get(self, key: Any, build: Callable[[], Any]) -> Any:
        with self._lock:
            if key in self._items:
                self._items.move_to_end(key)
                self.hits += 1
                return self._items[key]
        value = build()  # outside the lock: a build takes long; two threads building the same key is harmless
        with self._lock:
            self.misses += 1
            self._items[key] = value
            self._items.move_to_end(key)
            while len(self._items) > self.size:
                self._items.popitem(last=False)
        return value

    def clear(self) -> None:
        with self._lock:
            self._items.clear()
            self.hits = self.misses = 0


SDF_GRIDS = LruCache(4)
SUBSETS = LruCache(16)  # fast_hand.farthest_point_subset


def object_sdf_grid(vertices: np.ndarray, faces: np.ndarray, resolution: int, padding_m: float):
    """``SdfGrid.from_mesh(vertices, faces, resolution=resolution, padding_m=padding_m)``, built once per mesh and
    grid in this process (see the module docstring)."""
    from reisom_core.geometry.sdf import SdfGrid

    v = np.asarray(vertices, dtype=np.float64)
    f = np.asarray(faces, dtype=np.int64)
    key = (digest(v, f), int(resolution), float(padding_m))
    return SDF_GRIDS.get(key, lambda: SdfGrid.from_mesh(v, f, resolution=int(resolution), padding_m=float(padding_m)))


__all__ = ["LruCache", "SDF_GRIDS", "SUBSETS", "digest", "object_sdf_grid"]
