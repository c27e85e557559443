"""The live optimizer's run worker (reisom_core.live.run_worker): a job reconstructed there is the job reconstructed
here; a job's error comes back as its class; the worker runs nicer, in a session (autogroup) of its own; it dies
with the process that started it, and close() ends it."""

from __future__ import annotations

import os
import re
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import numpy as np
import pytest

from process_helpers import process_gone

from reisom_core import topics as T
from reisom_core.errors import InputError
from reisom_core.live.buffers import ONCE, PER_FRAME, HandModelSpec, RunJob, reconstruct_buffers
from reisom_core.live.run_worker import RunWorker, RunWorkerError, WarmUp

SAMPLE = Path(__file__).resolve().parents[2] / "bags" / "sample.mcap"


def _buffers(frames: int, first: int = 8):
    """The optimizer's buffers of ``frames`` frames of the sample bag from frame ``first`` (its hand comes in at
    frame 11), as the live node buffers them."""
    from reisom_core.io import BagReader

    per_frame = {t.name: {} for t in PER_FRAME}
    once = {}
    with BagReader(SAMPLE) as reader:
        stamps = sorted(s for _, s, _ in reader.messages(T.CAMERA_INFO.name))[first:first + frames]
        for m in reader.raw_messages([t.name for t in PER_FRAME + ONCE]):
            if m.topic in per_frame and m.stamp_ns in stamps:
                per_frame[m.topic][m.stamp_ns] = m.data
            elif m.topic not in per_frame:
                once[m.topic] = (m.stamp_ns, m.data)
    return per_frame, once


def _job(frames: int = 12) -> RunJob:
    from reisom_core.configio import load_yaml
    from reisom_core.optim import ReconstructConfig

    config = load_yaml(ReconstructConfig, None, ["interaction.steps=10", "grasping.steps=5", "sdf_resolution=24",
                                                 "sdf_hand_vertices=778", "num_threads=1"])
    per_frame, once = _buffers(frames)
    return RunJob(per_frame, once, config, timeline="camera", hand_model=HandModelSpec(kind="open"), label="test")


@pytest.mark.slow
def test_a_job_in_the_worker_is_the_job_here_and_errors_keep_their_class():
    from reisom_core.hand import load_hand_model

    job = _job()
    here = reconstruct_buffers(job, lambda side: load_hand_model(side, kind="open"))
    worker = RunWorker(nice=0, name="test worker")
    try:
        assert worker.run(WarmUp(HandModelSpec(kind="open"), ("right",))) is None  # loads the model only
        there = worker.run(job)
        assert there.result.num_frames == here.result.num_frames == 12
        np.testing.assert_allclose(there.result.hand.hand_pose, here.result.hand.hand_pose, atol=1e-6)
        np.testing.assert_allclose(there.result.hand.transl, here.result.hand.transl, atol=1e-7)
        assert there.result.grasp_frame == here.result.grasp_frame
        assert there.obj.object_id == here.obj.object_id and there.obj.vertices_obj.shape[0] > 0
        assert there.details["timings_s"] and there.seconds > 0
        # a job the reader refuses: the same InputError class, naming the live topics (not a temporary bag)
        bad = RunJob({t.name: {} for t in PER_FRAME}, {}, job.config, hand_model=job.hand_model)
        with pytest.raises(InputError, match="optimizer's input topics"):
            worker.run(bad)
        assert worker.alive()  # the worker survives a job's error and takes the next one
        assert worker.run(job).result.num_frames == 12
    finally:
        worker.close()
    assert not worker.alive()
    with pytest.raises(RunWorkerError, match="not running"):
        worker.run(job)


def test_the_worker_runs_nicer_in_a_session_of_its_own_and_a_job_may_ask_for_another_priority():
    """With autogroups its session's autogroup is nicer (a process nice would not count against other sessions)
    and a job's ``nice`` sets it for that job (the final run after the stream: 0); without, the process is
    nicer."""
    from reisom_core.live.run_worker import autogroups

    worker = RunWorker(nice=5, name="test worker")
    try:
        mine = os.getpriority(os.PRIO_PROCESS, 0)

        def group_nice() -> str:
            return open(f"/proc/{worker.pid}/autogroup").read().split()[-1]

        assert worker.run(WarmUp(HandModelSpec(kind="open"), ())) is None  # it has set its priority by now
        assert os.getsid(worker.pid) == worker.pid != os.getsid(0)
        if not autogroups():
            assert os.getpriority(os.PRIO_PROCESS, worker.pid) == min(mine + 5, 19)
            return
        assert group_nice() == "5" and os.getpriority(os.PRIO_PROCESS, worker.pid) == mine
        assert worker.run(WarmUp(HandModelSpec(kind="open"), (), nice=0)) is None
        assert group_nice() == "0"
        assert worker.run(WarmUp(HandModelSpec(kind="open"), ())) is None  # the next job: its own again
        assert group_nice() == "5"
    finally:
        worker.close()
    assert process_gone(worker.pid, 10.0, reap_own=True)


def test_the_worker_dies_with_the_process_that_started_it(tmp_path):
    """SIGKILL to its parent (nothing runs there to end it): the worker goes too (PR_SET_PDEATHSIG)."""
    script = textwrap.dedent("""
        import sys, time
        from reisom_core.live.run_worker import RunWorker
        w = RunWorker(nice=0)
        print(w.pid, flush=True)
        time.sleep(120)
    """)
    parent = subprocess.Popen([sys.executable, "-c", script], stdout=subprocess.PIPE, text=True,
                              env={**os.environ, "PYTHONPATH": os.pathsep.join(sys.path)})
    try:
        pid = int(parent.stdout.readline())
        time.sleep(0.5)
        os.kill(pid, 0)  # running
        parent.send_signal(signal.SIGKILL)
        parent.wait(timeout=10)
        assert process_gone(pid, 10.0, reap_own=True), f"run worker {pid} outlived its parent"
    finally:
        if parent.poll() is None:
            parent.kill()


def test_a_worker_killed_or_closed_during_a_job_is_a_run_worker_error_naming_its_exit_not_a_hang():
    """The worker dies in the middle of a job (SIGKILL, as the kernel's OOM killer would), or close() ends it
    while another thread waits for a job: that run() raises RunWorkerError with the exit status."""
    import threading

    job = _job()
    for how in ("kill", "close"):
        worker = RunWorker(nice=0, name="test worker")
        outcome: list[BaseException | object] = []

        def run(worker=worker, outcome=outcome) -> None:
            try:
                outcome.append(worker.run(job))
            except BaseException as exc:  # noqa: BLE001 (the test looks at it)
                outcome.append(exc)

        thread = threading.Thread(target=run, daemon=True)
        thread.start()
        time.sleep(1.0)  # the job is sent; the worker is importing or reconstructing
        t0 = time.monotonic()
        if how == "kill":
            os.kill(worker.pid, signal.SIGKILL)
        else:
            worker.close()
        thread.join(timeout=15.0)
        assert not thread.is_alive(), f"run() hung after the worker was ended ({how})"
        assert time.monotonic() - t0 < 10.0
        assert len(outcome) == 1 and isinstance(outcome[0], RunWorkerError), outcome
        expected = "killed by SIGKILL" if how == "kill" else "killed by SIG(TERM|KILL)"
        assert re.search(f"died during a job \\({expected}\\)", str(outcome[0])), str(outcome[0])
        worker.close()
        assert process_gone(worker.pid, 10.0, reap_own=True)
        with pytest.raises(RunWorkerError, match="not running"):
            worker.run(job)


@pytest.mark.slow
def test_after_its_warm_up_a_window_job_imports_nothing():
    """Everything a window's job imports at its first use (the message types and the bag, torch.optim.Adam's
    torch._dynamo with sympy: ~800 modules, seconds of CPU) is imported by the warm-up, before the first window;
    the job's steps do run (an Adam is constructed: 40 frames of the sample bag have a grasp)."""
    job = _job(40)
    worker = RunWorker(nice=0, name="test worker")
    try:
        assert worker.run(WarmUp(HandModelSpec(kind="open"), ("right", "left"))) is None
        outcome = worker.run(job)
        assert any(k.endswith("/steps") and v > 0 for k, v in outcome.result.losses.items())
        assert outcome.modules_imported == 0
    finally:
        worker.close()


def test_a_job_runs_on_the_threads_it_asks_for_and_the_process_setting_comes_back(monkeypatch):
    """``RunJob.threads`` (live windows: 1) holds for the whole job, the steps outside the optimization stages
    too, and the worker's own setting is restored after it (also after a failed job)."""
    import torch

    from reisom_core.hand import load_hand_model

    import importlib

    reconstruct_module = importlib.import_module("reisom_core.optim.reconstruct")  # (the package's name: the function)

    seen = []
    real = reconstruct_module.reconstruct

    def spy(*args, **kwargs):
        seen.append(torch.get_num_threads())
        return real(*args, **kwargs)

    monkeypatch.setattr(reconstruct_module, "reconstruct", spy)
    before = torch.get_num_threads()
    job = _job()
    job.threads = 1
    torch.set_num_threads(2)
    try:
        reconstruct_buffers(job, lambda side: load_hand_model(side, kind="open"))
        assert seen == [1] and torch.get_num_threads() == 2
        job.threads = None
        reconstruct_buffers(job, lambda side: load_hand_model(side, kind="open"))
        assert seen == [1, 2]
        bad = RunJob({t.name: {} for t in PER_FRAME}, {}, job.config, hand_model=job.hand_model, threads=1)
        with pytest.raises(InputError):
            reconstruct_buffers(bad, lambda side: load_hand_model(side, kind="open"))
        assert torch.get_num_threads() == 2
        with pytest.raises(InputError, match="threads must be >= 1"):
            reconstruct_buffers(RunJob({}, {}, job.config, threads=0), lambda side: None)
    finally:
        torch.set_num_threads(before)
