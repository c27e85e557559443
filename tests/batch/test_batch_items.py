"""Batch items, manifests, content keys and done markers (no Ray, no ROS)."""

from __future__ import annotations

import json

import numpy as np
import pytest

from reisom_core.batch import (BatchItem, ItemOutcome, content_digest, default_item_id, done_key, item_key,
                               load_items, mark_done, read_manifest)
from reisom_core.batch.ledger import ITEM_MARKER
from reisom_core.errors import InputError


@pytest.fixture
def recordings(tmp_path):
    (tmp_path / "a").mkdir()
    (tmp_path / "a" / "input.mcap").write_bytes(b"A" * 100)
    (tmp_path / "a" / "gt.npz").write_bytes(b"gt")
    (tmp_path / "b.mcap").write_bytes(b"B" * 100)
    (tmp_path / "b.gt.npz").write_bytes(b"gt")
    (tmp_path / "frames").mkdir()
    (tmp_path / "frames" / "color_000000.jpg").write_bytes(b"jpg")
    (tmp_path / "mesh.obj").write_text("v 0 0 0\n")
    return tmp_path


def test_command_line_inputs_get_readable_unique_ids_and_their_ground_truth(recordings):
    items = load_items([recordings / "a" / "input.mcap", recordings / "b.mcap", recordings / "frames"])
    ids = [i.item_id for i in items]
    assert ids[0].startswith("a_input-") and ids[1].startswith("b-") and ids[2].startswith("frames-")
    assert len(set(ids)) == 3
    assert items[0].gt == (recordings / "a" / "gt.npz").resolve()
    assert items[1].gt == (recordings / "b.gt.npz").resolve()
    assert items[2].gt is None
    # the id depends on the absolute path only: stable across runs, different for a copy elsewhere
    assert default_item_id(recordings / "b.mcap") == ids[1]


def test_csv_manifest_resolves_paths_against_itself_and_maps_options_to_flags(recordings):
    manifest = recordings / "list.csv"
    manifest.write_text("input,id,side,mesh,box,set,task\n"
                        "a/input.mcap,first,left,mesh.obj,\"1,2,30,40\",interaction.steps=5;sdf_resolution=32,pour\n"
                        "# a comment line\n"
                        "b.mcap,,,,,,\n")
    items = read_manifest(manifest)
    assert [i.item_id for i in items][0] == "first" and items[1].item_id.startswith("b-")
    first = items[0]
    assert first.input == (recordings / "a" / "input.mcap").resolve() and first.task == "pour"
    flags = first.reconstruct_flags()
    assert flags[flags.index("--side") + 1] == "left"
    assert flags[flags.index("--mesh") + 1] == str((recordings / "mesh.obj").resolve())
    assert flags[flags.index("--box") + 1] == "1,2,30,40"
    assert [flags[i + 1] for i, f in enumerate(flags) if f == "--set"] == ["interaction.steps=5", "sdf_resolution=32"]
    assert items[1].reconstruct_flags() == []


def test_jsonl_manifest_and_errors_name_the_line(recordings):
    good = recordings / "list.jsonl"
    good.write_text(json.dumps({"input": "b.mcap", "set": ["grasping.steps=3"], "side": "right"}) + "\n\n")
    (item,) = read_manifest(good)
    assert item.overrides == ("grasping.steps=3",) and item.options == {"side": "right"}
    cases = {
        '{"input": "missing.mcap"}': "list.jsonl:1: input 'missing.mcap' not found",
        '{"input": "b.mcap", "colour": 1}': "unknown column(s) colour",
        '{"input": "b.mcap", "side": "both"}': "side must be left, right or auto",
        '[1, 2]': "not a JSON object",
        '{"input": "b.mcap", "id": "../escape"}': "may only use letters",
        '{"input": "b.mcap", "set": "nokey"}': "KEY=VALUE",
    }
    for line, message in cases.items():
        good.write_text(line + "\n")
        with pytest.raises(InputError, match=message.replace("(", r"\(").replace(")", r"\)")):
            read_manifest(good)


def test_duplicate_ids_and_missing_inputs_are_refused_before_anything_runs(recordings):
    manifest = recordings / "dup.csv"
    manifest.write_text("input,id\nb.mcap,x\na/input.mcap,x\n")
    with pytest.raises(InputError, match="two items share the id 'x'"):
        load_items([manifest])
    with pytest.raises(InputError, match="batch input not found: nope.mcap"):
        load_items(["nope.mcap"])
    (recordings / "empty.csv").write_text("input\n")
    with pytest.raises(InputError, match="names no recording"):
        load_items([recordings / "empty.csv"])
    (recordings / "nohead.csv").write_text("b.mcap\n")
    with pytest.raises(InputError, match="header naming an 'input' column"):
        load_items([recordings / "nohead.csv"])


def test_content_key_changes_with_bytes_options_config_and_version(recordings):
    bag = recordings / "b.mcap"
    d0 = content_digest(bag)
    assert content_digest(recordings / "frames") != content_digest(recordings / "a")
    k0 = item_key(d0, {"flags": []}, {"args": []}, "1")
    assert k0 == item_key(d0, {"flags": []}, {"args": []}, "1")
    assert k0 != item_key(d0, {"flags": ["--side", "left"]}, {"args": []}, "1")
    assert k0 != item_key(d0, {"flags": []}, {"args": ["--set", "a=1"]}, "1")
    assert k0 != item_key(d0, {"flags": []}, {"args": []}, "2")
    bag.write_bytes(b"B" * 99 + b"C")
    assert content_digest(bag) != d0
    folder_digest = content_digest(recordings / "frames")
    (recordings / "frames" / "color_000001.jpg").write_bytes(b"jpg")
    assert content_digest(recordings / "frames") != folder_digest


def test_only_a_complete_marked_folder_counts_as_done(tmp_path):
    folder = tmp_path / "item"
    folder.mkdir()
    outcome = ItemOutcome("item", "in.mcap", "done", frames=3)
    assert done_key(folder) is None  # nothing there
    (folder / "trajectory.npz").write_bytes(b"x")
    mark_done(folder, "k1", outcome)
    assert done_key(folder) is None  # summary.json missing: a partial result
    (folder / "summary.json").write_text("{}")
    assert done_key(folder) == "k1"
    (folder / ITEM_MARKER).write_text("{not json")
    assert done_key(folder) is None  # a torn marker never counts


def test_batch_item_json_roundtrip():
    item = BatchItem("x", __import__("pathlib").Path("/data/x.mcap"), options={"side": "left"})
    doc = item.to_json()
    assert doc["id"] == "x" and doc["options"] == {"side": "left"} and doc["gt"] is None
    o = ItemOutcome("x", "/data/x.mcap", "failed", message="m", metrics={"reisom": {"mpjpe_mm": np.float64(1.0)}})
    assert ItemOutcome.from_json({**o.to_json(), "unknown_future_field": 1}).message == "m"


def test_dataset_view_and_rgb_only_columns(recordings):
    manifest = recordings / "views.jsonl"
    manifest.write_text(json.dumps({"input": "frames", "id": "v1", "camera": "840412060917", "no_depth": "true",
                                    "mesh": "ycb:002_master_chef_can", "max_frames": 20}) + "\n"
                        + json.dumps({"input": "frames", "id": "v2", "no_depth": "no"}) + "\n")
    v1, v2 = read_manifest(manifest)
    flags = v1.reconstruct_flags()
    assert flags[flags.index("--camera") + 1] == "840412060917" and "--no-depth" in flags
    assert flags[flags.index("--mesh") + 1] == "ycb:002_master_chef_can"  # a catalogue name, not a file
    assert flags[flags.index("--max-frames") + 1] == "20"
    assert v2.reconstruct_flags() == []
    manifest.write_text(json.dumps({"input": "frames", "no_depth": "maybe"}) + "\n")
    with pytest.raises(InputError, match="no_depth must be true or false"):
        read_manifest(manifest)
