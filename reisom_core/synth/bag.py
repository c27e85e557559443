"""Write a synthetic sequence as the project's input bag (``DIR/input.mcap``) plus its ``DIR/gt.npz``.

Raw topics always (rgb8 Image, 32FC1 depth in metres = the rendered depth, CameraInfo, ObjectPrompt = the object's
box on the first frame where it is visible); the simulated perception topics too unless ``raw_only``.
Deterministic bytes for the same sequence (BagWriter writes no wall-clock time).
"""

from __future__ import annotations

from pathlib import Path
from types import SimpleNamespace

import numpy as np

from reisom_core.synth.sequence import SynthSequence, save_gt
from reisom_core.io import BagWriter
from reisom_core.io.sequence_bag import write_perception_sequence, write_raw_frames

INPUT_BAG = "input.mcap"
GT_FILE = "gt.npz"


def synth_prompt(seq: SynthSequence) -> SimpleNamespace:
    """The object prompt in the perception ObjectPrompt shape (box_xyxy, frame_index, object_id)."""
    return SimpleNamespace(object_id=seq.gt.object_name, box_xyxy=np.asarray(seq.prompt_box_xyxy, np.float64),
                           points_uv=None, point_labels=None, frame_index=int(seq.prompt_frame))


def write_synth_dir(out_dir: str | Path, seq: SynthSequence, raw_only: bool | None = None,
                    compression: str = "zstd") -> tuple[Path, Path]:
    """Write OUT/input.mcap and OUT/gt.npz; returns their paths. ``raw_only`` None = ``seq.config.raw_only``."""
    if raw_only is None:
        raw_only = seq.config.raw_only

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    bag_path = out / INPUT_BAG
    prompt = synth_prompt(seq)
    with BagWriter(bag_path, compression=compression) as writer:
        if raw_only:
            write_raw_frames(writer, seq.gt.stamps_s, seq.rgb, seq.depth_m, seq.gt.intrinsics, prompt=prompt,
                             prompt_frame=seq.prompt_frame)
        else:
            write_perception_sequence(writer, seq.perception, rgb=seq.rgb, depth=seq.depth_m, prompt=prompt,
                                      hand_model=seq.gt.hand_model)
    gt_path = save_gt(out / GT_FILE, seq.gt)
    return bag_path, gt_path
