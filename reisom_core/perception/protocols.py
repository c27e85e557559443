"""The streaming protocols of the perception stages (masks, scene, object, pose, hands).

The data they exchange (Frame, ObjectPrompt, the per-frame estimates) are in reisom_core.types. Every backend of a stage (the CPU default or a foundation-model adapter) implements the same protocol, so the ROS
nodes and the offline driver ``run_perception`` call them identically. Frames follow reisom_core.types: camera
optical frame (x right, y down, z forward), metres, ``T_a_b`` maps frame b to frame a.
"""

from __future__ import annotations

from typing import Protocol, runtime_checkable

import numpy as np
from jaxtyping import Bool, Float

from ..types import CameraEstimate, Frame, HandEstimate, MaskEstimate, ObjectModel, ObjectPrompt, PoseEstimate


@runtime_checkable
class MaskTracker(Protocol):
    """Follows the prompted object through the video (SAM2 or CSRT + depth band)."""

    name: str

    def reset(self, frame: Frame, prompt: ObjectPrompt) -> MaskEstimate:
        """Start on ``frame`` (the prompt's frame) and return its mask."""

    def update(self, frame: Frame, exclude_mask: Bool[np.ndarray, "H W"] | None = None) -> MaskEstimate:
        """The mask in the next frame; ``exclude_mask`` (optional, may be ignored) marks pixels that are known not
        to be the object (the hand region from the hand stage)."""


@runtime_checkable
class SceneReconstructor(Protocol):
    """Metric depth and camera poses in the scene frame, and one scene cloud (sec. 3.2 back-projection)."""

    name: str

    def update(self, frame: Frame, exclude_mask: Bool[np.ndarray, "H W"] | None = None) -> CameraEstimate:
        """Camera pose of ``frame``; ``exclude_mask`` marks moving pixels (hand, object) to leave out."""

    def cloud(self) -> tuple[Float[np.ndarray, "N 3"], Float[np.ndarray, "N 3"]]:
        """The scene cloud so far in the scene frame, voxel-downsampled: (points, colors 0..1)."""

    def support_plane(self) -> tuple[Float[np.ndarray, "3"], float] | None:
        """The support plane n . p + d = 0 in the scene frame, normal towards the camera; None when not found."""


@runtime_checkable
class ObjectModeler(Protocol):
    """Builds the watertight object mesh: from a file (ready at once), fused depth, or a generative model."""

    name: str

    @property
    def ready(self) -> bool:
        """True once ``model()`` can return (a file: at once; fusion: after its frames)."""

    def update(self, frame: Frame, mask: MaskEstimate, camera: CameraEstimate) -> ObjectModel | None:
        """Take one more frame; return the model once it is complete (then the same model on later calls)."""

    def model(self) -> ObjectModel:
        """The model from what was seen so far (raises InputError when there is not enough)."""


@runtime_checkable
class ObjectPoseTracker(Protocol):
    """6-DoF object pose per frame: registration on the first frame, then tracking with lost-track recovery."""

    name: str

    def update(self, frame: Frame, mask: MaskEstimate, model: ObjectModel,
               camera: CameraEstimate | None = None) -> PoseEstimate:
        """Pose of ``model`` in the camera frame of ``frame``. ``camera`` supplies estimated depth when the frame
        has none."""


@runtime_checkable
class HandEstimator(Protocol):
    """Per-frame MANO hand estimates in the camera frame (HaPTIC or MediaPipe + depth lifting + IK)."""

    name: str

    def update(self, frame: Frame, camera: CameraEstimate | None = None) -> HandEstimate:
        """The tracked hand (the configured side, else the most confident one); ``valid`` False when none."""

    def update_all(self, frame: Frame, camera: CameraEstimate | None = None) -> list[HandEstimate]:
        """Every hand detected in ``frame`` (possibly empty)."""

