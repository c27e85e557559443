"""Where the latency after a window closes goes (the live optimizer's ledger; no ROS).

A frame's latency after its window closed (``reisom_core.live.windows``) is the time from that close to its
refined state going out. It is split here into parts that add up to it:

* before its run started, the time the run waited for:
  ``previous_run`` (another window's run was in progress: one job at a time),
  ``object_model`` (no object model yet), ``object_pose`` (the object pose stage had not reached the frames,
  ``windows.window_span``), ``hand`` (the hand stage had seen no hand in them yet) and ``schedule`` (the rest:
  the optimizer's timer and executor between the close, or the end of a wait, and the run's start);
* its run (``RunPhases``): ``worker_queue`` (the run worker busy with another job, e.g. its warm-up),
  ``prepare`` (the buffers aligned and assembled into a sequence), ``optimize`` (``reconstruct()``),
  ``transfer`` (the job and its result between the node and the worker) and ``publish`` (the states sent).

With the run's CPU seconds next to its wall seconds (``RunPhases.cpu_s``) this says whether a run's time is
computation or waiting for a core. Times are monotonic seconds.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

WAITS = ("previous_run", "object_model", "object_pose", "hand", "schedule")
RUN_PARTS = ("worker_queue", "prepare", "optimize", "transfer", "publish")
PARTS = WAITS + RUN_PARTS


@dataclass
class RunPhases:
    """One window run's wall time, by phase (s), and the worker's CPU seconds for its job."""

    start: float  # when the run started (monotonic)
    end: float  # when its last state went out
    worker_queue: float = 0.0
    prepare: float = 0.0
    optimize: float = 0.0
    publish: float = 0.0
    cpu_s: float | None = None  # CPU of the job where it ran (None: not measured)

    @property
    def transfer(self) -> float:
        """The rest of the run: the job and its result on their way."""
        return max(0.0, (self.end - self.start) - self.worker_queue - self.prepare - self.optimize - self.publish)

    def parts(self) -> dict[str, float]:
        return {"worker_queue": self.worker_queue, "prepare": self.prepare, "optimize": self.optimize,
                "transfer": self.transfer, "publish": self.publish}


def _overlap(a0: float, a1: float, b0: float, b1: float) -> float:
    return max(0.0, min(a1, b1) - max(a0, b0))


@dataclass
class LatencyLedger:
    """The intervals in which a closed window could not run, and the runs; per refined frame, its parts."""

    waits: list[tuple[float, float, str]] = field(default_factory=list)  # (from, to, one of WAITS[1:4])
    runs: list[RunPhases] = field(default_factory=list)
    frames: list[dict[str, float]] = field(default_factory=list)  # per refined frame: part -> s
    _open: tuple[float, str] | None = None  # the wait in progress: (since, why)

    def blocked(self, why: str, now: float) -> None:
        """A closed window's run could not start at ``now`` because of ``why`` (object_model, object_pose,
        hand)."""
        if why not in WAITS[1:4]:
            raise ValueError(f"unknown wait {why!r}; one of {', '.join(WAITS[1:4])}")
        if self._open is not None and self._open[1] == why:
            return
        self.unblocked(now)
        self._open = (now, why)

    def unblocked(self, now: float) -> None:
        """The wait in progress (if any) ended at ``now`` (a run started, or it waits for something else)."""
        if self._open is not None:
            since, why = self._open
            if now > since:
                self.waits.append((since, now, why))
            self._open = None

    def ran(self, phases: RunPhases, closes: list[float]) -> None:
        """A window run with these phases refined frames whose windows closed at ``closes`` (one per frame)."""
        previous = [r for r in self.runs if r.start < phases.start]
        self.runs.append(phases)
        run_parts = phases.parts()
        for close in closes:
            close = min(close, phases.start)
            parts = dict.fromkeys(WAITS, 0.0)
            for r in previous:
                parts["previous_run"] += _overlap(close, phases.start, r.start, r.end)
            for a, b, why in self.waits:
                # the time another run was in progress counts once, as previous_run
                span = _overlap(close, phases.start, a, b) - sum(
                    _overlap(max(a, close), min(b, phases.start), r.start, r.end) for r in previous)
                parts[why] += max(0.0, span)
            parts["schedule"] = max(0.0, (phases.start - close) - sum(parts.values()))
            self.frames.append({**parts, **run_parts})

    def summary(self) -> dict[str, object]:
        """Per part over the refined frames: median, p95, mean seconds; and the runs' wall and CPU seconds."""
        out: dict[str, object] = {}
        if self.frames:
            arr = {k: np.array([f[k] for f in self.frames]) for k in PARTS}
            out["frames"] = len(self.frames)
            out["parts_s"] = {k: {"median": float(np.median(v)), "p95": float(np.percentile(v, 95)),
                                  "mean": float(v.mean())} for k, v in arr.items()}
        if self.runs:
            wall = [r.end - r.start for r in self.runs]
            cpu = [r.cpu_s for r in self.runs if r.cpu_s is not None]
            out["runs"] = {"count": len(self.runs), "wall_s_median": float(np.median(wall)),
                           "cpu_s_median": float(np.median(cpu)) if cpu else None,
                           "optimize_s_median": float(np.median([r.optimize for r in self.runs]))}
        return out


__all__ = ["LatencyLedger", "PARTS", "RUN_PARTS", "RunPhases", "WAITS"]
