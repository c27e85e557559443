"""Result directory files (trajectory.npz + summary.json) and atomic writes."""

from __future__ import annotations

import json

import numpy as np
import pytest
from io_testdata import result, sequence

from reisom_core.errors import InputError
from reisom_core.io import atomic_open, atomic_write_json, atomic_write_npz
from reisom_core.io.results import load_result, write_result_dir


def test_result_dir_round_trip(tmp_path):
    seq = sequence()
    res = result(seq)
    npz, summary = write_result_dir(tmp_path / "out", res, seq, {"optim": {"lr": 0.01}}, {"input": "x.mcap"})
    assert sorted(p.name for p in (tmp_path / "out").iterdir()) == ["summary.json", "trajectory.npz"]
    loaded = load_result(tmp_path / "out")
    r = loaded.result
    np.testing.assert_array_equal(r.stamps_s, res.stamps_s)
    np.testing.assert_array_equal(r.hand.hand_pose, res.hand.hand_pose)
    np.testing.assert_array_equal(r.hand.transl, res.hand.transl)
    np.testing.assert_array_equal(r.hand.betas, res.hand.betas)
    np.testing.assert_array_equal(r.hand.joints, res.hand.joints)
    np.testing.assert_array_equal(r.T_world_obj, res.T_world_obj)
    np.testing.assert_array_equal(r.T_world_cam, res.T_world_cam)
    np.testing.assert_array_equal(r.T_world_scene, res.T_world_scene)
    np.testing.assert_array_equal(r.stage, res.stage)
    np.testing.assert_array_equal(r.observed, res.observed)
    assert r.grasp_frame == 3 and r.hand_model == "open" and r.hand.side == "right"
    assert r.losses == res.losses and r.timings_s == res.timings_s and r.warnings == res.warnings
    assert loaded.intrinsics == seq.intrinsics and loaded.object_id == "box"
    np.testing.assert_array_equal(loaded.object_vertices_obj, seq.obj.vertices_obj)
    np.testing.assert_array_equal(loaded.object_faces, seq.obj.faces)
    np.testing.assert_array_equal(loaded.T_scene_cam, seq.T_scene_cam)
    np.testing.assert_allclose(loaded.input_hand.hand_pose, seq.hand.hand_pose, rtol=1e-6)
    np.testing.assert_array_equal(loaded.input_hand.valid, seq.hand.valid)
    s = json.loads(summary.read_text())
    assert s["config"] == {"optim": {"lr": 0.01}} and s["extra"] == {"input": "x.mcap"}
    assert s["grasp_frame"] == 3 and s["grasp_stamp_s"] == pytest.approx(res.stamps_s[3]) and s["num_frames"] == 8
    with np.load(npz) as data:
        assert int(data["schema_version"]) == 1 and data["joints_world"].shape == (8, 21, 3)
        assert data["image_size"].tolist() == [64, 48] and int(data["grasp_frame"]) == 3


def test_result_without_grasp(tmp_path):
    seq = sequence()
    res = result(seq)
    res.grasp_frame = None
    write_result_dir(tmp_path, res, seq)
    loaded = load_result(tmp_path)
    assert loaded.result.grasp_frame is None and loaded.summary["grasp_frame"] is None


def test_result_frame_count_mismatch(tmp_path):
    seq = sequence()
    res = result(seq)
    res.stamps_s = res.stamps_s[:5]
    with pytest.raises(InputError, match="5 frames"):
        write_result_dir(tmp_path, res, seq)
    assert list(tmp_path.iterdir()) == []


def test_load_result_errors(tmp_path):
    with pytest.raises(InputError, match="not found"):
        load_result(tmp_path / "nothing")
    seq = sequence()
    write_result_dir(tmp_path, result(seq), seq)
    (tmp_path / "summary.json").write_text("{not json")
    with pytest.raises(InputError, match="corrupt result file .*summary.json"):
        load_result(tmp_path)
    write_result_dir(tmp_path, result(seq), seq)
    data = (tmp_path / "trajectory.npz").read_bytes()
    (tmp_path / "trajectory.npz").write_bytes(data[: len(data) // 2])
    with pytest.raises(InputError, match="corrupt result file .*trajectory.npz"):
        load_result(tmp_path)
    (tmp_path / "trajectory.npz").unlink()
    with pytest.raises(InputError, match="result file missing: .*trajectory.npz"):
        load_result(tmp_path)
    arrays = {"schema_version": np.int64(1), "stamps_s": np.zeros(3)}
    atomic_write_npz(tmp_path / "trajectory.npz", **arrays)
    with pytest.raises(InputError, match="missing key 'hand_pose'"):
        load_result(tmp_path)


def test_atomic_helpers(tmp_path):
    target = tmp_path / "sub" / "f.json"
    atomic_write_json(target, {"a": np.float32(1.5), "b": np.arange(3), "c": tmp_path})
    assert json.loads(target.read_text()) == {"a": 1.5, "b": [0, 1, 2], "c": str(tmp_path)}
    with pytest.raises(ValueError):
        with atomic_open(target) as stream:
            stream.write(b"partial")
            raise ValueError("boom")
    assert json.loads(target.read_text())["a"] == 1.5  # old content intact
    assert sorted(p.name for p in target.parent.iterdir()) == ["f.json"]  # no temp file left
    with pytest.raises(TypeError):
        atomic_write_json(tmp_path / "g.json", {"x": object()})
    assert not (tmp_path / "g.json").exists() and not list(tmp_path.glob(".g.json*"))


def test_joints_world_from_the_hand_model_when_the_result_has_none(tmp_path):
    torch = pytest.importorskip("torch")
    from reisom_core.hand import load_hand_model

    seq = sequence()
    res = result(seq, joints=False)
    res.hand.hand_pose = res.hand.hand_pose * 0.1
    write_result_dir(tmp_path, res, seq)
    joints = load_result(tmp_path).result.hand.joints
    model = load_hand_model(side="right", kind="open")
    with torch.no_grad():
        expected = model(torch.as_tensor(res.hand.hand_pose), torch.as_tensor(res.hand.betas),
                         torch.as_tensor(res.hand.transl)).joints.numpy()
    assert joints.shape == (8, 21, 3)
    np.testing.assert_allclose(joints, expected, atol=1e-6)
