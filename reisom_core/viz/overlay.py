"""Overlay frames: the input image with the reconstructed hand and object rendered from the estimated camera
(T_world_cam, K) and alpha-blended on top, outlined, and labelled with frame index and stage."""

from __future__ import annotations

from collections.abc import Iterator

import numpy as np

from reisom_core.io.export_source import ExportSource
from reisom_core.types import STAGE_INTERACTION, CameraIntrinsics
from reisom_core.viz.mesh_render import HAND_COLOR, HAND_ID, OBJECT_COLOR, OBJECT_ID, MeshLayer, SceneRenderer

NO_FRAME_GRAY = 96


def layers_at(src: ExportSource, t: int, hand_color=HAND_COLOR, object_color=OBJECT_COLOR,
              suffix: str = "") -> list[MeshLayer]:
    """The hand (if vertices are available) and object (if a mesh is) of frame t as render layers."""
    layers = []
    if src.has_object_mesh:
        color = src.object_colors if src.object_colors is not None and suffix == "" else object_color
        layers.append(MeshLayer("object" + suffix, src.object_vertices_obj, src.object_faces, color, OBJECT_ID,
                                T_world_local=np.asarray(src.result.T_world_obj[t])))
    if src.vertices_world is not None and src.hand_faces is not None:
        layers.append(MeshLayer("hand" + suffix, src.vertices_world[t], src.hand_faces, hand_color, HAND_ID))
    return layers


def blend(rgb: np.ndarray, render, alpha: float = 0.6) -> np.ndarray:
    """Alpha-blend rendered pixels (ids > 0) over rgb and draw each mesh's outline."""
    import cv2

    out = rgb.astype(np.float32)
    mask = render.ids > 0
    out[mask] = (1 - alpha) * out[mask] + alpha * render.rgb[mask].astype(np.float32)
    out = out.round().clip(0, 255).astype(np.uint8)
    for mesh_id, color in ((OBJECT_ID, OBJECT_COLOR), (HAND_ID, HAND_COLOR)):
        m = (render.ids == mesh_id).astype(np.uint8)
        if m.any():
            contours, _ = cv2.findContours(m, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_NONE)
            cv2.drawContours(out, contours, -1, tuple(int(c) for c in (color * 255)), 1, cv2.LINE_AA)
    return out


def _label(img: np.ndarray, text: str) -> None:
    import cv2

    scale = max(0.4, img.shape[0] / 900)
    cv2.putText(img, text, (8, int(24 * scale) + 4), cv2.FONT_HERSHEY_SIMPLEX, scale, (0, 0, 0), 3, cv2.LINE_AA)
    cv2.putText(img, text, (8, int(24 * scale) + 4), cv2.FONT_HERSHEY_SIMPLEX, scale, (255, 255, 255), 1,
                cv2.LINE_AA)


def overlay_frames(src: ExportSource, frames: list[np.ndarray | None], alpha: float = 0.6,
                   label: bool = True) -> Iterator[np.ndarray]:
    """One overlay image per result frame; a frame without input image is drawn on gray (and says so)."""
    if src.intrinsics is None:
        from reisom_core.errors import InputError

        raise InputError("overlay needs the camera intrinsics (missing from the result)")
    shape = next((f.shape for f in frames if f is not None), (src.intrinsics.height, src.intrinsics.width, 3))
    H, W = shape[:2]
    intr = src.intrinsics if (W, H) == (src.intrinsics.width, src.intrinsics.height) else \
        src.intrinsics.scaled(W, H)
    res = src.result
    with SceneRenderer(CameraIntrinsics(intr.fx, intr.fy, intr.cx, intr.cy, W, H)) as renderer:
        for t in range(src.num_frames):
            rgb = frames[t] if t < len(frames) and frames[t] is not None else \
                np.full((H, W, 3), NO_FRAME_GRAY, np.uint8)
            render = renderer.render(np.asarray(res.T_world_cam[t]), layers_at(src, t))
            img = blend(rgb, render, alpha)
            if label:
                stage = "interaction" if int(res.stage[t]) == STAGE_INTERACTION else "grasping"
                seen = "" if bool(res.observed[t]) else "  (hand not observed)"
                missing = "" if t < len(frames) and frames[t] is not None else "  [no input frame]"
                _label(img, f"frame {t}  t={res.stamps_s[t] - res.stamps_s[0]:.2f}s  {stage}{seen}{missing}")
            yield img
