"""LeRobot v3.0 dataset (written with pyarrow/PyAV, validated by our loader against the format) and the
simulator replay folder."""

import json

import numpy as np
import pytest

from reisom_core.errors import InputError
from reisom_core.export import load_lerobot_dataset, read_mesh
from reisom_core.export.export_result import ExportOptions, export_result, hand_state
from reisom_core.io.export_source import load_export_source
from reisom_core.geometry import se3
from reisom_core.viz import read_video


def test_lerobot_dataset_loads_back(demo, tmp_path):
    out = tmp_path / "ds"
    report = export_result("lerobot", demo.result_dir, out, ExportOptions(bag=str(demo.bag), task="lift the cube"))
    ds = load_lerobot_dataset(report.paths["dataset"])
    T = demo.result.num_frames
    assert ds.num_frames == T and ds.tasks == ["lift the cube"] and ds.info["fps"] == 10
    assert ds.info["codebase_version"] == "v3.0"
    state, action = ds.data["observation.state"], ds.data["action"]
    assert state.shape == (T, 51) and action.shape == (T, 51)
    assert ds.info["features"]["observation.state"]["names"][:3] == ["wrist_x", "wrist_y", "wrist_z"]
    np.testing.assert_allclose(action[:-1], state[1:])  # action = next state
    expected, _ = hand_state(load_export_source(demo.result_dir, with_vertices=False))
    np.testing.assert_allclose(state, expected, atol=1e-6)  # float32 storage
    np.testing.assert_allclose(state[:, :3], demo.result.hand.joints[:, 0], atol=1e-6)  # wrist position
    np.testing.assert_array_equal(ds.data["timestamp"], (np.arange(T) / 10).astype(np.float32))
    key = "observation.images.camera"
    assert ds.video_frames[key] == T and ds.info["features"][key]["shape"] == [120, 160, 3]
    video = read_video(out / f"videos/{key}/chunk-000/file-000.mp4")
    assert video.shape == (T, 120, 160, 3)
    assert np.abs(video.astype(int) - demo.rgb.astype(int)).mean() < 6  # the input frames (lossy codec)
    stats = json.loads((out / "meta/stats.json").read_text())
    np.testing.assert_allclose(stats["observation.state"]["mean"], state.mean(0), atol=1e-5)
    assert np.array(stats[key]["mean"]).shape == (3, 1, 1)


def test_lerobot_with_robot_and_validation_errors(demo, tmp_path):
    pytest.importorskip("dex_retargeting", reason="dex-retargeting not installed")
    out = tmp_path / "ds_robot"
    try:
        report = export_result("lerobot", demo.result_dir, out,
                               ExportOptions(bag=str(demo.bag), task="lift", robot="inspire"))
    except Exception as exc:  # noqa: BLE001
        if "not found" in str(exc):
            pytest.skip(f"inspire URDF unavailable: {exc}")
        raise
    ds = load_lerobot_dataset(report.paths["dataset"])
    names = ds.info["features"]["observation.state"]["names"]
    assert ds.info["robot_type"] == "inspire" and len(names) == 6 + 12 and ds.data["action"].shape[1] == 18
    # Corrupt the data: the validator names the problem.
    info = json.loads((out / "meta/info.json").read_text())
    info["total_frames"] += 1
    (out / "meta/info.json").write_text(json.dumps(info))
    with pytest.raises(InputError, match="data rows"):
        load_lerobot_dataset(out)
    with pytest.raises(InputError, match="exists"):
        export_result("lerobot", demo.result_dir, out, ExportOptions(bag=str(demo.bag), task="lift"))
    with pytest.raises(InputError, match="--task"):
        export_result("lerobot", demo.result_dir, tmp_path / "x", ExportOptions(bag=str(demo.bag)))


def test_sim_replay_folder(demo, tmp_path):
    paths = export_result("sim", demo.result_dir, tmp_path / "sim").paths
    z = np.load(paths["npz"])
    j = json.loads(paths["json"].read_text())
    np.testing.assert_array_equal(np.array(j["pose_xyz_wxyz"]), z["pose_xyz_wxyz"])
    np.testing.assert_allclose(se3.pose7_to_T(z["pose_xyz_wxyz"]), demo.result.T_world_obj, atol=1e-12)
    v, f = read_mesh(paths["mesh"])
    np.testing.assert_allclose(v, demo.cube_vertices, atol=1e-6)
    # The support plane is the cube's bottom face at frame 0 (z = 0 here).
    np.testing.assert_allclose(z["support_plane"], [0, 0, 1, 0], atol=1e-9)
    assert int(z["grasp_frame"]) == demo.result.grasp_frame
    assert "pose_xyz_wxyz" in paths["readme"].read_text()
