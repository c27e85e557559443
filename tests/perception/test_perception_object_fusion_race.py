"""TSDF fusion (reisom_core.perception.object_fusion) asked for its model while its first fusion is in progress:
the live object-model node's end of sequence (``model()``, the executor's thread) during the frames thread's
``update()`` that fuses. The second fusion cleared the views the first one was still reading, and the node
crashed (an IndexError on ``self._views[0]``, or a ValueError on an empty ``max``, depending on where the first
fusion was). Now each fusion fuses the views it started with, and a fusion with no view is a named InputError."""

from __future__ import annotations

import threading

import numpy as np
import pytest
import trimesh
from scenes import default_intrinsics, look_at, render

import reisom_core.perception.object_fusion as object_fusion
from reisom_core.errors import InputError
from reisom_core.perception.config import FusionConfig
from reisom_core.perception.object_fusion import TsdfFusionModeler
from reisom_core.types import CameraEstimate, Frame, MaskEstimate

HALF = (0.04, 0.03, 0.05)


def _views(n: int):
    intr = default_intrinsics(320, 240)
    T_wo = np.eye(4)
    T_wo[:3, 3] = [0, 0.1, 0.05]
    Ts = [look_at([0.05 * i - 0.12, -0.4, 0.35], [0, 0.1, 0.05]) for i in range(n)]
    out = []
    for i, T in enumerate(Ts):
        rgb, d, obj = render(T, intr, T_wo, HALF)
        out.append((Frame(i, i / 30, rgb, d, intr), MaskEstimate(i, obj, False, 1.0),
                    CameraEstimate(i, np.linalg.inv(Ts[0]) @ T, d, intr)))
    return out


def test_the_model_asked_for_during_the_first_fusion_is_a_model_not_a_crash(monkeypatch):
    views = _views(3)
    modeler = TsdfFusionModeler(FusionConfig(frames=3))
    for view in views[:2]:
        assert modeler.update(*view) is None
    entered, go = threading.Event(), threading.Event()
    real = object_fusion.depth_to_points

    def gated(*args, **kwargs):  # the frames thread's fusion waits (a loaded machine) inside its first view
        if threading.current_thread().name == "frames" and not entered.is_set():
            entered.set()
            assert go.wait(30.0)
        return real(*args, **kwargs)

    monkeypatch.setattr(object_fusion, "depth_to_points", gated)
    outcome: list = []

    def frames_thread() -> None:
        try:
            outcome.append(modeler.update(*views[2]))  # the third view: fuses
        except Exception as exc:  # noqa: BLE001 (the test looks at it)
            outcome.append(exc)

    thread = threading.Thread(target=frames_thread, name="frames", daemon=True)
    thread.start()
    assert entered.wait(30.0)
    at_end = modeler.model()  # the end of sequence, meanwhile: fuses the same views and clears them
    go.set()
    thread.join(60.0)
    assert not thread.is_alive()
    assert len(outcome) == 1 and not isinstance(outcome[0], Exception), outcome
    first = outcome[0]
    for model in (first, at_end):
        assert trimesh.Trimesh(model.vertices_obj, model.faces).is_watertight
        assert model.ref_frame_index == 0
    np.testing.assert_allclose(first.T_cam_obj_ref, at_end.T_cam_obj_ref, atol=1e-9)  # the same three views
    assert modeler.ready


def test_a_fusion_without_views_is_a_named_error():
    modeler = TsdfFusionModeler(FusionConfig(frames=3))
    with pytest.raises(InputError, match="no frame with a valid object mask"):
        modeler.model()
    with pytest.raises(InputError, match=r"object model \(tsdf_fusion\): no view to fuse"):
        modeler._fuse()  # what a second fusion met once the first had cleared the views
