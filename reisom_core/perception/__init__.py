"""Perception stages of reisom: per-stage streaming backends (CPU defaults and foundation-model adapters)."""

from .backends import Backends, build_backends, require_depth_source, scene_estimates_depth
from .config import PerceptionConfig, select_backends
from .driver import PerceptionRun, run_perception, run_perception_detailed
from ..types import (CameraEstimate, Frame, HandEstimate, MaskEstimate, ObjectModel, ObjectPrompt, PoseEstimate,
                     hand_observations_from_estimates)
from .protocols import HandEstimator, MaskTracker, ObjectModeler, ObjectPoseTracker, SceneReconstructor

__all__ = [
    "Backends", "build_backends", "require_depth_source", "scene_estimates_depth", "PerceptionConfig",
    "select_backends", "CameraEstimate", "Frame", "HandEstimate", "HandEstimator", "MaskEstimate", "MaskTracker",
    "ObjectModel", "ObjectModeler", "ObjectPoseTracker", "ObjectPrompt", "PoseEstimate",
    "SceneReconstructor", "hand_observations_from_estimates", "run_perception", "run_perception_detailed",
    "PerceptionRun",
]

