"""The object model node: builds the watertight object mesh with the configured ObjectModeler (a mesh file, TSDF
fusion of masked depth, or Hi3DGen/Amodal3R) and publishes it once, latched, on /reisom/object/model."""

from __future__ import annotations

from typing import Any

from reisom_core import topics as T
from reisom_core.io import convert

from reisom_nodes.node_base import main_for
from reisom_nodes.perception_base import PerceptionNode, StampSync


def object_mesh(model) -> convert.ObjectMesh:
    """The ObjectModel message content of a perception ObjectModel."""
    return convert.ObjectMesh(vertices_obj=model.vertices_obj, faces=model.faces, vertex_colors=model.vertex_colors,
                              object_id=model.object_id, source=model.source, scale=float(model.scale_applied))


class ObjectModelNode(PerceptionNode):
    INPUTS = (T.RGB, T.DEPTH, T.ESTIMATED_DEPTH, T.CAMERA_INFO, T.OBJECT_MASK, T.TF, T.END_OF_SEQUENCE)
    OUTPUTS = (T.OBJECT_MODEL,)

    def __init__(self, *, context=None, parameters=None, node_name: str = "reisom_object_model") -> None:
        super().__init__(node_name, context=context, parameters=parameters)
        self.modeler = self.build_backend("object_model")
        self.pub = self.raw_publisher(T.OBJECT_MODEL)
        self.published = False
        self.last_stamp = -1
        self.eos_stamp: int | None = None
        self.sync = StampSync(self, [T.RGB, self.depth_input, T.CAMERA_INFO, T.OBJECT_MASK, T.TF],
                              self.guarded(self._on_frame, "object model"))
        if self.modeler.ready:  # a mesh file: publish at once
            self._publish(self.modeler.model(), 0)

    def _on_frame(self, stamp_ns: int, parts: dict[str, Any]) -> None:
        self.last_stamp = stamp_ns
        if self.published:
            return
        frame = self.frame_of(stamp_ns, parts)
        model = self.modeler.update(frame, self.mask_of(frame.index, parts), self.camera_of(frame, parts))
        if model is not None:
            self._publish(model, stamp_ns)
        elif self.eos_stamp is not None and stamp_ns >= self.eos_stamp:
            self._publish(self.modeler.model(), stamp_ns)

    def on_end_of_sequence(self, stamp_ns: int) -> None:
        self.eos_stamp = stamp_ns
        if not self.published and self.last_stamp >= stamp_ns:
            self.guarded(lambda: self._publish(self.modeler.model(), stamp_ns), "object model")()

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
