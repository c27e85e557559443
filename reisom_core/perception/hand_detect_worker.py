"""The child side of the hand detection worker (``hand_pipeline.DetectionWorker``): MediaPipe's video-mode hand
landmarker in a process of its own, so that it detects the next frame while the parent fits the current one (two
cores; MediaPipe's Python callbacks need the parent's GIL, which the fit holds, so a thread did not overlap).

Run as a file by ``reisom_core.child_process`` (``ChildProcess(path=<this file>, args=(<settings json>,))``:
``sys.argv[1:] == [<socket fd>, <settings json>]``, its death signal armed by the boot lines before this file is
run): the child imports only the standard library, numpy and MediaPipe (importing ``reisom_core.perception`` costs
seconds and torch). It dies with its parent (PR_SET_PDEATHSIG, checked against the parent's pid for the race at
start).

Protocol (``multiprocessing.connection.Connection`` on a socket pair, pickled tuples), in order:
child -> ``("ready", pid)`` once the graph is built; then per ``("frame", rgb uint8 (H, W, 3))`` from the parent one
``("ok", detections, CPU seconds of the worker on it, all its threads)`` (``landmarks_to_arrays``) or ``("error", exception class name, message)``; ``("stop",)``
(or the parent's end of the socket closing) ends it.
"""

from __future__ import annotations

import json
import os
import sys
import time

import numpy as np


def landmarks_to_arrays(res, width: int, height: int) -> list[tuple[np.ndarray, np.ndarray, str, float]]:
    """MediaPipe Hands' result -> per hand (keypoints px (21, 2), metric hand-centred landmarks (21, 3), its raw
    handedness label, its score), in MediaPipe's order."""
    out = []
    if not res.multi_hand_landmarks:
        return out
    for lm, wl, hd in zip(res.multi_hand_landmarks, res.multi_hand_world_landmarks, res.multi_handedness):
        kp = np.array([[p.x * width, p.y * height] for p in lm.landmark], dtype=np.float64)
        world = np.array([[p.x, p.y, p.z] for p in wl.landmark], dtype=np.float64)
        c = hd.classification[0]
        out.append((kp, world, str(c.label), float(c.score)))
    return out


def serve(conn, settings: dict) -> None:
    """Build MediaPipe Hands with ``settings`` (its constructor's keywords) and answer frames until told to stop."""
    from mediapipe.python.solutions import hands as mp_hands

    hands = mp_hands.Hands(**settings)
    try:
        conn.send(("ready", os.getpid()))
        while True:
            try:
                msg = conn.recv()
            except EOFError:
                return
            if msg[0] != "frame":
                return
            rgb = msg[1]
            c0 = time.process_time()
            try:
                out = landmarks_to_arrays(hands.process(np.ascontiguousarray(rgb)), rgb.shape[1], rgb.shape[0])
            except Exception as exc:  # noqa: BLE001 (reported to the parent, which raises it as a named error)
                conn.send(("error", type(exc).__name__, str(exc)))
                continue
            conn.send(("ok", out, time.process_time() - c0))
    finally:
        hands.close()


def main(argv: list[str]) -> None:
    import signal
    from multiprocessing.connection import Connection

    # Ctrl-C (SIGINT to the terminal's or the launcher's process group) is for the parent, which ends this worker
    # (a stop message, EOF, SIGTERM); here it only printed a KeyboardInterrupt traceback on every stop
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    fd, settings = int(argv[1]), json.loads(argv[2])
    conn = Connection(fd)
    try:
        serve(conn, settings)
    except (BrokenPipeError, ConnectionResetError):  # the parent went away mid-answer
        pass
    finally:
        conn.close()


if __name__ == "__main__":
    main(sys.argv)
