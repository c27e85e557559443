"""Fixtures of the viz tests: the export tests' synthetic result directory + input bag."""

import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "export"))

from export_testdata import make_demo  # noqa: E402


@pytest.fixture(scope="session")
def viz_demo(tmp_path_factory):
    return make_demo(tmp_path_factory.mktemp("viz_demo"))
