"""Object mesh from one image with Hi3DGen (non-occluded objects) or Amodal3R (occluded ones), as OnePoseviaGen.

Routing: occluder = pixels inside the object's box, outside its mask, nearer than the object's 90th-percentile
depth, in connected components of >= 100 px; any occluder -> Amodal3R with the three-valued mask (255 background,
188 visible object, 0 occluder), else Hi3DGen. The generated mesh is turned +90 deg about X (OnePoseviaGen's export
convention), then given metric scale from depth: an extent-ratio estimate refined by registering scaled copies to
the masked depth; a refinement factor outside [0.5, 1.5] is rejected. Finally made watertight and centred.
"""

from __future__ import annotations

import cv2
import numpy as np

from ...errors import InputError
from ..config import GenerativeModelConfig, IcpPoseConfig
from ...types import CameraEstimate, Frame, MaskEstimate, ObjectModel
from ...upstream import import_upstream, resolve_hf_weights, torch_device
from ...geometry.camera import depth_to_points
from ..object_mesh import make_watertight
from ..pose_icp import IcpPoseTracker

HI3DGEN_INSTALL = ("git clone https://github.com/Stable-X/Hi3DGen, install its requirements on a CUDA machine "
                   "(keep torch) and set object_model.generative.hi3dgen_repo_dir")
AMODAL_INSTALL = ("git clone https://github.com/Sm0kyWu/Amodal3R, install its requirements on a CUDA machine "
                  "and set object_model.generative.amodal3r_repo_dir")
WEIGHTS_HINT = ("put the Hugging Face snapshots (Stable-X/trellis-normal-v0-1, Sm0kyWu/Amodal3R) under "
                "<weights_dir>/hi3dgen and <weights_dir>/amodal3r, or in the HF cache")
MASK_BACKGROUND, MASK_VISIBLE, MASK_OCCLUDER = 255, 188, 0
R_X90 = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, -1.0], [0.0, 1.0, 0.0]])  # +90 deg about X


def mask_box(mask: np.ndarray) -> tuple[int, int, int, int]:
    vv, uu = np.nonzero(mask)
    if len(vv) == 0:
        raise InputError("generative object model: empty object mask")
    return int(uu.min()), int(vv.min()), int(uu.max()) + 1, int(vv.max()) + 1


def occluder_mask(depth_m: np.ndarray, obj_mask: np.ndarray, percentile: float = 90.0,
                  min_component_px: int = 100) -> np.ndarray:
    """Pixels in the object's box, outside its mask, nearer than its ``percentile`` depth, in big components."""
    x0, y0, x1, y1 = mask_box(obj_mask)
    d_obj = depth_m[obj_mask & np.isfinite(depth_m) & (depth_m > 0)]
    if len(d_obj) == 0:
        return np.zeros_like(obj_mask, dtype=bool)
    thr = np.percentile(d_obj, percentile)
    box = np.zeros_like(obj_mask, dtype=bool)
    box[y0:y1, x0:x1] = True
    cand = box & ~obj_mask & np.isfinite(depth_m) & (depth_m > 0) & (depth_m < thr)
    n, labels, stats, _ = cv2.connectedComponentsWithStats(cand.astype(np.uint8), connectivity=8)
    keep = 1 + np.nonzero(stats[1:, cv2.CC_STAT_AREA] >= min_component_px)[0]
    return np.isin(labels, keep) & cand


def amodal_mask(obj_mask: np.ndarray, occluder: np.ndarray) -> np.ndarray:
    """Amodal3R's three-valued uint8 mask: 255 background, 188 visible object, 0 occluder."""
    out = np.full(obj_mask.shape, MASK_BACKGROUND, np.uint8)
    out[obj_mask] = MASK_VISIBLE
    out[occluder & ~obj_mask] = MASK_OCCLUDER
    return out


def rotate_x90(vertices: np.ndarray) -> np.ndarray:
    """Generated mesh -> OnePoseviaGen's object frame: +90 deg about X, (x, y, z) -> (x, -z, y)."""
    return np.asarray(vertices, dtype=np.float64) @ R_X90.T


def extent_scale(observed_points: np.ndarray, vertices: np.ndarray) -> float:
    """Initial metric scale: the observed cloud's largest robust extent over the mesh's largest extent."""
    def ext(p):
        c = p - np.median(p, 0)
        ax = np.linalg.svd(c, full_matrices=False)[2]
        proj = c @ ax.T
        return float(np.max(np.percentile(proj, 98, 0) - np.percentile(proj, 2, 0)))
    return ext(observed_points) / max(ext(vertices), 1e-9)


def check_scale_factor(factor: float, lo: float = 0.5, hi: float = 1.5) -> None:
    if not (lo <= factor <= hi):
        raise InputError(f"generative object model: the metric scale refinement {factor:.3f} is outside "
                         f"[{lo}, {hi}]; rejected (is the depth or the mask wrong?)")


def crop_rgba(rgb: np.ndarray, mask: np.ndarray, pad: float = 0.1):
    """A square RGBA crop around the mask (alpha = mask) as a PIL image, as the pipelines take."""
    from PIL import Image

    x0, y0, x1, y1 = mask_box(mask)
    s = int(max(x1 - x0, y1 - y0) * (1 + 2 * pad))
    cx, cy = (x0 + x1) // 2, (y0 + y1) // 2
    H, W = mask.shape
    rgba = np.zeros((s, s, 4), np.uint8)
    sx0, sy0 = cx - s // 2, cy - s // 2
    ix0, iy0, ix1, iy1 = max(sx0, 0), max(sy0, 0), min(sx0 + s, W), min(sy0 + s, H)
    rgba[iy0 - sy0:iy1 - sy0, ix0 - sx0:ix1 - sx0, :3] = rgb[iy0:iy1, ix0:ix1]
    rgba[iy0 - sy0:iy1 - sy0, ix0 - sx0:ix1 - sx0, 3] = mask[iy0:iy1, ix0:ix1] * 255
    return Image.fromarray(rgba, "RGBA"), (sx0, sy0, s)


def metric_model(vertices: np.ndarray, faces: np.ndarray, observed_cam: np.ndarray, source: str,
                 scale_min: float, scale_max: float) -> ObjectModel:
    """Scale a generated mesh to metres against the masked depth (observed points, camera frame) and register it:
    extent ratio, then the best of scaled copies (factors in [scale_min, scale_max]) by ICP fitness."""
    v = vertices - 0.5 * (vertices.max(0) + vertices.min(0))
    s0 = extent_scale(observed_cam, v)
    best = None
    for factor in np.linspace(scale_min, scale_max, 11):
        vv = v * s0 * factor
        trk = IcpPoseTracker(IcpPoseConfig(register_rotations=24))
        model = ObjectModel(vv, faces, source=source)
        from ..pose_icp import _ModelCloud

        trk._cloud = _ModelCloud(model, 800)
        T, fit, rmse = trk.register(observed_cam)
        key = fit - rmse / 0.01
        if best is None or key > best[0]:
            best = (key, factor, T)
    _, factor, T = best
    if factor in (scale_min, scale_max):  # at the edge of the search: the true factor is outside the range
        check_scale_factor(factor * (1.01 if factor == scale_max else 0.99), scale_min, scale_max)
    vw, fw, _ = make_watertight(v * s0 * factor, faces)
    return ObjectModel(vw, fw, source=source, watertight=True, scale_applied=float(s0 * factor), T_cam_obj_ref=T)


class GenerativeObjectModeler:
    """ObjectModeler with Hi3DGen / Amodal3R (the paper's object stage); one image at the reference frame."""

    def __init__(self, config: GenerativeModelConfig | None = None, weights_dir: str | None = None) -> None:
        self.config = config or GenerativeModelConfig()
        cfg = self.config
        hi = import_upstream("hi3dgen.pipelines", "object model hi3dgen", HI3DGEN_INSTALL, cfg.hi3dgen_repo_dir)
        am = import_upstream("amodal3r.pipelines", "object model amodal3r", AMODAL_INSTALL, cfg.amodal3r_repo_dir)
        self._hi_path = resolve_hf_weights("object model hi3dgen", cfg.hi3dgen_weights, weights_dir, "hi3dgen",
                                           WEIGHTS_HINT)
        self._am_path = resolve_hf_weights("object model amodal3r", cfg.amodal3r_weights, weights_dir, "amodal3r",
                                           WEIGHTS_HINT)
        self._hi_mod, self._am_mod = hi, am
        self._device = torch_device("object model generative", cfg.device)
        self._normal_predictor = None
        self.name = "hi3dgen_amodal3r"
        self._model: ObjectModel | None = None
        self._seen = 0

    @property
    def ready(self) -> bool:
        return self._model is not None

    def _generate(self, frame: Frame, mask: np.ndarray, depth: np.ndarray) -> tuple[np.ndarray, np.ndarray, str]:
        import torch

        cfg = self.config
        occ = occluder_mask(depth, mask, cfg.occluder_depth_percentile, cfg.occluder_min_component_px)
        img, _ = crop_rgba(frame.rgb, mask)
        if occ.sum() > cfg.min_occluded_fraction * mask.sum() and occ.any():
            pipe = self._am_mod.Amodal3RImageTo3DPipeline.from_pretrained(self._am_path).to(self._device)
            m3, _ = crop_rgba(np.repeat(amodal_mask(mask, occ)[..., None], 3, -1), np.ones_like(mask))
            out = pipe.run_multi_image([img.convert("RGB")], [m3.convert("L")], seed=cfg.seed)
            src = "amodal3r"
        else:
            pipe = self._hi_mod.Hi3DGenPipeline.from_pretrained(self._hi_path).to(self._device)
            if self._normal_predictor is None:
                self._normal_predictor = torch.hub.load("hugoycj/StableNormal", "StableNormal_turbo",
                                                        trust_repo=True, source="github")
            image = pipe.preprocess_image(img, resolution=1024)
            normal = self._normal_predictor(image, resolution=768, match_input_resolution=True, data_type="object")
            out = pipe.run(normal, seed=cfg.seed, formats=["mesh"], preprocess_image=False)
            src = "hi3dgen"
        mesh = out["mesh"][0]
        v = mesh.vertices.detach().cpu().numpy().astype(np.float64)
        f = mesh.faces.detach().cpu().numpy().astype(np.int64)
        return rotate_x90(v), f, src

    def update(self, frame: Frame, mask: MaskEstimate, camera: CameraEstimate) -> ObjectModel | None:
        if self._model is not None:
            return self._model
        self._seen += 1
        if self._seen - 1 < self.config.reference_frame or mask.lost or not mask.mask.any():
            return None

        depth = camera.depth_m
        v, f, src = self._generate(frame, mask.mask, depth)
        obs, _, _ = depth_to_points(depth, camera.intrinsics, mask=mask.mask, stride=2)
        model = metric_model(v, f, obs, src, self.config.scale_min, self.config.scale_max)
        model.ref_frame_index = frame.index
        self._model = model
        return model

    def model(self) -> ObjectModel:
        if self._model is None:
            raise InputError("object model (generative): no frame with a valid object mask was seen")
        return self._model
