"""The paper's evaluation metrics (sec. 4.2): MPJPE, MRPE, intersection volume, penetration depth, jerk; one
module reused by tests, ``reisom evaluate`` (reisom_core.evaluation), the error plots (reisom_core.viz) and every
benchmark."""

from .evaluate import METRIC_KEYS, compute_metrics
from .physics import (intersection_volume_cm3, intersection_volume_voxel_cm3, penetration_depth_mm,
                      to_manifold)
from .pose import mpjpe_mm, mrpe_mm, per_frame_mpjpe_mm, per_frame_root_error_mm
from .smoothness import JM_UNIT, jerk_magnitude, jerk_per_frame

__all__ = [
    "METRIC_KEYS", "compute_metrics",
    "intersection_volume_cm3", "intersection_volume_voxel_cm3", "penetration_depth_mm", "to_manifold",
    "mpjpe_mm", "mrpe_mm", "per_frame_mpjpe_mm", "per_frame_root_error_mm",
    "JM_UNIT", "jerk_magnitude", "jerk_per_frame",
]
