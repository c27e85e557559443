"""The hand node: every hand in each image from the configured HandEstimator (HaPTIC or MediaPipe + depth lifting
+ MANO IK), published as a HandEstimateArray per frame in the camera optical frame (empty: no hand)."""

from __future__ import annotations

from typing import Any

from reisom_core import topics as T
from reisom_core.io import convert

from reisom_nodes.node_base import main_for
from reisom_nodes.perception_base import PerceptionNode


def hand_frame(estimate) -> convert.HandFrame:
    """The HandEstimate message content of a perception HandEstimate."""
    return convert.HandFrame(side=estimate.side, valid=bool(estimate.valid), confidence=float(estimate.confidence),
                             hand_pose=estimate.hand_pose, betas=estimate.betas, transl_cam=estimate.transl_cam,
                             joints_cam=estimate.joints_cam, keypoints_2d=estimate.keypoints_2d,
                             source=estimate.source, hand_model=estimate.hand_model)


class HandNode(PerceptionNode):
    stage = "hand"
    INPUTS = (T.RGB, T.DEPTH, T.ESTIMATED_DEPTH, T.CAMERA_INFO, T.END_OF_SEQUENCE)
    OUTPUTS = (T.HAND_ESTIMATES,)

    def __init__(self, *, context=None, parameters=None, node_name: str = "reisom_hand") -> None:
        super().__init__(node_name, context=context, parameters=parameters)
        use_depth = bool(self.declare("use_depth", True, "synchronize the depth (depth_source) with images (metric lifting)"))
        self.estimator = self.build_backend("hand")
        self.pub = self.raw_publisher(T.HAND_ESTIMATES)
        topics = [T.RGB, T.CAMERA_INFO] + ([self.depth_input] if use_depth else [])
        self.sync = self.frame_sync(topics, self._on_frame, "hand estimation")

    def _on_frame(self, stamp_ns: int, parts: dict[str, Any]) -> None:
        frame = self.frame_of(stamp_ns, parts)
        hands = [hand_frame(h) for h in self.estimator.update_all(frame) if h.valid]
        self.pub.publish_msg(convert.hand_estimates_to_msg(hands, stamp_ns, T.FRAME_CAMERA))


main = main_for(HandNode)

if __name__ == "__main__":
    main()
