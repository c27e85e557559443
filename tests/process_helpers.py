"""Helpers of the tests that check a child process is gone (``tests/`` is on ``sys.path``: ``from process_helpers
import ...``)."""

from __future__ import annotations

import os
import time


def process_gone(pid: int, within_s: float, *, reap_own: bool = False) -> bool:
    """The process ``pid`` has exited and been reaped by its parent within ``within_s`` (a zombie still counts as
    present: the code under test must reap its children). ``reap_own``: ``pid`` is a child of the test process
    itself (nobody else can reap it), so a zombie of it is reaped here and counts as gone."""
    end = time.monotonic() + within_s
    while time.monotonic() < end:
        try:
            os.kill(pid, 0)
        except ProcessLookupError:
            return True
        if reap_own:
            try:
                if os.waitpid(pid, os.WNOHANG)[0] == pid:
                    return True
            except ChildProcessError:
                pass
        time.sleep(0.05)
    return False
