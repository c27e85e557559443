"""Fixtures of the export tests: one synthetic result directory + input bag per session."""

import pytest

from export_testdata import make_demo


@pytest.fixture(scope="session")
def demo(tmp_path_factory):
    return make_demo(tmp_path_factory.mktemp("export_demo"))
