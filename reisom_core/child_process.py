"""A supervised child process: a Python child that this process talks to over a connection, that dies with this
process, and that is ended in escalating steps (what the hand stage's detection worker,
``perception.hand_pipeline``, and the live optimizer's run worker, ``live.run_worker``, both are).

* Start: ``python [-P] -c BOOT <parent pid> <fd> <args...>``. The boot lines, standard library only, arm the death
  signal first (PR_SET_PDEATHSIG: SIGKILL when the process that started the child dies; checked against the
  parent's pid for the race at start: a parent gone before the signal was armed ends the child at once), before
  anything else is imported (an import can take 10-20 s on a loaded machine, and a parent killed meanwhile would
  leave the child running that long), then run the child's module or file as ``__main__`` with
  ``sys.argv[1:] == [<fd>, <args...>]``.
* The connection: a ``multiprocessing.connection.Connection`` over a socket pair (``send``/``recv`` frame and
  pickle); the child's end is the file descriptor in its ``sys.argv[1]`` (``Connection(int(sys.argv[1]))``) and
  lives in the child only, so the child's death is EOF here and closing our end is EOF there.
* Stop (``ChildProcess.end``): an optional stop message, our end of the connection closed, a grace period, then
  SIGTERM, then SIGKILL, and the exit status reaped (no zombie).
* ``exit_status()``: the child's exit in words ("still running", "exit status 1", "killed by SIGKILL"), for the
  users' error messages.
"""

from __future__ import annotations

import os
import signal
import socket
import subprocess
import sys
from multiprocessing.connection import Connection
from typing import Any

_PR_SET_PDEATHSIG = 1


def boot_code(*, module: str | None = None, path: str | None = None) -> str:
    """The child's first lines (``python -c``): the death signal, the parent check, then ``module`` (run as with
    ``-m``) or the file ``path`` as ``__main__``; argv: parent pid (taken off), then the child's own arguments."""
    if (module is None) == (path is None):
        raise ValueError("boot_code: give exactly one of module and path")
    run = (f"runpy.run_module({module!r}, run_name='__main__')" if module is not None
           else f"runpy.run_path({path!r}, run_name='__main__')")
    return ("import ctypes, os, signal, sys\n"
            "try:\n"
            f"    ctypes.CDLL(None, use_errno=True).prctl({_PR_SET_PDEATHSIG}, int(signal.SIGKILL), 0, 0, 0)\n"
            "except (OSError, AttributeError):\n"  # not Linux: the parent's end() and EOF still end the child
            "    pass\n"
            "if os.getppid() != int(sys.argv.pop(1)):\n"  # the parent died before the signal was armed
            "    os._exit(1)\n"
            "import runpy\n"
            f"{run}\n")


def exit_status_text(code: int | None) -> str:
    """A ``Popen.returncode`` in words."""
    if code is None:
        return "still running"
    if code < 0:
        try:
            return f"killed by {signal.Signals(-code).name}"
        except ValueError:
            return f"killed by signal {-code}"
    return f"exit status {code}"


class ChildProcess:
    """A started child process (see the module docstring) and our end of its connection (``conn``).

    ``module`` or ``path``: what the child runs; ``args``: its arguments after the file descriptor; ``isolated``:
    ``python -P`` (no script or working directory on its ``sys.path``); ``new_session``: the child in a session
    (process group, autogroup) of its own; ``env``: its environment (None: this process's); ``stdin``: as Popen's
    (its stdout and stderr are this process's). An OSError of the start is raised after the sockets are closed."""

    def __init__(self, *, module: str | None = None, path: str | None = None, args: tuple[str, ...] = (),
                 isolated: bool = False, new_session: bool = False, env: dict[str, str] | None = None,
                 stdin: Any = subprocess.DEVNULL) -> None:
        ours, theirs = socket.socketpair()
        try:
            self.proc = subprocess.Popen(
                [sys.executable] + (["-P"] if isolated else []) +
                ["-c", boot_code(module=module, path=path), str(os.getpid()), str(theirs.fileno()), *args],
                stdin=stdin, stdout=None, stderr=None, start_new_session=new_session,
                env=None if env is None else dict(env), close_fds=True, pass_fds=(theirs.fileno(),))
        except BaseException:
            ours.close()
            raise
        finally:
            theirs.close()  # the child's end lives in the child only: its death is EOF here
        self.conn = Connection(ours.detach())

    @property
    def pid(self) -> int:
        return self.proc.pid

    def alive(self) -> bool:
        return self.proc.poll() is None

    def exit_status(self) -> str:
        """The child's exit in words (``exit_status_text``), without waiting."""
        return exit_status_text(self.proc.poll())

    def wait_exit(self, timeout_s: float) -> int | None:
        """The child's return code once it exited within ``timeout_s`` (reaped), else None."""
        try:
            return self.proc.wait(timeout=timeout_s)
        except subprocess.TimeoutExpired:
            return None

    def close_connection(self) -> None:
        try:
            self.conn.close()
        except OSError:
            pass

    def end(self, *, stop_message: Any = None, close_connection: bool = True, grace_s: float = 0.2,
            term_s: float = 3.0, kill_s: float | None = None) -> None:
        """End the child: ``stop_message`` sent (when given; a failure to send is ignored), our end of the
        connection closed (``close_connection``: False leaves it to the thread that is using it), ``grace_s`` for
        the child to exit by itself, then SIGTERM and ``term_s``, then SIGKILL and ``kill_s`` (None: until it is
        reaped). Idempotent."""
        if stop_message is not None:
            try:
                self.conn.send(stop_message)
            except (OSError, ValueError):  # ValueError: the connection is closed already
                pass
        if close_connection:
            self.close_connection()
        if self.proc.poll() is not None:
            return
        for signal_it, wait_s in ((None, grace_s), (self.proc.terminate, term_s), (self.proc.kill, kill_s)):
            if signal_it is not None:
                signal_it()
            try:
                self.proc.wait(timeout=wait_s)
                return
            except subprocess.TimeoutExpired:
                continue
