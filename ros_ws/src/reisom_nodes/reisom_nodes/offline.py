"""Offline runs through the real node graph: play a bag into the perception and optimizer nodes over DDS on
loopback, record what the graph publishes, and write the result directory (``reisom reconstruct``) or a perception
bag (``reisom perceive``). Everything goes to a temporary name first and is moved into place only on success."""

from __future__ import annotations

import glob
import json
import logging
import os
import shutil
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from reisom_core import topics as T
from reisom_core.errors import InputError, ReisomError
from reisom_core.io.disk_errors import output_error

from reisom_nodes.graph import Graph, GraphError, GraphMode, NodeSpec
from reisom_nodes.record_plan import add_optimizer, perception_plan
from reisom_nodes.run_scope import RunScope
from reisom_nodes.stages import OPTIMIZER_REQUIRED, STAGES, Plan, depth_source_of, plan_offline, stages_for

log = logging.getLogger("reisom.offline")

RESULT_BAG = "result.mcap"
# Recorded into result.mcap: the camera image and calibration, every perception topic, every result topic.
RECORD_TOPICS = (T.RGB, T.CAMERA_INFO, T.PROMPT, T.PROMPT_MASK) + T.PERCEPTION_TOPICS + T.RESULT_TOPICS + \
    (T.END_OF_SEQUENCE, T.RUN_REPORT)
RECORDED = tuple(t.name for t in RECORD_TOPICS)


@dataclass
class OfflineOptions:
    mode: GraphMode | str = "auto"  # auto: in_process when every stage is replayed (only the optimizer runs)
    domain_id: int | None = None  # None: a private domain per run
    stage_parameters: dict[str, dict[str, Any]] = field(default_factory=dict)  # kind -> node parameters
    optimizer_parameters: dict[str, Any] = field(default_factory=dict)
    force_stages: tuple[str, ...] = ()
    timeout_s: float = 3600.0
    accept_partial: bool = False  # reconstruct the frames that arrived when some did not (flagged in summary.json)
    # Stage watchdog: a computed stage that published nothing new for this long ends the run naming the stage
    # and frame. Before its first output a stage gets ``stall_first_s`` (start-up, first frame); after that
    # ``stall_factor`` x its slowest frame so far, at least ``stall_min_s``: sized to the input, not fixed.
    stall_first_s: float = 180.0
    stall_factor: float = 10.0
    stall_min_s: float = 20.0
    # After the run ended (report / every output there), the recording waits for the messages still in flight
    # until every topic reached its count in the plan (reisom_nodes.record_plan); it gives up after this long
    # without a new message, and the count check then names what is missing.
    settle_s: float = 30.0
    progress: bool = True
    overwrite: bool = False
    log_dir: Path | None = None
    previews: bool = True  # DIR/preview/ through reisom_core.viz (when importable)
    quality: Any = None  # reisom_core.quality.QualityConfig (None: its defaults)
    accept_poor: bool = False  # a result below the quality gates is accepted (flagged in summary.json)


@dataclass
class OfflineRun:
    """What a run did (for summaries and benchmarks)."""

    plan: Plan
    frames: int
    report: dict[str, Any] | None = None
    counts: dict[str, int] = field(default_factory=dict)  # per recorded topic, the messages the result bag holds
    record_plan: Any = None  # reisom_nodes.record_plan.RecordPlan the counts were checked against
    seconds: dict[str, float] = field(default_factory=dict)
    mode: str = "processes"
    domain_id: int = 0
    quality: Any = None  # reisom_core.quality.QualityReport of the result


class _Staging:
    """A temporary directory next to ``final`` that replaces it only by ``commit()``. Its name carries the owning
    process id, so a later run into the same ``final`` removes what a killed run (SIGKILL) left behind."""

    def __init__(self, final: Path, overwrite: bool) -> None:
        self.final = final
        if final.exists() and not final.is_dir():
            raise InputError(f"output {final} exists and is not a directory")
        if final.is_dir() and any(final.iterdir()) and not overwrite:
            raise InputError(f"output directory {final} is not empty (use --overwrite to replace it)")
        prefix = f".{final.name}.{os.getpid()}-"
        max_name = os.pathconf(final.parent if final.parent.is_dir() else ".", "PC_NAME_MAX") \
            if hasattr(os, "pathconf") else 255
        if len(os.fsencode(prefix)) + 12 > max_name:  # + mkdtemp's random part and ".tmp"
            raise InputError(f"output name {final.name[:40]}... is {len(os.fsencode(final.name))} bytes long: with "
                             f"the staging prefix it would pass this file system's {max_name}-byte name limit; "
                             "choose a shorter --out name")
        final.parent.mkdir(parents=True, exist_ok=True)
        remove_abandoned_staging(final.parent, glob.escape(final.name))
        self.path = Path(tempfile.mkdtemp(prefix=prefix, suffix=".tmp", dir=final.parent))

    def commit(self) -> Path:
        os.chmod(self.path, 0o755)
        backup = None
        if self.final.exists():
            backup = self.final.with_name(f".{self.final.name}.old-{os.getpid()}")
            os.replace(self.final, backup)
        os.replace(self.path, self.final)
        if backup is not None:
            shutil.rmtree(backup, ignore_errors=True)
        return self.final

    def discard(self) -> None:
        shutil.rmtree(self.path, ignore_errors=True)


def remove_abandoned_staging(parent: Path, name_pattern: str = "*", wait_s: float = 0.0) -> list[Path]:
    """Remove the staging directories (``.NAME.<pid>-<random>.tmp``) under ``parent`` whose owning process ended
    (a run killed before it could clean up), waiting up to ``wait_s`` for owners still alive (a run stopping).
    Directories of live processes, this one included, are kept. Returns what was removed."""
    deadline = time.monotonic() + wait_s
    removed = []
    for old in sorted(parent.glob(f".{name_pattern}.*-*.tmp")):
        pid = old.name[:-len(".tmp")].rsplit(".", 1)[-1].split("-", 1)[0]
        if not pid.isdigit() or int(pid) == os.getpid():
            continue
        while Path(f"/proc/{pid}").exists() and time.monotonic() < deadline:
            time.sleep(0.1)
        if not Path(f"/proc/{pid}").exists() and old.exists():
            log.info("removing %s, left by a run that was killed (process %s)", old, pid)
            shutil.rmtree(old, ignore_errors=True)
            removed.append(old)
    return removed


def _resolve_mode(options: OfflineOptions, plan: Plan) -> OfflineOptions:
    """``auto``: one process when only the optimizer runs (no parallel stages to gain from, and no process
    start-up to pay: measured by ``reisom bench graph``), one process per node when perception stages run."""
    import dataclasses

    if options.mode == "auto":
        return dataclasses.replace(options, mode="processes" if plan.run else "in_process")
    if options.mode not in ("processes", "in_process"):
        raise InputError(f"graph mode must be auto, processes or in_process, got {options.mode!r}")
    return options


def _bag_summary(input_bag: Path) -> tuple[dict[str, int], int]:
    """Topic counts and the frame count of a bag whose per-frame stamps were checked (frame_plan: a missing,
    duplicated or corrupt-stamped frame is refused here, before any node starts)."""
    from reisom_core.io import BagReader
    from reisom_core.io.frame_plan import frame_plan

    with BagReader(input_bag) as reader:
        counts = {name: info.count for name, info in reader.topics.items()}
    return counts, frame_plan(input_bag).frames


PACE_WINDOW = 32  # the player keeps the computed stages within this many frames of each other


class _StageWatchdog:
    """Ends a run whose computed stage stopped publishing, naming the stage, its topic and the frame it is at. A
    stage ``pace_window`` frames ahead of the slowest one waits for the player (paced), and is not stalled."""

    def __init__(self, plan: Plan, frames: int, options: OfflineOptions, pace_window: int = PACE_WINDOW) -> None:
        self.pace_window = pace_window
        table = stages_for(plan.depth_source)
        self.topics = {o.name: k for k in plan.run for o in table[k].outputs if o.qos != "latched"}
        self.frames, self.options = frames, options
        now = time.monotonic()
        self.last: dict[str, tuple[int, float]] = {t: (0, now) for t in self.topics}
        self.slowest: dict[str, float] = {t: 0.0 for t in self.topics}
        self.progress = now  # last time any stage published (a stage waiting on a busy one is not stalled)

    def check(self, counts: dict[str, int]) -> None:
        now = time.monotonic()
        if any(counts.get(t, 0) != self.last[t][0] for t in self.topics):
            self.progress = now
        for topic, stage in self.topics.items():
            n, since = self.last[topic]
            c = counts.get(topic, 0)
            if c != n:
                if n > 0:
                    self.slowest[topic] = max(self.slowest[topic], (now - since) / max(1, c - n))
                self.last[topic] = (c, now)
                continue
            if c >= self.frames:
                continue
            if c - min(counts.get(t, 0) for t in self.topics) >= self.pace_window - 1:
                continue  # ahead of the slowest stage by the player's pace window: waiting for it, not stalled
            limit = self.options.stall_first_s if c == 0 else max(self.options.stall_min_s,
                                                                  self.options.stall_factor * self.slowest[topic])
            if now - max(since, self.progress) > limit:
                raise GraphError(f"stage {stage} stalled at frame {c} of {self.frames}: nothing new on {topic} for "
                                 f"{now - since:.0f} s (its slowest frame so far took {self.slowest[topic]:.1f} s); "
                                 "see the stage's log above")


def _subscriber_counts(specs: list[NodeSpec], record_topics: list[str], topics: list[str],
                       player_topics: list[str] = ()) -> list[str]:
    """``TOPIC=COUNT``: how many graph nodes (and the recorder; the player for ``player_topics``, those it paces
    on) subscribe to each of ``topics``."""
    counts = {t: (1 if t in record_topics else 0) + (1 if t in player_topics else 0) for t in topics}
    for spec in specs:
        inputs = [i.name for i in getattr(spec.node_class(), "INPUTS", ())]
        p = spec.parameters or {}
        unused = {T.DEPTH.name, T.ESTIMATED_DEPTH.name} if p.get("use_depth") is False else \
            {T.ESTIMATED_DEPTH.name if p.get("depth_source", "sensor") == "sensor" else T.DEPTH.name}
        if spec.kind == "scene":  # a scene backend estimating depth takes none (and publishes its own)
            from reisom_core.perception.backends import scene_estimates_depth

            from reisom_nodes.perception_params import perception_config_of

            config = perception_config_of(p.get("config_file", ""), p.get("backend", ""), list(p.get("overrides", [])))
            unused = {T.ESTIMATED_DEPTH.name} | ({T.DEPTH.name} if scene_estimates_depth(config) else set())
        if not p.get("use_hands", spec.kind != "object_pose"):  # the pose stage takes the hands only when told
            unused = set(unused) | {T.HAND_ESTIMATES.name}
        inputs = [i for i in inputs if i not in unused]
        for t in topics:
            if t in inputs:
                counts[t] += 1
    return [f"{t}={n}" for t, n in sorted(counts.items()) if n > 0]


def _depth_parameters(plan: Plan) -> dict[str, dict[str, Any]]:
    """Per computed stage: where its depth comes from (sensor or the scene's estimate) and, for the stages that
    can run without depth (mask, hand), whether any depth reaches them at all."""
    estimated = plan.depth_source == "estimated"
    available = T.DEPTH.name in plan.player_topics or T.ESTIMATED_DEPTH.name in plan.player_topics or \
        (estimated and "scene" in plan.run)
    out: dict[str, dict[str, Any]] = {}
    for kind in plan.run:
        # the scene stage's own backend decides whether it estimates depth; without any ("none") it is told too
        params: dict[str, Any] = {"depth_source": plan.depth_source} \
            if kind != "scene" or plan.depth_source == "none" else {}
        if kind in ("mask", "hand") and not available:
            params["use_depth"] = False
        out[kind] = params
    return out


def _stage_config(options: OfflineOptions, kind: str):
    """The PerceptionConfig the ``kind`` stage's node will build from its parameters."""
    from reisom_nodes.perception_params import perception_config_of

    p = options.stage_parameters.get(kind, {})
    return perception_config_of(p.get("config_file", ""), p.get("backend", ""), list(p.get("overrides", [])))


def scene_estimates_depth_of(options: OfflineOptions) -> bool:
    """Whether the run's scene backend estimates depth from RGB (the foundation one): an RGB-only bag then runs
    on estimated depth, else on none (the CPU RGB-only default)."""
    from reisom_core.perception.backends import scene_estimates_depth

    return scene_estimates_depth(_stage_config(options, "scene"))


def check_depth_source(plan: Plan, options: OfflineOptions, bag: Path) -> None:
    """Before anything starts: an RGB-only run on the CPU (no depth at all) needs the object's mesh when the
    object model is computed, and the CPU scene backend taking sensor depth must not have been chosen
    explicitly; InputError naming the ways out."""
    if plan.depth_source == "none":
        from reisom_core.perception.backends import (require_depth_source, require_object_model_without_depth,
                                                     rgb_only_config)

        if "object_model" in plan.run:
            require_object_model_without_depth(rgb_only_config(_stage_config(options, "object_model")),
                                               where=f"bag {bag}")
        if "scene" in plan.run:
            require_depth_source(rgb_only_config(_stage_config(options, "scene")), has_depth=False,
                                 where=f"bag {bag}")
        return
    if plan.depth_source != "estimated" or "scene" not in plan.run:
        return
    from reisom_core.perception.backends import require_depth_source

    from reisom_nodes.perception_params import perception_config_of

    table = stages_for("estimated")
    users = [k for k in plan.run if T.ESTIMATED_DEPTH in table[k].inputs]
    p = options.stage_parameters.get("scene", {})
    config = perception_config_of(p.get("config_file", ""), p.get("backend", ""), list(p.get("overrides", [])))
    require_depth_source(config, has_depth=False,
                         where=f"bag {bag}" + (f" (the {', '.join(users)} stage(s) need depth)" if users else ""))


def _run_graph(input_bag: Path, out_bag: Path, plan: Plan, frames: int, options: OfflineOptions,
               with_optimizer: bool, done_when: Any, record_plan_of: Any) -> OfflineRun:
    """Start the graph (computed stages [+ optimizer]), a recorder in this process and the player; wait until
    ``done_when(recorder, run)`` is true, then until the recording holds what ``record_plan_of(run)`` (a
    record_plan.RecordPlan) expects; write ``out_bag`` and check its counts against that plan (GraphError)."""
    scope = RunScope.acquire(options.domain_id)  # a domain no other run holds, this process's DDS partition
    if scope.token is None and options.mode == "processes":
        log.info("this process's DDS profile was fixed before the run (a participant existed): the run's node "
                 "processes are isolated by the ROS domain lock (%d) only, not by a partition token",
                 scope.domain_id)
    try:
        return _run_graph_in(scope, input_bag, out_bag, plan, frames, options, with_optimizer, done_when,
                             record_plan_of)
    finally:
        scope.release()


def _settle(recorder: Any, expected: Any, graph: Graph, local: Graph, settle_s: float) -> None:
    """Wait until the recording reached every count of ``expected``, or nothing new arrived for ``settle_s``."""
    last, since = recorder.counts(), time.monotonic()
    while not expected.reached(last) and time.monotonic() - since < settle_s:
        time.sleep(0.05)
        graph.check()
        if graph is not local:
            local.check()
        now = recorder.counts()
        if now != last:
            last, since = now, time.monotonic()


def _run_graph_in(scope: RunScope, input_bag: Path, out_bag: Path, plan: Plan, frames: int,
                  options: OfflineOptions, with_optimizer: bool, done_when: Any, record_plan_of: Any) -> OfflineRun:
    domain = scope.domain_id
    offline = {"offline": True}
    depth = _depth_parameters(plan)
    # the mask node leaves the hands out when hand estimates exist in this graph (computed or replayed)
    hands = {} if (T.HAND_ESTIMATES.name in plan.player_topics or "hand" in plan.run) else {"use_hands": False}
    # without depth (silhouettes) the pose stage also takes the hands: their pixels are known to hide the object
    pose_hands = {"use_hands": True} if plan.depth_source == "none" and not hands else {}
    specs = [NodeSpec(kind, parameters={**offline, **depth[kind], **(hands if kind == "mask" else {}),
                                        **(pose_hands if kind == "object_pose" else {}),
                                        **options.stage_parameters.get(kind, {})}) for kind in plan.run]
    if with_optimizer:
        # the stage watchdog below names a stalled stage (sized to its slowest frame); the optimizer's own wait
        # after the end of the sequence must not end the run first while a slow stage is still working
        specs.append(NodeSpec("optimizer", parameters={**offline, "exit_after_run": True,
                                                      "accept_partial": options.accept_partial,
                                                      "eos_idle_timeout_s": options.stall_first_s + 60.0,
                                                      **options.optimizer_parameters}))
    record = list(RECORDED)
    waits = _subscriber_counts(specs, record, plan.player_topics)
    # computed per-frame outputs pace the player (bounded queues in the stage nodes)
    pace = [o.name for k in plan.run for o in stages_for(plan.depth_source)[k].outputs if o.qos != "latched"]
    # each stage waits for its outputs' subscribers (the graph's, the recorder's, the player's pace) before its
    # first frame: discovery is asynchronous, and a message published before a subscription matched is lost to it
    for spec in specs:
        if spec.kind in plan.run:
            outputs = [o.name for o in stages_for(plan.depth_source)[spec.kind].outputs]
            counts = _subscriber_counts(specs, record, outputs, pace)
            spec.parameters = {"wait_for_subscribers": counts, **(spec.parameters or {})}
    played = [w.rsplit("=", 1)[0] for w in waits]  # topics nobody in the graph takes are not played
    recorder_spec = NodeSpec("recorder", parameters={**offline, "output": str(out_bag), "topics": record,
                                                     "stamp_source": "header", "stream": False})
    player_spec = NodeSpec("player", parameters={
        **offline, "bag": str(input_bag), "rate": 0.0, "topics": played,
        "wait_for_subscribers": waits, "wait_timeout_s": 120.0, "pace_topics": pace, "announce_sequence": True,
        "pace_timeout_s": options.stall_first_s + 60.0,  # the stage watchdog below names a stall first
        "pace_window": PACE_WINDOW})
    run = OfflineRun(plan=plan, frames=frames, mode=options.mode, domain_id=domain)
    t0 = time.monotonic()
    # in_process: the whole run is one private Context (no discovery: no message from outside the run, per run)
    local = Graph([recorder_spec], "in_process", scope=scope, private=options.mode == "in_process")
    graph = Graph(specs, options.mode, log_dir=options.log_dir, scope=scope) if options.mode == "processes" else local
    bar = None
    try:
        local.start()
        recorder = local.nodes[recorder_spec.name]
        if options.mode == "processes":
            graph.start()
        else:
            local.start(specs)
        graph.start([player_spec])
        run.seconds["startup"] = time.monotonic() - t0
        if options.progress:
            from tqdm import tqdm

            bar = tqdm(total=frames, desc="perception", unit="frame", leave=False, mininterval=1.0)
        deadline = t0 + options.timeout_s
        watchdog = _StageWatchdog(plan, frames, options, PACE_WINDOW)
        while True:
            graph.check()
            if graph is not local:
                local.check()
            counts = recorder.counts()
            if counts and "first_message" not in run.seconds:
                run.seconds["first_message"] = time.monotonic() - t0  # nodes up and discovered, player started
            if counts.get(T.END_OF_SEQUENCE.name) and "played" not in run.seconds:
                run.seconds["played"] = time.monotonic() - t0
            if counts.get(T.RUN_REPORT.name) and "report" not in run.seconds:
                run.seconds["report"] = time.monotonic() - t0
            if bar is not None:
                n = min(frames, counts.get(T.HAND_ESTIMATES.name, 0))
                if n > bar.n:
                    bar.update(n - bar.n)
                    if with_optimizer and n >= frames:
                        bar.set_description("optimizing")
            if done_when(recorder, run):
                break
            watchdog.check(counts)
            if time.monotonic() > deadline:
                raise GraphError(f"the graph did not finish within {options.timeout_s:.0f} s; recorded so far: "
                                 f"{json.dumps(counts)}")
            time.sleep(0.05)
        run.record_plan = record_plan_of(run)
        _settle(recorder, run.record_plan, graph, local, options.settle_s)
        run.seconds["graph"] = time.monotonic() - t0
        recorder.finish()
        run.counts = dict(recorder.written_counts)
        run.record_plan.check(run.counts)  # a lost, duplicated or foreign message fails the run
    finally:
        if bar is not None:
            bar.close()
        if graph is not local:
            graph.stop()
        local.stop()
    return run


def _report_of(recorder: Any) -> dict[str, Any] | None:
    """The last RunReport the recorder received, decoded."""
    from reisom_core.io.cdr import deserialize

    with recorder.recording.lock:
        raws = [m[4] for m in recorder.recording.messages if m[0] == T.RUN_REPORT.name]
    if not raws:
        return None
    msg = deserialize(raws[-1], T.RUN_REPORT.msgtype, where=f"topic {T.RUN_REPORT.name}")
    details = json.loads(msg.details_json) if msg.details_json else {}
    return {"node": msg.node, "status": msg.status, "message": msg.message, "num_frames": int(msg.num_frames),
            "details": details}


def _resolved_bag(input_bag: str | Path) -> Path:
    """The .mcap file of a bag path (a rosbag2 folder's single .mcap), checked readable before anything runs."""
    from reisom_core.io.bag_reader import BagReader

    with BagReader(input_bag, verify=False) as reader:
        return Path(reader.path)


def _apply_side(options: OfflineOptions, side: str | None) -> OfflineOptions:
    """The hand side chosen for the run (``--side`` or the bag's import record) into the hand and optimizer nodes."""
    import copy

    if not side:
        return options
    options = copy.deepcopy(options)
    hand = options.stage_parameters.setdefault("hand", {})
    hand["overrides"] = list(hand.get("overrides", [])) + [f"hand.side={side}"]
    options.optimizer_parameters["side"] = side
    return options


def reconstruct_offline(input_bag: str | Path, out_dir: str | Path, options: OfflineOptions | None = None,
                        config_dict: dict | None = None, prepare: Any = None) -> OfflineRun:
    """``reisom reconstruct``: DIR/result.mcap, DIR/trajectory.npz, DIR/summary.json and DIR/preview/.

    ``prepare(staging_dir)`` (optional) turns the source into the input bag inside the staging directory first
    (``reisom import``), returning a PreparedInput (bag, info, side, warnings); it ends up as DIR/input.mcap."""
    options = options or OfflineOptions()
    out_dir = Path(out_dir)
    try:
        staging = _Staging(out_dir, options.overwrite)
    except OSError as exc:
        raise output_error(exc, out_dir) or exc from None
    try:
        prepared = prepare(staging.path) if prepare is not None else None
        input_bag = prepared.bag if prepared is not None else _resolved_bag(input_bag)
        options = _apply_side(options, getattr(prepared, "side", None))
        counts, frames = _bag_summary(input_bag)
        plan = plan_offline(counts, OPTIMIZER_REQUIRED, options.force_stages, bag=f"bag {input_bag}",
                            estimates_depth=scene_estimates_depth_of(options))
        check_depth_source(plan, options, input_bag)
        log.info("%s", plan.describe())
        options = _resolve_mode(options, plan)
        result_bag = staging.path / RESULT_BAG

        def finished(recorder: Any, run: OfflineRun) -> bool:
            report = _report_of(recorder)
            if report is None:
                return False
            if report["status"] != "ok":
                raise GraphError(f"node {report['node']}: {report['message']}")
            run.report = report
            c = recorder.counts()
            n = report["num_frames"]
            accepted = (report["details"].get("completeness") or {}).get("accepted_partial", False)
            if n != frames and not accepted:
                raise GraphError(f"node {report['node']} reconstructed {n} of the input's {frames} frames "
                                 "(incomplete input; --accept-partial keeps such a result, flagged in summary.json)")
            return c.get(T.HAND_STATE.name, 0) >= n and c.get(T.HAND_TRAJECTORY.name, 0) >= 1 and \
                c.get(T.GRASP_EVENT.name, 0) >= 1

        def record_plan_of(run: OfflineRun) -> Any:
            details = (run.report or {}).get("details", {})
            partial = bool((details.get("completeness") or {}).get("accepted_partial"))
            expected = perception_plan(plan, counts, frames, RECORDED, options.stage_parameters, partial)
            add_optimizer(expected, run.report["num_frames"], details.get("published"),
                          bool(options.optimizer_parameters.get("publish_markers", True)))
            return expected

        run = _run_graph(input_bag, result_bag, plan, frames, options, True, finished, record_plan_of)
        _write_result_files(staging.path, input_bag, run, config_dict, options.previews, prepared, options.quality,
                            options.accept_poor)
        staging.commit()
        return run
    except OSError as exc:
        staging.discard()
        raise output_error(exc, out_dir) or exc from None
    except BaseException:
        staging.discard()
        raise


def _write_result_files(out: Path, input_bag: Path, run: OfflineRun, config_dict: dict | None,
                        previews: bool = True, prepared: Any = None, quality_config: Any = None,
                        accept_poor: bool = False) -> None:
    from reisom_core.io.result_bag import read_result_bag
    from reisom_core.quality import QualityConfig, assess_quality, quality_inputs_from_bags
    from reisom_core.io.results import write_result_dir
    from reisom_core.io.sequence_bag import read_perception_sequence

    t0 = time.monotonic()
    result_bag = out / RESULT_BAG
    result = read_result_bag(result_bag)
    details = (run.report or {}).get("details", {})
    result.losses = dict(details.get("losses", {}))
    result.timings_s = dict(details.get("timings_s", {}))
    result.warnings = list(details.get("warnings", [])) + list(result.warnings)
    result.evidence_gate = dict(details.get("evidence_gate", {}))
    result.camera_track = dict(details.get("camera_track", {}))
    if details.get("hand_model"):
        result.hand_model = details["hand_model"]
    if prepared is not None:
        result.warnings = list(prepared.warnings) + list(result.warnings)
    sequence = read_perception_sequence(result_bag, side=result.hand.side, name=input_bag.stem)
    extra = {"input_bag": str(input_bag), "graph": {"mode": run.mode, "domain_id": run.domain_id,
                                                   "computed_stages": run.plan.run,
                                                   "replayed_stages": run.plan.replayed,
                                                   "seconds": {k: round(v, 3) for k, v in run.seconds.items()}},
             "recorded_messages": run.counts,
             "recorded_vs_plan": run.record_plan.to_json(run.counts) if run.record_plan is not None else {},
             "completeness": {"frames_in_input": run.frames, "frames_reconstructed": result.num_frames,
                              "complete": result.num_frames == run.frames,
                              **({"accepted_partial": True, "missing_frames": details["completeness"]["missing"]}
                                 if details.get("completeness") else {})}}
    if prepared is not None:
        extra["input"] = {**(prepared.info or {}), "imported": prepared.imported, "kind": prepared.kind}
        if prepared.imported:
            extra["input_bag"] = input_bag.name  # imported into the result directory (relative path)
    t1 = time.monotonic()
    qcfg = quality_config or QualityConfig()
    report = assess_quality(sequence, result, quality_inputs_from_bags(sequence, result_bag, input_bag, details, qcfg),
                            qcfg)
    report.accepted_poor = bool(accept_poor and not report.passed)
    run.quality = report
    run.seconds["quality"] = time.monotonic() - t1
    write_result_dir(out, result, sequence, config_dict or details.get("config", {}), extra, quality=report)
    run.seconds["files"] = time.monotonic() - t0
    if not previews:
        return
    try:
        from reisom_core.viz.previews import write_previews
    except ImportError as exc:
        log.warning("previews skipped: reisom_core.viz is not available (%s)", exc)
        return
    write_previews(out, input_bag, out / "preview")
    run.seconds["previews"] = time.monotonic() - t0 - run.seconds["files"]


def _with_import_record(input_bag: Path, bag: Path) -> Path:
    """``bag`` with the input's ``reisom.import`` metadata record (source, calibration origin, prompt, side,
    warnings) copied in, so a reconstruction of the perception bag knows how its input was made."""
    from reisom_core.io import BagReader, BagWriter

    with BagReader(input_bag, verify=False) as reader:
        record = reader.metadata(T.IMPORT_METADATA)
    if record is None:
        return bag
    out = bag.with_name(bag.stem + ".with-import" + bag.suffix)
    with BagReader(bag, verify=False) as reader, BagWriter(out) as writer:
        for raw in reader.raw_messages():
            writer.add(raw.topic, raw.msgtype, raw.data, raw.stamp_ns)
        writer.add_metadata(T.IMPORT_METADATA, record)
    return out


def perceive_offline(input_bag: str | Path, out_bag: str | Path, options: OfflineOptions | None = None,
                     stages: tuple[str, ...] | None = None, prepare: Any = None) -> OfflineRun:
    """``reisom perceive``: run the perception nodes on a bag and record their topics into ``out_bag``.
    ``prepare(tmp_dir)``: as for reconstruct_offline (the imported bag is discarded afterwards)."""
    options = options or OfflineOptions()
    out_bag = Path(out_bag)
    if out_bag.exists() and not options.overwrite:
        raise InputError(f"{out_bag} exists (use --overwrite to replace it)")
    out_bag.parent.mkdir(parents=True, exist_ok=True)
    try:
        tmp_dir = Path(tempfile.mkdtemp(prefix=f".{out_bag.name}.", suffix=".tmp", dir=out_bag.parent))
    except OSError as exc:
        raise output_error(exc, out_bag) or exc from None
    try:
        prepared = prepare(tmp_dir) if prepare is not None else None
        input_bag = prepared.bag if prepared is not None else _resolved_bag(input_bag)
        options = _apply_side(options, getattr(prepared, "side", None))
        counts, frames = _bag_summary(input_bag)
        stages = tuple(stages or STAGES)
        estimates = scene_estimates_depth_of(options)
        table = stages_for(depth_source_of(counts, estimates))
        required = tuple(o for k in stages for o in table[k].outputs)
        plan = plan_offline(counts, required, force=stages, bag=f"bag {input_bag}", estimates_depth=estimates)
        check_depth_source(plan, options, input_bag)
        options = _resolve_mode(options, plan)
        per_frame = [o.name for k in plan.run for o in table[k].outputs if o.qos != "latched"]
        once = [o.name for k in plan.run for o in table[k].outputs if o.qos == "latched"]
        tmp_bag = tmp_dir / out_bag.name

        def finished(recorder: Any, run: OfflineRun) -> bool:
            c = recorder.counts()
            return all(c.get(t, 0) >= frames for t in per_frame) and all(c.get(t, 0) >= 1 for t in once)

        def record_plan_of(run: OfflineRun) -> Any:
            return perception_plan(plan, counts, frames, RECORDED, options.stage_parameters)

        run = _run_graph(input_bag, tmp_bag, plan, frames, options, False, finished, record_plan_of)
        tmp_bag = _with_import_record(input_bag, tmp_bag)
        os.replace(tmp_bag, out_bag)
        return run
    except OSError as exc:
        raise output_error(exc, out_bag) or exc from None
    finally:
        shutil.rmtree(tmp_dir, ignore_errors=True)


__all__ = ["OfflineOptions", "OfflineRun", "RECORD_TOPICS", "RESULT_BAG", "ReisomError", "perceive_offline",
           "reconstruct_offline"]
