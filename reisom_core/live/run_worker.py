"""The live optimizer's run worker: a child process that runs ``reisom_core.live.buffers.reconstruct_buffers`` jobs
one at a time, so that a window's reconstruction (seconds of torch and Python) neither holds the optimizer node's
interpreter (its executor publishes the perceived hand states of every hand-stage frame meanwhile) nor competes
with the hand stage at the hand stage's priority.

Priority: the worker runs in a session of its own, ``nice`` steps nicer. With the kernel's autogroup scheduling
(Linux's default on desktops and many servers, ``/proc/sys/kernel/sched_autogroup_enabled``), CPU time is shared
between sessions first and a nice value only counts inside its session, so there the worker sets its session's
autogroup nice (``/proc/self/autogroup``; a process nice would not make it yield to the hand stage's process at
all), and a job may ask for another one (``nice`` of a RunJob: the final run after the stream's end runs at 0,
nothing of the graph is left to yield to; an autogroup nice may go back down, a process nice may not). Without
autogroups the process runs ``nice`` nicer for every job.

Hygiene (``reisom_core.child_process``): the worker dies with the process that started it (PR_SET_PDEATHSIG, armed
before it imports anything and checked against the parent's pid for the race at start), ``close()`` ends it
(SIGTERM, then SIGKILL), and a worker that died is reported as a ``RunWorkerError`` naming its exit status, never
as a hang.

Protocol (private): a ``multiprocessing.connection.Connection`` over a socket pair (the child's end passed as a
file descriptor: ``Connection.send``/``recv`` frame and pickle), a ``RunJob`` (or ``WarmUp``) one way, ``("ok",
RunOutcome)`` or ``("error", class name, message, traceback)`` the other; the parent closing its end is the
child's EOF (it ends). The child's stdout and stderr (its log lines) are the parent's.
"""

from __future__ import annotations

import os
import signal
import sys
import threading
import time
from dataclasses import dataclass
from multiprocessing.connection import Connection
from typing import Any

from reisom_core.child_process import ChildProcess
from reisom_core.errors import InputError, ReisomError

class RunWorkerError(ReisomError):
    """The run worker died or could not be started."""


@dataclass
class WarmUp:
    """A job that only loads what later jobs need (the hand models of ``sides``, the object SDF's libraries), so
    the first window does not wait for it; its outcome is None."""

    hand_model: Any  # reisom_core.live.buffers.HandModelSpec
    sides: tuple[str, ...] = ("right", "left")
    nice: int | None = None  # as RunJob.nice


def autogroups() -> bool:
    """Whether the kernel schedules by autogroup (sessions first, then nice values inside each)."""
    try:
        enabled = open("/proc/sys/kernel/sched_autogroup_enabled", encoding="ascii").read().strip() == "1"
    except OSError:
        return False
    return enabled and os.path.exists("/proc/self/autogroup")


def set_autogroup_nice(nice: int) -> str | None:
    """This process's session's autogroup nice (see the module docstring); the error, or None (also None where
    the kernel has no autogroups)."""
    try:
        with open("/proc/self/autogroup", "w", encoding="ascii") as f:
            f.write(str(int(nice)))
    except FileNotFoundError:
        return None
    except OSError as exc:
        return str(exc)
    return None


class RunWorker:
    """A run worker process (started at once: its imports and hand models load before the first job)."""

    def __init__(self, nice: int = 5, name: str = "run worker", env: dict[str, str] | None = None) -> None:
        if not 0 <= int(nice) <= 19:
            raise InputError(f"{name}: nice must be 0..19, got {nice}")
        self.name = name
        self._lock = threading.Lock()
        self._closed = False
        try:  # its death signal is armed before it imports anything (reisom_core.child_process)
            self._child = ChildProcess(module="reisom_core.live.run_worker", args=(str(int(nice)), name),
                                       new_session=True, env=dict(os.environ if env is None else env))
        except OSError as exc:
            raise RunWorkerError(f"{name} could not be started: {exc}") from None
        self.proc = self._child.proc
        self._conn = self._child.conn

    @property
    def pid(self) -> int:
        return self.proc.pid

    def alive(self) -> bool:
        return self.proc.poll() is None

    def run(self, job: Any) -> Any:
        """Run ``job`` (a RunJob) in the worker and return its RunOutcome; blocks (the interpreter is free
        meanwhile). A ReisomError of the job is raised again here as the same class where it can be (else a
        ReisomError with its message); a crash of the worker is a RunWorkerError."""
        asked = time.monotonic()
        with self._lock:
            queued = time.monotonic() - asked  # another job (the warm-up, a window) held the worker
            if self._closed or not self.alive():
                raise RunWorkerError(f"{self.name} is not running ({self._exit_status()})")
            try:
                self._conn.send(job)
                reply = self._conn.recv()
            except (EOFError, OSError) as exc:  # OSError: BrokenPipeError, ConnectionResetError
                self._wait_exit(1.0)  # its exit status, for the message
                raise RunWorkerError(f"{self.name} died during a job ({self._exit_status()}): "
                                     f"{type(exc).__name__}: {exc}") from None
            finally:
                if self._closed:  # close() ended it meanwhile: the connection is ours to close
                    self._conn.close()
        if reply[0] == "ok":
            if hasattr(reply[1], "queue_s"):
                reply[1].queue_s = queued
            return reply[1]
        _, cls_name, message, trace = reply
        if cls_name is None:  # a bug in the job: its traceback comes along
            raise RuntimeError(f"{self.name}: the job failed unexpectedly:\n{trace}")
        import reisom_core.errors as errors

        cls = getattr(errors, cls_name, None)
        if isinstance(cls, type) and issubclass(cls, ReisomError):
            raise cls(message)
        raise ReisomError(message)

    def _exit_status(self) -> str:
        return self._child.exit_status()

    def _wait_exit(self, timeout_s: float) -> None:
        self._child.wait_exit(timeout_s)

    def close(self, timeout_s: float = 3.0) -> None:
        """End the worker (a job in progress is abandoned: its ``run`` raises RunWorkerError): EOF on its
        connection when no job is in progress, then SIGTERM, then SIGKILL."""
        self._closed = True
        idle = self._lock.acquire(blocking=False)  # no job in progress: the connection is free to close
        try:
            self._child.end(close_connection=idle, grace_s=0.2 if idle else 0.0, term_s=timeout_s, kill_s=None)
        finally:
            if idle:
                self._lock.release()


def _warm_sdf() -> None:
    """An object SDF grid of a box: a process's first grid takes seconds more than the next ones (the libraries'
    first use; measured 5.2 s then 0.3 s under load), which the first window would wait for otherwise."""
    import numpy as np
    import trimesh

    from reisom_core.geometry.sdf import SdfGrid

    box = trimesh.creation.box((0.1, 0.1, 0.1))
    SdfGrid.from_mesh(np.asarray(box.vertices), np.asarray(box.faces), resolution=16)


def _warm_messages() -> None:
    """The message path of a job: the type store (rosbags' store of every ROS distribution: ~0.25 s of CPU at
    its first use), each input type's CDR (de)serializer (generated at its first use) and a bag written and read
    back, as ``buffers.sequence_from_buffers`` does; measured on a live bench window: 0.59 s of CPU for the
    first job in a process, 0.23 s for the next one."""
    import tempfile
    from pathlib import Path

    import reisom_core.hand.manipulating  # noqa: F401  (the sequence's side choice, imported at its first use)
    from reisom_core.io import BagReader, BagWriter, new_msg
    from reisom_core.io.cdr import deserialize, serialize
    from reisom_core.live.buffers import ONCE, PER_FRAME

    with tempfile.TemporaryDirectory(prefix="reisom_run_worker_") as tmp:
        path = Path(tmp) / "warm.mcap"
        with BagWriter(path, compression="none") as bag:
            for topic in PER_FRAME + ONCE:
                raw = serialize(new_msg(topic.msgtype), topic.msgtype)
                deserialize(raw, topic.msgtype)
                bag.add(topic.name, topic.msgtype, raw, 1)
        with BagReader(path) as reader:
            for _ in reader.messages():
                pass


def _warm_adam() -> None:
    """torch.optim.Adam's first construction in a process imports torch._dynamo (with sympy and mpmath: ~800
    modules, 2.5-3 s of CPU); the windows' optimizations construct one per stage, so without this the first
    window that runs a step paid it (measured on a replayed bench run: 3.0 s of CPU with 2 steps, 1.2 s with 15
    once warm)."""
    import torch

    p = torch.zeros(1, requires_grad=True)
    opt = torch.optim.Adam([p], lr=1e-3)
    (p * p).sum().backward()
    opt.step()


def _serve(fd: int, nice: int, name: str) -> int:
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # Ctrl-C reaches the node; the node ends the worker
    by_autogroup = autogroups()
    current = [0]

    def priority(wanted: int) -> None:
        if by_autogroup and wanted != current[0]:
            failed = set_autogroup_nice(wanted)
            if failed:
                print(f"[{name}] autogroup nice {wanted} not set: {failed}", file=sys.stderr, flush=True)
            current[0] = wanted

    if nice and not by_autogroup:
        os.nice(nice)
    priority(nice)
    conn = Connection(fd)
    import torch

    import reisom_core.optim.reconstruct  # noqa: F401  (imported before the first job: it takes seconds)
    from reisom_core.hand import load_hand_model
    from reisom_core.live.buffers import reconstruct_buffers
    from reisom_core.live.run_worker import WarmUp as warm_up  # the class jobs are pickled with (not __main__'s)

    models: dict[tuple[str, str, str | None, str], Any] = {}

    def hand_model_of(spec: Any) -> Any:
        def get(side: str) -> Any:
            key = (side, spec.kind, spec.mano_dir, spec.dtype)
            if key not in models:
                models[key] = load_hand_model(side, kind=spec.kind, mano_dir=spec.mano_dir,
                                              dtype=getattr(torch, spec.dtype))
            return models[key]

        return get

    while True:
        try:
            job = conn.recv()
        except (EOFError, OSError):  # the parent closed its end (or is gone)
            return 0
        last = [0.0]

        def progress(stage: str, i: int, total: int, label: str = getattr(job, "label", "")) -> None:
            now = time.monotonic()
            if now - last[0] > 2.0 or i == total:
                last[0] = now
                print(f"[{name}] {label}: {stage}: {i}/{total}", file=sys.stderr, flush=True)

        job_nice = getattr(job, "nice", None)
        priority(nice if job_nice is None else max(0, min(19, int(job_nice))))
        try:
            if isinstance(job, warm_up):
                for side in job.sides:
                    hand_model_of(job.hand_model)(side)
                _warm_sdf()
                _warm_messages()
                _warm_adam()
                reply: tuple = ("ok", None)
            else:
                reply = ("ok", reconstruct_buffers(job, hand_model_of(job.hand_model), progress))
        except ReisomError as exc:
            reply = ("error", type(exc).__name__, str(exc), "")
        except Exception as exc:  # a bug: the parent gets its traceback
            import traceback

            reply = ("error", None, f"{type(exc).__name__}: {exc}", traceback.format_exc())
        try:
            conn.send(reply)
        except OSError:  # BrokenPipeError, ConnectionResetError: the parent is gone
            return 0


if __name__ == "__main__":
    sys.exit(_serve(int(sys.argv[1]), int(sys.argv[2]), sys.argv[3]))  # started by RunWorker: fd, nice, name
