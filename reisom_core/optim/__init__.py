"""The paper's two-stage optimizer: stage split, object smoothing, contacts, losses, both stages, ``reconstruct``."""

from .config import ReconstructConfig
from .motion_prior import InitialHandPose, KinematicCompletion, MotionPrior, build_motion_prior
from .object_trajectory import fill_invalid_poses, one_euro_filter, smooth_object_trajectory, stationary_pose
from .stage_split import StageSplit, split_stages

__all__ = [
    "InitialHandPose",
    "KinematicCompletion",
    "MotionPrior",
    "ReconstructConfig",
    "StageSplit",
    "build_motion_prior",
    "fill_invalid_poses",
    "one_euro_filter",
    "smooth_object_trajectory",
    "split_stages",
    "stationary_pose",
]
