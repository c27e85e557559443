"""Ground-truth invariants of generated sequences: determinism, depth back-projection, grasp contact and
penetration, rigid hand-object transport, visibility flags, gt.npz round trip."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from reisom_core.errors import InputError
from reisom_core.geometry.sdf import MeshDistance
from reisom_core.synth import generate_sequence, load_gt, save_gt
from reisom_core.synth.hand_estimates import hand_forward
from reisom_core.synth.sequence import ID_HAND, ID_OBJECT


def _gt_hand(hand_model, gt):
    v, _ = hand_forward(hand_model, gt.hand_pose, gt.betas, gt.transl)
    return v


def test_same_seed_same_arrays(small_seq, small_seq_again):
    again = small_seq_again
    np.testing.assert_array_equal(again.rgb, small_seq.rgb)
    np.testing.assert_array_equal(again.depth_m, small_seq.depth_m)
    np.testing.assert_array_equal(again.gt.hand_pose, small_seq.gt.hand_pose)
    np.testing.assert_array_equal(again.gt.T_world_obj, small_seq.gt.T_world_obj)
    np.testing.assert_array_equal(again.perception.hand.transl_cam, small_seq.perception.hand.transl_cam)
    np.testing.assert_array_equal(again.perception.obj.T_cam_obj, small_seq.perception.obj.T_cam_obj)
    np.testing.assert_array_equal(again.perception.scene_points, small_seq.perception.scene_points)


def test_other_seed_differs(hand_model, small_config, small_seq):
    from dataclasses import replace

    cheap = replace(small_config, frames=12, width=48, height=36)
    other = generate_sequence(replace(cheap, seed=small_config.seed + 1), hand_model=hand_model)
    assert not np.array_equal(other.gt.T_world_cam[0], small_seq.gt.T_world_cam[0])
    assert not np.array_equal(other.gt.hand_pose[-1], small_seq.gt.hand_pose[-1])


@pytest.mark.parametrize("which", ["small_seq", "moving_seq"])
def test_depth_backprojects_onto_meshes(request, hand_model, which):
    seq = request.getfixturevalue(which)
    gt = seq.gt
    K = gt.intrinsics
    obj_dist = MeshDistance(gt.obj_vertices, gt.obj_faces)
    hand_v = _gt_hand(hand_model, gt)
    checked = 0
    for t in range(gt.num_frames):
        T_world_cam = gt.T_world_cam[t]
        for mesh_id in (ID_OBJECT, ID_HAND):
            vv, uu = np.nonzero(seq.object_mask[t] if mesh_id == ID_OBJECT else seq.hand_mask[t])
            if len(uu) == 0:
                continue
            z = seq.depth_m[t, vv, uu].astype(np.float64)
            p_cam = np.stack([(uu - K.cx) / K.fx * z, (vv - K.cy) / K.fy * z, z], -1)
            p_world = p_cam @ T_world_cam[:3, :3].T + T_world_cam[:3, 3]
            if mesh_id == ID_OBJECT:
                T_obj_world = np.linalg.inv(gt.T_world_obj[t])
                d = obj_dist.unsigned(p_world @ T_obj_world[:3, :3].T + T_obj_world[:3, 3])
            else:
                closed_v, closed_f = hand_model.closed_mesh(torch.as_tensor(hand_v[t:t + 1], dtype=torch.float32))
                d = MeshDistance(closed_v[0].numpy(), closed_f.numpy()).unsigned(p_world)
            assert d.max() < 1e-3, f"frame {t} mesh {mesh_id}: {d.max() * 1e3:.3f} mm"
            checked += len(d)
    assert checked > 100
    assert (seq.depth_m[~(seq.object_mask | seq.hand_mask)] >= 0).all()


def test_grasp_no_penetration_and_contact(hand_model, small_seq):
    gt = small_seq.gt
    hand_v = _gt_hand(hand_model, gt)
    dist = MeshDistance(gt.obj_vertices, gt.obj_faces)
    cand = hand_model.contact_vertex_ids.numpy()
    zone = hand_model.contact_zone_of_candidate.numpy()
    for t in range(gt.grasp_frame, gt.num_frames):
        if gt.stage[t] == 0:
            continue
        T_obj_world = np.linalg.inv(gt.T_world_obj[t])
        v_obj = hand_v[t] @ T_obj_world[:3, :3].T + T_obj_world[:3, 3]
        sd = dist.signed(v_obj)
        assert sd.min() >= -1e-3, f"frame {t}: penetration {sd.min() * 1e3:.2f} mm"
    g = gt.grasp_frame
    T_obj_world = np.linalg.inv(gt.T_world_obj[g])
    sd = dist.signed(hand_v[g] @ T_obj_world[:3, :3].T + T_obj_world[:3, 3])
    fingers = [np.abs(sd[cand[zone == z]]).min() for z in (1, 2, 3, 4, 5)]
    assert sum(f <= 3e-3 for f in fingers) >= 3, np.round(np.array(fingers) * 1e3, 2)
    # The table is not penetrated either.
    table_z = gt.obj_vertices[:, 2].min()  # the object rests on the table in frame 0 (yaw-only pose)
    assert hand_v[:, :, 2].min() >= table_z - 1e-3


def test_hand_rigid_with_object_while_grasped(hand_model, small_seq):
    gt = small_seq.gt
    hand_v = _gt_hand(hand_model, gt)
    rel = []
    for t in range(gt.grasp_frame, gt.num_frames):
        T_obj_world = np.linalg.inv(gt.T_world_obj[t])
        rel.append(hand_v[t] @ T_obj_world[:3, :3].T + T_obj_world[:3, 3])
    rel = np.stack(rel)
    moved = np.linalg.norm(gt.T_world_obj[-1, :3, 3] - gt.T_world_obj[gt.grasp_frame, :3, 3])
    assert moved > 0.05  # the object really is carried
    # Rigid until release: frames where the fingers are unchanged relative to the object.
    rigid = np.linalg.norm(rel - rel[0], axis=-1).max(-1)
    n_rigid = int(np.argmax(rigid > 1e-4)) if (rigid > 1e-4).any() else len(rigid)
    assert n_rigid >= 0.5 * (gt.num_frames - gt.grasp_frame)
    assert rigid[:n_rigid].max() < 1e-4


def test_object_static_before_grasp(small_seq):
    gt = small_seq.gt
    T0 = gt.T_world_obj[0]
    for t in range(gt.grasp_frame + 1):
        np.testing.assert_allclose(gt.T_world_obj[t], T0, atol=1e-12)
    np.testing.assert_allclose(T0[:3, 3], 0.0, atol=1e-12)  # world = object-centred


def test_visibility_matches_projection(hand_model, small_seq, moving_seq):
    from reisom_core.geometry.camera import in_image, project

    for seq in (small_seq, moving_seq):
        gt = seq.gt
        hand_v = _gt_hand(hand_model, gt)
        for t in range(gt.num_frames):
            T_cam_world = np.linalg.inv(gt.T_world_cam[t])
            p = hand_v[t] @ T_cam_world[:3, :3].T + T_cam_world[:3, 3]
            uv, z = project(p, gt.intrinsics)
            frac = float(np.mean(in_image(np.asarray(uv), np.asarray(z), gt.intrinsics)))
            assert gt.visible[t] == (frac >= 0.5), f"frame {t}: fraction {frac}"
            if gt.visible[t]:
                assert seq.hand_mask[t].sum() > 0
        assert not gt.visible[0], "the hand must start outside the view"
        assert gt.visible.any()
        assert not seq.perception.hand.valid[~gt.visible].any()


def test_gt_roundtrip(tmp_path, small_seq):
    path = save_gt(tmp_path / "gt.npz", small_seq.gt)
    back = load_gt(path)
    for name, value in vars(small_seq.gt).items():
        other = getattr(back, name)
        if isinstance(value, np.ndarray):
            np.testing.assert_array_equal(other, value, err_msg=name)
        else:
            assert other == value, name
    assert not list(tmp_path.glob("*.tmp*"))
    with pytest.raises(InputError, match="not found"):
        load_gt(tmp_path / "missing.npz")


@pytest.mark.parametrize("name", ["sample", "hoi4d_mug_raw"])
def test_committed_sample_bags_match_the_current_hand_model(hand_model, name):
    """The sample ground truth was made with today's open hand; regenerate bags/ (bags/README.md) if this fails."""
    from pathlib import Path

    path = Path(__file__).resolve().parents[2] / "bags" / f"{name}.gt.npz"
    if not path.is_file():
        pytest.skip(f"{path} not present")
    gt = load_gt(path)
    if gt.hand_model != hand_model.name:
        pytest.skip(f"{path} was made with the {gt.hand_model} hand")
    _, joints = hand_forward(hand_model, gt.hand_pose, gt.betas, gt.transl)
    err = np.abs(joints - gt.joints_world).max()
    assert err < 1e-5, f"{path}: joints differ by {err * 1e3:.3f} mm from the current hand model: regenerate bags/"
