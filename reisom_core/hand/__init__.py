"""The hand model: MANO-layout skinning (MANO from the user's pkl, or the open procedural hand), joints, frames."""

from reisom_core.hand.contacts import CONTACT_ZONE_COUNTS, CONTACT_ZONE_NAMES, mano_contact_candidates
from reisom_core.hand.frames import mirror_hand_params, transform_hand_params
from reisom_core.hand.joints import (
    FINGER_NAMES,
    MANO21_JOINT_NAMES,
    MANO21_PARENTS,
    MANO21_TO_MEDIAPIPE,
    MEDIAPIPE_JOINT_NAMES,
    MEDIAPIPE_PARENTS,
    MEDIAPIPE_TO_MANO21,
)
from reisom_core.hand.layout import HandModelData
from reisom_core.hand.model import MANO_DIR_ENV, HandModel, HandOutput, find_mano_file, load_hand_model
from reisom_core.hand.poses import curl_pose, flexion_axes

__all__ = [
    "CONTACT_ZONE_COUNTS", "CONTACT_ZONE_NAMES", "FINGER_NAMES", "HandModel", "HandModelData", "HandOutput",
    "MANO21_JOINT_NAMES", "MANO21_PARENTS", "MANO21_TO_MEDIAPIPE", "MANO_DIR_ENV", "MEDIAPIPE_JOINT_NAMES",
    "MEDIAPIPE_PARENTS", "MEDIAPIPE_TO_MANO21", "curl_pose", "find_mano_file", "flexion_axes", "load_hand_model",
    "mano_contact_candidates", "mirror_hand_params", "transform_hand_params",
]
