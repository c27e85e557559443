"""Fixtures for the hand tests: a folder with fake MANO_RIGHT.pkl / MANO_LEFT.pkl (see hand_fake_mano)."""

from __future__ import annotations

from pathlib import Path

import pytest

from hand_fake_mano import make_fake_mano, write_fake_mano_pkl


@pytest.fixture(scope="session")
def fake_mano_dir(tmp_path_factory) -> Path:
    d = tmp_path_factory.mktemp("mano")
    write_fake_mano_pkl(d / "MANO_RIGHT.pkl", make_fake_mano(0))
    write_fake_mano_pkl(d / "MANO_LEFT.pkl", make_fake_mano(1))
    return d
