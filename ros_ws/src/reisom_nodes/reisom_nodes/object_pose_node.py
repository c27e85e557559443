"""The object pose node: the object's 6-DoF pose per frame from the configured ObjectPoseTracker (ICP or
FoundationPose), published as PoseStamped T_cam_obj (NaN orientation = lost) on the frames it gets (live: the
newest frame with a mask). Frames that arrive before the object model are kept and processed once it comes
(live: the newest ``live_backlog_frames`` of them, of which ``live_backlog_tracked`` spread over the wait)."""

from __future__ import annotations

import threading
from typing import Any

import numpy as np

from reisom_core import topics as T
from reisom_core.io import convert

from reisom_nodes.node_base import main_for
from reisom_nodes.perception_base import PerceptionNode


class ObjectPoseNode(PerceptionNode):
    stage = "pose"
    INPUTS = (T.RGB, T.DEPTH, T.ESTIMATED_DEPTH, T.CAMERA_INFO, T.OBJECT_MASK, T.OBJECT_MODEL, T.HAND_ESTIMATES,
              T.END_OF_SEQUENCE)
    OUTPUTS = (T.OBJECT_POSE,)

    def __init__(self, *, context=None, parameters=None, node_name: str = "reisom_object_pose") -> None:
        super().__init__(node_name, context=context, parameters=parameters)
        self.max_backlog = int(self.declare("max_backlog_frames", 600,
                                            "frames kept while waiting for the object model"))
        self.live_backlog = int(self.declare("live_backlog_frames", 32,
                                             "live: newest frames kept while the object model is not there yet"))
        self.live_backlog_tracked = int(self.declare("live_backlog_tracked", 8,
                                                     "live: of those, how many are tracked when the model comes "
                                                     "(spread over the wait; late poses rather than none)"))
        self._track_lock = threading.Lock()
        self.tracker = self.build_backend("pose")
        self.model = None
        self.backlog: list[tuple[int, dict[str, Any]]] = []
        self.pub = self.raw_publisher(T.OBJECT_POSE)
        self.msg_subscription(T.OBJECT_MODEL, self._on_model)
        self.use_hands = bool(self.declare("use_hands", False, f"synchronize {T.HAND_ESTIMATES.name}: the hands' "
                                                                "pixels are known to hide the object (silhouettes)"))
        self.sync = self.frame_sync([T.RGB, self.depth_input, T.CAMERA_INFO, T.OBJECT_MASK] +
                                    ([T.HAND_ESTIMATES] if self.use_hands else []), self._on_frame, "object pose")

    def _on_model(self, msg: Any) -> None:
        from reisom_core.perception import ObjectModel

        mesh = convert.msg_to_object_model(msg, T.OBJECT_MODEL.name)
        model = ObjectModel(vertices_obj=mesh.vertices_obj, faces=mesh.faces, source=mesh.source,
                            object_id=mesh.object_id, vertex_colors=mesh.vertex_colors)
        with self._track_lock:
            backlog, self.backlog = self.backlog, []
            if not self.offline and len(backlog) > self.live_backlog_tracked:  # live: a few, spread over the wait
                keep = np.unique(np.linspace(0, len(backlog) - 1, self.live_backlog_tracked).round().astype(int))
                backlog = [backlog[i] for i in keep]
            self.model = model
            tracked = []
            for stamp_ns, parts in sorted(backlog, key=lambda b: b[0]):
                self._track(stamp_ns, parts)
                tracked.append(stamp_ns)
            if not self.offline and hasattr(self.sync, "processed_late"):
                # live: they were counted as skipped when they came (no model yet); they are processed now
                self.sync.processed_late(tracked)

    def _on_frame(self, stamp_ns: int, parts: dict[str, Any]) -> bool:
        with self._track_lock:
            if self.model is None and not self.offline:
                # live: keep the newest frames; when the model comes, a few spread over the wait are tracked
                self.backlog.append((stamp_ns, parts))
                del self.backlog[:-self.live_backlog]
                return False
            return self._on_frame_locked(stamp_ns, parts)

    def _on_frame_locked(self, stamp_ns: int, parts: dict[str, Any]) -> bool:
        if self.model is None:
            if len(self.backlog) >= self.max_backlog:
                self.fail(f"{len(self.backlog)} frames arrived but no object model on {T.OBJECT_MODEL.name}")
                return
            self.backlog.append((stamp_ns, parts))
            return True
        self._track(stamp_ns, parts)
        return True

    def _track(self, stamp_ns: int, parts: dict[str, Any]) -> None:
        frame = self.frame_of(stamp_ns, parts)
        mask = self.mask_of(frame.index, parts)
        if T.HAND_ESTIMATES.name in parts and not mask.lost:
            import dataclasses

            from reisom_core.perception.driver import hand_exclusion_mask

            hands = [h for h in convert.msg_to_hand_estimates(parts[T.HAND_ESTIMATES.name], T.HAND_ESTIMATES.name)
                     if h.valid and h.keypoints_2d is not None]
            if hands:
                mask = dataclasses.replace(mask, occluded=hand_exclusion_mask(hands, frame.rgb.shape[:2]))
        estimate = self.tracker.update(frame, mask, self.model)
        pose = None if estimate.lost else estimate.T_cam_obj
        self.pub.publish_msg(convert.T_to_pose_stamped(pose, stamp_ns, T.FRAME_CAMERA))


main = main_for(ObjectPoseNode)

if __name__ == "__main__":
    main()
