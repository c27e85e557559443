"""The paper's two-stage optimizer: stage split, object smoothing, contacts, losses, both stages, ``reconstruct``."""

from .config import ReconstructConfig
from .contacts import ContactPairs, match_contacts
from .motion_prior import InitialHandPose, KinematicCompletion, MotionContext, MotionPrior, build_motion_prior
from .object_trajectory import fill_invalid_poses, one_euro_filter, smooth_object_trajectory, stationary_pose
from .reconstruct import reconstruct, validate_sequence
from .stage_split import StageSplit, split_stages
from .world_frame import world_from_scene

__all__ = [
    "ContactPairs",
    "InitialHandPose",
    "KinematicCompletion",
    "MotionContext",
    "MotionPrior",
    "ReconstructConfig",
    "StageSplit",
    "build_motion_prior",
    "fill_invalid_poses",
    "match_contacts",
    "one_euro_filter",
    "reconstruct",
    "smooth_object_trajectory",
    "split_stages",
    "stationary_pose",
    "validate_sequence",
    "world_from_scene",
]
