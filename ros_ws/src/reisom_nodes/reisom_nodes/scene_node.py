"""The scene node: camera poses from the configured SceneReconstructor (RGB-D odometry, SpatialTrackerV2, or the
static-camera check of RGB-only input) as
/tf scene -> camera optical frame per frame, the scene point cloud (PointCloud2, scene frame) at the end of the
sequence, and, when the backend estimates depth from RGB (SpatialTrackerV2), that depth per frame on
/reisom/scene/depth for the other stages (RGB-only input)."""

from __future__ import annotations

from typing import Any

from reisom_core import topics as T
from reisom_core.io import convert

from reisom_nodes.node_base import main_for
from reisom_nodes.perception_base import PerceptionNode


class SceneNode(PerceptionNode):
    stage = "scene"
    INPUTS = (T.RGB, T.DEPTH, T.CAMERA_INFO, T.END_OF_SEQUENCE)
    OUTPUTS = (T.TF, T.SCENE_CLOUD, T.ESTIMATED_DEPTH)

    def __init__(self, *, context=None, parameters=None, node_name: str = "reisom_scene") -> None:
        super().__init__(node_name, context=context, parameters=parameters)
        self.cloud_every = int(self.declare("cloud_every_frames", 0,
                                            "also publish the scene cloud every N frames (0: only at the end)"))
        from reisom_core.perception.backends import scene_estimates_depth, scene_needs_depth

        self.reconstructor = self.build_backend("scene")
        self.estimates_depth = scene_estimates_depth(self.config)
        self.depth_pub = self.raw_publisher(T.ESTIMATED_DEPTH) if self.estimates_depth else None
        self.tf_pub = self.raw_publisher(T.TF)
        self.cloud_pub = self.raw_publisher(T.SCENE_CLOUD)
        self.last_stamp = -1
        self.eos_stamp: int | None = None
        # a backend that estimates depth needs only RGB (+ calibration) and publishes its depth for the other stages;
        # the static-camera check of RGB-only input takes none either
        topics = [T.RGB, T.CAMERA_INFO] + ([T.DEPTH] if scene_needs_depth(self.config) else [])
        self.sync = self.frame_sync(topics, self._on_frame, "scene")

    def _on_frame(self, stamp_ns: int, parts: dict[str, Any]) -> None:
        frame = self.frame_of(stamp_ns, parts)
        estimate = self.reconstructor.update(frame)
        self.tf_pub.publish_msg(convert.T_to_tf_message(estimate.T_scene_cam, stamp_ns, T.FRAME_SCENE,
                                                        T.FRAME_CAMERA))
        if self.depth_pub is not None:
            convert.check_image_size(frame.intrinsics, estimate.depth_m.shape[1], estimate.depth_m.shape[0],
                                     T.ESTIMATED_DEPTH.name, frame.index)
            self.depth_pub.publish_msg(convert.depth_to_msg(estimate.depth_m, stamp_ns, T.FRAME_CAMERA))
        self.last_stamp = stamp_ns
        if (self.cloud_every and self.frames_seen % self.cloud_every == 0) or \
                (self.eos_stamp is not None and stamp_ns >= self.eos_stamp):
            self._publish_cloud(stamp_ns)

    def on_end_of_sequence(self, stamp_ns: int) -> None:
        self.eos_stamp = stamp_ns
        if self.last_stamp >= stamp_ns:
            self.guarded(self._publish_cloud, "scene cloud")(self.last_stamp)

    def _publish_cloud(self, stamp_ns: int) -> None:
        points, colors = self.reconstructor.cloud()
        self.cloud_pub.publish_msg(convert.points_to_cloud(points, colors, stamp_ns, T.FRAME_SCENE))


main = main_for(SceneNode)

if __name__ == "__main__":
    main()
