"""Per-frame data types and the streaming protocols of the perception stages (masks, scene, object, pose, hands).

Every backend of a stage (the CPU default or a foundation-model adapter) implements the same protocol, so the ROS
nodes and the offline driver ``run_perception`` call them identically. Frames follow reisom_core.types: camera
optical frame (x right, y down, z forward), metres, ``T_a_b`` maps frame b to frame a.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Protocol, runtime_checkable

import numpy as np
from jaxtyping import Bool, Float, Int, UInt8

from ..errors import InputError
from ..types import CameraIntrinsics, HandObservations, HandSide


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

