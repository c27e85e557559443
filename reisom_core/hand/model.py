"""``HandModel`` (a torch module over the MANO buffer layout) and ``load_hand_model`` choosing MANO or the open hand.

Pose convention (both models): ``hand_pose`` (B, 48) is the *full* axis-angle of the 16 joints (global
orientation, then the 15 finger joints in MANO order), with MANO's ``flat_hand_mean=True`` meaning: a zero pose is
the flat template hand. MANO's ``hands_mean`` is never added by ``forward``; a pose given relative to MANO's mean
hand (smplx ``flat_hand_mean=False``, or PCA coefficients) converts with ``HandModel.full_hand_pose``.
Vertices are ``LBS(hand_pose, betas) + transl``, the global rotation turning about the rest-pose root joint
(``root_joint(betas)``), exactly as MANO/smplx. Rest layout (both kinds): MANO's, i.e. for the right hand the
fingers point along -x, the palm faces -y and the thumb is toward +z; the left hand is its mirror image (fingers
along +x). Flexing a finger joint of the right hand is a positive rotation about +z (``poses.flexion_axes``).
"""

from __future__ import annotations

import logging
import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch
from jaxtyping import Float, Int
from torch import Tensor

from reisom_core.errors import InputError, ModelUnavailableError
from reisom_core.hand.layout import HandModelData
from reisom_core.hand.lbs import kinematic_levels, lbs, vertex_normals
from reisom_core.hand.topology import closing_faces
from reisom_core.types import HandSide
from reisom_core.hand.open_hand import load_open_hand_data

log = logging.getLogger(__name__)

MANO_DIR_ENV = "REISOM_MANO_DIR"
MANO_URL = "https://mano.is.tue.mpg.de"


@dataclass
class HandOutput:
    """Posed hand in the frame of ``transl``: vertices and the 21 MANO21 joints (16 skeleton + 5 fingertips)."""

    vertices: Float[Tensor, "B V 3"]
    joints: Float[Tensor, "B 21 3"]
    rotations: Float[Tensor, "B 16 3 3"]  # global rotation of each skeleton joint's frame

    def map(self, fn) -> "HandOutput":
        """The same output with ``fn`` applied to every tensor (slice frames, detach, move device...)."""
        return HandOutput(vertices=fn(self.vertices), joints=fn(self.joints), rotations=fn(self.rotations))


class HandModel(torch.nn.Module):
    """A skinned hand (MANO or the open procedural hand) in MANO's buffer layout; vectorized over frames B."""

    def __init__(self, data: HandModelData, dtype: torch.dtype = torch.float32) -> None:
        super().__init__()
        data.validate()
        self.name = data.name
        self.side: HandSide = data.side
        self.source = data.source
        self.num_vertices = data.num_vertices
        self.num_joints = data.num_joints
        self.num_betas = int(data.shapedirs.shape[-1])
        V, P = data.num_vertices, data.posedirs.shape[-1]

        def buf(name: str, arr: np.ndarray, dt: torch.dtype = dtype) -> None:
            self.register_buffer(name, torch.as_tensor(np.ascontiguousarray(arr)).to(dt), persistent=False)

        buf("v_template", data.v_template)
        buf("shapedirs", data.shapedirs)
        self.has_pose_correctives = bool(np.any(data.posedirs != 0))
        buf("posedirs", data.posedirs.reshape(V * 3, P).T)  # (P, V*3), smplx's layout
        buf("J_regressor", data.J_regressor)
        buf("weights", data.weights)
        buf("faces", data.faces, torch.long)
        buf("parents", data.parents, torch.long)
        buf("fingertip_vertex_ids", data.fingertip_vertex_ids, torch.long)
        buf("contact_vertex_ids", data.contact_vertex_ids, torch.long)
        buf("contact_zone_of_candidate", data.contact_zone_of_candidate, torch.long)
        self.has_pca = data.hands_components is not None and data.hands_mean is not None
        if self.has_pca:
            buf("hands_mean", data.hands_mean)  # type: ignore[arg-type]
            buf("hands_components", data.hands_components)  # type: ignore[arg-type]
        self._parents = [int(p) for p in data.parents]
        self._levels = kinematic_levels(self._parents)
        loops, close = closing_faces(data.faces, V)
        self._closing_loops = [torch.as_tensor(l) for l in loops]
        buf("faces_closed", np.concatenate([data.faces, close], axis=0), torch.long)

    # ------------------------------------------------------------------ skinning
    def forward(self, hand_pose: Float[Tensor, "B 48"], betas: Float[Tensor, "B 10"] | Float[Tensor, "10"] | None = None,
                transl: Float[Tensor, "B 3"] | None = None) -> HandOutput:
        """Pose the hand: ``hand_pose`` (B,48) full axis-angle, ``betas`` (B,10) or (10,), ``transl`` (B,3)."""
        dt = self.v_template.dtype
        if hand_pose.ndim != 2 or hand_pose.shape[1] != 3 * self.num_joints:
            raise InputError(f"{self.name} hand: hand_pose must be (B, {3 * self.num_joints}), got "
                             f"{tuple(hand_pose.shape)}")
        hand_pose = hand_pose.to(dt)
        B = hand_pose.shape[0]
        betas_b = self._batch_betas(betas, B)
        if transl is None:
            transl = torch.zeros(B, 3, dtype=dt, device=hand_pose.device)
        elif transl.shape != (B, 3):
            raise InputError(f"{self.name} hand: transl must be ({B}, 3), got {tuple(transl.shape)}")
        out = lbs(hand_pose, betas_b, transl.to(dt), self.v_template, self.shapedirs,
                  self.posedirs if self.has_pose_correctives else None, self.J_regressor, self.weights,
                  self._parents, self._levels)
        tips = out.vertices[:, self.fingertip_vertex_ids]
        return HandOutput(vertices=out.vertices, joints=torch.cat([out.joints, tips], dim=1), rotations=out.rotations)

    def _batch_betas(self, betas: Tensor | None, B: int) -> Tensor:
        dt = self.v_template.dtype
        if betas is None:
            return torch.zeros(B, self.num_betas, dtype=dt, device=self.v_template.device)
        betas = betas.to(dt)
        if betas.ndim == 1:
            betas = betas[None]
        if betas.shape[-1] != self.num_betas or betas.shape[0] not in (1, B):
            raise InputError(f"{self.name} hand: betas must be ({self.num_betas},) or ({B}, {self.num_betas}), "
                             f"got {tuple(betas.shape)}")
        return betas.expand(B, -1)

    def shaped_template(self, betas: Float[Tensor, "10"] | Float[Tensor, "B 10"] | None = None) -> Tensor:
        """Rest-pose vertices of the shape ``betas``: (V,3) for (10,) betas, (B,V,3) for (B,10)."""
        b = self._batch_betas(betas, 1 if betas is None or betas.ndim == 1 else betas.shape[0])
        v = self.v_template[None] + torch.einsum("vcs,bs->bvc", self.shapedirs, b)
        return v[0] if betas is None or betas.ndim == 1 else v

    def root_joint(self, betas: Float[Tensor, "10"] | Float[Tensor, "B 10"] | None = None) -> Tensor:
        """Rest-pose wrist joint J0 of the shape (the centre of the global rotation): (3,) or (B,3)."""
        v = self.shaped_template(betas)
        return self.J_regressor[0] @ v if v.ndim == 2 else torch.einsum("v,bvc->bc", self.J_regressor[0], v)

    def rest_joints(self, betas: Float[Tensor, "10"] | None = None) -> Float[Tensor, "21 3"]:
        """The 21 MANO21 joints of the zero (flat) pose of shape ``betas``, without translation."""
        pose = torch.zeros(1, 3 * self.num_joints, dtype=self.v_template.dtype, device=self.v_template.device)
        return self.forward(pose, betas).joints[0]

    # ------------------------------------------------------------------ surface
    def vertex_normals(self, vertices: Float[Tensor, "B V 3"]) -> Float[Tensor, "B V 3"]:
        """Unit outward vertex normals (area-weighted face normals), differentiable."""
        return vertex_normals(vertices, self.faces)

    def closed_mesh(self, vertices: Float[Tensor, "B V 3"]) -> tuple[Float[Tensor, "B Vc 3"], Int[Tensor, "Fc 3"]]:
        """A watertight version: each boundary loop (MANO's wrist) closed by a fan to its centroid vertex."""
        if not self._closing_loops:
            return vertices, self.faces
        centroids = [vertices[:, loop.to(vertices.device)].mean(dim=1, keepdim=True) for loop in self._closing_loops]
        return torch.cat([vertices, *centroids], dim=1), self.faces_closed

    # ------------------------------------------------------------------ pose conversions
    def full_hand_pose(self, global_orient: Float[Tensor, "B 3"], finger_params: Float[Tensor, "B n"],
                       add_mean: bool = True) -> Float[Tensor, "B 48"]:
        """Full axis-angle hand_pose (this module's convention) from MANO PCA coefficients (MANO only).

        ``finger_params`` (B, n <= 45) are coefficients over the first n rows of ``hands_components``; with
        ``add_mean`` (smplx ``flat_hand_mean=False``, MANO's own default) MANO's ``hands_mean`` is added, giving
        the pose that ``forward`` takes.
        """
        if not self.has_pca:
            raise InputError(f"the {self.name} hand has no PCA pose basis / mean pose (only MANO has)")
        n = finger_params.shape[-1]
        fingers = finger_params.to(self.hands_components.dtype) @ self.hands_components[:n]
        if add_mean:
            fingers = fingers + self.hands_mean
        return torch.cat([global_orient.to(fingers.dtype), fingers], dim=-1)

    def extra_repr(self) -> str:
        return f"name={self.name}, side={self.side}, V={self.num_vertices}, source={self.source}"


def find_mano_file(side: HandSide, mano_dir: str | os.PathLike[str] | None = None) -> Path | None:
    """Path of MANO_RIGHT.pkl / MANO_LEFT.pkl in ``mano_dir`` or $REISOM_MANO_DIR (also under a models/ folder)."""
    name = f"MANO_{side.upper()}.pkl"
    dirs = [d for d in (mano_dir, os.environ.get(MANO_DIR_ENV)) if d]
    for d in dirs:
        for cand in (Path(d) / name, Path(d) / "models" / name, Path(d) / "mano" / name):
            if cand.is_file():
                return cand
    return None


def check_mano_files(kind: str = "auto", mano_dir: str | os.PathLike[str] | None = None) -> Path | None:
    """Before a run starts: the folder whose MANO files the run will use (``mano_dir``, else $REISOM_MANO_DIR),
    with every MANO_*.pkl in it loaded and validated (memory-safe loader, npz cache), so a missing or hostile
    file stops the run up front with an error naming it. None when the open hand will be used."""
    if kind not in ("auto", "mano", "open"):
        raise InputError(f"hand model kind must be 'auto', 'mano' or 'open', got {kind!r}")
    if kind == "open":
        return None
    if mano_dir and not Path(mano_dir).is_dir():
        raise InputError(f"MANO folder {mano_dir} does not exist or is not a directory")
    found = [p for p in (find_mano_file(side, mano_dir) for side in ("right", "left")) if p is not None]
    if not found:
        if kind == "mano" or mano_dir:
            where = f"{mano_dir}" if mano_dir else f"${MANO_DIR_ENV} ({os.environ.get(MANO_DIR_ENV, 'unset')})"
            raise ModelUnavailableError(
                f"neither MANO_RIGHT.pkl nor MANO_LEFT.pkl is in {where} (nor in its models/ or mano/ folder): "
                f"download the MANO model from {MANO_URL} (licence required) and put the files there, or use "
                "the open hand (hand model 'open')")
        return None
    from reisom_core.hand.mano_loader import load_mano_arrays

    for path in found:
        load_mano_arrays(path)
    for d in (mano_dir, os.environ.get(MANO_DIR_ENV)):
        if d and Path(d).resolve() in found[0].resolve().parents:
            return Path(d).resolve()
    return found[0].parent.resolve()


def load_hand_model(side: HandSide = "right", kind: str = "auto", mano_dir: str | os.PathLike[str] | None = None,
                    cache_dir: str | os.PathLike[str] | None = None, dtype: torch.dtype = torch.float32) -> HandModel:
    """The hand model to use: ``kind`` "mano" (the user's MANO_{RIGHT,LEFT}.pkl), "open" (the project's procedural
    hand) or "auto" (MANO when its file is found in ``mano_dir`` or $REISOM_MANO_DIR, else open). Logs which."""
    if side not in ("right", "left"):
        raise InputError(f"hand side must be 'right' or 'left', got {side!r}")
    if kind not in ("auto", "mano", "open"):
        raise InputError(f"hand model kind must be 'auto', 'mano' or 'open', got {kind!r}")
    if kind in ("auto", "mano"):
        path = find_mano_file(side, mano_dir)
        if path is not None:
            from reisom_core.hand.mano_loader import load_mano_data

            data = load_mano_data(path, cache_dir=cache_dir)
            log.info("hand model: MANO %s hand from %s", side, path)
            return HandModel(data, dtype=dtype)
        if kind == "mano":
            where = f"{mano_dir}" if mano_dir else f"${MANO_DIR_ENV} ({os.environ.get(MANO_DIR_ENV, 'unset')})"
            raise ModelUnavailableError(
                f"MANO_{side.upper()}.pkl not found in {where}: download the MANO model from {MANO_URL} "
                f"(licence required), and put MANO_{side.upper()}.pkl in a folder given as mano_dir or in "
                f"${MANO_DIR_ENV}; or use kind='open' for the project's procedural hand")

    data = load_open_hand_data(side)
    log.info("hand model: open procedural %s hand (%d vertices); MANO not used%s", side, data.num_vertices,
             "" if kind == "open" else f" (no MANO_{side.upper()}.pkl in mano_dir/${MANO_DIR_ENV})")
    return HandModel(data, dtype=dtype)
