"""SAM2 video predictor adapter (facebookresearch/sam2, or the rf-sam-2 wheel): streaming object masks.

Frames are fed from memory: the predictor's frame loader is replaced by an appendable store of normalised
(3, S, S) tensors, and each ``update`` appends one frame and propagates exactly that frame
(``propagate_in_video(state, start_frame_idx=t, max_frame_num_to_track=0)``). Old frames and memories beyond what
SAM2 attends to (its 7-frame memory bank, 16 object pointers) are dropped, so a stream runs in bounded memory.
Prompts: box (x0, y0, x1, y1), points with labels, or a mask, for object id 1.
"""

from __future__ import annotations

import contextlib
from unittest import mock

import numpy as np

from ...errors import InputError, ModelUnavailableError
from ..config import Sam2Config
from ...types import Frame, MaskEstimate, ObjectPrompt
from ...upstream import find_weights, import_upstream, torch_device

INSTALL = ("install SAM2: pip install --no-deps rf-sam-2==1.0.3 && pip install hydra-core iopath tqdm (a plain "
           "install replaces torch), or git clone https://github.com/facebookresearch/sam2 && "
           "SAM2_BUILD_CUDA=0 pip install --no-deps -e sam2")
WEIGHTS_HINT = ("download sam2.1_hiera_tiny.pt (or small/base_plus/large, matching mask.sam2.config_file) from "
                "https://dl.fbaipublicfiles.com/segment_anything_2/092824/ and set mask.sam2.checkpoint, or put it "
                "in <weights_dir>/sam2/")
CKPT_FOR_CONFIG = {"t": "sam2.1_hiera_tiny.pt", "s": "sam2.1_hiera_small.pt", "b+": "sam2.1_hiera_base_plus.pt",
                   "l": "sam2.1_hiera_large.pt"}
IMG_MEAN = np.array([0.485, 0.456, 0.406], dtype=np.float32)
IMG_STD = np.array([0.229, 0.224, 0.225], dtype=np.float32)
KEEP_FRAMES = 20  # > SAM2's num_maskmem (7) and max_obj_ptrs_in_encoder (16)
OBJ_ID = 1


def preprocess_frame(rgb: np.ndarray, image_size: int):
    """SAM2's input for one frame: resized to image_size^2, /255, ImageNet-normalised, (3, S, S) float32 tensor
    (as sam2.utils.misc.load_video_frames does)."""
    import cv2
    import torch

    img = cv2.resize(rgb, (image_size, image_size), interpolation=cv2.INTER_LINEAR).astype(np.float32) / 255.0
    img = (img - IMG_MEAN) / IMG_STD
    return torch.from_numpy(np.ascontiguousarray(img.transpose(2, 0, 1)))


class _FrameStore:
    """A list-like of preprocessed frames that can grow while SAM2 holds it (its ``images``)."""

    def __init__(self) -> None:
        self._frames: dict[int, object] = {}
        self._n = 0

    def append(self, tensor) -> int:
        self._frames[self._n] = tensor
        self._n += 1
        return self._n - 1

    def drop_before(self, index: int) -> None:
        for k in [k for k in self._frames if k < index]:
            del self._frames[k]

    def __len__(self) -> int:
        return self._n

    def __getitem__(self, index: int):
        if index not in self._frames:
            raise IndexError(f"SAM2 frame {index} was dropped from the stream window")
        return self._frames[index]


class Sam2MaskTracker:
    """MaskTracker running SAM2's video predictor on a stream of frames."""

    def __init__(self, config: Sam2Config | None = None, weights_dir: str | None = None) -> None:
        self.config = config or Sam2Config()
        cfg = self.config
        build_sam = import_upstream("sam2.build_sam", "mask backend sam2", INSTALL)
        svp = import_upstream("sam2.sam2_video_predictor", "mask backend sam2", INSTALL)
        self._svp = svp
        ckpt = None
        if cfg.checkpoint or not cfg.allow_random_weights:
            size = cfg.config_file.rsplit("hiera_", 1)[-1].split(".")[0]
            names = (CKPT_FOR_CONFIG.get(size, ""), "sam2.1_hiera_tiny.pt") if size in CKPT_FOR_CONFIG else \
                ("sam2.1_hiera_tiny.pt",)
            ckpt = str(find_weights("mask backend sam2", cfg.checkpoint, weights_dir, "sam2", names, WEIGHTS_HINT))
        device = torch_device("mask backend sam2", cfg.device)
        overrides = [f"++model.image_size={int(cfg.image_size)}"] if cfg.image_size else []
        try:
            self.predictor = build_sam.build_sam2_video_predictor(cfg.config_file, ckpt_path=ckpt, device=device,
                                                                  hydra_overrides_extra=overrides)
        except Exception as exc:  # hydra / checkpoint errors: name the config and file
            raise ModelUnavailableError(f"mask backend sam2: building {cfg.config_file} with checkpoint {ckpt} "
                                        f"failed: {exc}") from exc
        self.name = "sam2" if ckpt else "sam2_random_weights"
        self.image_size = int(self.predictor.image_size)
        self._state = None
        self._store: _FrameStore | None = None
        self._index_of: dict[int, int] = {}

    @contextlib.contextmanager
    def _quiet(self):
        with mock.patch.object(self._svp, "tqdm", lambda it, *a, **k: it):
            yield

    def _push(self, frame: Frame) -> int:
        import torch

        t = preprocess_frame(frame.rgb, self.image_size).to(self._state["device"] if self._state else "cpu")
        idx = self._store.append(t)
        if self._state is not None:
            self._state["num_frames"] = len(self._store)
        return idx

    def reset(self, frame: Frame, prompt: ObjectPrompt) -> MaskEstimate:
        import torch

        self._store = _FrameStore()
        self._state = None
        self._push(frame)
        H, W = frame.height, frame.width
        store = self._store
        with mock.patch.object(self._svp, "load_video_frames", lambda **kw: (store, H, W)), \
                torch.inference_mode():
            self._state = self.predictor.init_state(video_path="<memory>")
        with torch.inference_mode():
            if prompt.mask is not None:
                if prompt.mask.shape != (H, W):
                    raise InputError(f"prompt mask shape {prompt.mask.shape} != frame {frame.index} ({H}, {W})")
                _, obj_ids, logits = self.predictor.add_new_mask(self._state, frame_idx=0, obj_id=OBJ_ID,
                                                                 mask=torch.from_numpy(prompt.mask))
            else:
                pts = lab = None
                if prompt.points_uv is not None:
                    pts = np.asarray(prompt.points_uv, np.float32)
                    lab = np.asarray(prompt.point_labels, np.int32)
                box = None if prompt.box_xyxy is None else np.asarray(prompt.box_xyxy, np.float32)
                _, obj_ids, logits = self.predictor.add_new_points_or_box(
                    self._state, frame_idx=0, obj_id=OBJ_ID, points=pts, labels=lab, box=box)
        self._frame0 = frame.index
        return self._estimate(frame.index, obj_ids, logits)

    def _estimate(self, index: int, obj_ids, logits) -> MaskEstimate:
        ids = list(obj_ids)
        if OBJ_ID not in ids:
            raise InputError(f"sam2: object id {OBJ_ID} missing from the predictor output on frame {index}")
        lg = logits[ids.index(OBJ_ID)]
        mask = (lg[0] > 0.0).cpu().numpy().astype(bool)
        area = int(mask.sum())
        score = float(lg[0][lg[0] > 0].sigmoid().mean()) if area else 0.0
        box = None
        if area:
            vv, uu = np.nonzero(mask)
            box = np.array([uu.min(), vv.min(), uu.max() + 1, vv.max() + 1], dtype=np.float64)
        return MaskEstimate(index, mask, lost=area == 0, score=score, box_xyxy=box)

    def update(self, frame: Frame, exclude_mask: np.ndarray | None = None) -> MaskEstimate:
        import torch

        if self._state is None:
            raise InputError(f"mask tracker sam2: update() before reset() (frame {frame.index})")
        idx = self._push(frame)
        out = None
        with torch.inference_mode(), self._quiet():
            for fidx, obj_ids, logits in self.predictor.propagate_in_video(self._state, start_frame_idx=idx,
                                                                           max_frame_num_to_track=0):
                if fidx == idx:
                    out = (obj_ids, logits)
        if out is None:
            raise InputError(f"sam2: no output for frame {frame.index}")
        self._trim(idx)
        return self._estimate(frame.index, *out)

    def _trim(self, idx: int) -> None:
        """Forget frames and non-conditioning memories older than KEEP_FRAMES (SAM2 no longer reads them)."""
        old = idx - KEEP_FRAMES
        if old <= 0:
            return
        self._store.drop_before(old)
        self._state["cached_features"] = {k: v for k, v in self._state["cached_features"].items() if k >= old}
        for per_obj in self._state["output_dict_per_obj"].values():
            nc = per_obj["non_cond_frame_outputs"]
            for k in [k for k in nc if k < old]:
                del nc[k]
        for d in self._state.get("frames_tracked_per_obj", {}).values():
            for k in [k for k in d if k < old]:
                del d[k]
