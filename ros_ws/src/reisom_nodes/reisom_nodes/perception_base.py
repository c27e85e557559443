"""What the perception nodes share: a stamp synchronizer that assembles per-frame inputs (RGB, depth, calibration,
mask, camera pose) into ``reisom_core.perception.Frame`` objects in stamp order, and a base class that builds the
stage's backend from its parameters (PerceptionConfig YAML + overrides + the CLI backend choice)."""

from __future__ import annotations

import threading
from collections.abc import Callable
from typing import Any

from reisom_core import topics as T
from reisom_core.errors import InputError
from reisom_core.io import convert
from reisom_core.io.cdr import deserialize

from reisom_nodes.node_base import ReisomNode
from reisom_nodes.recorder import header_stamp_ns

# How many later complete frames may wait for an incomplete earlier one before it is given up (live streams).
MAX_PENDING = 64


class StampSync:
    """Collects messages of ``topics`` by header stamp and calls ``on_frame(stamp_ns, {topic: decoded})`` once
    every topic has a message at that stamp, in increasing stamp order."""

    def __init__(self, node: ReisomNode, topics: list[T.Topic], on_frame: Callable[[int, dict[str, Any]], None],
                 max_pending: int = MAX_PENDING) -> None:
        self.node = node
        self.topics = topics
        self.on_frame = on_frame
        self.max_pending = max_pending
        self._parts: dict[int, dict[str, bytes]] = {}
        self._last_emitted = -1
        self._lock = threading.Lock()
        for topic in topics:
            node.raw_subscription(topic, lambda raw, t=topic: self._on_raw(t, bytes(raw)))

    def _on_raw(self, topic: T.Topic, raw: bytes) -> None:
        stamp = header_stamp_ns(raw, topic.msgtype)
        if stamp is None or stamp <= self._last_emitted:
            return
        with self._lock:
            self._parts.setdefault(stamp, {})[topic.name] = raw
            ready = self._take_ready()
        for stamp_ns, parts in ready:
            decoded = {name: deserialize(data, T.by_name(name).msgtype, where=f"topic {name}")
                       for name, data in parts.items()}
            self.on_frame(stamp_ns, decoded)

    def _take_ready(self) -> list[tuple[int, dict[str, bytes]]]:
        names = {t.name for t in self.topics}
        out = []
        for stamp in sorted(self._parts):
            parts = self._parts[stamp]
            if set(parts) >= names:
                out.append((stamp, self._parts.pop(stamp)))
                self._last_emitted = stamp
                continue
            complete_after = sum(1 for s, p in self._parts.items() if s > stamp and set(p) >= names)
            if complete_after > self.max_pending:
                missing = sorted(names - set(parts))
                self.node.get_logger().warning(f"frame at {stamp} ns never got {', '.join(missing)}: skipped")
                del self._parts[stamp]
                continue
            break
        return out


class PerceptionNode(ReisomNode):
    """Base of the five perception nodes: ``stage`` is the PerceptionConfig section the node runs."""

    stage = ""

    def __init__(self, node_name: str, *, context=None, parameters=None) -> None:
        super().__init__(node_name, context=context, parameters=parameters)
        self.config_file = self.declare("config_file", "", "PerceptionConfig YAML (empty: defaults)")
        self.overrides = self.declare("overrides", [], "PerceptionConfig overrides, key.sub=value")
        self.backend_choice = self.declare("backend", "", "backend choice as the CLI takes it: cpu, foundation or "
                                                          "stage=name,...")
        from reisom_nodes.perception_params import perception_config_of

        self.config = perception_config_of(self.config_file, self.backend_choice, list(self.overrides))
        depth_source = self.declare("depth_source", "sensor",
                                    f"sensor: {T.DEPTH.name}; estimated: the scene stage's {T.ESTIMATED_DEPTH.name} "
                                    "(RGB-only input)")
        if depth_source not in ("sensor", "estimated"):
            raise InputError(f"{node_name}: depth_source must be sensor or estimated, got {depth_source!r}")
        self.depth_input = T.DEPTH if depth_source == "sensor" else T.ESTIMATED_DEPTH
        self.frames_seen = 0
        self.subscribe_end_of_sequence()

    def build_backend(self, stage: str) -> Any:
        from reisom_core.perception import build_backends

        backends = build_backends(self.config, stages=(stage,))
        backend = getattr(backends, stage)
        self.get_logger().info(f"{stage} backend: {backend.name}")
        return backend

    def frame_of(self, stamp_ns: int, parts: dict[str, Any]):
        """The perception Frame of one synchronized set of camera messages."""
        from reisom_core.perception import Frame

        rgb = convert.msg_to_rgb(parts[T.RGB.name], T.RGB.name)
        intrinsics = convert.msg_to_intrinsics(parts[T.CAMERA_INFO.name], T.CAMERA_INFO.name)
        name = self.depth_input.name
        depth = convert.msg_to_depth(parts[name], name) if name in parts else None
        frame = Frame(index=self.frames_seen, stamp_s=stamp_ns / 1e9, rgb=rgb, depth_m=depth, intrinsics=intrinsics)
        self.frames_seen += 1
        return frame

    def mask_of(self, index: int, parts: dict[str, Any]):
        from reisom_core.perception import MaskEstimate

        mask = convert.msg_to_mask(parts[T.OBJECT_MASK.name], T.OBJECT_MASK.name)
        return MaskEstimate(index=index, mask=mask, lost=not bool(mask.any()), score=1.0 if mask.any() else 0.0)

    def camera_of(self, frame, parts: dict[str, Any]):
        """CameraEstimate of a frame from its scene -> camera transform and the frame's depth."""
        import numpy as np

        from reisom_core.perception import CameraEstimate

        T_scene_cam = None
        for tf in convert.tf_message_to_transforms(parts[T.TF.name], T.TF.name):
            if tf.parent == T.FRAME_SCENE and tf.child == T.FRAME_CAMERA:
                T_scene_cam = tf.T_parent_child
        if T_scene_cam is None:
            raise InputError(f"{T.TF.name} at {frame.stamp_s:.6f} s has no {T.FRAME_SCENE} -> {T.FRAME_CAMERA}")
        depth = frame.depth_m if frame.depth_m is not None else np.zeros(frame.rgb.shape[:2], np.float32)
        return CameraEstimate(index=frame.index, T_scene_cam=T_scene_cam, depth_m=depth, intrinsics=frame.intrinsics)

    # --- end of sequence ----------------------------------------------------------------------------------------
    def subscribe_end_of_sequence(self) -> None:
        self.msg_subscription(T.END_OF_SEQUENCE, lambda msg: self.on_end_of_sequence(convert.stamp_to_ns(msg.stamp)))

    def on_end_of_sequence(self, stamp_ns: int) -> None:
        """Called when the player's end-of-sequence marker arrives (nodes with whole-sequence outputs publish)."""
