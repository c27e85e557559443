"""npz/json trajectory exports: round trips, agreement with the result, the wrist-frame convention, schema docs."""

from pathlib import Path

import numpy as np
import pytest
import torch

from reisom_core.errors import InputError
from reisom_core.export import read_mesh, read_trajectory, schema_markdown, wrist_pose_from_joints
from reisom_core.export.export_result import ExportOptions, export_result
from reisom_core.export.trajectory_file import FIELDS
from reisom_core.geometry import se3
from reisom_core.hand import MANO21_TO_MEDIAPIPE, load_hand_model

REPO = Path(__file__).resolve().parents[2]


def _equal(a: dict, b: dict) -> None:
    assert sorted(a) == sorted(b)
    for k in a:
        assert a[k].shape == b[k].shape, k
        if a[k].dtype.kind == "f":
            np.testing.assert_array_equal(a[k], b[k], err_msg=k)
        else:
            assert np.array_equal(a[k], b[k]), k


def test_npz_and_json_round_trip_equal(demo, tmp_path):
    npz = export_result("npz", demo.result_dir, tmp_path / "t.npz", ExportOptions(vertices=True)).paths
    js = export_result("json", demo.result_dir, tmp_path / "t.json", ExportOptions(vertices=True)).paths
    a, b = read_trajectory(npz["trajectory"]), read_trajectory(js["trajectory"])
    _equal(a, b)  # json float64 text round-trips exactly
    for name in ("schema_md",):
        assert npz[name].read_text() == schema_markdown()
    assert js["schema_json"].is_file()
    # The export carries the result's values (float32 in trajectory.npz -> float64 here, exactly).
    res = demo.result
    np.testing.assert_array_equal(a["hand_pose"], res.hand.hand_pose.astype(np.float32).astype(np.float64))
    np.testing.assert_array_equal(a["T_world_obj"], res.T_world_obj)
    np.testing.assert_array_equal(a["T_world_cam"], res.T_world_cam)
    np.testing.assert_array_equal(a["stamps_s"], res.stamps_s)
    assert int(a["grasp_frame"]) == res.grasp_frame and list(a["observed"]) == list(res.observed)
    np.testing.assert_allclose(a["joints_world"], res.hand.joints[:, MANO21_TO_MEDIAPIPE], atol=1e-6)
    assert a["vertices_world"].shape[0] == res.num_frames and a["hand_faces"].shape[1] == 3
    # Re-posing the exported MANO parameters gives the exported vertices and joints.
    model = load_hand_model("right", kind=str(a["hand_model"]))
    with torch.no_grad():
        out = model(torch.as_tensor(a["hand_pose"]), torch.as_tensor(a["betas"]), torch.as_tensor(a["transl"]))
    np.testing.assert_allclose(out.vertices.numpy(), a["vertices_world"], atol=1e-5)
    np.testing.assert_allclose(out.joints.numpy()[:, MANO21_TO_MEDIAPIPE], a["joints_world"], atol=1e-5)
    # The object mesh reference resolves beside the file and is the result's mesh.
    v, f = read_mesh(npz["trajectory"].parent / str(a["object_mesh"]))
    np.testing.assert_allclose(v, demo.cube_vertices, atol=1e-6)
    assert np.array_equal(f, demo.cube_faces)
    # Every required field of the schema is present; K matches the camera.
    assert {f.name for f in FIELDS if not f.optional} <= set(a)
    np.testing.assert_allclose(a["root_joint_rest"], model.root_joint(torch.zeros(10)).numpy(), atol=1e-6)
    np.testing.assert_allclose(a["K"], demo.sequence.intrinsics.K)


def test_wrist_frame_convention(demo, tmp_path):
    a = read_trajectory(export_result("npz", demo.result_dir, tmp_path / "w.npz").paths["trajectory"])
    T = a["T_world_wrist"]
    j = a["joints_world"]  # MediaPipe order
    R = T[:, :3, :3]
    np.testing.assert_allclose(R.transpose(0, 2, 1) @ R, np.broadcast_to(np.eye(3), R.shape), atol=1e-9)
    np.testing.assert_allclose(np.linalg.det(R), 1.0, atol=1e-9)
    np.testing.assert_allclose(T[:, :3, 3], j[:, 0], atol=1e-12)  # origin = wrist
    to_mid = j[:, 9] - j[:, 0]
    np.testing.assert_allclose(R[:, :, 2], to_mid / np.linalg.norm(to_mid, axis=1, keepdims=True), atol=1e-9)
    # y: pinky side -> thumb side (right hand); x: out of the palm, toward where the fingers curl.
    assert np.all(np.einsum("ti,ti->t", R[:, :, 1], j[:, 5] - j[:, 17]) > 0)
    assert np.all(np.einsum("ti,ti->t", R[:, :, 1], j[:, 1] - j[:, 0]) > 0)  # thumb CMC on +y
    curl = j[-1, 8] - j[-1, 5]  # index tip relative to its MCP, fingers flexed at the last frame
    assert curl @ R[-1, :, 0] > 0
    # T_world_wrist = T_world_mano_root @ T_mano_root_wrist with one constant offset.
    np.testing.assert_allclose(a["T_world_mano_root"] @ a["T_mano_root_wrist"], T, atol=1e-6)


def test_wrist_frame_left_hand_mirrors_y():
    right, left = load_hand_model("right", kind="open"), load_hand_model("left", kind="open")
    pose = torch.zeros(1, 48, dtype=torch.float64)
    with torch.no_grad():
        jr = right(pose).joints.double().numpy()
        jl = left(pose).joints.double().numpy()
    for side, j in (("right", jr), ("left", jl)):
        T = wrist_pose_from_joints(j, side)
        local = np.asarray(se3.transform_points(se3.invert_T(T[0]), j[0]))
        thumb_y, pinky_y = local[13, 1], local[7, 1]  # MANO21: 13 thumb CMC, 7 pinky MCP
        assert (thumb_y > 0 > pinky_y) if side == "right" else (thumb_y < 0 < pinky_y)
        assert local[4, 2] > 0 and abs(local[4, 0]) < 1e-9 and abs(local[4, 1]) < 1e-9  # middle MCP on +z


def test_docs_schema_is_current():
    doc = REPO / "docs" / "export_schema.md"
    assert doc.read_text() == schema_markdown(), "regenerate docs/export_schema.md from schema_markdown()"


def test_read_trajectory_errors(tmp_path):
    bad = tmp_path / "x.json"
    bad.write_text('{"format": "other"}')
    with pytest.raises(InputError, match="not a reisom.trajectory"):
        read_trajectory(bad)
    with pytest.raises(InputError, match="not found"):
        read_trajectory(tmp_path / "missing.npz")
    with pytest.raises(InputError, match="result directory not found"):
        export_result("npz", tmp_path / "nope", tmp_path / "o.npz")


def test_cli_export_and_render(demo, tmp_path, capsys):
    from reisom_nodes.cli.main import main

    assert main(["export", "json", str(demo.result_dir), "--out", str(tmp_path / "cli.json")]) == 0
    assert (tmp_path / "cli.json").is_file() and (tmp_path / "cli.schema.md").is_file()
    assert main(["export", "npz", str(tmp_path / "missing"), "--out", str(tmp_path / "x.npz")]) == 2
    assert "result directory not found" in capsys.readouterr().err
    assert main(["render", str(demo.result_dir), "--bag", str(demo.bag), "--out", str(tmp_path / "pv")]) == 0
    assert (tmp_path / "pv" / "overlay.mp4").is_file() and (tmp_path / "pv" / "freeview_side.png").is_file()
