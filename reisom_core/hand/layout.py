"""The MANO buffer layout as plain numpy arrays (``HandModelData``), shared by the MANO loader and the open hand."""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np
from jaxtyping import Float, Int

from reisom_core.errors import InputError
from reisom_core.types import HandSide


@dataclass(frozen=True)
class HandModelData:
    """Everything a ``HandModel`` needs, in MANO's layout and units (metres).

    ``posedirs`` is MANO's (V, 3, (J-1)*9) array (pose correctives for the flattened ``R_j - I`` of joints 1..J-1);
    ``hands_mean``/``hands_components`` are MANO's mean hand pose and PCA basis of the 45 finger parameters
    (None for the open hand, which has neither).
    """

    name: str  # "mano" | "open"
    side: HandSide
    v_template: Float[np.ndarray, "V 3"]
    shapedirs: Float[np.ndarray, "V 3 S"]
    posedirs: Float[np.ndarray, "V 3 P"]
    J_regressor: Float[np.ndarray, "J V"]
    weights: Float[np.ndarray, "V J"]
    parents: Int[np.ndarray, "J"]
    faces: Int[np.ndarray, "F 3"]
    fingertip_vertex_ids: Int[np.ndarray, "5"]  # thumb, index, middle, ring, pinky
    contact_vertex_ids: Int[np.ndarray, "K"]
    contact_zone_of_candidate: Int[np.ndarray, "K"]  # index into contacts.CONTACT_ZONE_NAMES
    hands_mean: Float[np.ndarray, "45"] | None = None
    hands_components: Float[np.ndarray, "45 45"] | None = None
    source: str = ""

    @property
    def num_vertices(self) -> int:
        return int(self.v_template.shape[0])

    @property
    def num_joints(self) -> int:
        return int(self.J_regressor.shape[0])

    def validate(self) -> "HandModelData":
        """Check shapes and index ranges; raises InputError naming the field and the source."""
        V, J = self.num_vertices, self.num_joints
        S = self.shapedirs.shape[-1] if self.shapedirs.ndim == 3 else -1
        expect = {
            "v_template": (V, 3), "shapedirs": (V, 3, S), "posedirs": (V, 3, (J - 1) * 9),
            "J_regressor": (J, V), "weights": (V, J), "parents": (J,), "fingertip_vertex_ids": (5,),
            "contact_zone_of_candidate": self.contact_vertex_ids.shape,
        }
        for key, shape in expect.items():
            got = getattr(self, key).shape
            if tuple(got) != tuple(shape):
                raise InputError(f"hand model {self.name} ({self.source}): {key} has shape {got}, expected {shape}")
        if self.faces.ndim != 2 or self.faces.shape[1] != 3:
            raise InputError(f"hand model {self.name} ({self.source}): faces has shape {self.faces.shape}")
        for key in ("faces", "fingertip_vertex_ids", "contact_vertex_ids"):
            arr = getattr(self, key)
            if arr.size and (arr.min() < 0 or arr.max() >= V):
                raise InputError(f"hand model {self.name} ({self.source}): {key} indexes outside 0..{V - 1}")
        par = self.parents
        if par[0] >= 0 or any(not (0 <= par[j] < j) for j in range(1, J)):
            raise InputError(f"hand model {self.name} ({self.source}): parents {par.tolist()} is not a tree "
                             "rooted at joint 0 in topological order")
        return self

    def mirrored(self) -> "HandModelData":
        """The mirror image through the x = 0 plane (x -> -x, winding flipped): right hand <-> left hand.

        Vertex and joint indices are unchanged. A pose of the original maps to the mirrored model as
        axis-angle (ax, ay, az) -> (ax, -ay, -az) per joint (``frames.mirror_hand_params``). Pose correctives
        cannot be mirrored by this construction and must be zero.
        """
        if np.any(self.posedirs != 0):
            raise InputError(f"hand model {self.name}: mirroring needs zero posedirs (it has pose correctives)")
        flip = np.array([-1.0, 1.0, 1.0])
        side: HandSide = "left" if self.side == "right" else "right"
        return replace(self, side=side, v_template=self.v_template * flip,
                       shapedirs=self.shapedirs * flip[None, :, None], faces=self.faces[:, [0, 2, 1]].copy(),
                       source=f"{self.source} (mirrored to {side})")
