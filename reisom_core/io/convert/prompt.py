"""reisom_msgs/ObjectPrompt <-> a box and/or points (pixels) for one object id on one image."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np
from jaxtyping import Float, Int

from reisom_core.errors import InputError
from reisom_core.io.convert._buffers import as_array
from reisom_core.io.convert.stamps import header, stamp_to_ns
from reisom_core.io.messages import new_msg
from reisom_core.topics import FRAME_CAMERA


@dataclass
class PromptData:
    """A mask-stage prompt: ``box`` (x0, y0, x1, y1) px or None, ``points`` (N, 2) px with labels (1 fg, 0 bg)."""

    object_id: str = "object"
    box: Float[np.ndarray, "4"] | None = None
    points: Float[np.ndarray, "N 2"] = field(default_factory=lambda: np.zeros((0, 2), dtype=np.float32))
    labels: Int[np.ndarray, "N"] = field(default_factory=lambda: np.zeros(0, dtype=np.int8))
    stamp_ns: int = 0


def prompt_to_msg(prompt: PromptData, frame_id: str = FRAME_CAMERA) -> Any:
    points = np.asarray(prompt.points, dtype=np.float32).reshape(-1, 2)
    labels = np.asarray(prompt.labels, dtype=np.int8).reshape(-1)
    if len(points) != len(labels):
        raise InputError(f"prompt has {len(points)} points but {len(labels)} labels")
    if prompt.box is None and len(points) == 0:
        raise InputError(f"prompt for {prompt.object_id!r} has neither a box nor points")
    box = np.zeros(4, dtype=np.float32) if prompt.box is None else np.asarray(prompt.box, dtype=np.float32).reshape(4)
    return new_msg("reisom_msgs/msg/ObjectPrompt", header=header(prompt.stamp_ns, frame_id),
                   object_id=str(prompt.object_id), has_box=prompt.box is not None, box=box,
                   points=points.reshape(-1), point_labels=labels)


def msg_to_prompt(msg: Any, topic: str = "") -> PromptData:
    points = as_array(msg.points, np.float32)
    labels = as_array(msg.point_labels, np.int8)
    if points.size != 2 * labels.size:
        raise InputError(f"ObjectPrompt{' on ' + topic if topic else ''}: {points.size} point values for "
                         f"{labels.size} labels")
    box = as_array(msg.box, np.float32) if bool(msg.has_box) else None
    return PromptData(str(msg.object_id), box, points.reshape(-1, 2), labels, stamp_to_ns(msg.header.stamp))
