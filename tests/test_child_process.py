"""The supervised child process (reisom_core/child_process.py): the child talks over its connection, a child
that ignores its stop message and SIGTERM is SIGKILLed and reaped, a child whose parent is not the one named on
its command line ends before running anything, and exit codes read as words."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import textwrap
import time

from reisom_core.child_process import ChildProcess, boot_code, exit_status_text

ECHO = textwrap.dedent("""
    import signal, sys
    from multiprocessing.connection import Connection
    conn = Connection(int(sys.argv[1]))
    if sys.argv[2] == "stubborn":
        signal.signal(signal.SIGTERM, signal.SIG_IGN)
    while True:
        try:
            msg = conn.recv()
        except EOFError:
            sys.exit(3)
        conn.send((msg, sys.argv[2:]))
        while sys.argv[2] == "stubborn":  # deaf to stop messages, EOF and SIGTERM
            signal.pause()
""")


def test_a_child_answers_on_its_connection_and_ends_on_eof(tmp_path):
    script = tmp_path / "echo.py"
    script.write_text(ECHO)
    child = ChildProcess(path=str(script), args=("polite", "x"), isolated=True)
    try:
        child.conn.send("hello")
        assert child.conn.poll(30) and child.conn.recv() == ("hello", ["polite", "x"])
        assert child.alive() and child.exit_status() == "still running"
    finally:
        child.end(grace_s=10.0)
    assert child.proc.returncode == 3 and child.exit_status() == "exit status 3"  # EOF: its own exit


def test_a_child_that_ignores_sigterm_is_killed_and_reaped(tmp_path):
    script = tmp_path / "echo.py"
    script.write_text(ECHO)
    child = ChildProcess(path=str(script), args=("stubborn",), isolated=True)
    child.conn.send("ready?")
    assert child.conn.poll(30) and child.conn.recv()[0] == "ready?"  # its SIGTERM handler is set by now
    t0 = time.monotonic()
    child.end(stop_message=("stop",), grace_s=0.1, term_s=0.3)
    assert time.monotonic() - t0 < 5.0
    assert child.proc.returncode == -signal.SIGKILL and child.exit_status() == "killed by SIGKILL"
    child.end()  # idempotent


def test_the_boot_lines_end_a_child_whose_parent_is_gone_before_running_it(tmp_path):
    marker = tmp_path / "ran"
    script = tmp_path / "mark.py"
    script.write_text(f"open({str(marker)!r}, 'w').write('x')\n")
    not_the_parent = os.getpid() + 1  # the child's parent is this process
    proc = subprocess.run([sys.executable, "-c", boot_code(path=str(script)), str(not_the_parent)], timeout=60)
    assert proc.returncode == 1 and not marker.exists()
    proc = subprocess.run([sys.executable, "-c", boot_code(path=str(script)), str(os.getpid())], timeout=60)
    assert proc.returncode == 0 and marker.exists()


def test_exit_codes_in_words():
    assert exit_status_text(None) == "still running"
    assert exit_status_text(0) == "exit status 0"
    assert exit_status_text(-9) == "killed by SIGKILL"
    assert exit_status_text(-15) == "killed by SIGTERM"
