"""PerceptionConfig: which backend runs each perception stage, with every backend's parameters and weight paths.

Loadable with reisom_core.configio (YAML + dotted overrides, e.g. ``mask.backend=sam2``). Each stage's ``backend``
is "cpu" (the offline default), "foundation" (the paper's model) or a specific backend name; ``select_backends``
turns the CLI form ("cpu", "foundation", "mask=sam2,scene=cpu") into per-stage choices.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field

from ..errors import ConfigError


# ----------------------------------------------------------------------------------------------------------- masks
@dataclass
class BoxMaskConfig:
    """CPU mask tracker: an OpenCV box tracker refined by a depth band around the object's median depth."""

    tracker: str = "kcf"  # "kcf" (cv2.TrackerKCF) or "csrt" (cv2.TrackerCSRT, contrib: 4x slower here, same IoU)
    depth_band_m: float = 0.06  # keep pixels within +- this of the object's median depth inside the box
    box_margin: float = 0.05  # grow the tracked box by this fraction per side before the depth test
    morph_kernel_px: int = 5  # opening/closing kernel of the refined mask
    min_area_px: int = 30  # fewer mask pixels than this = lost
    max_depth_jump_m: float = 0.25  # median object depth jumping more than this between frames = lost
    colour_gate: bool = True  # drop pixels whose hue-saturation is rare in the object's first-frame colours
    colour_min_probability: float = 2e-4  # histogram mass (of 30 x 32 bins) below this = not the object
    track_width: int = 320  # the box tracker runs on images downscaled to this width (0: full resolution)


@dataclass
class Sam2Config:
    """SAM2 video predictor (facebookresearch/sam2 or the rf-sam-2 wheel)."""

    config_file: str = "configs/sam2.1/sam2.1_hiera_t.yaml"
    checkpoint: str | None = None  # sam2.1_hiera_tiny.pt etc.; also searched in $REISOM_WEIGHTS_DIR/sam2/
    device: str = "cuda"
    image_size: int | None = None  # override the config's image size (e.g. 256 for CPU tests)
    allow_random_weights: bool = False  # build without a checkpoint (tests/benchmarks of the plumbing only)
    window: int = 0  # frames kept in memory for streaming (0: all)


@dataclass
class GrabCutMaskConfig:
    """RGB-only mask tracking by GrabCut."""

    iterations_first: int = 5  # GrabCut iterations on the prompt frame
    iterations: int = 2  # ... on every later frame
    search_margin: float = 0.35  # the search window: the last mask's box grown by this fraction of its size per side
    box_shrink: float = 0.0  # prompt box: shrink by this fraction per side before the cut (a loose box)
    sure_erode_frac: float = 0.15  # the moved mask eroded by this fraction of its size = certain foreground
    band_frac: float = 0.06  # beyond the moved mask dilated by this fraction of its size = certain background
    min_cut_fraction: float = 0.6  # a cut smaller than this fraction of the moved mask's visible part: use that
    max_area_ratio: float = 2.5  # the mask's area changing more than this factor between frames = lost
    min_overlap: float = 0.5  # IoU with the flow-moved last mask (its hidden part included) below this = lost
    min_area_px: int = 80  # fewer pixels than this = lost
    flow_corners: int = 60  # corners inside the last mask tracked by Lucas-Kanade to move it
    morph_kernel_px: int = 3  # opening of the cut


@dataclass
class MaskConfig:
    backend: str = "cpu"  # "cpu" | "csrt" | "kcf" | "grabcut" (RGB-only) | "foundation" | "sam2"
    box: BoxMaskConfig = field(default_factory=BoxMaskConfig)
    grabcut: GrabCutMaskConfig = field(default_factory=GrabCutMaskConfig)
    sam2: Sam2Config = field(default_factory=Sam2Config)


# ----------------------------------------------------------------------------------------------------------- scene
@dataclass
class OdometryConfig:
    """CPU scene reconstructor: sensor depth + OpenCV RGB-D odometry between consecutive frames."""

    method: str = "rgbd"  # cv2 OdometryType: "rgbd" (photometric + ICP), "depth" (ICP) or "rgb"
    min_depth_m: float = 0.1
    max_depth_m: float = 4.0
    static_translation_m: float = 0.002  # below these per-frame motions over the first frames: a static camera
    static_rotation_deg: float = 0.2
    static_check_frames: int = 5  # frames inspected before deciding the camera is static
    keyframe_every: int = 1  # odometry against the last keyframe (1: previous frame)
    max_step_translation_m: float = 0.15  # a larger step between frames = odometry failure (keep last pose)
    cloud_voxel_m: float = 0.01  # voxel size of the scene cloud
    cloud_stride_px: int = 4  # pixel stride of the back-projection per frame
    cloud_every: int = 5  # add every n-th frame to the scene cloud
    plane_distance_m: float = 0.01  # RANSAC inlier distance of the support plane


@dataclass
class SpaTrackerV2Config:
    """SpatialTrackerV2 (henry123-boy/SpaTrackerV2): depth and camera poses from RGB only."""

    repo_dir: str | None = None  # a git clone of SpaTrackerV2 (added to sys.path); else it must be importable
    front_weights: str = "Yuxihenry/SpatialTrackerV2_Front"  # local dir or HF id (already in the HF cache)
    tracker_weights: str = "Yuxihenry/SpatialTrackerV2-Offline"
    device: str = "cuda"
    conf_threshold: float = 0.5  # depth where the confidence is below this is set to 0 (invalid)
    window: int = 64  # frames per chunk in streaming use


@dataclass
class StaticCameraConfig:
    """The static-camera check of RGB-only input."""

    max_corners: int = 400  # background corners of the first frame
    min_corners: int = 30  # fewer found on the first frame: the check cannot run (warned, camera taken static)
    work_width: int = 320  # tracked on images downscaled to this width
    max_background_shift_px: float = 2.0  # median background displacement (full-resolution px) above this = moving
    min_tracked_fraction: float = 0.1  # fewer of the corners found again than this = the view changed = moving
    #                                    (a person in front of the background hides many: not lower than this)
    check_every: int = 1  # check every n-th frame


@dataclass
class SceneConfig:
    backend: str = "cpu"  # "cpu" | "rgbd_odometry" | "static_camera" (RGB-only) | "foundation" | "spatracker_v2"
    odometry: OdometryConfig = field(default_factory=OdometryConfig)
    static: StaticCameraConfig = field(default_factory=StaticCameraConfig)
    spatracker: SpaTrackerV2Config = field(default_factory=SpaTrackerV2Config)


# ---------------------------------------------------------------------------------------------------- object model
@dataclass
class MeshFileConfig:
    path: str | None = None  # obj / ply / stl / glb
    max_extent_m: float = 2.0  # a mesh larger than this across is taken to be in millimetres (scaled 1e-3, warned)
    centre: bool = True  # move the mesh origin to its bounding-box centre


@dataclass
class FusionConfig:
    """CPU object model from masked depth: TSDF fusion (Open3D VoxelBlockGrid) over the first frames, closed."""

    frames: int = 8  # frames fused (the object must not move in them: before the grasp)
    frame_stride: int = 1
    voxel_m: float = 0.003
    trunc_voxels: float = 4.0  # truncation distance in voxels
    erode_px: int = 2  # erode the mask before fusing (drops boundary depth)
    min_points: int = 200


@dataclass
class GenerativeModelConfig:
    """Hi3DGen (non-occluded objects) / Amodal3R (occluded objects), routed as OnePoseviaGen does."""

    hi3dgen_repo_dir: str | None = None
    hi3dgen_weights: str = "Stable-X/trellis-normal-v0-1"
    amodal3r_repo_dir: str | None = None
    amodal3r_weights: str = "Sm0kyWu/Amodal3R"
    device: str = "cuda"
    seed: int = 1
    occluder_min_component_px: int = 100  # occluder components smaller than this are ignored
    occluder_depth_percentile: float = 90.0  # occluder = nearer than this percentile of the object's depth
    min_occluded_fraction: float = 0.0  # any occluder pixel routes to Amodal3R (OnePoseviaGen)
    scale_min: float = 0.5  # metric scale factors outside [scale_min, scale_max] are rejected
    scale_max: float = 1.5
    reference_frame: int = 0


@dataclass
class ObjectModelConfig:
    backend: str = "cpu"  # "cpu" (mesh file if mesh.path else fusion) | "mesh_file" | "tsdf_fusion" | "foundation" | "generative"
    mesh: MeshFileConfig = field(default_factory=MeshFileConfig)
    fusion: FusionConfig = field(default_factory=FusionConfig)
    generative: GenerativeModelConfig = field(default_factory=GenerativeModelConfig)


# ----------------------------------------------------------------------------------------------------- object pose
@dataclass
class IcpPoseConfig:
    """CPU object pose: multi-start point-to-plane ICP registration, then frame-to-frame ICP tracking."""

    model_points: int = 1500  # points sampled on the mesh
    observed_stride_px: int = 2
    observed_voxel_m: float = 0.003
    max_observed_points: int = 3000
    register_rotations: int = 24  # starting rotations of the multi-start registration
    register_max_distance_m: float = 0.02
    track_max_distance_m: float = 0.01
    track_iterations: int = 20
    track_point_to_plane: bool = True  # False: point-to-point (stops planes sliding under occlusion; worse on YCB)
    visible_only: bool = True  # match only the model points facing the camera (hidden-point removal)
    lost_fitness: float = 0.3  # fitness below this = lost (then re-registration)
    lost_rmse_m: float = 0.008
    lost_coverage: float = 0.6  # fewer camera-facing model points projecting into the mask than this = lost
    reregister_every: int = 5  # while lost, retry the global registration every n frames


@dataclass
class FoundationPoseConfig:
    repo_dir: str | None = None  # a git clone of NVlabs/FoundationPose (built extensions), added to sys.path
    weights_dir: str | None = None  # its weights/ folder (2023-10-28-18-33-37 refiner, 2024-01-11-20-02-45 scorer)
    register_iterations: int = 5
    track_iterations: int = 2
    lost_mask_iou: float = 0.3  # rendered-vs-tracked mask IoU below this = lost -> re-register


@dataclass
class SilhouettePoseConfig:
    """Silhouette alignment of a given mesh (RGB-only, CPU)."""

    model_points: int = 1000  # points sampled on the mesh surface (inside term)
    rim_spacing_m: float = 0.002  # spacing of the outline points along the mesh edges (coverage term)
    contour_points: int = 160  # points sampled on the mask's boundary
    register_rotations: int = 24  # starting rotations of the registration (the 24 of the cube group, then random)
    register_points: int = 300  # model points (inside term), ...
    register_rim_stride: int = 3  # ... every n-th outline point (coverage term) and
    register_contour_points: int = 100  # ... boundary points of the short refinement of every start
    register_iterations: int = 5  # least-squares iterations per start (short refinement)
    register_keep: int = 3  # best starts (after the short refinement) refined fully; the best rendered IoU wins
    refine_iterations: int = 15  # least-squares iterations per round of the full refinement and of tracking
    robust_px: float = 3.0  # soft-L1 scale of the residuals: occlusions (a hand over the object) count less
    prior_rotation_px_per_rad: float = 10.0  # tracking: pull towards the previous rotation (px of residual per rad)
    prior_translation_px_per_m: float = 50.0  # ... and translation (1 cm: 0.5 px; depth is seen weakly: more lags)
    lost_mask_coverage: float = 0.75  # fraction of the mask inside the rendered silhouette below this = lost
    lost_iou: float = 0.35  # rendered silhouette vs mask IoU below this = lost (a hand may hide half the object)
    min_mask_px: int = 80  # fewer mask pixels than this = lost
    reregister_every: int = 5  # while lost, a fresh registration every n frames (tracking from the last pose between)


@dataclass
class PoseConfig:
    backend: str = "cpu"  # "cpu" | "icp" | "silhouette" (RGB-only) | "foundation" | "foundationpose"
    icp: IcpPoseConfig = field(default_factory=IcpPoseConfig)
    silhouette: SilhouettePoseConfig = field(default_factory=SilhouettePoseConfig)
    foundationpose: FoundationPoseConfig = field(default_factory=FoundationPoseConfig)


# ----------------------------------------------------------------------------------------------------------- hands
@dataclass
class MediaPipeHandConfig:
    """CPU hands: MediaPipe hand landmarker (offline models in the wheel) + depth lifting + MANO IK."""

    max_num_hands: int = 2  # 1: MediaPipe skips palm detection while it tracks one hand (hand stage 62 -> 50 ms
    #   CPU a frame on DexYCB) but never finds a second hand (the idle one of a two-hand scene); same accuracy on
    #   the one-hand DexYCB sequence (docs/real_benchmark.md, third session)
    model_complexity: int = 1  # 1: hand_landmark_full, 0: lite (palm + landmark lite models in the wheel; 62 ->
    #   53 ms CPU a frame, DexYCB root-aligned MPJPE 28.0 -> 30.0 mm mean, 19.4 -> 29.0 on its worst view)
    min_detection_confidence: float = 0.5
    min_tracking_confidence: float = 0.5
    static_image_mode: bool = False  # False: video tracking between frames
    pipeline_detection: bool = True  # where the caller announces the next frame (``prefetch``: the offline
    #   driver, bench real, bench synth-hands), MediaPipe's video-mode detection runs in a worker process a frame
    #   ahead of the fit, on the other core (perception/hand_pipeline.py); the same frames through the same graph
    #   in the same order, so the same outputs. False: both halves in this process, one after the other
    mirror_handedness: bool = True  # MediaPipe labels handedness for a mirrored (selfie) image: swap for a
    #                                 normal camera image (checked on the real samples, see hands_mediapipe.py)
    depth_patch_px: int = 5  # half-size of the depth patch around a keypoint (median)
    joint_depth_offset_m: float = 0.015  # joints lie this far behind the skin seen at their pixels (half a palm)
    fit_mano: bool = True
    fit_max_iterations: int = 40  # Levenberg-Marquardt iterations at most, cold start (per stage)
    fit_warm_start: bool = True  # start the articulation and orientation from the previous frame's fit (its
    #   position always from this frame's lifted palm; redone cold when its residual rises or it turned, below;
    #   off: every frame cold from its own lifted joints). ~30 % less fit work at the same accuracy (DexYCB and
    #   synthetic seeds, docs/real_benchmark.md)
    fit_max_iterations_warm: int = 8  # ... warm-started from the previous frame
    fit_warm_restart_ratio: float = 1.5  # a warm fit whose evidence residual exceeds this x the previous frame's
    #   is redone cold, the better kept (0: never)
    fit_warm_max_turn_deg: float = 45.0  # a warm fit whose global orientation is more than this from the frame's
    #   own cold start (the flat hand's palm aligned to the lifted palm) is redone cold, and the cold fit kept unless
    #   its evidence residual is fit_warm_restart_ratio x worse: a wrong (flipped) frame is not carried (0: never)
    fit_analytic_jacobian: bool = True  # the fit's Jacobian in closed form (hand_fit.PointSkeleton.jacobian; a
    #   model with pose correctives, MANO, always uses forward differences)
    fit_tolerance: float = 1e-3  # stop when an iteration lowers the cost by less than this fraction
    ik_damping: float = 1e-3
    w_joint3d: float = 1.0  # per cm^2 of 3D joint error to the depth-lifted keypoints (first stage, RGB-D only)
    w_reproj: float = 0.01  # per px^2 of 2D reprojection error
    w_relative3d: float = 0.3  # per cm^2 of MediaPipe's hand-centred 3D landmarks vs the model's (about the palm)
    relative3d_free_rotation: str = "depth"  # "depth": where the fit has the hand's sensor depth points, MediaPipe's
    #   hand-centred 3D is compared with the model's joints after its own best rotation onto them (hand_fit
    #   _rel_target): it shapes the articulation only, the global orientation comes from the 2D keypoints, the
    #   depth points and the wrist point, and a turned MediaPipe frame no longer bends the fingers to make up the
    #   turn. "always": also without depth (RGB only: the orientation from the keypoints alone). "off": as given
    #   (it also sets the orientation). Measured in docs/real_benchmark.md (fifth session)
    relative3d_frame_gate_deg: float = 15.0  # with the free rotation in use ("depth" with depth points), MediaPipe's
    #   frame (the rotation of its palm, wrist + 4 MCPs, onto the model's) is measured after the first round of the
    #   rigid surface fit, which ran without it: within this angle the two agree and it joins the rest of the fit
    #   as an orientation term of the old fit's weight (w_relative3d per cm^2 of its landmarks' displacement by that
    #   rotation) that cannot bend the fingers; farther, it is left out (0: never kept, the free rotation alone)
    fit_anchor_palm_only: bool = True  # RGB-D: the first stage's anchor to the depth-lifted joints (w_joint3d) on the
    #   palm joints only (wrist + 4 MCPs); the lifted finger joints are MediaPipe's relative depths at the palm's
    #   depth (its out-of-plane frame, its guesses for hidden fingers). False: all 21 (the old fit)
    fit_rigid_palm_keypoints: bool = True  # the second stage (the hand's rigid pose on the sensor's surface points)
    #   with the palm's 2D keypoints only (wrist + MCPs): the finger keypoints, MediaPipe's least reliable under
    #   occlusion, set the articulation (stages 1 and 3), not the hand's turn. False: all 21 (the old fit)
    relative3d_ray_correction: bool = False  # rotate MediaPipe's hand-centred 3D from the crop's axes (a camera
    #   looking straight at the hand) into the camera's (hand_fit.ray_rotation)
    w_depth: float = 1.0  # per cm^2 of point-to-plane distance of the hand's depth points (x 21 / points)
    w_pose_prior: float = 1e-3  # per rad^2 of finger pose (towards the flat hand)
    w_joint_limits: float = 10.0  # per rad^2 beyond a joint limit (hand_fit.JOINT_LIMITS_RIGHT)
    w_temporal: float = 0.1  # per rad^2 of change from the previous frame
    fit_depth_rounds: int = 3  # correspondence rounds of the depth-point fit
    fit_depth_rounds_warm: int = 2  # ... when warm-started (last frame's correspondences are close already)
    fit_depth_keep: float = 0.8  # keep this fraction of depth points (nearest to the model) per round
    fit_depth_max_m: float = 0.02  # and none farther than this from the model
    fit_min_depth_points: int = 30  # fewer hand depth points than this: fit without the surface term
    depth_band_m: float = 0.08  # hand depth points within this of the lifted palm depth
    w_wrist_depth: float = 3.0  # per cm^2 of the fitted wrist joint from the sensor's wrist point (its keypoint's
    #   ray at the depth seen there + joint_depth_offset_m), RGB-D only (0: off). MediaPipe's
    #   relative depth puts the wrist 14-32 mm too deep on real DexYCB views, tilting the whole hand; gated below
    wrist_depth_gate_m: float = 0.04  # it fits stage 1, then stays only if the rigid surface fit without it
    #   (stage 2's first round) keeps the wrist within this of it: farther, the pixel sees what is in front of the
    #   wrist (its forearm end-on, the held object; hand_fit.HandFitter._fit)
    wrist_depth_tol_m: float = 0.06  # the wrist's sensor depth is used only within this of the palm keypoints'
    #   median sensor depth (farther: the pixel sees the background or the object, not the wrist)
    betas_frames: int = 5  # fit a candidate hand shape (betas) to the bone lengths of this many detections of a
    #   side (0: betas 0); it is used only if it passes the check below (perception/hand_shape.py)
    betas_check_frames: int = 5  # the candidate checked on this many later detections: cold fits with betas 0,
    #   half and all of the candidate, scored by the 2D keypoint + depth point residual; the lowest wins (0: no check)
    betas_attempts: int = 3  # candidates tried (each from the previous check's frames) before keeping betas 0
    betas_max: float = 3.0  # each beta within +- this (the betas are unit-variance: standard deviations)
    betas_prior: float = 0.05  # per unit beta^2 against the relative bone-length error^2 (a bone-length noise of
    #   sqrt(0.05) = 22 % relative)
    handedness_fit_frames: int = 3  # a hand track's first N detections also fit both hand models: the better
    #   fitting side gets a vote (detector + fit residual + the track's vote over time; 0: the detector alone)
    handedness_fit_weight: float = 0.5  # that vote's weight per unit relative cost difference (a detector vote
    #   is its score, 0.5-1)
    handedness_settle_ratio: float = 2.0  # offline, a track's side is settled when its votes are this x the other
    #   side's over the whole track; its earlier estimates of the other side are then refitted (relabel_tracks)
    temporal_smoothing: bool = False  # offline, once every frame is seen: each frame's fitted parameters from its
    #   neighbours' fits (robust local polynomial regression in time; perception/hand_temporal.py, smooth_tracks).
    #   Off by default: it lowers the root-aligned error and the jerk, but the smoothed hand agrees less with each
    #   frame's 2D keypoints on fast synthetic motion, and with the translation smoothed too the optimizer's jerk
    #   acceptance refuses its interaction stage (measured in docs/real_benchmark.md, seventh wave). The live node
    #   fits frame by frame and never smooths
    temporal_sigma_s: float = 0.067  # its Gaussian time weights' standard deviation (s): 2 frames at 30 fps
    temporal_max_gap_s: float = 0.2  # detections farther apart than this are not smoothed together
    temporal_robust_iterations: int = 2  # bisquare reweighting rounds (0: plain local linear regression)
    temporal_degree: int = 1  # the local polynomial's degree (1: a line; 2: a parabola, no bias from acceleration)
    temporal_translation: str = "none"  # "none": each frame keeps its own translation (only the joint rotations are
    #   smoothed); "depth": the root joint's depth along its viewing ray is smoothed too (its pixel stays the
    #   frame's own); "all": the translation smoothed like the rotations
    redetect: bool = True  # no hand found: look again on upscaled crops around the last hands and the search box
    redetect_size_px: int = 320  # the crop's longer side is upscaled to this
    redetect_box_scale: float = 2.0  # crop side = this x the last hand's (or the search box's) size
    redetect_max_gap: int = 15  # frames since a hand was last seen for its region to be searched
    redetect_min_confidence: float = 0.4  # MediaPipe detection confidence on the crops
    hand_model: str = "auto"  # reisom_core.hand.load_hand_model kind
    mano_dir: str | None = None


@dataclass
class HapticConfig:
    results_dir: str | None = None  # folder of per-frame .pkl results written by HaPTIC's demo.py
    repo_dir: str | None = None  # a git clone of JudyYe/haptic, added to sys.path
    checkpoint: str | None = None
    mano_dir: str | None = None  # MANO_RIGHT.pkl
    device: str = "cuda"
    window: int = 8
    overlap: int = 1


@dataclass
class HandConfig:
    backend: str = "cpu"  # "cpu" | "mediapipe" | "foundation" | "haptic"
    side: str = "auto"  # "right" | "left" | "auto" (the most confident hand)
    mediapipe: MediaPipeHandConfig = field(default_factory=MediaPipeHandConfig)
    haptic: HapticConfig = field(default_factory=HapticConfig)


# ------------------------------------------------------------------------------------------------------------ all
@dataclass
class PerceptionConfig:
    """Backends and parameters of every perception stage; defaults run offline on a CPU."""

    mask: MaskConfig = field(default_factory=MaskConfig)
    scene: SceneConfig = field(default_factory=SceneConfig)
    object_model: ObjectModelConfig = field(default_factory=ObjectModelConfig)
    pose: PoseConfig = field(default_factory=PoseConfig)
    hand: HandConfig = field(default_factory=HandConfig)
    weights_dir: str | None = None  # default root for weights ($REISOM_WEIGHTS_DIR when unset)


STAGES = ("mask", "scene", "object_model", "pose", "hand")

# Per stage: accepted names -> canonical backend.
BACKEND_NAMES: dict[str, dict[str, str]] = {
    "mask": {"cpu": "kcf", "csrt": "csrt", "kcf": "kcf", "grabcut": "grabcut", "foundation": "sam2", "sam2": "sam2"},
    "scene": {"cpu": "rgbd_odometry", "rgbd_odometry": "rgbd_odometry", "static_camera": "static_camera",
              "foundation": "spatracker_v2", "spatracker_v2": "spatracker_v2"},
    "object_model": {"cpu": "cpu", "mesh_file": "mesh_file", "tsdf_fusion": "tsdf_fusion",
                     "foundation": "generative", "generative": "generative"},
    "pose": {"cpu": "icp", "icp": "icp", "silhouette": "silhouette", "foundation": "foundationpose",
             "foundationpose": "foundationpose"},
    "hand": {"cpu": "mediapipe", "mediapipe": "mediapipe", "foundation": "haptic", "haptic": "haptic"},
}


def canonical_backend(stage: str, name: str) -> str:
    """The backend a stage's ``backend`` value selects; ConfigError naming the choices when unknown."""
    if stage == "motion_prior":
        raise ConfigError("perception: the motion prior is the optimizer's (ReconstructConfig.motion_prior), not a "
                          "perception stage: choose it with --set motion_prior.kind=egoallo on reisom reconstruct")
    if stage not in BACKEND_NAMES:
        raise ConfigError(f"perception: unknown stage {stage!r}; stages: {list(STAGES)}")
    choices = BACKEND_NAMES[stage]
    if name not in choices:
        raise ConfigError(f"perception.{stage}.backend: {name!r} is not one of {sorted(choices)}")
    return choices[name]


def select_backends(config: PerceptionConfig, spec: str | None) -> PerceptionConfig:
    """Apply a CLI backend choice: "cpu", "foundation", or "stage=name,stage=name" (others unchanged)."""
    if not spec:
        return config
    out = dataclasses.replace(config)
    items = [s.strip() for s in spec.split(",") if s.strip()]
    for item in items:
        if "=" in item:
            stage, name = (x.strip() for x in item.split("=", 1))
            canonical_backend(stage, name)
            setattr(out, stage, dataclasses.replace(getattr(out, stage), backend=name))
        else:
            for stage in STAGES:
                canonical_backend(stage, item)
                setattr(out, stage, dataclasses.replace(getattr(out, stage), backend=item))
    return out
