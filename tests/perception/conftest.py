"""Shared fixtures of the perception tests: small exact RGB-D scenes (see scenes.py)."""

import sys
from pathlib import Path

import pytest
import torch

sys.path.insert(0, str(Path(__file__).parent))

from reisom_core.shared_data import real_data_dir  # noqa: E402

REAL = real_data_dir()


@pytest.fixture(autouse=True)
def _one_thread():
    n = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(n)


@pytest.fixture
def real_dir():
    if not REAL.is_dir():
        pytest.skip(f"real test data folder {REAL} is absent")
    return REAL
