"""Pictures: projection correctness, overlay blending, previews (video + free view) and error plots."""

import numpy as np
import pytest

from reisom_core.errors import InputError
from reisom_core.io.export_source import load_export_source
from reisom_core.types import CameraIntrinsics
from reisom_core.viz import (look_at, overlay_frames, plot_per_frame_errors, project_world, read_video,
                             write_previews)
from reisom_core.viz.input_frames import read_input_frames
from reisom_core.viz.mesh_render import HAND_ID, MeshLayer, SceneRenderer
from reisom_core.viz.overlay import layers_at

INTR = CameraIntrinsics(fx=200.0, fy=210.0, cx=63.5, cy=47.5, width=128, height=96)


def test_projection_known_point_and_rendered_mesh_land_on_expected_pixel():
    T_world_cam = look_at(np.array([0.3, -0.4, 0.5]), np.array([0.0, 0.0, 0.1]))
    # The look-at target projects onto the principal point; world up points up in the image (smaller v).
    uv, z = project_world(np.array([[0.0, 0.0, 0.1], [0.0, 0.0, 0.2]]), T_world_cam, INTR)
    np.testing.assert_allclose(uv[0], [INTR.cx, INTR.cy], atol=1e-9)
    assert uv[1, 1] < uv[0, 1] and z[0] > 0
    # A known camera-frame point: (0.02, -0.01, 0.5) -> u = fx x / z + cx, v = fy y / z + cy.
    p_cam = np.array([0.02, -0.01, 0.5])
    p_world = T_world_cam[:3, :3] @ p_cam + T_world_cam[:3, 3]
    uv, _ = project_world(p_world[None], T_world_cam, INTR)
    np.testing.assert_allclose(uv[0], [200 * 0.04 + 63.5, 210 * -0.02 + 47.5], atol=1e-9)
    # A small cube rendered there covers that pixel and is centred on it.
    import trimesh

    box = trimesh.creation.box(extents=[0.01] * 3)
    layer = MeshLayer("box", np.asarray(box.vertices) + p_world, np.asarray(box.faces), np.array([1.0, 0, 0]), 7)
    with SceneRenderer(INTR) as r:
        out = r.render(T_world_cam, [layer])
    vv, uu = np.nonzero(out.ids == 7)
    assert len(uu) > 4
    np.testing.assert_allclose([uu.mean(), vv.mean()], uv[0], atol=0.75)
    assert out.ids[int(round(uv[0, 1])), int(round(uv[0, 0]))] == 7


def test_overlay_changes_pixels_only_where_the_reconstruction_is(viz_demo):
    import cv2

    src = load_export_source(viz_demo.result_dir, with_vertices=True)
    frames = read_input_frames(viz_demo.bag, src.result.stamps_s)
    assert frames.num_rgb == src.num_frames
    np.testing.assert_array_equal(frames.rgb[3], viz_demo.rgb[3])
    images = list(overlay_frames(src, frames.rgb, label=False))
    assert len(images) == src.num_frames
    with SceneRenderer(src.intrinsics) as r:
        for t in (0, 6):
            out = r.render(src.result.T_world_cam[t], layers_at(src, t))
            ids = out.ids
            hand = ids == HAND_ID
            assert hand.sum() > 30, "the hand must be in view"
            diff = np.abs(images[t].astype(int) - viz_demo.rgb[t].astype(int)).sum(-1)
            assert (diff[hand] > 0).mean() > 0.95  # blended where the hand is
            far = cv2.dilate((ids > 0).astype(np.uint8), np.ones((5, 5), np.uint8)) == 0
            assert np.all(diff[far] == 0)  # untouched elsewhere
            # Inside the hand (away from its outline) a pixel is 0.4 input + 0.6 rendered hand.
            inner = cv2.erode(hand.astype(np.uint8), np.ones((5, 5), np.uint8)) > 0  # outlines are anti-aliased
            expected = 0.4 * viz_demo.rgb[t][inner] + 0.6 * out.rgb[inner]
            assert inner.sum() > 10
            assert np.abs(images[t][inner] - expected).max() <= 1.0


def test_write_previews(viz_demo, tmp_path):
    written = write_previews(viz_demo.result_dir, viz_demo.bag, tmp_path / "preview")
    T = viz_demo.result.num_frames
    video = read_video(written["overlay"])
    assert video.shape == (T, 120, 160, 3)
    stills = [k for k in written if k.startswith("overlay_")]
    assert f"overlay_{viz_demo.result.grasp_frame:04d}" in stills
    import cv2

    for name in ("freeview_side", "freeview_top"):
        img = cv2.imread(str(written[name]))[..., ::-1]
        assert img.shape == (720, 960, 3)
        white = np.all(img == 255, axis=-1)
        assert 0.05 < (~white).mean() < 0.95  # something drawn, not everything
        blue = (img[..., 2] > img[..., 0] + 60) & ~white  # early instants: blue hands
        red = (img[..., 0] > img[..., 2] + 60) & ~white  # late instants: red hands
        assert blue.sum() > 500 and red.sum() > 500
    # Without any input frames the overlay still renders, on gray.
    only = write_previews(viz_demo.result_dir, None, tmp_path / "nobag")
    gray = read_video(only["overlay"])
    assert gray.shape[0] == T and np.median(gray[0]) == pytest.approx(96, abs=3)


def test_plot_per_frame_errors(tmp_path):
    import cv2

    t = np.arange(40) / 10
    series = {"input": {"mrpe_mm": 20 + np.sin(t), "penetration_mm": 3 + np.cos(t)},
              "reisom": {"mrpe_mm": 8 + np.sin(t), "penetration_mm": np.where(t > 1, 0.5, np.nan)}}
    path = plot_per_frame_errors(series, tmp_path / "errors.png", stamps_s=t, grasp_frame=10, title="demo")
    img = cv2.imread(str(path))
    assert img is not None and img.shape[0] > 400 and img.std() > 10
    with pytest.raises(InputError, match="stamps"):
        plot_per_frame_errors(series, tmp_path / "bad.png", stamps_s=t[:5])
