"""The object model node: builds the watertight object mesh with the configured ObjectModeler (a mesh file, TSDF
fusion of masked depth, or Hi3DGen/Amodal3R) and publishes it once, latched, on /reisom/object/model."""

from __future__ import annotations

import threading
from typing import Any

from reisom_core import topics as T
from reisom_core.io import convert

from reisom_nodes.node_base import main_for
from reisom_nodes.perception_base import PerceptionNode


def object_mesh(model) -> convert.ObjectMesh:
    """The ObjectModel message content of a perception ObjectModel."""
    return convert.ObjectMesh(vertices_obj=model.vertices_obj, faces=model.faces, vertex_colors=model.vertex_colors,
                              object_id=model.object_id, source=model.source, scale=float(model.scale_applied))


class ObjectModelNode(PerceptionNode):
    stage = "object_model"
    INPUTS = (T.RGB, T.DEPTH, T.ESTIMATED_DEPTH, T.CAMERA_INFO, T.OBJECT_MASK, T.TF, T.END_OF_SEQUENCE)
    OUTPUTS = (T.OBJECT_MODEL,)

    def __init__(self, *, context=None, parameters=None, node_name: str = "reisom_object_model") -> None:
        super().__init__(node_name, context=context, parameters=parameters)
        self.modeler = self.build_backend("object_model")
        self.pub = self.raw_publisher(T.OBJECT_MODEL)
        self.published = False
        self.last_stamp = -1
        self.eos_stamp: int | None = None
        # the modeler is used by the frames thread (update) and the executor's (end of sequence: model); one at a
        # time: an end of sequence during the first fusion otherwise fused the same views a second time
        self._model_lock = threading.Lock()
        if self.offline:
            self.sync = self.frame_sync([T.RGB, self.depth_input, T.CAMERA_INFO, T.OBJECT_MASK, T.TF], self._on_frame,
                                        "object model")
        else:  # live: the mask and scene stages skip different frames; the camera pose is interpolated
            self._tf_history: dict[int, Any] = {}
            self.raw_subscription(T.TF, self.guarded(self._on_tf, f"topic {T.TF.name}"))
            self.sync = self.frame_sync([T.RGB, self.depth_input, T.CAMERA_INFO, T.OBJECT_MASK], self._on_frame,
                                        "object model")
        if self.modeler.ready:  # a mesh file: publish at once
            self._publish(self.modeler.model(), 0)

    def _on_tf(self, raw: bytes) -> None:
        from reisom_core.io.cdr import deserialize

        msg = deserialize(bytes(raw), T.TF.msgtype, where=f"topic {T.TF.name}")
        for tf in convert.tf_message_to_transforms(msg, T.TF.name):
            if tf.parent == T.FRAME_SCENE and tf.child == T.FRAME_CAMERA:
                self._tf_history[tf.stamp_ns] = tf.T_parent_child
                while len(self._tf_history) > 600:
                    del self._tf_history[min(self._tf_history)]

    def _live_camera(self, frame, stamp_ns: int):
        """The camera pose of a live frame interpolated from the scene stage's nearby frames (None: none near)."""
        import numpy as np

        from reisom_core.perception import CameraEstimate
        from reisom_core.perception.stage_alignment import AlignmentConfig, interpolate_poses

        history = dict(self._tf_history)
        if not history:
            return None
        stamps = np.array(sorted(history), dtype=np.int64)
        T_sc, ok, _ = interpolate_poses(stamps, np.stack([history[s] for s in stamps]), np.array([stamp_ns]),
                                        AlignmentConfig(max_gap_s=0.5, hold_s=0.5))
        if not ok[0]:
            return None
        depth = frame.depth_m if frame.depth_m is not None else np.zeros(frame.rgb.shape[:2], np.float32)
        return CameraEstimate(index=frame.index, T_scene_cam=T_sc[0], depth_m=depth, intrinsics=frame.intrinsics)

    def _on_frame(self, stamp_ns: int, parts: dict[str, Any]) -> bool:
        with self._model_lock:
            self.last_stamp = stamp_ns
            if self.published:
                return True
            frame = self.frame_of(stamp_ns, parts)
            camera = self.camera_of(frame, parts) if self.offline else self._live_camera(frame, stamp_ns)
            if camera is None:
                if self.eos_stamp is not None and stamp_ns >= self.eos_stamp:
                    self._publish(self.modeler.model(), stamp_ns)
                return False  # no camera pose near this frame (yet): skipped
            model = self.modeler.update(frame, self.mask_of(frame.index, parts), camera)
            if model is not None:
                self._publish(model, stamp_ns)
            elif self.eos_stamp is not None and stamp_ns >= self.eos_stamp:
                self._publish(self.modeler.model(), stamp_ns)
            return True

    def on_end_of_sequence(self, stamp_ns: int) -> None:
        self.eos_stamp = stamp_ns
        if not self._model_lock.acquire(blocking=False):
            return  # the frames thread is on a frame (fusing, maybe): it sees eos_stamp when done and publishes
        try:
            if not self.published and self.last_stamp >= stamp_ns:
                self.guarded(lambda: self._publish(self.modeler.model(), stamp_ns), "object model")()
        finally:
            self._model_lock.release()

    def _publish(self, model, stamp_ns: int) -> None:
        self.pub.publish_msg(convert.object_model_to_msg(object_mesh(model), stamp_ns))
        self.published = True
        for warning in getattr(model, "warnings", []):
            self.get_logger().warning(warning)
        self.get_logger().info(f"object model {model.object_id}: {len(model.vertices_obj)} vertices, "
                               f"{len(model.faces)} faces ({model.source})")


main = main_for(ObjectModelNode)

if __name__ == "__main__":
    main()
