"""Anatomical pose helpers in MANO's pose space: per-joint flexion/spread axes from the rest skeleton, curl poses.

Both models use MANO's rest layout (fingers along -x for the right hand, +x for the left, palm toward -y), so a
joint's local axis-angle at rest is expressed in world-aligned axes: flexing a finger joint is a rotation about
``bone_direction x palm_normal``. These helpers give synthetic motions and tests a plausible, model-independent
way to bend fingers; they are kinematic conventions, not a learned pose prior.
"""

from __future__ import annotations

import torch
from jaxtyping import Float
from torch import Tensor

from reisom_core.hand.joints import MANO16_FINGER_JOINTS

_PALM_NORMAL = (0.0, -1.0, 0.0)  # the palm faces -y at rest (both sides)
_THUMB_BEND = (0.0, -0.7, -0.7)  # the thumb's pad turns toward the palm and the fingers (-z, both sides)
# Maximum flexion per joint of a finger (base, middle, distal), radians: a full fist at curl = 1.
FINGER_MAX_FLEXION = (1.45, 1.65, 1.1)
THUMB_MAX_FLEXION = (0.5, 0.55, 1.0)


def flexion_axes(model) -> Float[Tensor, "15 3"]:
    """Unit flexion axis of each finger joint 1..15 (MANO order): positive angles curl toward the palm."""
    rest = model(torch.zeros(1, 48, dtype=model.v_template.dtype, device=model.v_template.device)).joints[0]
    axes = torch.zeros(15, 3, dtype=rest.dtype, device=rest.device)
    tip_of = {13: 16, 1: 17, 4: 18, 10: 19, 7: 20}
    for f, chain in enumerate(MANO16_FINGER_JOINTS.tolist()):
        bend = torch.tensor(_THUMB_BEND if f == 0 else _PALM_NORMAL, dtype=rest.dtype, device=rest.device)
        ends = chain[1:] + [tip_of[chain[0]]]
        for j, c in zip(chain, ends):
            d = rest[c] - rest[j]
            d = d / d.norm()
            b = bend - (bend @ d) * d
            a = torch.linalg.cross(d, b / b.norm())
            axes[j - 1] = a / a.norm()
    return axes


def curl_pose(model, curl: Float[Tensor, "B 5"], global_orient: Float[Tensor, "B 3"] | None = None
              ) -> Float[Tensor, "B 48"]:
    """A hand_pose bending each finger (thumb, index, middle, ring, pinky) by ``curl`` in [0, 1] (1 = fist)."""
    axes = flexion_axes(model).to(curl.dtype)
    B = curl.shape[0]
    pose = torch.zeros(B, 16, 3, dtype=curl.dtype, device=curl.device)
    for f, chain in enumerate(MANO16_FINGER_JOINTS.tolist()):
        maxima = THUMB_MAX_FLEXION if f == 0 else FINGER_MAX_FLEXION
        for j, mx in zip(chain, maxima):
            pose[:, j] = (mx * curl[:, f])[:, None] * axes[j - 1]
    if global_orient is not None:
        pose[:, 0] = global_orient.to(curl.dtype)
    return pose.reshape(B, 48)
