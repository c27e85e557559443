"""The hand node: every hand in each image from the configured HandEstimator (HaPTIC or MediaPipe + depth lifting
+ MANO IK), published as a HandEstimateArray per frame in the camera optical frame (empty: no hand).

Live, with MediaPipe and ``hand.mediapipe.pipeline_detection`` (the default), the stage runs in two halves on two
cores (``reisom_core.perception.hand_pipeline``): the video-mode detection of the next frame in the estimator's
worker process while this process fits the frame before. The live synchronizer announces each frame it takes to
the worker (``prefetch``) and takes the newest frame that came meanwhile before the fit of the one before starts
(``LatestFrameSync``'s prefetch), so frames are still detected, fitted and published in stamp order, each once,
with no backlog (at most one frame ahead). The worker is started before the warm-up (its graph is warmed, not an
in-process one) and ended with the node."""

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
        self.pipelined = False  # live: detection a frame ahead in the estimator's worker process
        self.estimator = self.build_backend("hand", before_warm_up=self._start_pipeline)
        self._frames: dict[int, Any] = {}  # stamp -> the Frame announced to the worker, not yet fitted
        self.pub = self.raw_publisher(T.HAND_ESTIMATES)
        topics = [T.RGB, T.CAMERA_INFO] + ([self.depth_input] if use_depth else [])
        self.sync = self.frame_sync(topics, self._on_frame, "hand estimation",
                                    prefetch=self._prefetch if self.pipelined else None)

    def _start_pipeline(self, estimator) -> None:
        start = getattr(estimator, "start_pipeline", None)
        if callable(start) and start():
            self.pipelined = True
            self.get_logger().info(f"hand detection a frame ahead in worker process {estimator.pipeline.pid}")

    def _prefetch(self, stamp_ns: int, parts: dict[str, Any]) -> None:
        frame = self.frame_of(stamp_ns, parts)
        self._frames[stamp_ns] = frame
        self.estimator.prefetch(frame)

    def _on_frame(self, stamp_ns: int, parts: dict[str, Any]) -> None:
        frame = self._frames.pop(stamp_ns, None)
        if frame is None:
            frame = self.frame_of(stamp_ns, parts)
        hands = [hand_frame(h) for h in self.estimator.update_all(frame) if h.valid]
        self.pub.publish_msg(convert.hand_estimates_to_msg(hands, stamp_ns, T.FRAME_CAMERA))

    def destroy_node(self) -> None:
        super().destroy_node()  # the synchronizer's thread first: it may be fitting a frame
        close = getattr(self.estimator, "close", None)
        if callable(close):
            close()  # ends the detection worker (else only its finalizer or the death signal would)


main = main_for(HandNode)

if __name__ == "__main__":
    main()
