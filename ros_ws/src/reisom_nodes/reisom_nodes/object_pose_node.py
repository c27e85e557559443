"""The object pose node: the object's 6-DoF pose per frame from the configured ObjectPoseTracker (ICP or
FoundationPose), published as PoseStamped T_cam_obj (NaN orientation = lost). Frames that arrive before the
object model are kept and processed once it comes."""

from __future__ import annotations

from typing import Any

from reisom_core import topics as T
from reisom_core.io import convert

from reisom_nodes.node_base import main_for
from reisom_nodes.perception_base import PerceptionNode, StampSync


class ObjectPoseNode(PerceptionNode):
    INPUTS = (T.RGB, T.DEPTH, T.ESTIMATED_DEPTH, T.CAMERA_INFO, T.OBJECT_MASK, T.OBJECT_MODEL, T.END_OF_SEQUENCE)
    OUTPUTS = (T.OBJECT_POSE,)

    def __init__(self, *, context=None, parameters=None, node_name: str = "reisom_object_pose") -> None:
        super().__init__(node_name, context=context, parameters=parameters)
        self.max_backlog = int(self.declare("max_backlog_frames", 600,
                                            "frames kept while waiting for the object model"))
        self.tracker = self.build_backend("pose")
        self.model = None
        self.backlog: list[tuple[int, dict[str, Any]]] = []
        self.pub = self.raw_publisher(T.OBJECT_POSE)
        self.msg_subscription(T.OBJECT_MODEL, self._on_model)
        self.sync = StampSync(self, [T.RGB, self.depth_input, T.CAMERA_INFO, T.OBJECT_MASK],
                              self.guarded(self._on_frame, "object pose"))

    def _on_model(self, msg: Any) -> None:
        from reisom_core.perception import ObjectModel

        mesh = convert.msg_to_object_model(msg, T.OBJECT_MODEL.name)
        self.model = ObjectModel(vertices_obj=mesh.vertices_obj, faces=mesh.faces, source=mesh.source,
                                 object_id=mesh.object_id, vertex_colors=mesh.vertex_colors)
        backlog, self.backlog = self.backlog, []
        for stamp_ns, parts in backlog:
            self._track(stamp_ns, parts)

    def _on_frame(self, stamp_ns: int, parts: dict[str, Any]) -> None:
        if self.model is None:
            if len(self.backlog) >= self.max_backlog:
                self.fail(f"{len(self.backlog)} frames arrived but no object model on {T.OBJECT_MODEL.name}")
                return
            self.backlog.append((stamp_ns, parts))
            return
        self._track(stamp_ns, parts)

    def _track(self, stamp_ns: int, parts: dict[str, Any]) -> None:
        frame = self.frame_of(stamp_ns, parts)
        estimate = self.tracker.update(frame, self.mask_of(frame.index, parts), self.model)
        pose = None if estimate.lost else estimate.T_cam_obj
        self.pub.publish_msg(convert.T_to_pose_stamped(pose, stamp_ns, T.FRAME_CAMERA))


main = main_for(ObjectPoseNode)

if __name__ == "__main__":
    main()
