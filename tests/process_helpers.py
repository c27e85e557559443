"""Helpers of the tests that check a child process is gone (``tests/`` is on ``sys.path``: ``from process_helpers
import ...``)."""

from __future__ import annotations

import os
import time


def process_gone(pid: int, within_s: float) -> bool:
    """The process ``pid`` has exited and been reaped by its parent within ``within_s`` (a zombie still counts as
    present: the code under test must reap its children)."""
    end = time.monotonic() + within_s
    while time.monotonic() < end:
        try:
            os.kill(pid, 0)
        except ProcessLookupError:
            return True
        time.sleep(0.05)
    return False
