"""Write a synthetic sequence as the project's input bag (``DIR/input.mcap``) plus its ``DIR/gt.npz``.

Raw topics always (rgb8 Image, 32FC1 depth in metres = the rendered depth, CameraInfo, ObjectPrompt = the object's
box on the first frame where it is visible); the simulated perception topics too unless ``raw_only``. ``given``
writes a user's recording with a given mesh: the raw topics (``"rgb"``: without depth, the RGB-only case;
``"rgbd"``: with it), the object's true mesh as the object model, and the simulated hand estimates (the CPU hand
stage does not detect the synthetic hands yet), so that the mask, scene and object-pose stages are computed.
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


GIVEN = ("rgb", "rgbd")


def write_synth_dir(out_dir: str | Path, seq: SynthSequence, raw_only: bool | None = None,
                    compression: str = "zstd", given: str | None = None) -> tuple[Path, Path]:
    """Write OUT/input.mcap and OUT/gt.npz; returns their paths. ``raw_only`` None = ``seq.config.raw_only``;
    ``given`` ("rgb" / "rgbd", see the module docstring) overrides it."""
    if raw_only is None:
        raw_only = seq.config.raw_only
    if given is not None and given not in GIVEN:
        from reisom_core.errors import ConfigError

        raise ConfigError(f"synth: given must be one of {GIVEN}, got {given!r}")

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    bag_path = out / INPUT_BAG
    prompt = synth_prompt(seq)
    with BagWriter(bag_path, compression=compression) as writer:
        if given is not None:
            _write_given(writer, seq, prompt, with_depth=given == "rgbd")
        elif raw_only:
            write_raw_frames(writer, seq.gt.stamps_s, seq.rgb, seq.depth_m, seq.gt.intrinsics, prompt=prompt,
                             prompt_frame=seq.prompt_frame)
        else:
            write_perception_sequence(writer, seq.perception, rgb=seq.rgb, depth=seq.depth_m, prompt=prompt,
                                      hand_model=seq.gt.hand_model)
    gt_path = save_gt(out / GT_FILE, seq.gt)
    return bag_path, gt_path


def _write_given(writer: BagWriter, seq: SynthSequence, prompt: SimpleNamespace, with_depth: bool) -> None:
    """Raw frames (with or without depth), the true mesh as the object model, the simulated hand estimates."""
    from reisom_core import topics as T
    from reisom_core.io import convert
    from reisom_core.io.sequence_bag import _stamps_ns

    g = seq.gt
    write_raw_frames(writer, g.stamps_s, seq.rgb, seq.depth_m if with_depth else None, g.intrinsics, prompt=prompt,
                     prompt_frame=seq.prompt_frame)
    stamps = _stamps_ns(g.stamps_s, "synthetic sequence")
    mesh = convert.ObjectMesh(np.asarray(g.obj_vertices), np.asarray(g.obj_faces), np.asarray(g.obj_vertex_colors),
                              g.object_name, f"given mesh ({g.object_name})")
    writer.add(T.OBJECT_MODEL.name, T.OBJECT_MODEL.msgtype, convert.object_model_to_msg(mesh, stamps[0]), stamps[0])
    hand = seq.perception.hand
    for t, stamp in enumerate(stamps):
        frame = convert.hand_frame_from_observations(hand, t, g.hand_model)
        writer.add(T.HAND_ESTIMATES.name, T.HAND_ESTIMATES.msgtype,
                   convert.hand_estimates_to_msg([frame], stamp, T.FRAME_CAMERA), stamp)
