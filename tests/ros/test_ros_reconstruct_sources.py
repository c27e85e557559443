"""``reisom reconstruct`` / ``perceive`` take any SRC ``reisom import`` reads: a rosbag2 folder (metadata.yaml +
one .mcap) runs as the bag inside it (previews included), a folder that is not one bag stops before any node
starts, an image folder is imported into the run first and the mask stage runs on it, and the import's record
(source, calibration origin, prompt, side) reaches summary.json."""

from __future__ import annotations

import json
import shutil

import cv2
import numpy as np
import pytest

from cli_helpers import FAST_OPTIMIZER, reisom, write_small_synth

pytestmark = [pytest.mark.ros, pytest.mark.slow]


@pytest.fixture(scope="module")
def synth_seq(tmp_path_factory):
    out = tmp_path_factory.mktemp("synth")
    seq = write_small_synth(out, seed=2)
    return out, seq


def test_rosbag2_folder_runs_as_its_bag_with_previews(synth_seq, tmp_path):
    synth_dir, _ = synth_seq
    folder = tmp_path / "input"
    folder.mkdir()
    shutil.copy(synth_dir / "input.mcap", folder / "input.mcap")
    (folder / "metadata.yaml").write_text("rosbag2_bagfile_information:\n  version: 9\n  storage_identifier: mcap\n")
    out = tmp_path / "res"
    proc = reisom("reconstruct", str(folder), "--out", str(out), "--side", "right", *FAST_OPTIMIZER)
    assert proc.returncode == 0, proc.stderr[-3000:]
    summary = json.loads((out / "summary.json").read_text())
    assert summary["extra"]["input_bag"] == str(folder / "input.mcap")
    assert summary["extra"]["input"]["imported"] is False and summary["side"] == "right"
    assert (out / "preview").is_dir() and any((out / "preview").iterdir())


def test_folder_that_is_not_one_bag_fails_before_the_graph(synth_seq, tmp_path):
    synth_dir, _ = synth_seq
    folder = tmp_path / "two"
    folder.mkdir()
    for name in ("a.mcap", "b.mcap"):
        shutil.copy(synth_dir / "input.mcap", folder / name)
    out = tmp_path / "res"
    proc = reisom("reconstruct", str(folder), "--out", str(out), *FAST_OPTIMIZER, timeout=60)
    assert proc.returncode == 2 and "holds 2 bag files (a.mcap, b.mcap)" in proc.stderr, proc.stderr[-2000:]
    assert "Traceback" not in proc.stderr and "perception" not in proc.stderr  # nothing ran
    assert not out.exists() and not list(tmp_path.glob(".res.*"))


def test_perceive_on_an_image_folder_imports_then_runs_the_mask_stage_from_a_mask_prompt(synth_seq, tmp_path):
    from reisom_core.io import BagReader, convert

    _, seq = synth_seq
    folder = tmp_path / "frames"
    folder.mkdir()
    for t in range(seq.gt.num_frames):
        cv2.imwrite(str(folder / f"color_{t:04d}.png"), cv2.cvtColor(seq.rgb[t], cv2.COLOR_RGB2BGR))
        cv2.imwrite(str(folder / f"depth_{t:04d}.png"), np.round(seq.depth_m[t] * 1000).astype(np.uint16))
    K = seq.gt.intrinsics
    cv2.imwrite(str(tmp_path / "prompt.png"), seq.object_mask[seq.prompt_frame].astype(np.uint8) * 255)
    out = tmp_path / "perception.mcap"
    proc = reisom("perceive", str(folder), "--out", str(out), "--stages", "mask", "--fps", "30",
                  "--intrinsics", f"{K.fx},{K.fy},{K.cx},{K.cy}", "--mask", str(tmp_path / "prompt.png"),
                  "--prompt-frame", str(seq.prompt_frame))
    assert proc.returncode == 0, proc.stderr[-3000:]
    with BagReader(out) as reader:
        masks = [convert.msg_to_mask(m) for _, _, m in reader.messages("/reisom/object/mask")]
    assert len(masks) == seq.gt.num_frames
    # the mask prompt reached the tracker through /reisom/prompt/mask: its first mask is the prompt itself
    np.testing.assert_array_equal(masks[seq.prompt_frame], seq.object_mask[seq.prompt_frame])
    t = seq.prompt_frame + 1
    inter = (masks[t] & seq.object_mask[t]).sum()
    union = (masks[t] | seq.object_mask[t]).sum()
    assert inter / union > 0.5  # the prompted object is tracked on the imported frames
    from reisom_core.io.importers import read_import_metadata

    record = read_import_metadata(out)  # how the input was made travels with the perception bag
    assert record["kind"] == "folder" and record["intrinsics_origin"] == "flag" and record["prompt"]["mask"]
    assert not list(tmp_path.glob(".perception.mcap.*"))


def test_rgb_only_bag_stages_take_the_scene_stages_estimated_depth(synth_seq, tmp_path):
    """An RGB-only bag with the scene stage's output recorded (poses + /reisom/scene/depth, as ``reisom perceive
    --backend scene=spatracker_v2`` writes it on a GPU machine): the mask and object-pose stages run here on
    the estimated depth (no sensor depth anywhere); without it the run is refused up front."""
    from reisom_core import topics as T
    from reisom_core.io import BagReader, BagWriter, convert

    synth_dir, seq = synth_seq
    bag = tmp_path / "rgb_only.mcap"
    drop = {T.DEPTH.name, T.OBJECT_MASK.name, T.OBJECT_POSE.name}
    with BagReader(synth_dir / "input.mcap") as reader, BagWriter(bag) as writer:
        rgb_stamps = []
        for raw in reader.raw_messages():
            if raw.topic in drop:
                continue
            writer.add(raw.topic, raw.msgtype, raw.data, raw.stamp_ns)
            if raw.topic == T.RGB.name:
                rgb_stamps.append(raw.stamp_ns)
        for t, stamp in enumerate(rgb_stamps):  # the depth a depth-estimating scene backend would publish
            writer.add(T.ESTIMATED_DEPTH.name, T.ESTIMATED_DEPTH.msgtype,
                       convert.depth_to_msg(seq.depth_m[t], stamp), stamp)
    out = tmp_path / "perception.mcap"
    proc = reisom("perceive", str(bag), "--out", str(out), "--stages", "mask,object_pose", "--in-process")
    assert proc.returncode == 0, proc.stderr[-3000:]
    with BagReader(out) as reader:
        masks = [convert.msg_to_mask(m) for _, _, m in reader.messages(T.OBJECT_MASK.name)]
        poses = [convert.pose_stamped_to_T(m) for _, _, m in reader.messages(T.OBJECT_POSE.name)]
    n = seq.gt.num_frames
    assert len(masks) == len(poses) == n
    t = n - 1
    iou = (masks[t] & seq.object_mask[t]).sum() / (masks[t] | seq.object_mask[t]).sum()
    assert iou > 0.5
    assert sum(np.isfinite(P).all() for P in poses[seq.prompt_frame:]) >= (n - seq.prompt_frame) // 2
    # the same bag without the estimated depth and without the mesh: the CPU RGB-only default needs the mesh (it
    # cannot fuse one without depth), refused before the graph
    bare = tmp_path / "bare.mcap"
    with BagReader(bag) as reader, BagWriter(bare) as writer:
        for raw in reader.raw_messages():
            if raw.topic not in (T.ESTIMATED_DEPTH.name, T.TF.name, T.SCENE_CLOUD.name, T.OBJECT_MODEL.name):
                writer.add(raw.topic, raw.msgtype, raw.data, raw.stamp_ns)
    proc = reisom("reconstruct", str(bare), "--out", str(tmp_path / "res"), timeout=60)
    assert proc.returncode == 2 and "no object mesh" in proc.stderr and "--mesh" in proc.stderr, \
        proc.stderr[-2000:]
    assert "perception" not in proc.stderr  # nothing ran
