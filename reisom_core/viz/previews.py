"""``write_previews``: the pictures of a result directory (overlay video + stills, free-view figures), as
``reisom render`` and ``reisom reconstruct`` (into DIR/preview/) produce them."""

from __future__ import annotations

import logging
from pathlib import Path

import numpy as np

from reisom_core.errors import InputError
from reisom_core.io.export_source import load_export_source
from reisom_core.geometry import se3
from reisom_core.viz.free_view import pick_instants, render_free_view
from reisom_core.viz.input_frames import InputFrames, bag_has_rgb, depth_cloud_world, read_input_frames
from reisom_core.viz.overlay import overlay_frames
from reisom_core.viz.video import even_size, write_video
from reisom_core.io.atomic import atomic_write_bytes

log = logging.getLogger(__name__)


def _frames_source(result_dir: Path, input_bag: str | Path | None) -> Path | None:
    if input_bag is not None:
        if not Path(input_bag).is_file():
            raise InputError(f"input bag not found: {input_bag}")
        return Path(input_bag)
    candidate = result_dir / "result.mcap"
    if candidate.is_file() and bag_has_rgb(candidate):
        return candidate
    return None


def write_previews(result_dir: str | Path, input_bag: str | Path | None, out_dir: str | Path,
                   fps: float | None = None, stills: int = 3, hand_model=None,
                   gt_path: str | Path | None = None) -> dict[str, Path]:
    """Write OUT/overlay.mp4, OUT/overlay_<frame>.png stills, OUT/freeview_side.png and OUT/freeview_top.png
    (and OUT/errors.png, per-frame errors input vs reisom, when a synthetic ground truth ``gt_path`` is given).

    Input frames come from ``input_bag`` or RESULT_DIR/result.mcap (if it has RGB images); without either, the
    overlay is drawn on gray and says so. Returns the written paths by name.
    """
    import cv2

    result_dir, out_dir = Path(result_dir), Path(out_dir)
    src = load_export_source(result_dir, with_vertices=True, hand_model=hand_model)
    res = src.result
    bag = _frames_source(result_dir, input_bag)
    instants = pick_instants(src)
    if bag is not None:
        frames = read_input_frames(bag, res.stamps_s, depth_frames=set(instants[:1]))
        log.info("previews: %d/%d input frames from %s", frames.num_rgb, res.num_frames, bag)
    else:
        frames = InputFrames([None] * res.num_frames, [None] * res.num_frames)
        log.warning("previews: no input frames (give the input bag); drawing the overlay on gray")
    if frames.scene_points is not None:
        src.scene_points_world = np.asarray(se3.transform_points(np.asarray(res.T_world_scene),
                                                                 frames.scene_points.astype(np.float64)))
        src.scene_colors = frames.scene_colors
    else:
        cloud = depth_cloud_world(frames, np.asarray(res.T_world_cam), src.intrinsics, instants[:1])
        if cloud is not None:
            src.scene_points_world, src.scene_colors = cloud
    if fps is None:
        dt = np.median(np.diff(res.stamps_s)) if res.num_frames > 1 else 1 / 30
        fps = float(np.clip(1.0 / dt, 1.0, 120.0))
    out_dir.mkdir(parents=True, exist_ok=True)
    written: dict[str, Path] = {}
    still_ids = set(np.linspace(0, res.num_frames - 1, min(stills, res.num_frames)).round().astype(int).tolist())
    if res.grasp_frame is not None:
        still_ids.add(int(res.grasp_frame))

    def video_frames():
        for t, img in enumerate(overlay_frames(src, frames.rgb)):
            if t in still_ids:
                ok, png = cv2.imencode(".png", img[..., ::-1])
                written[f"overlay_{t:04d}"] = atomic_write_bytes(out_dir / f"overlay_{t:04d}.png", png.tobytes())
            yield even_size(img)

    write_video(out_dir / "overlay.mp4", video_frames(), fps)
    written["overlay"] = out_dir / "overlay.mp4"
    for name, (az, el) in {"freeview_side": (60.0, 25.0), "freeview_top": (20.0, 70.0)}.items():
        img = render_free_view(src, instants, azimuth_deg=az, elevation_deg=el)
        ok, png = cv2.imencode(".png", img[..., ::-1])
        written[name] = atomic_write_bytes(out_dir / f"{name}.png", png.tobytes())
    if gt_path is not None:
        from reisom_core.viz.error_curves import plot_errors_vs_gt

        written["errors"] = plot_errors_vs_gt(result_dir, gt_path, out_dir / "errors.png")
    return written
