"""Where the optional real test data lives (``../shared/data`` beside a checkout, or ``$REISOM_SHARED_DATA``).

That data (real hand images, videos, robot hand URDFs) is research-licensed and never copied into the project:
tests and benchmarks that use it skip with a clear reason when it is absent.
"""

from __future__ import annotations

import os
from pathlib import Path


def shared_data_dir() -> Path:
    """``$REISOM_SHARED_DATA`` if set, else ``shared/data`` next to the repository checkout holding this package."""
    env = os.environ.get("REISOM_SHARED_DATA")
    if env:
        return Path(env)
    return Path(__file__).resolve().parents[2] / "shared" / "data"


def real_data_dir() -> Path:
    """The ``real/`` folder of the shared data (``$REISOM_REAL_DATA`` overrides it)."""
    env = os.environ.get("REISOM_REAL_DATA")
    return Path(env) if env else shared_data_dir() / "real"
