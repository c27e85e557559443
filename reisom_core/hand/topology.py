"""Mesh topology helpers for the hand: boundary loops and the fan faces that close them (MANO's open wrist)."""

from __future__ import annotations

from collections import defaultdict

import numpy as np
from jaxtyping import Int


def boundary_loops(faces: Int[np.ndarray, "F 3"]) -> list[Int[np.ndarray, "L"]]:
    """Ordered vertex loops of the mesh boundary (edges used by exactly one face), following the face winding."""
    faces = np.asarray(faces, dtype=np.int64)
    directed = np.concatenate([faces[:, [0, 1]], faces[:, [1, 2]], faces[:, [2, 0]]], axis=0)
    key = {tuple(e) for e in directed.tolist()}
    boundary = [(a, b) for a, b in directed.tolist() if (b, a) not in key]
    nxt: dict[int, int] = {}
    for a, b in boundary:
        if a in nxt:
            raise ValueError(f"non-manifold boundary at vertex {a}")
        nxt[a] = b
    loops: list[np.ndarray] = []
    seen: set[int] = set()
    for start in sorted(nxt):
        if start in seen:
            continue
        loop = [start]
        seen.add(start)
        v = nxt[start]
        while v != start:
            if v in seen or v not in nxt:
                raise ValueError(f"boundary loop through vertex {v} does not close")
            loop.append(v)
            seen.add(v)
            v = nxt[v]
        loops.append(np.asarray(loop, dtype=np.int64))
    return loops


def closing_faces(faces: Int[np.ndarray, "F 3"], num_vertices: int) -> tuple[list[Int[np.ndarray, "L"]],
                                                                             Int[np.ndarray, "F2 3"]]:
    """Boundary loops and fan faces closing each with one new centroid vertex (indices num_vertices, +1, ...).

    A boundary edge a->b of an existing face gets the new face (b, a, c), so winding stays consistent.
    """
    loops = boundary_loops(faces)
    new_faces = []
    for k, loop in enumerate(loops):
        c = num_vertices + k
        a = loop
        b = np.roll(loop, -1)
        new_faces.append(np.stack([b, a, np.full_like(a, c)], axis=1))
    if not new_faces:
        return loops, np.zeros((0, 3), dtype=np.int64)
    return loops, np.concatenate(new_faces, axis=0)


def edge_face_counts(faces: Int[np.ndarray, "F 3"]) -> dict[tuple[int, int], int]:
    """How many faces use each undirected edge (2 everywhere on a closed manifold)."""
    counts: dict[tuple[int, int], int] = defaultdict(int)
    for f in np.asarray(faces).tolist():
        for i in range(3):
            a, b = f[i], f[(i + 1) % 3]
            counts[(min(a, b), max(a, b))] += 1
    return dict(counts)
