"""``reisom bench live``: a 30 fps RGB-D bag played at its recorded rate into the live graph (graph_live.yaml: every
stage on the newest frame it can take, sliding-window optimizer), next to the offline run of the same bag.

The bag: by default the recipe of bags/hoi4d_mug_raw.mcap (``reisom synth``, hoi4d profile, mug, seed 2, 256x192,
raw only) synthesized at bench time with ``--frames`` frames (150: a 5 s stream, longer than the graph's start-up
and the first object model, so that "while the stream runs" is reachable; 36 is the committed bag's length, not its
bytes: the generator changed since it was made), or ``--bag`` (``--bag bags/hoi4d_mug_raw.mcap``: the committed
bag). The offline run reconstructs the same bag.

Prints per stage the frames it processed per second and its coverage of the sequence; the hand states counted by
when they first arrived (while the stream ran, and after it: the final run's) and the frame they came in
(header.frame_id: scene or camera before the world frame, world after); the hand-state rate while the stream ran
and over its second half; the latency from a frame's camera_info arriving to its first hand state arriving (both
seen by this process), and to its refined (window) state as the optimizer measured it; and the reconstruction's
metrics against the ground truth next to the offline run's (all frames, and the live run's frames only). Targets
on 2 cores: coverage >= 90 % of the duration, hand states >= 10 Hz, latency p95 <= 1 s, MRPE <= 1.2x offline.
Other processes on the machine slow the live stages down (they skip more): the figures are then pessimistic, and
the command says the load it saw.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import tempfile
import threading
import time
from pathlib import Path
from typing import Any

import numpy as np

NAME = "live"
HELP = "play a 30 fps bag at rate 1.0 into the live graph: per-stage rate, coverage, latency, metrics vs offline"

GRAPH = Path(__file__).resolve().parents[3] / "config" / "graph_live.yaml"  # ros_ws/src/reisom_nodes/config
# bags/README.md's recipe of bags/hoi4d_mug_raw.mcap (36 frames there), synthesized here with --frames frames
BENCH_SYNTH = {"object": "ycb:025_mug", "profile": "hoi4d", "seed": 2, "width": 256, "height": 192,
               "raw_only": True, "hand_model": "open", "rgb_noise_sigma": 0.0}
DEFAULT_FRAMES = 150


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--bag", default=None, help="RGB-D bag with a prompt (default: bags/hoi4d_mug_raw.mcap's "
                        "recipe synthesized with --frames frames; --bag bags/hoi4d_mug_raw.mcap: the committed bag)")
    parser.add_argument("--frames", type=int, default=None,
                        help=f"frames of the synthesized bench bag (default: {DEFAULT_FRAMES} = a 5 s stream; 36: "
                        "the committed bag's length); not with --bag")
    parser.add_argument("--gt", default=None, help="its ground truth (default: BAG with .gt.npz)")
    parser.add_argument("--rate", type=float, default=1.0, help="playback rate (1.0: the camera's own)")
    parser.add_argument("--graph", default=str(GRAPH), help="the live graph (default: config/graph_live.yaml)")
    parser.add_argument("--window", type=float, default=None, help="optimizer window_s (default: the graph's)")
    parser.add_argument("--no-offline", action="store_true", help="skip the offline run of the same bag")
    parser.add_argument("--timeout", type=float, default=600.0, help="give up after this many seconds")
    parser.add_argument("--json", default=None, help="also write the figures here")
    parser.add_argument("--keep", default=None, help="keep the live run's recording (no images) and node logs in "
                        "this folder")


class _Probe:
    """In this process: arrival times of camera_info and hand states, and the RunReports, on the graph's domain."""

    def __init__(self, domain: int) -> None:
        import rclpy
        from rclpy.context import Context
        from rclpy.executors import SingleThreadedExecutor

        from reisom_core import topics as T
        from reisom_core.io.cdr import deserialize

        from reisom_nodes.node_base import ReisomNode
        from reisom_nodes.recorder import header_stamp_ns

        self.context = Context()
        rclpy.init(context=self.context, domain_id=domain)
        self.node = ReisomNode("reisom_bench_live_probe", context=self.context,
                               parameters={"offline": True})  # deep reliable queues: every state is counted
        self.info_at: dict[int, float] = {}
        self.state_at: dict[int, float] = {}  # stamp -> when its first hand state arrived
        self.state_frame: dict[int, str] = {}  # stamp -> the frame (header.frame_id) of its first hand state
        self.reports: list[dict[str, Any]] = []
        self.lock = threading.Lock()

        def on_info(raw: bytes) -> None:
            stamp = header_stamp_ns(bytes(raw), T.CAMERA_INFO.msgtype)
            with self.lock:
                self.info_at.setdefault(stamp, time.monotonic())

        def on_state(raw: bytes) -> None:
            now = time.monotonic()
            header = deserialize(bytes(raw), T.HAND_STATE.msgtype).header
            stamp = int(header.stamp.sec) * 1_000_000_000 + int(header.stamp.nanosec)
            with self.lock:
                if stamp not in self.state_at:
                    self.state_at[stamp] = now
                    self.state_frame[stamp] = str(header.frame_id)

        def on_report(raw: bytes) -> None:
            msg = deserialize(bytes(raw), T.RUN_REPORT.msgtype)
            details = json.loads(msg.details_json) if msg.details_json else {}
            with self.lock:
                self.reports.append({"node": msg.node, "status": msg.status, "message": msg.message,
                                     "num_frames": int(msg.num_frames), "details": details, "at": time.monotonic()})

        self.statuses: dict[str, Any] = {}  # node -> its last StageStatus (/reisom/status)
        self.status_count = 0

        def on_status(raw: bytes) -> None:
            msg = deserialize(bytes(raw), T.STATUS.msgtype)
            with self.lock:
                self.statuses[msg.node] = msg
                self.status_count += 1

        self.node.raw_subscription(T.CAMERA_INFO, on_info)
        self.node.raw_subscription(T.HAND_STATE, on_state)
        self.node.raw_subscription(T.RUN_REPORT, on_report)
        from reisom_core.errors import InputError

        try:
            self.node.raw_subscription(T.STATUS, on_status)
        except InputError:  # reisom_msgs built before StageStatus: the RunReports still carry the figures
            self.status_count = -1
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        self._thread = threading.Thread(target=self._spin, daemon=True)
        self._thread.start()

    def _spin(self) -> None:
        while self.context.ok():
            try:
                self.executor.spin_once(timeout_sec=0.05)
            except Exception:
                return

    def final_report(self) -> dict[str, Any] | None:
        with self.lock:
            finals = [r for r in self.reports if r["node"] == "reisom_optimizer"]
        return finals[-1] if finals else None

    def stage_reports(self) -> dict[str, dict[str, Any]]:
        out: dict[str, dict[str, Any]] = {}
        with self.lock:
            for r in self.reports:
                stage = r["details"].get("stage")
                if stage:
                    merged = out.setdefault(stage, {"processed": set(), "skipped": set()})
                    merged["processed"].update(r["details"].get("processed_stamps_ns", []))
                    merged["skipped"].update(r["details"].get("skipped_stamps_ns", []))
                    merged["last"] = r["details"]
        return out

    def close(self) -> None:
        self.node.destroy_node()
        self.context.try_shutdown()
        self._thread.join(timeout=2.0)


def _subset(obj: Any, index: np.ndarray, n: int) -> Any:
    """A dataclass with every array of leading length ``n`` indexed by ``index`` (nested dataclasses too)."""
    changes = {}
    for f in dataclasses.fields(obj):
        value = getattr(obj, f.name)
        if dataclasses.is_dataclass(value) and not isinstance(value, type):
            changes[f.name] = _subset(value, index, n)
        elif isinstance(value, np.ndarray) and value.ndim >= 1 and value.shape[0] == n:
            changes[f.name] = value[index]
    return dataclasses.replace(obj, **changes)


def _metrics_on(gt, result, stamps_ns: np.ndarray, align: str = "object") -> dict[str, float]:
    """The reisom row of ``result`` against ``gt``, both on the frames at ``stamps_ns`` (present in both), the
    result put into the ground truth's world by ``align`` (reisom_core.evaluation.alignment: its first frame's
    object pose, or camera pose)."""
    from reisom_core.evaluation import evaluate_against_gt

    gt_ns = np.round(np.asarray(gt.stamps_s) * 1e9).astype(np.int64)
    res_ns = np.round(np.asarray(result.stamps_s) * 1e9).astype(np.int64)
    common = np.intersect1d(np.intersect1d(gt_ns, res_ns), stamps_ns)
    gi = np.searchsorted(gt_ns, common)
    ri = np.searchsorted(res_ns, common)
    sub_gt = _subset(gt, gi, len(gt_ns))
    sub_res = _subset(result, ri, len(res_ns))
    if sub_res.grasp_frame is not None:
        later = np.flatnonzero(ri >= result.grasp_frame)
        sub_res = dataclasses.replace(sub_res, grasp_frame=int(later[0]) if later.size else None)
    return evaluate_against_gt(sub_gt, None, sub_res, align=align)["reisom"]


def _stats(values: list[float]) -> dict[str, float] | None:
    if not values:
        return None
    arr = np.asarray(values, dtype=np.float64)
    return {"count": int(arr.size), "median": round(float(np.median(arr)), 3),
            "p95": round(float(np.percentile(arr, 95)), 3), "max": round(float(arr.max()), 3)}


def _state_figures(probe: _Probe, frames: list[int], rate: float) -> dict[str, Any]:
    """The hand states as this process saw them: each frame's first state, counted by when it arrived (while the
    stream ran: from the second frame's camera_info to the last frame's, the first frame being primed for
    seconds before the stream starts; after it: mostly the final run's) and by its frame, the rate while the
    stream ran and over its second half, and the latency from a frame's camera_info to its first state (the
    primed first frame excluded)."""
    with probe.lock:
        first = dict(probe.state_at)
        frame_of = dict(probe.state_frame)
        info = dict(probe.info_at)
    stream = sorted(s for s in frames if s in info)
    if len(stream) < 2:
        raise RuntimeError(f"only {len(stream)} of the {len(frames)} frames' camera_info arrived here")
    start, end = info[stream[1]], max(info[s] for s in stream)
    stream_s = max(end - start, 1e-3)
    during = {s: t for s, t in first.items() if start <= t <= end}
    second_half = sum(1 for t in during.values() if t >= end - stream_s / 2)
    by_frame: dict[str, int] = {}
    for s in during:
        by_frame[frame_of[s]] = by_frame.get(frame_of[s], 0) + 1
    primed = min(frames)
    lat = [first[s] - info[s] for s in first if s in info and s != primed]
    lat_during = [during[s] - info[s] for s in during if s in info and s != primed]
    return {"stream_s": round(stream_s, 2), "bag_s": round((max(frames) - min(frames)) / 1e9 / rate, 2),
            "hand_states": len(first), "hand_states_during_stream": len(during),
            "hand_states_after_stream": sum(1 for t in first.values() if t > end),
            "hand_states_during_stream_by_frame": by_frame,
            "hand_state_hz_during_stream": round(len(during) / stream_s, 2),
            "hand_state_hz_second_half": round(second_half / (stream_s / 2), 2),
            "latency_s": _stats(lat), "latency_during_stream_s": _stats(lat_during)}


def _cpu_s(pid: int) -> float:
    """CPU seconds (user + system) a process and its descendants used so far (Linux /proc; 0 when gone)."""
    total, todo, seen = 0.0, [pid], set()
    tick = os.sysconf("SC_CLK_TCK")
    while todo:
        p = todo.pop()
        if p in seen:
            continue
        seen.add(p)
        try:
            fields = Path(f"/proc/{p}/stat").read_text().rsplit(")", 1)[1].split()
            total += (int(fields[11]) + int(fields[12])) / tick  # utime, stime
            for task in Path(f"/proc/{p}/task").iterdir():
                todo += [int(c) for c in (task / "children").read_text().split()]
        except (OSError, ValueError, IndexError):
            continue
    return total


def _cpu_by_node(graph: Any) -> dict[str, float]:
    return {name: _cpu_s(proc.pid) for name, proc in graph.procs.items()}


def _live_run(args: argparse.Namespace, bag: Path, tmp: Path) -> dict[str, Any]:
    from reisom_core import topics as T
    from reisom_core.io import BagReader
    from reisom_core.io.result_bag import read_result_bag

    from reisom_nodes.graph import Graph, NodeSpec, load_graph_file
    from reisom_nodes.offline import RECORD_TOPICS
    from reisom_nodes.run_scope import RunScope

    specs, _, _ = load_graph_file(args.graph)
    if args.window is not None:
        for spec in specs:
            if spec.kind == "optimizer":
                spec.parameters["window_s"] = float(args.window)
    with BagReader(bag) as reader:
        frames = sorted(s for _, s, _ in reader.messages(T.CAMERA_INFO.name))
    scope = RunScope.acquire()  # a private domain no other run holds
    domain = scope.domain_id
    out_bag = tmp / "live.mcap"
    # what the figures read (the result, its /tf, the perception outputs), not the images: recording 50 MB of them
    # in this process would take CPU from the graph it measures
    images = (T.RGB, T.OBJECT_MASK, T.ESTIMATED_DEPTH, T.PROMPT_MASK)
    record = [t.name for t in RECORD_TOPICS if t not in images] + [T.RUN_REPORT.name]
    local = Graph([NodeSpec("recorder", parameters={"output": str(out_bag), "topics": sorted(set(record)),
                                                    "stamp_source": "header", "stream": False})],
                  "in_process", scope=scope)
    graph = Graph(specs, "processes", scope=scope, log_dir=tmp / "logs")
    probe = None
    perception = sum(1 for s in specs if s.kind in ("mask", "scene", "object_model", "object_pose", "hand"))
    figures: dict[str, Any] = {"frames": len(frames), "rate": args.rate}
    load0 = os.getloadavg()
    try:
        local.start()
        probe = _Probe(domain)
        t0 = time.monotonic()
        graph.start()
        waits = [f"{T.RGB.name}={perception + 0}", f"{T.CAMERA_INFO.name}={perception + 3}",
                 f"{T.PROMPT.name}=1"]
        player = NodeSpec("player", parameters={"bag": str(bag), "rate": float(args.rate), "offline": False,
                                                "wait_for_subscribers": waits, "wait_timeout_s": 300.0,
                                                "prime_s": 3.0})
        graph.start([player])
        print(f"live graph: {len(specs)} nodes starting (domain {domain}); the player waits until they subscribe",
              flush=True)
        cpu0 = None  # each node's CPU seconds when the stream started (the second frame, the first is primed)
        while not graph.done(player.name):
            graph.check()
            if time.monotonic() - t0 > args.timeout:
                raise RuntimeError(f"the player did not finish within {args.timeout:.0f} s")
            if cpu0 is None and len(probe.info_at) >= 2:
                cpu0, streamed = _cpu_by_node(graph), time.monotonic()
            time.sleep(0.05)
        figures["startup_s"] = round(min(probe.info_at.values(), default=time.monotonic()) - t0, 1)
        played = time.monotonic()
        cpu1 = _cpu_by_node(graph)
        while probe.final_report() is None:
            graph.check()
            if time.monotonic() - t0 > args.timeout:
                raise RuntimeError(f"no final report from the optimizer within {args.timeout:.0f} s")
            time.sleep(0.1)
        report = probe.final_report()
        cpu2 = _cpu_by_node(graph)
        if cpu0 is not None:  # what each node (the optimizer with its run worker) cost while the stream ran
            span = max(played - streamed, 1e-3)
            figures["cpu_during_stream"] = {
                "stream_s": round(span, 2), "cores": os.cpu_count(),
                "nodes": {n: {"cpu_s": round(cpu1[n] - cpu0.get(n, 0.0), 2),
                              "cores_used": round((cpu1[n] - cpu0.get(n, 0.0)) / span, 2),
                              "cpu_s_after_stream": round(cpu2.get(n, 0.0) - cpu1[n], 2)}
                          for n in cpu1 if n != player.name}}
        figures["final_after_stream_s"] = round(report["at"] - played, 2)
        time.sleep(1.0)  # the last states still in flight
    finally:
        load1 = os.getloadavg()
        graph.stop()
        if args.keep:
            keep = Path(args.keep)
            keep.mkdir(parents=True, exist_ok=True)
            for log in (tmp / "logs").glob("*.log"):
                (keep / log.name).write_bytes(log.read_bytes())
        local.nodes["reisom_recorder"].finish() if "reisom_recorder" in local.nodes else None
        local.stop()
        if probe is not None:
            probe.close()
        scope.release()
    figures["load_average_before_after"] = [round(load0[0], 2), round(load1[0], 2)]
    if report["status"] != "ok":
        raise RuntimeError(f"the live reconstruction failed: {report['message']}")
    if args.keep:
        (Path(args.keep) / "live.mcap").write_bytes(out_bag.read_bytes())
    # per stage: processed rate (its own reports) and coverage (the optimizer's, on the camera's frames)
    live = report["details"].get("live", {})
    stages = probe.stage_reports()
    figures["stages"] = {}
    for stage, cov in live.get("coverage", {}).items():
        own = stages.get(stage, {}).get("last", {})
        figures["stages"][stage] = {"processed_hz": own.get("processed_hz"), **cov}
    figures["reconstruction_coverage"] = live.get("reconstruction_coverage")
    figures.update(_state_figures(probe, frames, args.rate))
    figures["windows"] = live.get("windows")
    figures["perceived_states"] = live.get("perceived_states")
    figures["perceived_side"] = live.get("perceived_side")
    figures["optimizer_latency"] = {k: live.get(k) for k in ("latency_s", "latency_after_window_s",
                                                             "refined_latency_s")}
    for key in ("window_runs", "frames_refined_by_windows", "final_only", "latency_after_window_parts"):
        figures[key] = live.get(key)
    from reisom_nodes.stage_status import status_line

    with probe.lock:
        figures["status_messages"] = probe.status_count
        figures["status_lines"] = dict(status_line(m) for m in probe.statuses.values())
    result = read_result_bag(out_bag)
    figures["result_frames"] = result.num_frames
    figures["_result"] = result
    return figures


def _synth_bag(frames: int, out: Path) -> tuple[Path, Path]:
    """The bench bag: BENCH_SYNTH with ``frames`` frames (-> input.mcap, gt.npz under ``out``)."""
    from reisom_core.errors import ConfigError
    from reisom_core.synth import SynthConfig, generate_sequence, write_synth_dir

    if frames < 2:
        raise ConfigError(f"--frames {frames}: a stream needs at least 2 frames")
    t0 = time.monotonic()
    seq = generate_sequence(SynthConfig(frames=frames, **BENCH_SYNTH))
    bag, gt = write_synth_dir(out, seq, raw_only=True)
    print(f"bench bag: {frames} frames synthesized in {time.monotonic() - t0:.1f} s ({bag})", flush=True)
    return Path(bag), Path(gt)


def run(args: argparse.Namespace) -> int:
    from reisom_core.evaluation import evaluate_result_dir
    from reisom_core.synth.sequence import load_gt

    with tempfile.TemporaryDirectory(prefix="reisom_bench_live_") as tmp_name:
        tmp = Path(tmp_name)
        if args.bag:
            if args.frames is not None:
                from reisom_core.errors import ConfigError

                raise ConfigError("--frames synthesizes the bench bag: give it or --bag, not both")
            bag = Path(args.bag)
            gt_path = Path(args.gt) if args.gt else bag.with_suffix(".gt.npz")
            if not gt_path.is_file():
                gt_path = bag.parent / (bag.stem + ".gt.npz")
            source = str(bag)
        else:
            frames = DEFAULT_FRAMES if args.frames is None else args.frames
            bag, gt_path = _synth_bag(frames, tmp / "synth")
            source = f"bags/hoi4d_mug_raw.mcap's recipe with {frames} frames (synthesized here)"
        gt = load_gt(gt_path)
        figures: dict[str, Any] = {"bag": source, "gt": str(gt_path)}
        live = _live_run(args, bag, tmp)
        result = live.pop("_result")
        figures["live"] = live
        res_ns = np.round(np.asarray(result.stamps_s) * 1e9).astype(np.int64)
        figures["live"]["metrics"] = _metrics_on(gt, result, res_ns)
        # the object model is fused by the graph: its object frame is its own, not the ground truth mesh's, so the
        # object alignment also turns the whole reconstruction by the model's orientation (frame 0's object
        # rotation against the ground truth's: 140-170 deg on the bench's mug), and MPJPE (root-aligned, not
        # rotation-aligned) and MRPE with it; the camera alignment does not depend on the model's frame
        figures["live"]["metrics_camera_aligned"] = _metrics_on(gt, result, res_ns, "camera")
        if not args.no_offline:
            from reisom_core.io.results import load_result

            from reisom_nodes.offline import OfflineOptions, reconstruct_offline

            t0 = time.monotonic()
            reconstruct_offline(bag, tmp / "offline", OfflineOptions(progress=False, previews=False))
            figures["offline_s"] = round(time.monotonic() - t0, 1)
            figures["offline_metrics"] = evaluate_result_dir(tmp / "offline", gt_path)["reisom"]
            offline = load_result(tmp / "offline").result
            figures["offline_metrics_on_live_frames"] = _metrics_on(gt, offline, res_ns)
            figures["offline_metrics_on_live_frames_camera_aligned"] = _metrics_on(gt, offline, res_ns, "camera")
    _print(figures)
    if args.json:
        Path(args.json).write_text(json.dumps(figures, indent=2, default=float) + "\n")
    return 0


def _fmt(v: Any, spec: str = ".1f") -> str:
    return "-" if v is None or (isinstance(v, float) and not np.isfinite(v)) else format(v, spec)


def _print(f: dict[str, Any]) -> None:
    live = f["live"]
    print(f"\nreisom bench live: {f['bag']} ({live['frames']} frames) at rate {live['rate']}; "
          f"load average {live['load_average_before_after'][0]} -> {live['load_average_before_after'][1]} "
          f"(2 cores: other work on the machine makes these figures pessimistic)")
    cpu = (live.get("cpu_during_stream") or {}).get("nodes", {})
    node_of = {"hand": "reisom_hand", "scene": "reisom_scene", "pose": "reisom_object_pose", "mask": "reisom_mask"}
    print("| stage | frames/s over the stream | frames processed | frames | coverage of frames | coverage of duration "
          "| CPU while the stream ran (cores) |")
    print("|---|---|---|---|---|---|---|")
    for stage, s in live["stages"].items():
        used = cpu.get(node_of.get(stage, ""), {}).get("cores_used")
        print(f"| {stage} | {s['processed'] / max(live['bag_s'], 1e-3):.1f} | {s['processed']} | {s['frames']} | "
              f"{100 * s['frame_fraction']:.0f} % | {100 * s['duration_fraction']:.0f} % | {_fmt(used, '.2f')} |")
    rc = live.get("reconstruction_coverage") or {}
    if rc:
        print(f"reconstruction: {live['result_frames']} frames, {100 * rc['duration_fraction']:.0f} % of the "
              f"sequence's duration (target >= 90 %)")
    frames_by = ", ".join(f"{n} in {k}" for k, n in sorted(live["hand_states_during_stream_by_frame"].items()))
    print(f"hand states: {live['hand_states']} frames with a state; {live['hand_states_during_stream']} while the "
          f"stream ran ({live['stream_s']:.1f} s here, {live['bag_s']:.1f} s in the bag; "
          f"{frames_by or 'none'}), {live['hand_states_after_stream']} after it (the final run); "
          f"{live.get('perceived_states')} perceived at once, {live.get('windows')} windows")
    if live.get("perceived_side"):
        print(f"perceived side: {live['perceived_side']['reason']}")
    print(f"hand-state rate while the stream ran: {live['hand_state_hz_during_stream']:.1f} Hz, over its second "
          f"half {live['hand_state_hz_second_half']:.1f} Hz (target >= 10 Hz)")
    lat = live.get("latency_s") or {}
    during = live.get("latency_during_stream_s") or {}
    opt = live.get("optimizer_latency") or {}
    refined = opt.get("refined_latency_s") or {}
    after = opt.get("latency_after_window_s") or {}
    runs = live.get("window_runs") or {}
    final_only = live.get("final_only") or {}
    print(f"latency after a window closed -> its refined states (the target: p95 <= 1 s; a window closes when the "
          f"hand stage's frame at or past its end reaches the optimizer; at the optimizer): median "
          f"{_fmt(after.get('median'), '.2f')} s, p95 {_fmt(after.get('p95'), '.2f')} s, max "
          f"{_fmt(after.get('max'), '.2f')} s, over the {live.get('frames_refined_by_windows') or 0} frames windows "
          f"refined (of {live['result_frames']})")
    if runs:
        print(f"window runs: {runs['count']}, {_fmt(runs['frames']['median'], '.0f')} frames each (median; "
              f"{_fmt(runs['new_frames']['median'], '.0f')} new), {_fmt(runs['wall_s']['median'], '.2f')} s each "
              f"(median, p95 {_fmt(runs['wall_s']['p95'], '.2f')} s; reconstruct() alone "
              f"{_fmt(runs['reconstruct_s']['median'], '.2f')} s)")
    parts = (live.get("latency_after_window_parts") or {}).get("parts_s") or {}
    if parts:  # reisom_core.live.latency: the parts add up to each frame's latency after its window closed
        print("latency after a window closed, by part (median / p95 / mean over the frames windows refined, s): "
              + ", ".join(f"{k} {_fmt(v['median'], '.2f')} / {_fmt(v['p95'], '.2f')} / {_fmt(v['mean'], '.2f')}"
                          for k, v in parts.items()))
        wr = (live.get("latency_after_window_parts") or {}).get("runs") or {}
        if wr.get("cpu_s_median") is not None:
            print(f"a window run: {_fmt(wr['wall_s_median'], '.2f')} s wall, its job's CPU "
                  f"{_fmt(wr['cpu_s_median'], '.2f')} s (median over {wr['count']} runs)")
    no_window = final_only.get("frames", 0)
    after_end = final_only.get("after_stream_end_s") or {}
    print(f"frames no window reached: {no_window}" + (
        f", first refined by the final run {_fmt(after_end.get('median'), '.1f')} s after the stream's end"
        if no_window else "") + f"; final run {live['final_after_stream_s']:.1f} s after the stream")
    print(f"latency frame -> its first hand state (perceived at once or refined; camera_info and state arrival "
          f"here): median {_fmt(lat.get('median'), '.2f')} s, p95 {_fmt(lat.get('p95'), '.2f')} s over all "
          f"{lat.get('count', 0)} frames; over the {during.get('count', 0)} states while the stream ran: median "
          f"{_fmt(during.get('median'), '.2f')} s, p95 {_fmt(during.get('p95'), '.2f')} s")
    print(f"latency frame -> its refined state, at the optimizer: median {_fmt(refined.get('median'), '.2f')} s, "
          f"p95 {_fmt(refined.get('p95'), '.2f')} s ({refined.get('count', 0)} frames)")
    cpu = live.get("cpu_during_stream")
    if cpu:
        used = sum(n["cores_used"] for n in cpu["nodes"].values())
        print(f"CPU while the stream ran ({cpu['stream_s']:.1f} s, {cpu['cores']} cores; the optimizer with its "
              f"run worker): " + ", ".join(f"{k.removeprefix('reisom_')} {v['cores_used']:.2f}"
                                           for k, v in sorted(cpu["nodes"].items())) + f" cores; {used:.2f} in all")
    if live.get("status_messages", -1) >= 0:
        print(f"/reisom/status: {live['status_messages']} StageStatus messages; the last of each node:")
        for node, line in sorted(live.get("status_lines", {}).items()):
            print(f"  {node}: {line}")
    else:
        print("/reisom/status: not available here (reisom_msgs built before StageStatus: make install)")
    rows = [("live", "object", live["metrics"])]
    if live.get("metrics_camera_aligned"):
        rows.append(("live", "camera", live["metrics_camera_aligned"]))
    if "offline_metrics" in f:
        rows += [("offline, all frames", "object", f["offline_metrics"]),
                 ("offline, the live run's frames", "object", f["offline_metrics_on_live_frames"])]
        if f.get("offline_metrics_on_live_frames_camera_aligned"):
            rows.append(("offline, the live run's frames", "camera",
                         f["offline_metrics_on_live_frames_camera_aligned"]))
    print("aligned by: object = frame 0's object pose (the object model's own frame: a fused model's differs from "
          "the ground truth mesh's, which turns the whole hand), camera = frame 0's camera pose")
    print("| run | aligned by | MPJPE mm | MRPE mm | IV-mean cm3 | JM |")
    print("|---|---|---|---|---|---|")
    for name, align, m in rows:
        print(f"| {name} | {align} | {_fmt(m['mpjpe_mm'])} | {_fmt(m['mrpe_mm'])} | {_fmt(m['iv_mean_cm3'], '.2f')} | "
              f"{_fmt(m['jm'], '.2f')} |")
    if "offline_metrics" in f:
        ratio = live["metrics"]["mrpe_mm"] / f["offline_metrics_on_live_frames"]["mrpe_mm"]
        print(f"MRPE live / offline (same frames): {ratio:.2f}x (target <= 1.2x)")
        cam = f.get("offline_metrics_on_live_frames_camera_aligned")
        if cam and live.get("metrics_camera_aligned"):
            print(f"MRPE live / offline (same frames, camera-aligned): "
                  f"{live['metrics_camera_aligned']['mrpe_mm'] / cam['mrpe_mm']:.2f}x")
