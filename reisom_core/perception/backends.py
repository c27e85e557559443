"""build_backends: construct the configured backend of every perception stage (CPU defaults or adapters).

Foundation-model adapters import their upstream code when built, so a missing model fails here, before any frame
is processed, with one ModelUnavailableError saying what to install and where to put the weights. Each builder
imports its backend's module when it is chosen (a registry: building one backend does not load every other
backend's dependencies).
"""

from __future__ import annotations

from dataclasses import dataclass

from ..errors import InputError
from .config import PerceptionConfig, canonical_backend
from .protocols import HandEstimator, MaskTracker, ObjectModeler, ObjectPoseTracker, SceneReconstructor

STAGE_NAMES_FOR_USER = {"mask": "mask tracker", "scene": "scene reconstructor", "object_model": "object modeler",
                        "pose": "object pose tracker", "hand": "hand estimator"}


@dataclass
class Backends:
    """One constructed backend per stage (``None`` for a stage that was not requested)."""

    mask: MaskTracker | None
    scene: SceneReconstructor | None
    object_model: ObjectModeler | None
    pose: ObjectPoseTracker | None
    hand: HandEstimator | None

    def names(self) -> dict[str, str | None]:
        return {k: (getattr(self, k).name if getattr(self, k) is not None else None)
                for k in ("mask", "scene", "object_model", "pose", "hand")}


def build_mask_tracker(config: PerceptionConfig) -> MaskTracker:
    kind = canonical_backend("mask", config.mask.backend)
    if kind == "grabcut":
        from .masks_grabcut import GrabCutMaskTracker
        return GrabCutMaskTracker(config.mask.grabcut)
    if kind in ("csrt", "kcf"):  # "cpu" = the box tracker configured in mask.box (kcf by default)
        from .masks_box import BoxDepthMaskTracker
        box = config.mask.box
        if config.mask.backend in ("csrt", "kcf"):
            import dataclasses
            box = dataclasses.replace(box, tracker=config.mask.backend)
        return BoxDepthMaskTracker(box)
    from .adapters.sam2 import Sam2MaskTracker
    return Sam2MaskTracker(config.mask.sam2, weights_dir=config.weights_dir)


def build_scene_reconstructor(config: PerceptionConfig) -> SceneReconstructor:
    kind = canonical_backend("scene", config.scene.backend)
    if kind == "rgbd_odometry":
        from .scene_odometry import RgbdOdometryScene
        return RgbdOdometryScene(config.scene.odometry)
    if kind == "static_camera":
        from .scene_static import StaticCameraScene
        return StaticCameraScene(config.scene.static)
    from .adapters.spatracker import SpaTrackerV2Scene
    return SpaTrackerV2Scene(config.scene.spatracker, weights_dir=config.weights_dir,
                             cloud_config=config.scene.odometry)


def build_object_modeler(config: PerceptionConfig) -> ObjectModeler:
    kind = canonical_backend("object_model", config.object_model.backend)
    if kind == "cpu":
        kind = "mesh_file" if config.object_model.mesh.path else "tsdf_fusion"
    if kind == "mesh_file":
        from .object_mesh import MeshFileModeler
        return MeshFileModeler(config.object_model.mesh)
    if kind == "tsdf_fusion":
        from .object_fusion import TsdfFusionModeler
        return TsdfFusionModeler(config.object_model.fusion)
    from .adapters.generative import GenerativeObjectModeler
    return GenerativeObjectModeler(config.object_model.generative, weights_dir=config.weights_dir)


def build_pose_tracker(config: PerceptionConfig) -> ObjectPoseTracker:
    kind = canonical_backend("pose", config.pose.backend)
    if kind == "icp":
        from .pose_icp import IcpPoseTracker
        return IcpPoseTracker(config.pose.icp)
    if kind == "silhouette":
        from .pose_silhouette import SilhouettePoseTracker
        return SilhouettePoseTracker(config.pose.silhouette)
    from .adapters.foundationpose import FoundationPoseTracker
    return FoundationPoseTracker(config.pose.foundationpose, weights_dir=config.weights_dir)


def build_hand_estimator(config: PerceptionConfig) -> HandEstimator:
    kind = canonical_backend("hand", config.hand.backend)
    if kind == "mediapipe":
        from .hands_mediapipe import MediaPipeHandEstimator
        return MediaPipeHandEstimator(config.hand.mediapipe, side=config.hand.side)
    from .adapters.haptic import HapticHandEstimator
    return HapticHandEstimator(config.hand.haptic, side=config.hand.side, weights_dir=config.weights_dir)


_BUILDERS = {"mask": build_mask_tracker, "scene": build_scene_reconstructor, "object_model": build_object_modeler,
             "pose": build_pose_tracker, "hand": build_hand_estimator}


def build_backends(config: PerceptionConfig | None = None, stages: tuple[str, ...] | None = None,
                   has_depth: bool | None = None) -> Backends:
    """Construct the configured backend of each stage in ``stages`` (default: all).

    ``has_depth`` False (an RGB-only input) with a scene backend that needs sensor depth stops here, before any
    work, with one InputError naming both ways out (see ``require_depth_source``).
    """
    config = config or PerceptionConfig()
    stages = stages or tuple(_BUILDERS)
    for stage in stages:
        canonical_backend(stage, getattr(config, stage).backend)  # unknown names fail before building anything
    if has_depth is False:
        require_depth_source(config, has_depth=False)
    built = {stage: _BUILDERS[stage](config) for stage in stages}
    return Backends(**{s: built.get(s) for s in _BUILDERS})


def scene_estimates_depth(config: PerceptionConfig) -> bool:
    """True when the configured scene backend estimates metric depth from RGB (SpatialTrackerV2)."""
    return canonical_backend("scene", config.scene.backend) == "spatracker_v2"


def scene_needs_depth(config: PerceptionConfig) -> bool:
    """True when the configured scene backend takes sensor depth (RGB-D odometry)."""
    return canonical_backend("scene", config.scene.backend) == "rgbd_odometry"


# The CPU default of each stage for RGB-only input from a static camera with a given mesh: GrabCut masks, the
# static-camera check, the mesh file, silhouette alignment of the mesh; the hand fit runs depth-free as it is.
RGB_ONLY_CPU = {"mask": "grabcut", "scene": "static_camera", "pose": "silhouette"}


def rgb_only_config(config: PerceptionConfig) -> PerceptionConfig:
    """``config`` for RGB-only input without a depth-estimating scene backend: each stage left on "cpu" gets its
    RGB-only CPU backend (RGB_ONLY_CPU); explicit choices stay (and fail clearly if they need depth)."""
    import dataclasses

    if scene_estimates_depth(config):
        return config
    out = dataclasses.replace(config)
    for stage, name in RGB_ONLY_CPU.items():
        section = getattr(out, stage)
        if section.backend == "cpu":
            setattr(out, stage, dataclasses.replace(section, backend=name))
    return out


def require_depth_source(config: PerceptionConfig, has_depth: bool, where: str = "input") -> None:
    """Refuse an RGB-only input unless depth is estimated or the scene backend needs none (the CPU RGB-only
    default, static camera): reisom never invents depth."""
    if has_depth or not scene_needs_depth(config):
        return
    raise InputError(
        f"{where}: RGB-only input (no depth) and the scene backend {config.scene.backend!r} needs sensor depth. "
        "Either add a metric depth topic (/camera/depth/image_raw, 32FC1 metres or 16UC1 millimetres, registered "
        "to the RGB camera), or, for a static camera and a given object mesh, use the CPU RGB-only default "
        "(--backend cpu, scene=static_camera), or install SpatialTrackerV2 (git clone "
        "https://github.com/henry123-boy/SpaTrackerV2, set scene.spatracker.repo_dir, weights "
        "Yuxihenry/SpatialTrackerV2_Front + -Offline) and choose the foundation scene backend "
        "(--backend scene=spatracker_v2)."
    )


def require_object_model_without_depth(config: PerceptionConfig, where: str = "input") -> None:
    """RGB-only input with a CPU object modeler: only a given mesh works (TSDF fusion needs depth)."""
    kind = canonical_backend("object_model", config.object_model.backend)
    if kind == "cpu":
        kind = "mesh_file" if config.object_model.mesh.path else "tsdf_fusion"
    if kind == "tsdf_fusion":
        raise InputError(
            f"{where}: RGB-only input (no depth) and no object mesh: the CPU object model fuses depth. Give the "
            "object's mesh (--mesh PATH or --mesh ycb:NAME; object_model.mesh.path), or choose the foundation "
            "object model (--backend object_model=generative, Hi3DGen/Amodal3R) with the foundation scene backend")
