"""Typed containers shared by every reisom stage: camera, frames and prompts, per-frame perception estimates,
perception sequences, hand/object trajectories, results. Only the errors module is below it.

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
from typing import Any, Literal

import numpy as np
from jaxtyping import Bool, Float, Int, UInt8

from reisom_core.errors import InputError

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
    warnings: list[str] = field(default_factory=list)  # input values masked at the edge (reported in the result)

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
    # the camera track's decision (reisom_core.geometry.camera_track.CameraTrackDecision.as_dict): static or
    # moving, snapped / smoothed / kept, and the measures it was decided on; summary.json "quality.measures.camera"
    camera_track: dict = field(default_factory=dict)
    # live windows only (reconstruct(..., carry=...)): the reisom_core.optim.window_carry.WindowCarry for the next
    # window (grasp frame, world frame, scene-frame hand of these frames); None otherwise
    carry: Any = None

    @property
    def num_frames(self) -> int:
        return int(self.stamps_s.shape[0])


# ------------------------------------------------------------------ per-frame perception inputs and estimates
@dataclass
class Frame:
    """One synchronised camera frame: RGB, optional metric depth registered to it, and its intrinsics."""

    index: int
    stamp_s: float
    rgb: UInt8[np.ndarray, "H W 3"]
    depth_m: Float[np.ndarray, "H W"] | None  # float32 metres, 0 or NaN invalid; None when the input is RGB-only
    intrinsics: CameraIntrinsics

    def __post_init__(self) -> None:
        if self.rgb.ndim != 3 or self.rgb.shape[2] != 3 or self.rgb.dtype != np.uint8:
            raise InputError(f"frame {self.index}: rgb must be uint8 (H, W, 3), got {self.rgb.dtype} {self.rgb.shape}")
        if self.depth_m is not None:
            if self.depth_m.shape != self.rgb.shape[:2]:
                raise InputError(f"frame {self.index}: depth shape {self.depth_m.shape} != rgb {self.rgb.shape[:2]}")
            self.depth_m = np.asarray(self.depth_m, dtype=np.float32)
        if (self.intrinsics.width, self.intrinsics.height) != (self.rgb.shape[1], self.rgb.shape[0]):
            raise InputError(f"frame {self.index}: intrinsics are {self.intrinsics.width}x{self.intrinsics.height} "
                             f"but the image is {self.rgb.shape[1]}x{self.rgb.shape[0]}")

    @property
    def height(self) -> int:
        return int(self.rgb.shape[0])

    @property
    def width(self) -> int:
        return int(self.rgb.shape[1])


@dataclass
class ObjectPrompt:
    """The user's prompt for the object on frame ``frame_index``: a box, points, and/or a mask (pixels).

    Mirrors reisom_msgs/ObjectPrompt (as isaac_ros SAM2's AddObjects): box (x0, y0, x1, y1), points (u, v) with
    labels 1 foreground / 0 background, or a full first-frame mask.
    """

    frame_index: int = 0
    box_xyxy: Float[np.ndarray, "4"] | None = None
    points_uv: Float[np.ndarray, "N 2"] | None = None
    point_labels: Int[np.ndarray, "N"] | None = None
    mask: Bool[np.ndarray, "H W"] | None = None
    object_id: str = "object"

    def __post_init__(self) -> None:
        if self.box_xyxy is None and self.points_uv is None and self.mask is None:
            raise InputError("object prompt: give a box, points or a mask")
        if self.box_xyxy is not None:
            self.box_xyxy = np.asarray(self.box_xyxy, dtype=np.float64).reshape(4)
            x0, y0, x1, y1 = self.box_xyxy
            if not (x1 > x0 and y1 > y0):
                raise InputError(f"object prompt: box {self.box_xyxy.tolist()} is empty (need x1 > x0, y1 > y0)")
        if self.points_uv is not None:
            self.points_uv = np.asarray(self.points_uv, dtype=np.float64).reshape(-1, 2)
            labels = np.ones(len(self.points_uv), np.int64) if self.point_labels is None else self.point_labels
            self.point_labels = np.asarray(labels, dtype=np.int64).reshape(-1)
            if len(self.point_labels) != len(self.points_uv):
                raise InputError(f"object prompt: {len(self.points_uv)} points but {len(self.point_labels)} labels")
        if self.mask is not None:
            self.mask = np.asarray(self.mask).astype(bool)
            if not self.mask.any():
                raise InputError("object prompt: the mask is empty")

    def bbox(self) -> Float[np.ndarray, "4"]:
        """A box (x0, y0, x1, y1) for box-based trackers: the box, else the mask's bounds, else the positive points'
        bounds padded by 10 px."""
        if self.box_xyxy is not None:
            return self.box_xyxy.copy()
        if self.mask is not None:
            vv, uu = np.nonzero(self.mask)
            return np.array([uu.min(), vv.min(), uu.max() + 1, vv.max() + 1], dtype=np.float64)
        pos = self.points_uv[self.point_labels > 0]
        if len(pos) == 0:
            raise InputError("object prompt: points only, but none is a foreground point (label 1)")
        lo, hi = pos.min(0) - 10.0, pos.max(0) + 10.0
        return np.array([lo[0], lo[1], hi[0], hi[1]], dtype=np.float64)


@dataclass
class MaskEstimate:
    """The object's mask in one frame. ``lost``: the tracker lost the object (mask then empty or last-known)."""

    index: int
    mask: Bool[np.ndarray, "H W"]
    lost: bool
    score: float  # tracker confidence 0..1 (1 for a mask taken from the prompt)
    box_xyxy: Float[np.ndarray, "4"] | None = None
    occluded: Bool[np.ndarray, "H W"] | None = None  # pixels known to be in front of the object (the hand), if known


@dataclass
class CameraEstimate:
    """The scene reconstructor's output for one frame: camera pose in the scene frame and the metric depth used.

    ``depth_m`` is the sensor depth (CPU default) or the estimated depth (SpatialTrackerV2), registered to the RGB
    frame at ``intrinsics``. ``static``: the reconstructor decided the camera does not move (T_scene_cam = I).
    """

    index: int
    T_scene_cam: Float[np.ndarray, "4 4"]
    depth_m: Float[np.ndarray, "H W"]
    intrinsics: CameraIntrinsics
    static: bool = False
    score: float = 1.0  # odometry / tracker confidence 0..1
    lost: bool = False  # odometry failed for this frame (pose is the last good one)


@dataclass
class ObjectModel:
    """A watertight object mesh in its own frame ``obj`` (metres), and where it was seen when it was built.

    ``T_cam_obj_ref`` (when known) is the object pose in the camera frame of frame ``ref_frame_index``, e.g. for a
    model fused from depth; a pose tracker uses it as its first registration.
    """

    vertices_obj: Float[np.ndarray, "V 3"]
    faces: Int[np.ndarray, "F 3"]
    source: str  # "mesh_file:<path>", "tsdf_fusion", "hi3dgen", "amodal3r"
    object_id: str = "object"
    vertex_colors: Float[np.ndarray, "V 3"] | None = None  # 0..1 RGB
    watertight: bool = True
    scale_applied: float = 1.0  # factor applied to the source mesh (e.g. 0.001 for a mesh in mm)
    T_cam_obj_ref: Float[np.ndarray, "4 4"] | None = None
    ref_frame_index: int | None = None
    T_source_obj: Float[np.ndarray, "4 4"] | None = None  # the model frame in the source mesh's frame (units fixed)
    warnings: list[str] = field(default_factory=list)

    @property
    def extent_m(self) -> float:
        v = self.vertices_obj
        return float(np.linalg.norm(v.max(0) - v.min(0))) if len(v) else 0.0


@dataclass
class PoseEstimate:
    """The object pose in one frame. ``lost``: the tracker could not follow the object (pose = last good one)."""

    index: int
    T_cam_obj: Float[np.ndarray, "4 4"]
    lost: bool
    score: float  # registration fitness 0..1 (inlier fraction)
    rmse_m: float = float("nan")  # inlier RMSE of the registration
    reregistered: bool = False  # the pose came from a fresh (global) registration, not frame-to-frame tracking


@dataclass
class HandEstimate:
    """One hand in one image, in the camera optical frame (as reisom_msgs/HandEstimate).

    MANO parameters (``hand_model`` "mano" or "open"): ``hand_pose`` (48) axis-angle, ``betas`` (10), ``transl_cam``.
    ``joints_cam`` and ``keypoints_2d`` are in the MANO 21-joint order (reisom_core.hand.joints). ``valid`` False:
    no hand in this image (other fields undefined but finite; keypoints NaN).
    """

    index: int
    side: HandSide
    valid: bool
    confidence: float
    hand_pose: Float[np.ndarray, "48"]
    betas: Float[np.ndarray, "10"]
    transl_cam: Float[np.ndarray, "3"]
    joints_cam: Float[np.ndarray, "21 3"]
    keypoints_2d: Float[np.ndarray, "21 2"]
    hand_model: str = "mano"
    source: str = "unknown"

    @classmethod
    def invalid(cls, index: int, side: HandSide, source: str, hand_model: str = "mano") -> "HandEstimate":
        return cls(index, side, False, 0.0, np.zeros(48), np.zeros(10), np.zeros(3), np.zeros((21, 3)),
                   np.full((21, 2), np.nan), hand_model, source)


def hand_observations_from_estimates(estimates: list[HandEstimate], side: HandSide,
                                     source: str) -> HandObservations:
    """Stack per-frame estimates of one hand into the optimizer's HandObservations (betas: mean of valid frames)."""
    T = len(estimates)
    valid = np.array([e.valid for e in estimates], dtype=bool)
    betas_rows = [e.betas for e in estimates if e.valid]
    betas = np.mean(betas_rows, 0) if betas_rows else np.zeros(10)
    return HandObservations(
        side=side,
        hand_pose=np.stack([e.hand_pose for e in estimates]) if T else np.zeros((0, 48)),
        betas=np.asarray(betas, dtype=np.float64),
        transl_cam=np.stack([e.transl_cam for e in estimates]) if T else np.zeros((0, 3)),
        valid=valid,
        confidence=np.array([e.confidence for e in estimates], dtype=np.float64),
        joints_cam=np.stack([e.joints_cam for e in estimates]) if T else np.zeros((0, 21, 3)),
        keypoints_2d=np.stack([e.keypoints_2d for e in estimates]) if T else np.zeros((0, 21, 2)),
        source=source,
    )


def replace(obj, **changes):
    """``dataclasses.replace`` re-exported so callers need one import for the types."""
    return dataclasses.replace(obj, **changes)
