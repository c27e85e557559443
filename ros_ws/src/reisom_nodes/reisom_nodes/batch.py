"""``reisom batch``: many recordings through ``reisom reconstruct`` on Ray, resumable, isolated, merged.

One Ray task per item declares its CPU need (and a GPU when a computed stage uses a foundation model). A task runs
the item exactly as a user would (``python -m reisom_nodes.cli.main reconstruct INPUT --out DIR/items/ID ...`` in a
child process with its own process group and a parent-death signal), so one item's crash, hang or bad input never
touches another, each offline graph draws its own ROS domain, and the exit code says what happened (0 done,
2 input error, 3 refused for poor quality, a signal: the process was lost). Ray runs in-process by default (a local
instance started by ``ray.init``, nothing to set up) or on an existing cluster (``--address auto`` / ``ray://``),
through the same code. ``engine="loop"`` runs the same item function one after another without Ray (the baseline
of ``reisom bench batch``).

DIR layout: ``batch.json`` (rewritten after every item), ``items/ID/`` (a result folder + ``batch_item.json``),
``logs/ID.log``, ``dataset/`` (LeRobot v3.0, one episode per finished item) and ``index.npz``.
"""

from __future__ import annotations

import contextlib
import fcntl
import json
import logging
import os
import signal
import subprocess
import sys
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from reisom_core import __version__
from reisom_core.batch import (BatchItem, BatchReport, ItemOutcome, content_digest, done_key, format_table,
                               item_key, mark_done)
from reisom_core.batch.ledger import RETRYABLE, read_marker
from reisom_core.batch.merge import DATASET_DIR, INDEX_FILE, MergeEntry, write_dataset, write_index
from reisom_core.errors import InputError, ReisomError
from reisom_core.export.export_result import ExportOptions
from reisom_core.perception.config import STAGES, canonical_backend

from reisom_nodes.graph import Terminated, die_with_parent, raise_on_sigterm
from reisom_nodes.offline import remove_abandoned_staging
from reisom_nodes.perception_params import perception_config_of

log = logging.getLogger("reisom.batch")

ITEMS_DIR = "items"
LOGS_DIR = "logs"
LOCK_FILE = ".batch.lock"
DEFAULT_TASK = "manipulate the object with the hand"
EXIT_PARTIAL = 4  # the batch finished but some items have no result (batch.json says which and why)


@dataclass
class BatchOptions:
    """How a batch runs (``reisom batch`` flags)."""

    workers: int | None = None  # concurrent items on a local Ray (default: CPU count / cpus_per_item)
    address: str | None = None  # None: a local Ray started here; "auto" or "ray://HOST:PORT": an existing cluster
    engine: str = "ray"  # "ray", or "loop": the same items one after another in this process, no Ray
    cpus_per_item: float = 1.0  # Ray resources an item declares
    gpus_per_item: float | None = None  # None: 1 when a computed stage uses a foundation model, else 0
    retry: int = 1  # extra attempts for failures that may be transient (a lost worker); none for input errors
    reconstruct_args: list[str] = field(default_factory=list)  # flags given to every `reisom reconstruct`
    config_files: list[str] = field(default_factory=list)  # files those flags name (their content joins the key)
    timeout_s: float = 3600.0  # per item
    task: str = DEFAULT_TASK  # LeRobot task string of items whose manifest row has none
    export: ExportOptions = field(default_factory=ExportOptions)  # --robot / --urdf for the merged dataset
    merge: bool = True  # write DIR/dataset and DIR/index.npz
    progress: bool = True
    stop_on_sigterm: bool = False  # SIGTERM stops the batch like Ctrl-C (the CLI sets it; needs the main thread)


# ------------------------------------------------------------------------------------------------ one item
def _error_line(log_path: Path) -> str:
    """The CLI's own ``error:`` line from an item's log, else its last non-empty line."""
    try:
        lines = [ln.strip() for ln in log_path.read_text(errors="replace").splitlines() if ln.strip()]
    except OSError:
        return ""
    errors = [ln for ln in lines if ": error: " in ln or ln.startswith("error:")]
    return (errors or lines or [""])[-1][:2000]


def _run_cli(args: list[str], log_path: Path, timeout_s: float) -> int:
    """``python -m reisom_nodes.cli.main ARGS`` in its own process group, output appended to ``log_path``; on
    timeout the group gets SIGTERM, then SIGKILL. Returns the exit code (negative: killed by that signal)."""
    env = dict(os.environ)
    env.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    env["PYTHONUNBUFFERED"] = "1"
    with open(log_path, "ab") as fh:
        fh.write(f"\n$ reisom {' '.join(args)}\n".encode())
        fh.flush()
        proc = subprocess.Popen([sys.executable, "-m", "reisom_nodes.cli.main", *args], stdout=fh,
                                stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL, env=env,
                                start_new_session=True,
                                preexec_fn=die_with_parent(os.getpid(), signal.SIGTERM))
        try:
            return proc.wait(timeout=timeout_s)
        except subprocess.TimeoutExpired:
            _stop_group(proc)
            return -int(signal.SIGALRM)
        except BaseException:
            _stop_group(proc)
            raise


def _stop_group(proc: subprocess.Popen) -> None:
    for sig, wait in ((signal.SIGTERM, 10.0), (signal.SIGKILL, 5.0)):
        with contextlib.suppress(ProcessLookupError):
            os.killpg(proc.pid, sig)
        try:
            proc.wait(timeout=wait)
            return
        except subprocess.TimeoutExpired:
            continue


def _status_of(rc: int) -> str:
    if rc == 0:
        return "done"
    if rc == 2:
        return "input_error"
    if rc == 3:
        return "refused"
    if rc == -int(signal.SIGALRM):
        return "failed"
    if rc < 0 or rc in (128 + 9, 128 + 15):
        return "lost"
    return "failed"


def run_item(item: dict[str, Any], out_dir: str, key: str, reconstruct_args: list[str], timeout_s: float,
             attempt: int = 1) -> dict[str, Any]:
    """Reconstruct one item into ``out_dir/items/ID`` (and evaluate it when it has ground truth); the outcome as a
    JSON-able dict. Top-level so Ray ships it by reference; also the ``loop`` engine's body."""
    out = Path(out_dir)
    item_id = item["id"]
    result_dir = out / ITEMS_DIR / item_id
    log_path = out / LOGS_DIR / f"{item_id}.log"
    log_path.parent.mkdir(parents=True, exist_ok=True)
    t0 = time.monotonic()
    args = ["reconstruct", item["input"], "--out", str(result_dir), "--overwrite", *reconstruct_args,
            *item["flags"]]
    rc = _run_cli(args, log_path, timeout_s)
    status = _status_of(rc)
    outcome = ItemOutcome(item_id=item_id, input=item["input"], status=status, exit_code=rc, attempts=attempt,
                          log=str(log_path), key=key)
    if rc == -int(signal.SIGALRM):
        outcome.message = f"timed out after {timeout_s:.0f} s (raise --timeout)"
    elif status != "done":
        outcome.message = _error_line(log_path) or f"reisom reconstruct exited {rc}"
    else:
        try:
            summary = json.loads((result_dir / "summary.json").read_text(encoding="utf-8"))
        except (OSError, ValueError) as exc:
            outcome.status, outcome.message = "failed", f"result folder without a readable summary.json: {exc}"
            summary = None
        if summary is not None:
            outcome.result_dir = str(result_dir)
            outcome.frames = summary.get("num_frames")
            outcome.quality = summary.get("quality")
            gt, align = item.get("gt"), []
            if not gt:  # a dataset source (e.g. DexYCB) imported by reconstruct leaves its ground truth beside
                imported = sorted(result_dir.glob("*.gt.npz"))  # its input bag, in camera coordinates
                gt, align = (str(imported[0]), ["--align", "camera"]) if imported else (None, [])
            if gt:
                metrics_path = result_dir / "metrics.json"
                erc = _run_cli(["evaluate", str(result_dir), "--gt", gt, *align, "--json", str(metrics_path)],
                               log_path, timeout_s)
                if erc == 0 and metrics_path.is_file():
                    outcome.metrics = json.loads(metrics_path.read_text(encoding="utf-8"))
                else:
                    outcome.extra["evaluate"] = f"reisom evaluate exited {erc}: {_error_line(log_path)}"
            outcome.seconds = time.monotonic() - t0
            mark_done(result_dir, key, outcome)  # only now does the folder count as done
    outcome.seconds = time.monotonic() - t0
    return outcome.to_json()


# --------------------------------------------------------------------------------------------- the batch
@dataclass
class _Planned:
    item: BatchItem
    key: str
    payload: dict[str, Any]
    attempt: int = 1


def _lock(out_dir: Path):
    fh = open(out_dir / LOCK_FILE, "w")
    try:
        fcntl.flock(fh, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except BlockingIOError:
        fh.close()
        raise InputError(f"another reisom batch is writing {out_dir} (lock {out_dir / LOCK_FILE}); wait for it or "
                         "choose another --out") from None
    return fh


def needs_gpu(reconstruct_args: list[str]) -> bool:
    """Whether ``--backend``/``--perception-config`` choose a foundation model for some stage."""
    backend, config_file = "", ""
    for flag, value in zip(reconstruct_args, reconstruct_args[1:]):
        if flag == "--backend":
            backend = value
        elif flag == "--perception-config":
            config_file = value
    config = perception_config_of(config_file, backend, [])
    return any(canonical_backend(s, getattr(config, s).backend) == canonical_backend(s, "foundation")
               for s in STAGES)


def plan(items: list[BatchItem], out_dir: Path, options: BatchOptions) -> tuple[list[_Planned], list[ItemOutcome]]:
    """Keys of every item; items whose folder is done under the same key are skipped."""
    settings = {"reconstruct_args": options.reconstruct_args,
                "config_files": {f: content_digest(f) for f in options.config_files}}
    todo, skipped = [], []
    for item in items:
        flags = item.reconstruct_flags()
        option_files = {k: content_digest(v) for k, v in item.options.items() if k in ("mesh", "mask")
                        or (k == "intrinsics" and Path(v).is_file())}
        key = item_key(content_digest(item.input), {"flags": flags, "files": option_files}, settings, __version__)
        result_dir = out_dir / ITEMS_DIR / item.item_id
        if done_key(result_dir) == key:
            earlier = read_marker(result_dir) or ItemOutcome(item.item_id, str(item.input), "done")
            earlier.status = "skipped"
            earlier.message = "already done (same input, options, configuration and reisom version)"
            earlier.seconds = 0.0
            skipped.append(earlier)
            continue
        payload = {"id": item.item_id, "input": str(item.input), "flags": flags,
                   "gt": str(item.gt) if item.gt else None}
        todo.append(_Planned(item, key, payload))
    return todo, skipped


class _LoopEngine:
    """One item after another in this process (no Ray)."""

    name = "loop"

    def __init__(self, options: BatchOptions) -> None:
        self.options = options
        self.queue: list[tuple[int, _Planned]] = []
        self.n = 0
        if options.stop_on_sigterm:
            raise_on_sigterm()

    def info(self) -> dict[str, Any]:
        return {"engine": "loop", "workers": 1}

    def submit(self, p: _Planned, out_dir: Path) -> int:
        self.n += 1
        self.queue.append((self.n, p))
        return self.n

    def wait(self, out_dir: Path) -> list[tuple[int, dict[str, Any] | BaseException]]:
        ref, p = self.queue.pop(0)
        return [(ref, run_item(p.payload, str(out_dir), p.key, self.options.reconstruct_args,
                               self.options.timeout_s, p.attempt))]

    def pending(self) -> int:
        return len(self.queue)

    def cancel(self) -> None:
        self.queue.clear()

    def shutdown(self) -> None:
        pass


class _RayEngine:
    """Items as Ray tasks on a local instance started here or on an existing cluster."""

    name = "ray"

    def __init__(self, options: BatchOptions) -> None:
        try:
            import ray
        except ImportError as exc:
            raise ReisomError("reisom batch runs on Ray, which is not installed here: `pip install ray` (the "
                              "project's lock pins it), or run with --engine loop") from exc
        self.ray = ray
        self.options = options
        gpus = options.gpus_per_item
        if gpus is None:
            gpus = 1.0 if needs_gpu(options.reconstruct_args) else 0.0
        self.gpus = gpus
        if options.address:
            ray.init(address=options.address, include_dashboard=False, log_to_driver=False,
                     configure_logging=False)
            self.workers = None
        else:
            cpus = os.cpu_count() or 1
            self.workers = options.workers or max(1, int(cpus // max(options.cpus_per_item, 1e-3)))
            ray.init(address="local", num_cpus=self.workers * options.cpus_per_item,
                     num_gpus=None if gpus == 0 else max(gpus * self.workers, 0), include_dashboard=False,
                     log_to_driver=False, configure_logging=False)
        self.terminated: int | None = None
        if options.stop_on_sigterm and threading.current_thread() is threading.main_thread():
            # ray.init installs its own SIGTERM handler (abort); record the signal instead and stop from wait()
            # (raising inside Ray's C-level wait would corrupt it)
            signal.signal(signal.SIGTERM, self._on_sigterm)
        self.remote = ray.remote(num_cpus=options.cpus_per_item, num_gpus=gpus, max_retries=0)(run_item)
        self.refs: dict[Any, Any] = {}

    def info(self) -> dict[str, Any]:
        res = self.ray.cluster_resources()
        return {"engine": "ray", "ray_version": self.ray.__version__, "address": self.options.address or "local",
                "workers": self.workers, "cpus_per_item": self.options.cpus_per_item, "gpus_per_item": self.gpus,
                "cluster_cpus": res.get("CPU"), "cluster_gpus": res.get("GPU", 0.0),
                "nodes": len(self.ray.nodes())}

    def submit(self, p: _Planned, out_dir: Path) -> Any:
        ref = self.remote.remote(p.payload, str(out_dir), p.key, self.options.reconstruct_args,
                                 self.options.timeout_s, p.attempt)
        self.refs[ref] = p
        return ref

    def _on_sigterm(self, signum: int, frame: Any) -> None:
        self.terminated = signum

    def wait(self, out_dir: Path) -> list[tuple[Any, dict[str, Any] | BaseException]]:
        if self.terminated is not None:
            raise Terminated(self.terminated)
        ready, _ = self.ray.wait(list(self.refs), num_returns=1, timeout=0.5)
        out = []
        for ref in ready:
            self.refs.pop(ref)
            try:
                out.append((ref, self.ray.get(ref)))
            except Exception as exc:  # noqa: BLE001 - a lost worker/node: Ray's exception, reported per item
                out.append((ref, exc))
        return out

    def pending(self) -> int:
        return len(self.refs)

    def cancel(self, grace_s: float = 30.0) -> None:
        """Interrupt the running items (their ``reisom reconstruct`` gets SIGTERM and removes its staging folder),
        wait up to ``grace_s`` for them, then kill the workers of any still running."""
        refs = list(self.refs)
        for ref in refs:
            with contextlib.suppress(Exception):
                self.ray.cancel(ref, force=False)
        with contextlib.suppress(Exception):
            _, refs = self.ray.wait(refs, num_returns=len(refs), timeout=grace_s)
        for ref in refs:
            with contextlib.suppress(Exception):
                self.ray.cancel(ref, force=True)
        self.refs.clear()

    def shutdown(self) -> None:
        with contextlib.suppress(Exception):
            self.ray.shutdown()


def run_batch(items: list[BatchItem], out_dir: str | Path, options: BatchOptions | None = None,
              on_item: Callable[[ItemOutcome], None] | None = None) -> BatchReport:
    """Run every item not already done; write ``DIR/batch.json`` after each; merge the finished items."""
    options = options or BatchOptions()
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    (out_dir / ITEMS_DIR).mkdir(exist_ok=True)
    lock = _lock(out_dir)
    t0 = time.monotonic()
    report = BatchReport(out_dir=out_dir, settings={"reconstruct_args": options.reconstruct_args,
                                                    "retry": options.retry, "timeout_s": options.timeout_s,
                                                    "task": options.task, "reisom": __version__})
    engine = None
    try:
        todo, skipped = plan(items, out_dir, options)
        by_id = {o.item_id: o for o in skipped}
        for item in items:  # report rows in input order
            report.items[item.item_id] = by_id.get(item.item_id) or ItemOutcome(item.item_id, str(item.input),
                                                                                 "interrupted",
                                                                                 message="not started")
        report.write()
        bar = None
        if options.progress:
            from tqdm import tqdm

            bar = tqdm(total=len(items), initial=len(skipped), desc="batch", unit="item", mininterval=0.5)
        try:
            if todo:
                engine = _LoopEngine(options) if options.engine == "loop" else _RayEngine(options)
                report.engine = engine.info()
                by_ref = {engine.submit(p, out_dir): p for p in todo}
                while engine.pending():
                    for ref, got in engine.wait(out_dir):
                        p = by_ref.pop(ref)
                        if isinstance(got, BaseException):
                            outcome = ItemOutcome(p.item.item_id, str(p.item.input), "lost", attempts=p.attempt,
                                                  message=f"worker lost: {type(got).__name__}: "
                                                          f"{str(got).splitlines()[0] if str(got) else ''}"[:2000],
                                                  key=p.key)
                        else:
                            outcome = ItemOutcome.from_json(got)
                        if outcome.status in RETRYABLE and p.attempt <= options.retry:
                            log.warning("batch: %s %s (attempt %d), retrying: %s", p.item.item_id, outcome.status,
                                        p.attempt, outcome.message)
                            p.attempt += 1
                            by_ref[engine.submit(p, out_dir)] = p
                            continue
                        report.items[p.item.item_id] = outcome
                        report.seconds = time.monotonic() - t0
                        report.write()
                        if on_item:
                            on_item(outcome)
                        if bar is not None:
                            bar.update(1)
                            bar.set_postfix_str(", ".join(f"{n} {s}" for s, n in sorted(report.counts().items())))
        except BaseException:
            if engine is not None:
                engine.cancel()
            for o in report.items.values():
                if o.status == "interrupted":
                    o.message = "stopped before it finished; rerun the same command to continue"
            report.seconds = time.monotonic() - t0
            report.write()
            raise
        finally:
            if bar is not None:
                bar.close()
            if engine is not None:
                engine.shutdown()
            if (out_dir / ITEMS_DIR).is_dir():  # items stopped mid-run: their reconstruct removes its own staging
                remove_abandoned_staging(out_dir / ITEMS_DIR, wait_s=30.0)  # folder, unless it was killed first
        if options.merge:
            _merge(report, items, options)
        report.seconds = time.monotonic() - t0
        report.write()
        return report
    finally:
        lock.close()


def _merge(report: BatchReport, items: list[BatchItem], options: BatchOptions) -> None:
    entries = [MergeEntry(i.item_id, Path(report.items[i.item_id].result_dir or
                                          report.out_dir / ITEMS_DIR / i.item_id), i.task or options.task)
               for i in items if report.items[i.item_id].status in ("done", "skipped")]
    if not entries:
        report.outputs["merge"] = "no item has a result; nothing merged"
        return
    try:
        index = write_index(entries, report.out_dir / INDEX_FILE)
        report.outputs["index"] = str(index)
        dataset = write_dataset(entries, report.out_dir / DATASET_DIR, options.export)
        report.outputs["dataset"] = str(dataset)
        report.outputs["episodes"] = [e.item_id for e in entries]
    except ReisomError as exc:
        report.outputs["merge_error"] = str(exc)
        log.error("batch: merged outputs not written: %s", exc)


__all__ = ["BatchOptions", "DEFAULT_TASK", "EXIT_PARTIAL", "format_table", "needs_gpu", "plan", "run_batch",
           "run_item"]
