"""Shared small synthetic sequences for the synth tests (generated once per session)."""

from __future__ import annotations

import pytest
import torch

from reisom_core.hand import load_hand_model
from reisom_core.synth import SynthConfig, generate_sequence

SMALL = dict(width=96, height=72, frames=18, seed=7, object="ycb:025_mug", task="move")


@pytest.fixture(scope="session")
def hand_model():
    torch.set_num_threads(1)
    return load_hand_model("right", kind="open")


@pytest.fixture(scope="session")
def small_config() -> SynthConfig:
    return SynthConfig(**SMALL)


@pytest.fixture(scope="session")
def small_seq(hand_model, small_config):
    return generate_sequence(small_config, hand_model=hand_model)


@pytest.fixture(scope="session")
def moving_seq(hand_model):
    cfg = SynthConfig(width=96, height=72, frames=16, seed=11, object="box", profile="hoi4d", task="pour")
    return generate_sequence(cfg, hand_model=hand_model)


@pytest.fixture(scope="session")
def small_seq_again(hand_model, small_config):
    """The same config generated a second time (determinism checks)."""
    return generate_sequence(small_config, hand_model=hand_model)
