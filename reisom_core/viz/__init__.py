"""Pictures of a reconstruction: overlay video on the input frames, free-view figures, per-frame error plots."""

from reisom_core.viz.error_curves import per_frame_errors_vs_gt, plot_errors_vs_gt
from reisom_core.viz.free_view import free_view_camera, look_at, pick_instants, render_free_view
from reisom_core.viz.overlay import blend, overlay_frames
from reisom_core.viz.plots import plot_per_frame_errors
from reisom_core.viz.previews import write_previews
from reisom_core.viz.projection import project_world, splat_points
from reisom_core.viz.video import read_video, write_video

__all__ = ["blend", "free_view_camera", "look_at", "overlay_frames", "per_frame_errors_vs_gt", "pick_instants", "plot_errors_vs_gt",
           "plot_per_frame_errors",
           "project_world", "read_video", "render_free_view", "splat_points", "write_previews", "write_video"]
