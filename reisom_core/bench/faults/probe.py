"""Run a loader over many hostile files in a worker process and classify each outcome, so a crash (SIGSEGV, an
abort, the OOM killer) or a hang is one counted outcome instead of the end of the caller.

Outcomes: ``ok`` (loaded), ``refused`` (a ReisomError: the clean refusal), ``traceback`` (any other exception
escaped: a bug), ``crash`` (the worker died), ``hang`` (no answer within the time limit). The worker answers one
JSON line per file; after a crash or hang it is restarted for the remaining files.
"""

from __future__ import annotations

import importlib
import json
import os
import resource
import selectors
import subprocess
import sys
import time
import traceback
from collections import Counter
from dataclasses import dataclass
from pathlib import Path

from reisom_core.hand.mano_loader import read_mano_pkl  # imported before the worker says ready (no start-up
# time counted against the first file)

OUTCOMES = ("ok", "refused", "traceback", "crash", "hang")
BAD_OUTCOMES = ("traceback", "crash", "hang")


@dataclass
class Probe:
    name: str
    outcome: str
    detail: str = ""
    seconds: float = 0.0


def load_mano(path: str) -> str:
    """The MANO loader under test (no cache): a short description of what loaded."""
    arrays = read_mano_pkl(path)
    return f"{len(arrays)} arrays"


def _worker(target: str, memory_mb: int) -> None:
    if memory_mb > 0:  # an allocation the loader did not bound fails here (MemoryError) instead of swapping
        resource.setrlimit(resource.RLIMIT_AS, (memory_mb << 20, memory_mb << 20))
    module, _, name = target.partition(":")
    fn = getattr(importlib.import_module(module), name)
    from reisom_core.errors import ReisomError

    print(json.dumps({"ready": True}), flush=True)
    for line in sys.stdin:
        path = line.rstrip("\n")
        try:
            detail, outcome = str(fn(path)), "ok"
        except ReisomError as exc:
            detail, outcome = str(exc), "refused"
        except BaseException as exc:  # noqa: BLE001 - exactly what the campaign counts
            detail, outcome = f"{type(exc).__name__}: {exc}\n{traceback.format_exc(limit=4)}", "traceback"
        print(json.dumps({"outcome": outcome, "detail": detail[:2000]}), flush=True)


class _Worker:
    def __init__(self, target: str, memory_mb: int) -> None:
        env = dict(os.environ, PYTHONUNBUFFERED="1")
        self.proc = subprocess.Popen([sys.executable, "-m", __name__, target, str(memory_mb)],
                                     stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=subprocess.DEVNULL,
                                     text=True, env=env)
        self.sel = selectors.DefaultSelector()
        self.sel.register(self.proc.stdout, selectors.EVENT_READ)
        self.buf = ""

    def readline(self, timeout_s: float) -> str | None:
        deadline = time.monotonic() + timeout_s
        while "\n" not in self.buf:
            left = deadline - time.monotonic()
            if left <= 0 or not self.sel.select(left):
                return None
            chunk = os.read(self.proc.stdout.fileno(), 65536).decode(errors="replace")
            if not chunk:
                return ""  # EOF: the worker died
            self.buf += chunk
        line, self.buf = self.buf.split("\n", 1)
        return line

    def close(self) -> int | None:
        if self.proc.poll() is None:
            self.proc.kill()
        self.proc.wait()
        self.sel.close()
        return self.proc.returncode


def classify_files(files: dict[str, Path], target: str = f"{__name__}:load_mano", timeout_s: float = 60.0,
                   memory_mb: int = 4096) -> list[Probe]:
    """Load every file with ``target`` ("module:function") in a worker; one Probe per file, in order."""
    out: list[Probe] = []
    items = list(files.items())
    worker: _Worker | None = None
    i = 0
    while i < len(items):
        if worker is None:
            worker = _Worker(target, memory_mb)
            if not worker.readline(120.0):
                raise RuntimeError(f"the probe worker for {target} did not start")
        name, path = items[i]
        t0 = time.monotonic()
        try:
            worker.proc.stdin.write(f"{path}\n")
            worker.proc.stdin.flush()
            line = worker.readline(timeout_s)
        except BrokenPipeError:
            line = ""
        dt = time.monotonic() - t0
        if line:
            answer = json.loads(line)
            out.append(Probe(name, answer["outcome"], answer["detail"], dt))
        else:
            rc = worker.close()
            worker = None
            out.append(Probe(name, "hang" if line is None else "crash",
                             f"no answer within {timeout_s:.0f} s" if line is None else f"worker exit code {rc}", dt))
        i += 1
    if worker is not None:
        worker.proc.stdin.close()
        worker.close()
    return out


def counts(probes: list[Probe]) -> dict[str, int]:
    c = Counter(p.outcome for p in probes)
    return {k: c.get(k, 0) for k in OUTCOMES}


if __name__ == "__main__":
    _worker(sys.argv[1], int(sys.argv[2]) if len(sys.argv) > 2 else 0)
