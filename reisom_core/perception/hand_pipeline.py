"""The hand stage's two halves on two cores: MediaPipe's video-mode detection in a worker process
(``hand_detect_worker``), a frame ahead of the MANO fit in the caller's process.

The detection of frame t + 1 depends only on the frames before it (MediaPipe's own tracking), never on a fit; the
fit of frame t + 1 needs the fit of frame t (the warm start). So the caller announces frames in order
(``DetectionPipeline.submit``) and takes their detections back in the same order (``take``), fitting each as it
comes: the worker detects the next frame meanwhile. Every frame goes through the one worker graph in the order it
was submitted, as the in-process graph would see it, so the detections (and so the fits) are the sequential ones.

Hygiene (``reisom_core.child_process``): the worker dies with its parent (PR_SET_PDEATHSIG), ``close()`` ends it (a
stop message, then SIGTERM, then SIGKILL) and so does the pipeline's finalizer if it is dropped unclosed; a worker
that died, failed or went silent is a ``HandPipelineError`` naming its pid, exit status and frame, never a hang.
"""

from __future__ import annotations

import json
import sys
import weakref
from collections import deque

import numpy as np

from ..child_process import ChildProcess
from ..errors import ReisomError
from . import hand_detect_worker


class HandPipelineError(ReisomError):
    """The hand detection worker died, failed on a frame, or frames were taken out of the order they were given."""


def _end(child: ChildProcess, timeout_s: float = 5.0) -> None:
    """Stop the worker: a stop message, then SIGTERM, then SIGKILL; its socket closed, its exit status reaped."""
    child.end(stop_message=("stop",), grace_s=timeout_s, term_s=timeout_s, kill_s=timeout_s)


class DetectionPipeline:
    """MediaPipe Hands (``settings``: its constructor's keywords) in a worker process, fed frames in order."""

    def __init__(self, settings: dict, start_timeout_s: float = 120.0, frame_timeout_s: float = 60.0) -> None:
        self.frame_timeout_s = frame_timeout_s
        try:  # the file, not the module: the child imports no reisom_core (torch, seconds), only MediaPipe
            self._child = ChildProcess(path=hand_detect_worker.__file__, args=(json.dumps(settings),), isolated=True)
        except OSError as exc:
            raise HandPipelineError(f"could not start the hand detection worker ({sys.executable}): {exc}") from exc
        self._proc = self._child.proc
        self._conn = self._child.conn
        self._finalizer = weakref.finalize(self, _end, self._child)
        self._pending: deque = deque()  # keys of the frames submitted, not yet taken, in order
        self.last_cpu_s = float("nan")  # the worker's CPU time (all its threads) on the frame taken last
        self._recv("starting", start_timeout_s)

    @property
    def pid(self) -> int:
        return self._proc.pid

    @property
    def pending(self) -> int:
        return len(self._pending)

    def alive(self) -> bool:
        return self._finalizer.alive and self._proc.poll() is None

    def submit(self, key, rgb: np.ndarray) -> None:
        """Queue ``rgb`` (uint8 (H, W, 3)) for detection; ``key`` names the frame for ``take``'s order check."""
        if not self._finalizer.alive:
            raise HandPipelineError(f"the hand detection pipeline is closed (frame {key!r} submitted)")
        try:
            self._conn.send(("frame", np.ascontiguousarray(rgb, dtype=np.uint8)))
        except OSError as exc:
            raise self._died(f"sending frame {key!r}") from exc
        self._pending.append(key)

    def next_key(self):
        """The key of the frame ``take`` gives next (None: nothing pending)."""
        return self._pending[0] if self._pending else None

    def take(self, key) -> list[tuple[np.ndarray, np.ndarray, str, float]]:
        """The detections of the oldest pending frame, which must be ``key`` (``landmarks_to_arrays``' tuples)."""
        if not self._pending or self._pending[0] != key:
            raise HandPipelineError(f"hand detections taken out of order: frame {key!r} asked for, "
                                    f"{list(self._pending)[:3]!r} pending (frames are taken in the order given)")
        msg = self._recv(f"detecting frame {key!r}", self.frame_timeout_s)
        self._pending.popleft()
        if msg[0] == "error":
            raise HandPipelineError(f"the hand detection worker (pid {self.pid}) failed on frame {key!r}: "
                                    f"{msg[1]}: {msg[2]}")
        self.last_cpu_s = float(msg[2])
        return msg[1]

    def close(self) -> None:
        """End the worker (idempotent); pending frames are dropped."""
        self._pending.clear()
        self._finalizer()

    def _recv(self, what: str, timeout_s: float):
        waited = 0.0
        try:
            while not self._conn.poll(0.5):
                waited += 0.5
                if self._proc.poll() is not None:
                    raise self._died(what)
                if waited >= timeout_s:
                    pid = self.pid
                    self.close()
                    raise HandPipelineError(f"the hand detection worker (pid {pid}) gave no answer in "
                                            f"{timeout_s:.0f} s while {what}; it was ended")
            return self._conn.recv()
        except (EOFError, OSError) as exc:
            raise self._died(what) from exc

    def _died(self, what: str) -> HandPipelineError:
        status = self._child.wait_exit(5.0)
        self.close()
        return HandPipelineError(f"the hand detection worker (pid {self.pid}) died while {what} "
                                 f"(exit status {status}: {self._child.exit_status()}; its stderr is this "
                                 "process's)")
