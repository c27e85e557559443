"""FastHand equals HandModel.forward; the world frame; the config loads from YAML with the paper's values."""

import math

import numpy as np
import pytest
import torch

from reisom_core.configio import dump_yaml, load_yaml
from reisom_core.errors import ConfigError
from reisom_core.optim import ReconstructConfig, world_from_scene
from reisom_core.optim.fast_hand import FastHand, farthest_point_subset


def test_fast_hand_matches_the_hand_model(hand_model):
    torch.manual_seed(0)
    B = 7
    pose = torch.randn(B, 48) * 0.4
    transl = torch.randn(B, 3) * 0.1
    betas = torch.randn(10) * 0.5
    ref = hand_model(pose, betas, transl)
    ids = farthest_point_subset(hand_model.v_template, 300, hand_model.contact_vertex_ids)
    assert ids.numel() >= 300 and torch.isin(hand_model.contact_vertex_ids, ids).all()
    fast = FastHand(hand_model, betas, vertex_ids=ids)
    out = fast(pose, transl)
    assert torch.allclose(out.vertices, ref.vertices[:, ids], atol=2e-6)
    assert torch.allclose(out.joints, ref.joints, atol=2e-6)
    assert (fast.local_index[ids] == torch.arange(ids.numel())).all()
    # gradients flow to the pose and the translation
    pose.requires_grad_(True)
    fast(pose, transl).vertices.sum().backward()
    assert torch.isfinite(pose.grad).all() and pose.grad.abs().sum() > 0


def test_world_frame_from_table_plane():
    # camera 0.5 m above a table (z = 0 in the scene), looking down at 45 deg
    c, s = math.cos(math.radians(45)), math.sin(math.radians(45))
    T_scene_cam = np.eye(4)
    T_scene_cam[:3, :3] = np.stack([[1.0, 0, 0], [0, -s, -c], [0, c, -s]], 1)  # columns: cam x, y, z in scene
    T_scene_cam[:3, 3] = [0, -0.5, 0.5]
    rng = np.random.default_rng(0)
    table = np.c_[rng.uniform(-0.5, 0.5, (2000, 2)), rng.normal(scale=0.001, size=2000)]
    obj = np.array([0.05, 0.02, 0.04])
    T_world_scene, warnings = world_from_scene(T_scene_cam, obj, table)
    assert not warnings
    assert np.allclose(T_world_scene[:3, :3] @ [0, 0, 1.0], [0, 0, 1.0], atol=1e-2)  # z up = table normal
    assert np.allclose(T_world_scene[:3, :3] @ obj + T_world_scene[:3, 3], 0, atol=1e-9)  # object-centred
    _, warnings = world_from_scene(T_scene_cam, obj, None)
    assert any("no scene cloud" in w for w in warnings)


def test_config_paper_defaults_and_yaml(tmp_path):
    cfg = ReconstructConfig()
    i, g = cfg.interaction, cfg.grasping
    assert (i.lambda_con, i.lambda_sdf, i.lambda_sm, i.lambda_reg, i.steps, i.lr) == (2, 5, 1, 5, 8000, 5e-3)
    assert (g.lambda_sdf, g.lambda_sm, g.lambda_reg, g.steps, g.lr) == (2, 1, 5, 2000, 1e-2)
    assert (cfg.one_euro.f_min, cfg.one_euro.f_d, cfg.one_euro.beta) == (1.5, 1.0, 10.0)  # 0.01 per mm/s
    assert cfg.one_euro.beta_rotation == pytest.approx(0.01 * 180 / np.pi)  # 0.01 per degree/s
    path = tmp_path / "c.yaml"
    path.write_text(dump_yaml(cfg))
    back = load_yaml(ReconstructConfig, path, ["interaction.losses.sdf=false", "interaction.translation_only=true"])
    assert back.interaction.losses.sdf is False and back.interaction.translation_only is True
    assert back.stage_split == cfg.stage_split
    full = cfg.full_budget()
    assert not full.interaction.early_stop.enabled and cfg.interaction.early_stop.enabled
    with pytest.raises(ConfigError):
        load_yaml(ReconstructConfig, None, ["interaction.stpes=3"])
    with pytest.raises(ConfigError):
        load_yaml(ReconstructConfig, None, ["stage_split.m=0"])
