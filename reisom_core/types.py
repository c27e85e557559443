"""Typed containers shared by every reisom stage: camera, perception inputs, hand/object trajectories, results.

Conventions (everywhere in reisom):
- SI units inside: metres, radians, seconds. mm / cm^3 appear only in reported metrics.
- A transform named ``T_a_b`` is a (4, 4) homogeneous matrix mapping points in frame ``b`` to frame ``a``:
  ``p_a = T_a_b @ p_b``. Arrays of them are (T, 4, 4).
- Frames: ``cam`` is the camera optical frame (x right, y down, z forward, REP-103 ``*_optical_frame``);
  ``scene`` is the frame the scene reconstructor (SpatialTrackerV2 or RGB-D odometry) expresses camera poses in;
  ``world`` is the paper's output frame: object-centred with z up (normal of the support plane);
  ``obj`` is the object mesh's own frame.
- MANO parameters: ``hand_pose`` (T, 48) axis-angle, global orientation (3) then 15 joints (45), in MANO's joint
  order; ``betas`` (10,); ``transl`` (T, 3). Hand vertices are ``LBS(hand_pose, betas) + transl`` with the global
  rotation about the root joint, as MANO/smplx define it. The frame a hand is expressed in is stated by the field
  name (``transl_cam``) or a ``frame`` attribute.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from typing import Literal

import numpy as np
from jaxtyping import Bool, Float, Int

HandSide = Literal["right", "left"]


@dataclass(frozen=True)
class CameraIntrinsics:
    """Pinhole intrinsics of an undistorted image, in pixels."""

    fx: float
    fy: float
    cx: float
    cy: float
    width: int
    height: int

    @property
    def K(self) -> Float[np.ndarray, "3 3"]:
        return np.array([[self.fx, 0.0, self.cx], [0.0, self.fy, self.cy], [0.0, 0.0, 1.0]])

    @classmethod
    def from_K(cls, K: Float[np.ndarray, "3 3"], width: int, height: int) -> "CameraIntrinsics":
        K = np.asarray(K, dtype=np.float64)
        return cls(float(K[0, 0]), float(K[1, 1]), float(K[0, 2]), float(K[1, 2]), int(width), int(height))

    def scaled(self, width: int, height: int) -> "CameraIntrinsics":
        """The same camera at another resolution (pixel-centre convention: u' + 0.5 = s (u + 0.5))."""
        sx, sy = width / self.width, height / self.height
        return CameraIntrinsics(self.fx * sx, self.fy * sy, (self.cx + 0.5) * sx - 0.5, (self.cy + 0.5) * sy - 0.5,
                                int(width), int(height))


@dataclass
class HandObservations:
    """Per-frame hand estimates from a hand estimator (HaPTIC, MediaPipe+IK, or a simulated profile).

    Expressed in the camera optical frame of each frame. Frames where the estimator saw no hand have
    ``valid[t] == False``; their parameter rows are undefined (kept finite, usually zeros or the last value).
    """

    side: HandSide
    hand_pose: Float[np.ndarray, "T 48"]
    betas: Float[np.ndarray, "10"]
    transl_cam: Float[np.ndarray, "T 3"]
    valid: Bool[np.ndarray, "T"]
    confidence: Float[np.ndarray, "T"] | None = None
    joints_cam: Float[np.ndarray, "T 21 3"] | None = None  # MANO 21-joint order (see reisom_core.hand.joints)
    keypoints_2d: Float[np.ndarray, "T 21 2"] | None = None  # pixels, same order
    source: str = "unknown"

    @property
    def num_frames(self) -> int:
        return int(self.hand_pose.shape[0])


@dataclass
class ObjectObservations:
    """The object: a watertight mesh in its own frame (metres) and its per-frame pose in the camera frame."""

    vertices_obj: Float[np.ndarray, "V 3"]
    faces: Int[np.ndarray, "F 3"]
    T_cam_obj: Float[np.ndarray, "T 4 4"]
    valid: Bool[np.ndarray, "T"]  # False where the pose tracker lost the object
    object_id: str = "object"
    vertex_colors: Float[np.ndarray, "V 3"] | None = None  # 0..1 RGB
    source: str = "unknown"


@dataclass
class PerceptionSequence:
    """Everything the optimizer takes: the output of the perception stages for one video.

    ``masks`` are the object masks from the mask tracker (SAM2 or the CPU default); the contact stage renders
    its own mask from mesh + pose as the paper does, so masks are optional.
    """

    stamps_s: Float[np.ndarray, "T"]
    intrinsics: CameraIntrinsics
    T_scene_cam: Float[np.ndarray, "T 4 4"]
    hand: HandObservations
    obj: ObjectObservations
    scene_points: Float[np.ndarray, "N 3"] | None = None  # in the scene frame
    scene_colors: Float[np.ndarray, "N 3"] | None = None  # 0..1 RGB
    masks: Bool[np.ndarray, "T H W"] | None = None
    name: str = "sequence"

    @property
    def num_frames(self) -> int:
        return int(self.stamps_s.shape[0])


@dataclass
class HandTrajectory:
    """A MANO trajectory in one named frame (``frame``), e.g. the reconstruction in ``world``."""

    side: HandSide
    hand_pose: Float[np.ndarray, "T 48"]
    betas: Float[np.ndarray, "10"]
    transl: Float[np.ndarray, "T 3"]
    frame: str = "world"
    joints: Float[np.ndarray, "T 21 3"] | None = None  # MANO 21-joint order, in ``frame``

    @property
    def num_frames(self) -> int:
        return int(self.hand_pose.shape[0])


STAGE_GRASPING = 0  # approach until the grasp frame t* (inclusive)
STAGE_INTERACTION = 1  # after t*: the hand manipulates the object


@dataclass
class ReconstructionResult:
    """The output of ``reisom_core.reconstruct``: scene-aligned hand and object motion in the ``world`` frame."""

    stamps_s: Float[np.ndarray, "T"]
    hand: HandTrajectory  # frame == "world"
    T_world_obj: Float[np.ndarray, "T 4 4"]
    T_world_cam: Float[np.ndarray, "T 4 4"]
    T_world_scene: Float[np.ndarray, "4 4"]
    grasp_frame: int | None  # t*; None when the object never moves
    stage: Int[np.ndarray, "T"]  # STAGE_GRASPING / STAGE_INTERACTION per frame
    observed: Bool[np.ndarray, "T"]  # the hand estimator saw the hand in this frame (input HandObservations.valid)
    hand_model: str  # "mano" or "open"
    losses: dict[str, float] = field(default_factory=dict)  # final loss terms per stage, e.g. "interaction/con"
    timings_s: dict[str, float] = field(default_factory=dict)
    warnings: list[str] = field(default_factory=list)
    # the evidence gate's per-sequence decision (reisom_core.optim.evidence.EvidenceDecision.as_dict): how far the
    # contacts were allowed to move the hand and why; summary.json "evidence_gate"
    evidence_gate: dict = field(default_factory=dict)

    @property
    def num_frames(self) -> int:
        return int(self.stamps_s.shape[0])


def replace(obj, **changes):
    """``dataclasses.replace`` re-exported so callers need one import for the types."""
    return dataclasses.replace(obj, **changes)
